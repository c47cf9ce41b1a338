//! The Carrier estimator: a Kalman filter (paper §IV, eqs. 40–47) with latency-exact fusion,
//! gating, re-initialisation and a track status (docs/estimator.md).
//!
//! Time: the filter state lives at the capture time of the last fused measurement. A new
//! measurement is predicted to its own capture time and fused there, against the Follower pose
//! interpolated at that time; [`Estimator::estimate_at`] predicts (without mutating) to `now`.
//!
//! Symbols (inside the algorithm only): x state, P its covariance, F transition, Q process
//! noise, H measurement matrix, R measurement noise, z innovation, Z its covariance, K gain.

use crate::filter::{Kalman, PositionMeasurement, TrackFilter};
use crate::history::{FollowerHistory, FollowerSample, HistoryError};
use crate::manoeuvre::ManoeuvreDetector;
use crate::model::{ConstantVelocity, MotionModel};
use crate::params::EstimatorParams;
use remora_core::check::{Checker, InvalidValues};
use remora_core::{Mat3, Vec3};
use std::fmt;

/// One marker detection from the vision process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerObservation {
    /// Capture time of the camera frame (s, the host's monotonic clock): the time the
    /// measurement is valid at, not the time it arrives.
    pub capture_s: f64,
    /// Position of the marker (deck centre) in the camera frame (m, OpenCV: x right, y down,
    /// z along the optical axis).
    pub position_camera_m: Vec3,
    /// Covariance of `position_camera_m` as the vision process estimated it (m², camera frame;
    /// zeros = not estimated). The update's R is this with every eigenvalue raised to at least
    /// `r_meas` ([`measurement_noise`]).
    pub covariance_camera_m2: Mat3,
}

/// The R of the update for a measurement of covariance `covariance` (m², symmetric PSD, camera
/// frame): the same principal axes, every variance raised to at least `floor` (m², > 0). A zero
/// (not estimated) covariance gives `floor · I`, the paper's R = r_meas I. The floor stands for
/// what the vision's own model does not know (calibration, mounting, Follower attitude and time
/// errors). `None` if `covariance` is not finite.
pub fn measurement_noise(covariance: &Mat3, floor: f64) -> Option<Mat3> {
    if !covariance.iter().all(|v| v.is_finite()) {
        return None;
    }
    let sym = (covariance + covariance.transpose()) * 0.5;
    let eig = sym.symmetric_eigen();
    let clamped = eig.eigenvalues.map(|l| l.max(floor));
    Some(eig.eigenvectors * Mat3::from_diagonal(&clamped) * eig.eigenvectors.transpose())
}

/// The camera's fixed mounting on the Follower and the measurement model (paper eq. 41,
/// docs/estimator.md): y = C_bc (R_fᵀ (x_t − x_f) − b_c).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraMount {
    /// C_bc: body FLU → camera OpenCV.
    pub rotation_body: Mat3,
    /// b_c: camera optical centre in the body frame (m, FLU).
    pub offset_body_m: Vec3,
}

impl CameraMount {
    /// The mounting given by the parameters.
    pub fn from_params(p: &EstimatorParams) -> Self {
        Self {
            rotation_body: p.camera_rotation(),
            offset_body_m: Vec3::from(p.camera_offset_body_m),
        }
    }

    /// The measurement the camera would make of a Carrier marker at `carrier_enu_m` from the
    /// Follower state `follower`: C_bc (R_fᵀ (x_t − x_f) − b_c), m in the camera frame.
    pub fn measure(&self, follower: &FollowerSample, carrier_enu_m: &Vec3) -> Vec3 {
        let rel_body = follower
            .attitude
            .inverse_transform_vector(&(carrier_enu_m - follower.position_enu_m));
        self.rotation_body * (rel_body - self.offset_body_m)
    }

    /// The Carrier position (ENU, m) that gives the camera measurement `y`:
    /// x_f + R_f (C_bcᵀ y + b_c).
    pub fn invert(&self, follower: &FollowerSample, y_camera_m: &Vec3) -> Vec3 {
        let rel_body = self.rotation_body.transpose() * y_camera_m + self.offset_body_m;
        follower.position_enu_m + follower.attitude.transform_vector(&rel_body)
    }

    /// ∂y/∂x_t = C_bc R_fᵀ (the position block of H; the rest of H is zero).
    pub fn jacobian_position(&self, follower: &FollowerSample) -> Mat3 {
        self.rotation_body * follower.attitude.to_rotation_matrix().matrix().transpose()
    }
}

/// Track status, for guidance and the supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimatorStatus {
    /// No estimate yet (position and velocity are NaN), or the filter was (re-)initialised from
    /// a single measurement and the velocity is not observed yet (it reads 0 with the initial
    /// velocity std).
    Initializing,
    /// At least two measurements fused since (re-)initialisation, the last one no older than
    /// `coast_after_s`.
    Tracking,
    /// No accepted measurement for more than `coast_after_s`: the estimate is a prediction.
    Coasting,
    /// No accepted measurement for more than `lost_after_s`: the estimate is not to be used,
    /// and the next measurement re-initialises the filter.
    Lost,
}

/// Rejected measurements, by reason (counts since construction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectionCounts {
    /// Outside the innovation gate (zᵀ Z⁻¹ z > gate_chi2).
    pub gated: u64,
    /// Captured before the filter time (the last fused capture time).
    pub out_of_order: u64,
    /// No Follower pose at the capture time (history empty, too old or in the future).
    pub no_follower_pose: u64,
    /// Non-finite capture time or position, or a numerically failed update.
    pub non_finite: u64,
}

impl RejectionCounts {
    /// Every rejection.
    pub fn total(&self) -> u64 {
        self.gated + self.out_of_order + self.no_follower_pose + self.non_finite
    }
}

/// The Carrier state at a time, with its uncertainty and the track's health.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarrierEstimate {
    /// Time of validity (s): the `now` asked for.
    pub t_s: f64,
    /// Carrier (deck centre) position, ENU (m). NaN if there is no estimate yet.
    pub position_enu_m: Vec3,
    /// Carrier velocity, ENU (m/s). NaN if there is no estimate yet.
    pub velocity_enu_m_s: Vec3,
    /// Standard deviation of each position component (m). Infinite if no estimate.
    pub position_std_m: Vec3,
    /// Standard deviation of each velocity component (m/s). Infinite if no estimate.
    pub velocity_std_m_s: Vec3,
    /// Track status.
    pub status: EstimatorStatus,
    /// The manoeuvre detector's fading average of the measurements' NIS, ε̄ (dimensionless,
    /// ≥ 0; χ²(3) mean 3 on a quiet Carrier; [`crate::manoeuvre`]). NaN without a track.
    pub manoeuvre_nis: f64,
    /// The detector's bias statistic β of the whitened innovations' fading mean
    /// (dimensionless, ≥ 0; χ²(3) on a quiet Carrier). NaN without a track.
    pub manoeuvre_bias: f64,
    /// The detector declares the Carrier manoeuvring (ε̄ above `nis_threshold`, detector
    /// enabled): its last measurements disagreed with the motion model. False without a track.
    pub manoeuvring: bool,
    /// `now` − capture time of the last accepted measurement (s, ≥ 0). Infinite if none.
    pub age_s: f64,
    /// Capture time of the last accepted measurement (s): the `origin` of this estimate in the
    /// latency chain. None if none.
    pub last_capture_s: Option<f64>,
    /// Measurements accepted (fused or used to initialise).
    pub accepted: u64,
    /// Measurements rejected, all reasons (`rejected_by.total()`).
    pub rejected: u64,
    /// Measurements rejected, by reason.
    pub rejected_by: RejectionCounts,
    /// Times the filter was (re-)initialised from one measurement (the first time included).
    pub initialisations: u64,
    /// Follower states refused by the history (non-finite or not increasing in time).
    pub follower_samples_rejected: u64,
}

/// Why the filter was (re-)initialised rather than updated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitReason {
    /// First measurement ever (or after [`Estimator::reset`]).
    First,
    /// The previous accepted measurement was more than `lost_after_s` before this one.
    AfterLost,
    /// The previous `max_reject_streak` measurements were all gated out.
    AfterRejectStreak,
}

/// What happened to an accepted measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fused {
    /// The filter was initialised from this measurement alone.
    Initialised(InitReason),
    /// The measurement was fused; `nis` is its normalised innovation squared zᵀ Z⁻¹ z.
    Updated {
        /// zᵀ Z⁻¹ z (dimensionless).
        nis: f64,
    },
}

/// Why a measurement was not used. The filter state is unchanged in every case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// A non-finite capture time or position, or an update that would give a non-finite state.
    NonFinite,
    /// Captured before the filter's time (the capture time of the last fused measurement).
    OutOfOrder {
        /// The measurement's capture time (s).
        capture_s: f64,
        /// The filter's time (s).
        filter_s: f64,
    },
    /// No Follower pose at the capture time.
    NoFollowerPose(HistoryError),
    /// Outside the innovation gate.
    Gated {
        /// zᵀ Z⁻¹ z (dimensionless), > gate_chi2.
        nis: f64,
    },
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::NonFinite => write!(f, "non-finite measurement"),
            Rejection::OutOfOrder {
                capture_s,
                filter_s,
            } => write!(
                f,
                "measurement captured at {capture_s} s is older than the filter time {filter_s} s"
            ),
            Rejection::NoFollowerPose(e) => write!(f, "no Follower pose: {e}"),
            Rejection::Gated { nis } => write!(f, "outside the innovation gate (NIS {nis})"),
        }
    }
}

impl std::error::Error for Rejection {}

/// The filter's state at its time.
#[derive(Debug, Clone, Copy)]
struct Track<S> {
    /// Capture time of the last fused measurement (s).
    t_s: f64,
    /// The filter state x̂⁺, P⁺ (per mode for an IMM).
    state: S,
    /// The manoeuvre detector on this track's innovations.
    manoeuvre: ManoeuvreDetector,
    /// Measurements used since (re-)initialisation (1 after initialisation).
    fused: u32,
}

/// The Carrier estimator around the filter `F` (one Kalman filter on a motion model, or an
/// IMM). [`CarrierEstimator`] is the paper's constant-velocity filter.
#[derive(Debug, Clone)]
pub struct Estimator<F: TrackFilter> {
    params: EstimatorParams,
    camera: CameraMount,
    filter: F,
    history: FollowerHistory,
    track: Option<Track<F::State>>,
    reject_streak: u32,
    accepted: u64,
    rejected_by: RejectionCounts,
    initialisations: u64,
    follower_samples_rejected: u64,
}

/// The paper's filter: constant-velocity model, state [x_t, v_t].
pub type CarrierEstimator = Estimator<Kalman<ConstantVelocity, 6>>;

impl Estimator<Kalman<ConstantVelocity, 6>> {
    /// The paper's constant-velocity estimator (whatever `params.model` says). Refuses invalid
    /// parameters (keys as in [`EstimatorParams::validate`], without a section).
    pub fn new(params: EstimatorParams) -> Result<Self, InvalidValues> {
        let model = ConstantVelocity {
            q_v: params.q_v,
            nominal_dt_s: params.nominal_dt_s(),
        };
        Self::with_filter(params, Kalman { model })
    }
}

impl<M: MotionModel<N>, const N: usize> Estimator<Kalman<M, N>> {
    /// An estimator with one Kalman filter on any motion model whose state starts with
    /// position and velocity.
    pub fn with_model(params: EstimatorParams, model: M) -> Result<Self, InvalidValues> {
        assert!(
            N >= 6,
            "a motion model's state starts with position and velocity"
        );
        Self::with_filter(params, Kalman { model })
    }
}

impl<F: TrackFilter> Estimator<F> {
    /// An estimator around any filter.
    pub fn with_filter(params: EstimatorParams, filter: F) -> Result<Self, InvalidValues> {
        let mut c = Checker::new();
        params.validate(&mut c);
        c.finish()?;
        Ok(Self {
            camera: CameraMount::from_params(&params),
            history: FollowerHistory::new(
                params.follower_history_s,
                params.follower_max_extrapolation_s,
            ),
            params,
            filter,
            track: None,
            reject_streak: 0,
            accepted: 0,
            rejected_by: RejectionCounts::default(),
            initialisations: 0,
            follower_samples_rejected: 0,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &EstimatorParams {
        &self.params
    }

    /// The filter (model and its parameters).
    pub fn filter(&self) -> &F {
        &self.filter
    }

    /// The camera mounting and measurement model in use.
    pub fn camera(&self) -> &CameraMount {
        &self.camera
    }

    /// The Follower state history.
    pub fn history(&self) -> &FollowerHistory {
        &self.history
    }

    /// The filter's time (s) and state, if initialised (for logs and golden tests).
    pub fn state(&self) -> Option<(f64, &F::State)> {
        self.track.as_ref().map(|t| (t.t_s, &t.state))
    }

    /// Whether the manoeuvre detector declares the Carrier manoeuvring ([`crate::manoeuvre`]);
    /// false without a track.
    pub fn manoeuvring(&self) -> bool {
        self.track
            .as_ref()
            .is_some_and(|t| t.manoeuvre.manoeuvring(&self.params.manoeuvre))
    }

    /// Forgets the track (the next measurement initialises); keeps the Follower history and
    /// the counts.
    pub fn reset(&mut self) {
        self.track = None;
        self.reject_streak = 0;
    }

    /// Records a Follower state (strictly increasing in time, finite). A refused sample is
    /// counted in `follower_samples_rejected`.
    pub fn push_follower(&mut self, sample: FollowerSample) -> Result<(), HistoryError> {
        let r = self.history.push(sample);
        if r.is_err() {
            self.follower_samples_rejected += 1;
        }
        r
    }

    /// Uses one marker measurement: predicts the filter to its capture time and fuses it there
    /// against the Follower pose at that time, or initialises the filter from it (first, after
    /// `Lost`, or after `max_reject_streak` gated measurements). A rejected measurement leaves
    /// the filter unchanged and is counted by reason.
    pub fn fuse(&mut self, m: &MarkerObservation) -> Result<Fused, Rejection> {
        let r = self.fuse_inner(m);
        match &r {
            Ok(_) => self.accepted += 1,
            Err(Rejection::NonFinite) => self.rejected_by.non_finite += 1,
            Err(Rejection::OutOfOrder { .. }) => self.rejected_by.out_of_order += 1,
            Err(Rejection::NoFollowerPose(_)) => self.rejected_by.no_follower_pose += 1,
            Err(Rejection::Gated { .. }) => self.rejected_by.gated += 1,
        }
        r
    }

    fn fuse_inner(&mut self, m: &MarkerObservation) -> Result<Fused, Rejection> {
        let y = m.position_camera_m;
        if !m.capture_s.is_finite() || !y.iter().all(|v| v.is_finite()) {
            return Err(Rejection::NonFinite);
        }
        let Some(r) = measurement_noise(&m.covariance_camera_m2, self.params.r_meas) else {
            return Err(Rejection::NonFinite);
        };
        if let Some(track) = &self.track
            && m.capture_s < track.t_s
        {
            return Err(Rejection::OutOfOrder {
                capture_s: m.capture_s,
                filter_s: track.t_s,
            });
        }
        let follower = self
            .history
            .at(m.capture_s)
            .map_err(Rejection::NoFollowerPose)?;

        let init = match &self.track {
            None => Some(InitReason::First),
            Some(t) if m.capture_s - t.t_s > self.params.lost_after_s => {
                Some(InitReason::AfterLost)
            }
            Some(_) if self.reject_streak >= self.params.max_reject_streak => {
                Some(InitReason::AfterRejectStreak)
            }
            Some(_) => None,
        };
        if let Some(reason) = init {
            let position = self.camera.invert(&follower, &y);
            let state = self.filter.initial(
                &position,
                self.params.r_meas,
                self.params.initial_velocity_std_m_s.powi(2),
            );
            self.track = Some(Track {
                t_s: m.capture_s,
                state,
                manoeuvre: ManoeuvreDetector::default(),
                fused: 1,
            });
            self.reject_streak = 0;
            self.initialisations += 1;
            return Ok(Fused::Initialised(reason));
        }
        let track = self.track.as_ref().expect("initialised above");

        // Prediction to the capture time (eqs. 43–44).
        let dt_s = m.capture_s - track.t_s;
        let mut predicted = self.filter.predict(&track.state, dt_s);

        // The measurement, linear in the Carrier position: y = H p + c, H = C_bc R_fᵀ.
        let measurement = PositionMeasurement {
            y,
            h: self.camera.jacobian_position(&follower),
            offset: self.camera.measure(&follower, &Vec3::zeros()),
            r,
        };
        // The manoeuvre detector reads the innovation against the nominal prediction; while it
        // fires, the prediction carries the manoeuvre noise too.
        let Some(u) = self.filter.whitened_innovation(&predicted, &measurement) else {
            return Err(Rejection::NonFinite);
        };
        let nominal_nis = u.norm_squared();
        let mp = &self.params.manoeuvre;
        let mut manoeuvre = track.manoeuvre;
        manoeuvre.observe_innovation(mp, u.into(), dt_s);
        if let Some(t) = self.track.as_mut() {
            t.manoeuvre = manoeuvre;
        }
        let track = self.track.as_ref().expect("initialised above");
        let nis = if manoeuvre.manoeuvring(mp) {
            predicted = self
                .filter
                .add_manoeuvre_noise(&predicted, mp.accel_psd_m2_s3, dt_s);
            let Some(nis) = self.filter.nis(&predicted, &measurement) else {
                return Err(Rejection::NonFinite);
            };
            nis
        } else {
            nominal_nis
        };
        // Gate (eq. 47) on the normalised innovation squared zᵀ Z⁻¹ z.
        if nis > self.params.gate_chi2 {
            self.reject_streak = self.reject_streak.saturating_add(1);
            return Err(Rejection::Gated { nis });
        }

        // Correction (eqs. 45–46).
        let Some(state) = self.filter.update(&predicted, &measurement) else {
            return Err(Rejection::NonFinite);
        };
        let fused = track.fused.saturating_add(1);
        self.track = Some(Track {
            t_s: m.capture_s,
            state,
            manoeuvre,
            fused,
        });
        self.reject_streak = 0;
        Ok(Fused::Updated { nis })
    }

    /// The Carrier state predicted to `now_s` (s), without changing the filter. If `now_s`
    /// precedes the filter time (the last fused capture), the filter state itself is returned.
    /// A non-finite `now_s` gives NaN values and status `Lost`.
    pub fn estimate_at(&self, now_s: f64) -> CarrierEstimate {
        let mut e = CarrierEstimate {
            t_s: now_s,
            position_enu_m: Vec3::repeat(f64::NAN),
            velocity_enu_m_s: Vec3::repeat(f64::NAN),
            position_std_m: Vec3::repeat(f64::INFINITY),
            velocity_std_m_s: Vec3::repeat(f64::INFINITY),
            status: EstimatorStatus::Initializing,
            manoeuvre_nis: f64::NAN,
            manoeuvre_bias: f64::NAN,
            manoeuvring: false,
            age_s: f64::INFINITY,
            last_capture_s: self.track.as_ref().map(|t| t.t_s),
            accepted: self.accepted,
            rejected: self.rejected_by.total(),
            rejected_by: self.rejected_by,
            initialisations: self.initialisations,
            follower_samples_rejected: self.follower_samples_rejected,
        };
        let Some(track) = &self.track else {
            return e;
        };
        if !now_s.is_finite() {
            e.status = EstimatorStatus::Lost;
            return e;
        }
        let ahead_s = (now_s - track.t_s).max(0.0);
        let mut predicted = self.filter.predict(&track.state, ahead_s);
        let mp = &self.params.manoeuvre;
        e.manoeuvre_nis = track.manoeuvre.average();
        e.manoeuvre_bias = track.manoeuvre.bias_statistic();
        e.manoeuvring = track.manoeuvre.manoeuvring(mp);
        // The published σ: the manoeuvre noise while the detector fires, else the noise of a
        // manoeuvre that may have started unseen since the last measurement.
        let psd = if track.manoeuvre.manoeuvring(mp) {
            mp.accel_psd_m2_s3
        } else if mp.enabled {
            mp.unseen_accel_psd_m2_s3
        } else {
            0.0
        };
        if psd > 0.0 {
            predicted = self.filter.add_manoeuvre_noise(&predicted, psd, ahead_s);
        }
        let (x, p) = self.filter.moments(&predicted);
        e.position_enu_m = x.fixed_rows::<3>(0).into_owned();
        e.velocity_enu_m_s = x.fixed_rows::<3>(3).into_owned();
        e.position_std_m = Vec3::new(p[(0, 0)], p[(1, 1)], p[(2, 2)]).map(f64::sqrt);
        e.velocity_std_m_s = Vec3::new(p[(3, 3)], p[(4, 4)], p[(5, 5)]).map(f64::sqrt);
        e.age_s = (now_s - track.t_s).max(0.0);
        e.status = if e.age_s > self.params.lost_after_s {
            EstimatorStatus::Lost
        } else if e.age_s > self.params.coast_after_s {
            EstimatorStatus::Coasting
        } else if track.fused < 2 {
            EstimatorStatus::Initializing
        } else {
            EstimatorStatus::Tracking
        };
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::Quat;

    use remora_testkit::Rng;

    /// Follower 2 m above the Carrier's path, moving in a straight line and rotating at a
    /// constant body rate (tilted, yawing): exactly what the history interpolates without error.
    fn follower_at(t: f64) -> FollowerSample {
        let v = Vec3::new(0.35, 0.1, -0.05);
        let rate = Vec3::new(0.05, -0.04, 0.5); // rad/s, body
        FollowerSample {
            t_s: t,
            position_enu_m: Vec3::new(-0.5, 0.3, 3.0) + v * t,
            velocity_enu_m_s: v,
            attitude: Quat::from_euler_angles(0.08, -0.05, 0.4) * Quat::from_scaled_axis(rate * t),
        }
    }

    /// Carrier on a straight line at constant velocity.
    fn carrier_at(t: f64) -> (Vec3, Vec3) {
        let v = Vec3::new(0.4, 0.15, -0.02);
        (Vec3::new(0.0, 0.0, 1.0) + v * t, v)
    }

    const FOLLOWER_DT: f64 = 0.005;

    fn follower_time(i: usize) -> f64 {
        i as f64 * FOLLOWER_DT
    }

    fn observe(est: &CarrierEstimator, t: f64, noise: Vec3) -> MarkerObservation {
        MarkerObservation {
            capture_s: t,
            position_camera_m: est.camera().measure(&follower_at(t), &carrier_at(t).0) + noise,
            covariance_camera_m2: Mat3::zeros(),
        }
    }

    /// Runs `duration_s` of 200 Hz Follower states and 30 Hz measurements delivered
    /// `latency_s` after capture; `corrupt(k, y)` may alter measurement k. Calls `each` with the
    /// estimate at every Follower tick and returns the fusion results.
    fn run(
        est: &mut CarrierEstimator,
        duration_s: f64,
        latency_s: f64,
        noise_sigma: f64,
        seed: u64,
        mut corrupt: impl FnMut(usize, Vec3) -> Vec3,
        mut each: impl FnMut(f64, &CarrierEstimate),
    ) -> Vec<(usize, Result<Fused, Rejection>)> {
        let mut rng = Rng(seed);
        let capture = |k: usize| 0.0123 + k as f64 / 30.0;
        let mut k_next = 0;
        let mut results = Vec::new();
        let mut i = 0;
        while follower_time(i) <= duration_s {
            let now = follower_time(i);
            est.push_follower(follower_at(now)).unwrap();
            while capture(k_next) + latency_s <= now {
                let t = capture(k_next);
                let mut m = observe(est, t, rng.normal3::<Vec3>(noise_sigma));
                m.position_camera_m = corrupt(k_next, m.position_camera_m);
                results.push((k_next, est.fuse(&m)));
                k_next += 1;
            }
            each(now, &est.estimate_at(now));
            i += 1;
        }
        results
    }

    #[test]
    fn converges_to_a_constant_velocity_carrier() {
        // GIVEN the paper's filter, a moving and rotating Follower, a constant-velocity Carrier,
        // 30 Hz measurements with the paper's noise (σ = 0.1 m) and 60 ms latency
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        let (mut n, mut sq_p, mut sq_v, mut nees) = (0.0, 0.0, 0.0, 0.0);
        // WHEN run for 30 s
        let results = run(
            &mut est,
            30.0,
            0.06,
            0.1,
            7,
            |_, y| y,
            |now, e| {
                if now < 15.0 {
                    return;
                }
                let (p, v) = carrier_at(now);
                let (ep, ev) = (e.position_enu_m - p, e.velocity_enu_m_s - v);
                n += 1.0;
                sq_p += ep.norm_squared();
                sq_v += ev.norm_squared();
                for i in 0..3 {
                    nees += (ep[i] / e.position_std_m[i]).powi(2)
                        + (ev[i] / e.velocity_std_m_s[i]).powi(2);
                }
                assert_eq!(e.status, EstimatorStatus::Tracking, "t = {now}");
            },
        );
        // THEN the errors over the last 15 s are small
        let (rms_p, rms_v) = ((sq_p / n).sqrt(), (sq_v / n).sqrt());
        // (the filter's own std at the paper's tuning is 0.037 m and 0.083 m/s per axis)
        assert!(rms_p < 0.08, "position RMS {rms_p} m");
        assert!(rms_v < 0.12, "velocity RMS {rms_v} m/s");
        // AND the reported std is consistent with them (NEES per component ≈ 1)
        let nees = nees / (6.0 * n);
        assert!(nees > 0.2 && nees < 3.0, "NEES per component {nees}");
        // AND every measurement was used except ≈5% false gate rejections
        let e = est.estimate_at(30.0);
        assert_eq!(e.accepted + e.rejected, results.len() as u64);
        assert_eq!(e.rejected, e.rejected_by.gated);
        assert!((e.rejected as f64) < 0.1 * results.len() as f64, "{e:?}");
        assert_eq!(e.initialisations, 1);
    }

    #[test]
    fn gates_out_outliers_and_counts_them() {
        // GIVEN every 7th measurement displaced by 1.5 m (lower noise, so that false rejections
        // of good measurements are rare)
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        let mut rng = Rng(99);
        let outlier = |k: usize| k > 10 && k.is_multiple_of(7);
        let mut last = None;
        // WHEN run for 10 s
        let results = run(
            &mut est,
            10.0,
            0.05,
            0.05,
            3,
            |k, y| {
                if outlier(k) {
                    y + rng.normal3::<Vec3>(1.0).normalize() * 1.5
                } else {
                    y
                }
            },
            |_, e| last = Some(*e),
        );
        // THEN every outlier was gated out, and counted
        let n_outliers = results.iter().filter(|(k, _)| outlier(*k)).count() as u64;
        for (k, r) in &results {
            if outlier(*k) {
                assert!(
                    matches!(r, Err(Rejection::Gated { nis }) if *nis > 7.815),
                    "{k}: {r:?}"
                );
            }
        }
        let e = last.unwrap();
        assert!(e.rejected_by.gated >= n_outliers);
        assert!(
            e.rejected_by.gated <= n_outliers + 10,
            "{:?}",
            e.rejected_by
        );
        assert_eq!(e.rejected, e.rejected_by.gated);
        assert_eq!(e.accepted + e.rejected, results.len() as u64);
        // AND the estimate is still close to the truth
        let (p, v) = carrier_at(e.t_s);
        assert!((e.position_enu_m - p).norm() < 0.08, "{e:?}");
        assert!((e.velocity_enu_m_s - v).norm() < 0.1, "{e:?}");
        assert_eq!(e.initialisations, 1);
    }

    /// 30 Hz measurements for `duration_s` (latency 50 ms, 200 Hz Follower states) whose noise
    /// is drawn from the covariance `cov(k)` of measurement k (camera frame), published with
    /// that covariance if `publish_covariance`; measurement k is displaced by `outlier(k)`.
    /// Returns (k, was an outlier, result) per measurement.
    fn run_with_covariance(
        est: &mut CarrierEstimator,
        duration_s: f64,
        cov: impl Fn(usize) -> Mat3,
        outlier: impl Fn(usize) -> Option<Vec3>,
        publish_covariance: bool,
    ) -> Vec<(usize, bool, Result<Fused, Rejection>)> {
        let mut rng = Rng(5);
        let capture = |k: usize| 0.0123 + k as f64 / 30.0;
        let (mut k, mut i, mut out) = (0, 0, Vec::new());
        while follower_time(i) <= duration_s {
            let now = follower_time(i);
            est.push_follower(follower_at(now)).unwrap();
            while capture(k) + 0.05 <= now {
                let c = cov(k);
                let l = c.cholesky().expect("positive definite").l();
                let mut m = observe(est, capture(k), l * rng.normal3::<Vec3>(1.0));
                let bad = outlier(k);
                if let Some(d) = bad {
                    m.position_camera_m += d;
                }
                if publish_covariance {
                    m.covariance_camera_m2 = c;
                }
                out.push((k, bad.is_some(), est.fuse(&m)));
                k += 1;
            }
            i += 1;
        }
        out
    }

    #[test]
    fn the_gate_uses_each_measurements_covariance() {
        // GIVEN measurements as the vision makes them: a few mm across the optical axis, cm
        // along it, the scale changing from frame to frame (range), drawn from the covariance
        // each one carries; every 9th displaced 6 cm sideways (a corner mislocated), and a
        // floor r_meas (1e-6 m², σ 1 mm) below the vision's noise
        let cov = |k: usize| {
            let s = [1.0, 2.0, 3.0][k % 3];
            Mat3::from_diagonal(&Vec3::new(0.003, 0.003, 0.02).map(|v| (s * v) * (s * v)))
        };
        let outlier = |k: usize| (k > 30 && k.is_multiple_of(9)).then(|| Vec3::new(0.06, 0.0, 0.0));
        let params = EstimatorParams {
            r_meas: 1e-6,
            ..EstimatorParams::paper()
        };
        // WHEN fused with their covariances
        let mut est = CarrierEstimator::new(params.clone()).unwrap();
        let results = run_with_covariance(&mut est, 20.0, cov, outlier, true);
        // THEN every outlier is gated out
        let outliers: Vec<_> = results.iter().filter(|r| r.1).collect();
        assert!(outliers.len() > 50);
        for (k, _, r) in &outliers {
            assert!(matches!(r, Err(Rejection::Gated { .. })), "{k}: {r:?}");
        }
        // AND of the good ones only the χ²(3) tail is (0.95 gate: ≈ 5 %), with the big z noise
        let good: Vec<_> = results.iter().filter(|r| !r.1).collect();
        let false_rejections = good.iter().filter(|r| r.2.is_err()).count();
        let rate = false_rejections as f64 / good.len() as f64;
        assert!(
            rate < 0.09,
            "{false_rejections} of {} good gated out",
            good.len()
        );
        assert!(
            good.iter()
                .all(|r| matches!(r.2, Ok(_) | Err(Rejection::Gated { .. })))
        );
        let e = est.estimate_at(20.0);
        assert!(
            (e.position_enu_m - carrier_at(20.0).0).norm() < 0.02,
            "{e:?}"
        );

        // AND without the covariance, the paper's fixed R (σ 0.1 m) lets the outliers in
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        let fixed = run_with_covariance(&mut est, 20.0, cov, outlier, false);
        let admitted = fixed.iter().filter(|r| r.1 && r.2.is_ok()).count();
        assert!(
            admitted * 2 > outliers.len(),
            "{admitted} of {}",
            outliers.len()
        );
        // AND a fixed R small enough to catch them (σ 3 mm) gates out good measurements too
        let mut est = CarrierEstimator::new(EstimatorParams {
            r_meas: 0.003f64.powi(2),
            ..EstimatorParams::paper()
        })
        .unwrap();
        let tight = run_with_covariance(&mut est, 20.0, cov, outlier, false);
        let lost = tight.iter().filter(|r| !r.1 && r.2.is_err()).count();
        assert!(
            lost as f64 > 0.3 * good.len() as f64,
            "{lost} of {}",
            good.len()
        );
    }

    #[test]
    fn measurement_noise_floors_each_principal_variance() {
        // GIVEN a covariance with principal variances 1e-6, 4e-4 and 0 along rotated axes
        let r = Quat::from_euler_angles(0.3, -0.2, 1.0)
            .to_rotation_matrix()
            .into_inner();
        let c = r * Mat3::from_diagonal(&Vec3::new(1e-6, 4e-4, 0.0)) * r.transpose();
        // WHEN floored at 1e-4
        let n = measurement_noise(&c, 1e-4).unwrap();
        // THEN the axes are kept, the small variances raised to the floor, the large one kept
        let expected = r * Mat3::from_diagonal(&Vec3::new(1e-4, 4e-4, 1e-4)) * r.transpose();
        assert!((n - expected).abs().max() < 1e-15, "{n}");
        // AND zeros (no covariance) give the paper's r_meas I; a NaN gives None
        assert_eq!(
            measurement_noise(&Mat3::zeros(), 1e-2).unwrap(),
            Mat3::identity() * 1e-2
        );
        let mut bad = c;
        bad[(1, 2)] = f64::NAN;
        assert!(measurement_noise(&bad, 1e-4).is_none());
    }

    /// Fuses the 30 Hz measurements captured up to `last_capture_s`, each `latency_s` after
    /// capture, with 200 Hz Follower states up to `end_s`. `naive` fuses each measurement as if
    /// captured at its arrival (the mistake latency-exact fusion avoids). Returns the estimate
    /// at each capture time right after its fusion, and at `end_s`.
    fn fuse_late(
        latency_s: f64,
        noise_sigma_m: f64,
        naive: bool,
        last_capture_s: f64,
        end_s: f64,
    ) -> (Vec<CarrierEstimate>, CarrierEstimate) {
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        let mut rng = Rng(11);
        let capture = |k: usize| 0.0123 + k as f64 / 30.0;
        let (mut k, mut i) = (0, 0);
        let mut at_capture = Vec::new();
        while follower_time(i) <= end_s {
            let now = follower_time(i);
            est.push_follower(follower_at(now)).unwrap();
            while capture(k) <= last_capture_s && capture(k) + latency_s <= now {
                let mut m = observe(&est, capture(k), rng.normal3::<Vec3>(noise_sigma_m));
                if naive {
                    m.capture_s += latency_s;
                }
                // estimate_at must not change the filter: call it before fusing.
                let _ = est.estimate_at(now + 1.0);
                let _ = est.fuse(&m);
                at_capture.push(est.estimate_at(m.capture_s));
                k += 1;
            }
            i += 1;
        }
        (at_capture, est.estimate_at(end_s))
    }

    #[test]
    fn a_delayed_measurement_fused_at_capture_time_equals_the_undelayed_one() {
        // GIVEN the same noisy measurements of a Carrier seen from a moving, rotating Follower,
        // delivered 5 ms after capture (as soon as the next Follower state is in) or 150 ms
        // after capture
        // WHEN each is fused, and the result predicted to the same "now"
        let (fast, fast_end) = fuse_late(0.005, 0.1, false, 5.8, 6.0);
        let (slow, slow_end) = fuse_late(0.150, 0.1, false, 5.8, 6.0);
        // THEN the estimates agree to 1e-9, measurement by measurement and at the end
        assert_eq!(fast.len(), slow.len());
        assert!(fast.len() > 170);
        for (a, b) in fast.iter().zip(&slow) {
            assert_eq!(a.t_s, b.t_s);
            assert!(
                (a.position_enu_m - b.position_enu_m).norm() < 1e-9,
                "{a:?} {b:?}"
            );
            assert!((a.velocity_enu_m_s - b.velocity_enu_m_s).norm() < 1e-9);
            assert!((a.position_std_m - b.position_std_m).norm() < 1e-9);
        }
        assert!((fast_end.position_enu_m - slow_end.position_enu_m).norm() < 1e-9);
        assert!((fast_end.velocity_enu_m_s - slow_end.velocity_enu_m_s).norm() < 1e-9);
        assert_eq!(fast_end.accepted, slow_end.accepted);
        // AND (so the test would see a filter that ignores latency) with noise-free
        // measurements, latency-exact fusion converges onto the truth while fusing each delayed
        // measurement as if captured at its arrival, against the Follower pose then, stays
        // centimetres off
        let (_, slow_end) = fuse_late(0.150, 0.0, false, 5.8, 6.0);
        let (_, naive_end) = fuse_late(0.150, 0.0, true, 5.8, 6.0);
        let truth = carrier_at(6.0).0;
        let e_exact = (slow_end.position_enu_m - truth).norm();
        let e_naive = (naive_end.position_enu_m - truth).norm();
        assert!(
            e_naive > 0.03 && e_naive > 3.0 * e_exact,
            "naive {e_naive} m, exact {e_exact} m"
        );
    }

    #[test]
    fn out_of_order_measurements_are_rejected_and_counted() {
        // GIVEN a filter that fused measurements captured at 1.0 and 1.1 s
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        for i in 0..=300 {
            est.push_follower(follower_at(follower_time(i))).unwrap();
        }
        est.fuse(&observe(&est, 1.0, Vec3::zeros())).unwrap();
        est.fuse(&observe(&est, 1.1, Vec3::zeros())).unwrap();
        let before = est.estimate_at(1.3);
        // WHEN a measurement captured at 1.05 s arrives
        let r = est.fuse(&observe(&est, 1.05, Vec3::zeros()));
        // THEN it is rejected as out of order, counted, and the filter is unchanged
        assert_eq!(
            r,
            Err(Rejection::OutOfOrder {
                capture_s: 1.05,
                filter_s: 1.1
            })
        );
        let after = est.estimate_at(1.3);
        assert_eq!(after.rejected_by.out_of_order, 1);
        assert_eq!(after.rejected, 1);
        assert_eq!(after.position_enu_m, before.position_enu_m);
        assert_eq!(after.position_std_m, before.position_std_m);
        // AND a measurement at the filter's own time is fused (two detections of one frame)
        assert!(est.fuse(&observe(&est, 1.1, Vec3::zeros())).is_ok());
    }

    #[test]
    fn first_measurement_initialises_from_the_inverted_measurement() {
        // GIVEN a Follower history and no measurement yet
        let p = EstimatorParams {
            camera_offset_body_m: [0.05, -0.02, -0.08],
            ..EstimatorParams::paper()
        };
        let mut est = CarrierEstimator::new(p).unwrap();
        for i in 0..=100 {
            est.push_follower(follower_at(follower_time(i))).unwrap();
        }
        // THEN there is no estimate
        let e = est.estimate_at(0.3);
        assert_eq!(e.status, EstimatorStatus::Initializing);
        assert!(e.position_enu_m.x.is_nan() && e.age_s.is_infinite());
        // WHEN a noise-free measurement captured at 0.3 s arrives
        let r = est.fuse(&observe(&est, 0.3, Vec3::zeros()));
        // THEN the filter starts at the true position, at rest, with P = diag(r_meas, 1)
        assert_eq!(r, Ok(Fused::Initialised(InitReason::First)));
        let e = est.estimate_at(0.3);
        assert!((e.position_enu_m - carrier_at(0.3).0).norm() < 1e-12);
        assert_eq!(e.velocity_enu_m_s, Vec3::zeros());
        assert!((e.position_std_m - Vec3::repeat(0.1)).norm() < 1e-12);
        assert!((e.velocity_std_m_s - Vec3::repeat(1.0)).norm() < 1e-12);
        assert_eq!(e.status, EstimatorStatus::Initializing);
        assert_eq!(
            (e.accepted, e.initialisations, e.last_capture_s),
            (1, 1, Some(0.3))
        );
        // AND predicting 0.1 s ahead grows P by F P Fᵀ + Q: 1e-2 + 0.01·1, velocity 1 + 10·q_v
        let e = est.estimate_at(0.4);
        assert!((e.position_std_m.x.powi(2) - 0.02).abs() < 1e-12);
        assert!((e.velocity_std_m_s.y.powi(2) - (1.0 + 10.0 * 1e-4)).abs() < 1e-12);
    }

    #[test]
    fn the_published_sigma_grows_with_the_unseen_manoeuvre_noise() {
        // GIVEN two filters, with and without the unseen-manoeuvre noise, fed the same
        // measurement at 0.3 s
        let with = EstimatorParams::default();
        let q = with.manoeuvre.unseen_accel_psd_m2_s3;
        assert!(q > 0.0);
        let mut without = with.clone();
        without.manoeuvre.unseen_accel_psd_m2_s3 = 0.0;
        let mut a = CarrierEstimator::new(with).unwrap();
        let mut b = CarrierEstimator::new(without).unwrap();
        for i in 0..=100 {
            a.push_follower(follower_at(follower_time(i))).unwrap();
            b.push_follower(follower_at(follower_time(i))).unwrap();
        }
        a.fuse(&observe(&a, 0.3, Vec3::zeros())).unwrap();
        b.fuse(&observe(&b, 0.3, Vec3::zeros())).unwrap();
        // WHEN predicted τ ahead THEN the position variance is larger by q τ³ / 3 per axis,
        // the estimate itself unchanged
        for tau in [0.0, 0.1, 0.35] {
            let (ea, eb) = (a.estimate_at(0.3 + tau), b.estimate_at(0.3 + tau));
            assert_eq!(ea.position_enu_m, eb.position_enu_m);
            for i in 0..3 {
                let extra = ea.position_std_m[i].powi(2) - eb.position_std_m[i].powi(2);
                assert!(
                    (extra - q * tau.powi(3) / 3.0).abs() < 1e-12,
                    "τ {tau}: {extra}"
                );
            }
        }
        // AND the filter's own state is untouched: the next fusion is the same in both
        let (ra, rb) = (
            a.fuse(&observe(&a, 0.4, Vec3::zeros())),
            b.fuse(&observe(&b, 0.4, Vec3::zeros())),
        );
        assert_eq!(ra, rb);
    }

    #[test]
    fn a_second_measurement_at_the_same_time_is_averaged() {
        // GIVEN a filter initialised from y1 at t = 0.2 s (P = r_meas I on position)
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        for i in 0..=100 {
            est.push_follower(follower_at(follower_time(i))).unwrap();
        }
        let (w1, w2) = (Vec3::new(0.05, -0.03, 0.02), Vec3::new(-0.01, 0.04, -0.06));
        est.fuse(&observe(&est, 0.2, w1)).unwrap();
        // WHEN y2 captured at the same time is fused (dt = 0: no prediction)
        let r = est.fuse(&observe(&est, 0.2, w2)).unwrap();
        // THEN the position is the mean of both inverted measurements, its variance halved,
        // the NIS is |y2 − y1|² / (2 r_meas), and the velocity is untouched
        let cam = *est.camera();
        let f = follower_at(0.2);
        let y1 = cam.measure(&f, &carrier_at(0.2).0) + w1;
        let y2 = cam.measure(&f, &carrier_at(0.2).0) + w2;
        let mean = (cam.invert(&f, &y1) + cam.invert(&f, &y2)) * 0.5;
        let e = est.estimate_at(0.2);
        assert!((e.position_enu_m - mean).norm() < 1e-12);
        assert!((e.position_std_m - Vec3::repeat(0.005_f64.sqrt())).norm() < 1e-12);
        assert_eq!(e.velocity_enu_m_s, Vec3::zeros());
        let Fused::Updated { nis } = r else {
            panic!("{r:?}")
        };
        assert!((nis - (y2 - y1).norm_squared() / 0.02).abs() < 1e-9);
        assert_eq!(e.status, EstimatorStatus::Tracking);
    }

    #[test]
    fn status_goes_tracking_coasting_lost_and_reinitialises() {
        // GIVEN a filter tracking from measurements at 0.5 and 0.533 s
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        for i in 0..=120 {
            est.push_follower(follower_at(follower_time(i))).unwrap();
        }
        est.fuse(&observe(&est, 0.5, Vec3::zeros())).unwrap();
        est.fuse(&observe(&est, 0.533, Vec3::zeros())).unwrap();
        // THEN the status follows the age of the last accepted measurement
        let at = |t: f64| est.estimate_at(t);
        assert_eq!(at(0.533).status, EstimatorStatus::Tracking);
        assert_eq!(at(0.533 + 0.25).status, EstimatorStatus::Tracking);
        assert_eq!(at(0.533 + 0.26).status, EstimatorStatus::Coasting);
        assert_eq!(at(0.533 + 2.0).status, EstimatorStatus::Coasting);
        assert_eq!(at(0.533 + 2.01).status, EstimatorStatus::Lost);
        assert!((at(1.533).age_s - 1.0).abs() < 1e-12);
        assert_eq!(at(0.4).age_s, 0.0);
        // Coasting is a prediction along the velocity, with a growing std.
        assert!(at(1.5).position_std_m.x > at(0.6).position_std_m.x);
        // WHEN, after 3 s without a measurement, one arrives (the Carrier moved on)
        for i in 121..=800 {
            est.push_follower(follower_at(follower_time(i))).unwrap();
        }
        let r = est.fuse(&observe(&est, 3.6, Vec3::zeros()));
        // THEN the filter re-initialises at the measured position (no blend with the old track)
        assert_eq!(r, Ok(Fused::Initialised(InitReason::AfterLost)));
        let e = est.estimate_at(3.6);
        assert!((e.position_enu_m - carrier_at(3.6).0).norm() < 1e-12);
        assert_eq!(e.status, EstimatorStatus::Initializing);
        assert_eq!(e.initialisations, 2);
        // AND a second measurement makes it track again
        est.fuse(&observe(&est, 3.633, Vec3::zeros())).unwrap();
        assert_eq!(est.estimate_at(3.65).status, EstimatorStatus::Tracking);
    }

    #[test]
    fn a_streak_of_gated_measurements_reinitialises() {
        // GIVEN a converged track
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        let mut next = 0;
        let mut follow_until = |est: &mut CarrierEstimator, t: f64| {
            while follower_time(next) <= t + FOLLOWER_DT {
                est.push_follower(follower_at(follower_time(next))).unwrap();
                next += 1;
            }
        };
        for k in 0..30 {
            let t = 0.1 + k as f64 * 0.033;
            follow_until(&mut est, t);
            est.fuse(&observe(&est, t, Vec3::zeros())).unwrap();
        }
        // WHEN the measurements jump by 2 m for good (e.g. a wrong initial lock corrected)
        let jump = Vec3::new(2.0, 0.0, 0.0);
        let mut results = Vec::new();
        for k in 30..50 {
            let t = 0.1 + k as f64 * 0.033;
            follow_until(&mut est, t);
            results.push(est.fuse(&observe(&est, t, jump)));
        }
        // THEN the first 15 are gated out, the 16th re-initialises, the next ones are fused
        for r in &results[..15] {
            assert!(matches!(r, Err(Rejection::Gated { .. })), "{r:?}");
        }
        assert_eq!(
            results[15],
            Ok(Fused::Initialised(InitReason::AfterRejectStreak))
        );
        for r in &results[16..] {
            assert!(matches!(r, Ok(Fused::Updated { .. })), "{r:?}");
        }
        let e = est.estimate_at(0.1 + 49.0 * 0.033);
        assert_eq!(e.rejected_by.gated, 15);
        assert_eq!(e.initialisations, 2);
    }

    #[test]
    fn non_finite_inputs_are_rejected_and_counted() {
        // GIVEN a tracking filter
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        for i in 0..=100 {
            est.push_follower(follower_at(follower_time(i))).unwrap();
        }
        est.fuse(&observe(&est, 0.2, Vec3::zeros())).unwrap();
        est.fuse(&observe(&est, 0.25, Vec3::zeros())).unwrap();
        let before = est.estimate_at(0.5);
        // WHEN measurements with NaN / infinite values, and a NaN Follower state, arrive
        let mut m = observe(&est, 0.3, Vec3::zeros());
        m.position_camera_m.y = f64::NAN;
        assert_eq!(est.fuse(&m), Err(Rejection::NonFinite));
        let m = MarkerObservation {
            capture_s: f64::INFINITY,
            ..observe(&est, 0.3, Vec3::zeros())
        };
        assert_eq!(est.fuse(&m), Err(Rejection::NonFinite));
        let mut m = observe(&est, 0.3, Vec3::zeros());
        m.position_camera_m.z = f64::NEG_INFINITY;
        assert_eq!(est.fuse(&m), Err(Rejection::NonFinite));
        let mut f = follower_at(0.6);
        f.attitude = Quat::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
        assert_eq!(est.push_follower(f), Err(HistoryError::NonFinite));
        // THEN they are counted and the filter is unchanged
        let after = est.estimate_at(0.5);
        assert_eq!(after.rejected_by.non_finite, 3);
        assert_eq!(after.rejected, 3);
        assert_eq!(after.follower_samples_rejected, 1);
        assert_eq!(after.position_enu_m, before.position_enu_m);
        assert_eq!(after.velocity_std_m_s, before.velocity_std_m_s);
        // AND a non-finite "now" gives no estimate
        let e = est.estimate_at(f64::NAN);
        assert!(e.position_enu_m.x.is_nan());
        assert_eq!(e.status, EstimatorStatus::Lost);
    }

    #[test]
    fn measurements_without_a_follower_pose_are_rejected() {
        // GIVEN no Follower state yet
        let mut est = CarrierEstimator::new(EstimatorParams::paper()).unwrap();
        let m = MarkerObservation {
            capture_s: 0.1,
            position_camera_m: Vec3::new(0.0, 0.0, 2.0),
            covariance_camera_m2: Mat3::zeros(),
        };
        // THEN a measurement is rejected
        assert_eq!(
            est.fuse(&m),
            Err(Rejection::NoFollowerPose(HistoryError::Empty))
        );
        // GIVEN Follower states over [0, 2] s
        for i in 0..=400 {
            est.push_follower(follower_at(follower_time(i))).unwrap();
        }
        // THEN a measurement 1.5 s old, or 50 ms in the future, is rejected
        let r = est.fuse(&observe(&est, 0.5, Vec3::zeros()));
        assert!(
            matches!(
                r,
                Err(Rejection::NoFollowerPose(HistoryError::TooOld { .. }))
            ),
            "{r:?}"
        );
        let r = est.fuse(&observe(&est, 2.05, Vec3::zeros()));
        assert!(matches!(
            r,
            Err(Rejection::NoFollowerPose(HistoryError::InFuture { .. }))
        ));
        let e = est.estimate_at(2.0);
        assert_eq!(e.rejected_by.no_follower_pose, 3);
        assert_eq!(e.status, EstimatorStatus::Initializing);
        assert_eq!(e.accepted, 0);
    }

    #[test]
    fn measurement_jacobian_matches_finite_differences() {
        // GIVEN an arbitrary Follower pose, camera mounting and Carrier position
        let p = EstimatorParams {
            camera_offset_body_m: [0.1, -0.05, -0.12],
            ..EstimatorParams::paper()
        };
        let cam = CameraMount::from_params(&p);
        let mut rng = Rng(42);
        for _ in 0..20 {
            let f = FollowerSample {
                t_s: 0.0,
                position_enu_m: rng.normal3::<Vec3>(2.0),
                velocity_enu_m_s: rng.normal3::<Vec3>(1.0),
                attitude: Quat::from_scaled_axis(rng.normal3::<Vec3>(1.0)),
            };
            let x = rng.normal3::<Vec3>(3.0);
            // WHEN H is compared with central differences of y(x_t)
            let h = cam.jacobian_position(&f);
            let eps = 1e-6;
            for j in 0..3 {
                let mut dx = Vec3::zeros();
                dx[j] = eps;
                let col = (cam.measure(&f, &(x + dx)) - cam.measure(&f, &(x - dx))) / (2.0 * eps);
                // THEN they agree
                assert!((h.column(j) - col).norm() < 1e-8, "{h} {col}");
            }
            // AND invert is the inverse of measure
            let y = cam.measure(&f, &x);
            assert!((cam.invert(&f, &y) - x).norm() < 1e-12);
        }
        // AND straight below a level Follower, the marker is on the optical axis
        let level = FollowerSample {
            t_s: 0.0,
            position_enu_m: Vec3::new(1.0, 2.0, 3.0),
            velocity_enu_m_s: Vec3::zeros(),
            attitude: Quat::identity(),
        };
        let cam0 = CameraMount::from_params(&EstimatorParams::paper());
        let y = cam0.measure(&level, &Vec3::new(1.0, 2.0, 1.0));
        assert!((y - Vec3::new(0.0, 0.0, 2.0)).norm() < 1e-15);
        // AND facing north (yaw +90°), a marker 1 m north and 2 m below is 1 m ahead: towards
        // the top of the image (camera −y), 2 m along the optical axis
        let north = FollowerSample {
            attitude: Quat::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            ..level
        };
        let y = cam0.measure(&north, &Vec3::new(1.0, 3.0, 1.0));
        assert!((y - Vec3::new(0.0, -1.0, 2.0)).norm() < 1e-12, "{y}");
        // and 1 m east of it is to the body's right: camera +x
        let y = cam0.measure(&north, &Vec3::new(2.0, 2.0, 1.0));
        assert!((y - Vec3::new(1.0, 0.0, 2.0)).norm() < 1e-12, "{y}");
    }

    #[test]
    fn invalid_parameters_are_refused_by_new() {
        // GIVEN coast_after_s ≥ lost_after_s
        let p = EstimatorParams {
            coast_after_s: 2.0,
            ..EstimatorParams::paper()
        };
        // THEN construction fails naming the key
        let err = CarrierEstimator::new(p).unwrap_err();
        assert_eq!(err.0[0].key, "coast_after_s");
    }

    /// A level Follower 2 m above the point `carrier`(t) and the Carrier itself, 30 Hz
    /// measurements with σ = 1 cm noise and that covariance; returns, per measurement, the
    /// capture time, whether the detector fired, and the velocity error (m/s).
    fn fly_manoeuvre(
        params: EstimatorParams,
        carrier: impl Fn(f64) -> (Vec3, Vec3),
        duration_s: f64,
    ) -> Vec<(f64, bool, f64)> {
        let mut est = crate::CarrierFilter::new(params).unwrap();
        let mut rng = Rng(7);
        let sigma = 0.01;
        let follower = |t: f64| {
            let (p, v) = carrier(t);
            FollowerSample {
                t_s: t,
                position_enu_m: p + Vec3::new(0.0, 0.0, 2.0),
                velocity_enu_m_s: v,
                attitude: Quat::identity(),
            }
        };
        let mut out = Vec::new();
        let mut i = 0;
        let mut k = 0;
        while follower_time(i) <= duration_s {
            let now = follower_time(i);
            est.push_follower(follower(now)).unwrap();
            let t = k as f64 / 30.0;
            if t <= now {
                let m = MarkerObservation {
                    capture_s: t,
                    position_camera_m: est.camera().measure(&follower(t), &carrier(t).0)
                        + rng.normal3::<Vec3>(sigma),
                    covariance_camera_m2: Mat3::identity() * sigma * sigma,
                };
                let _ = est.fuse(&m);
                let e = est.estimate_at(t);
                out.push((
                    t,
                    est.manoeuvring(),
                    (e.velocity_enu_m_s - carrier(t).1).norm(),
                ));
                k += 1;
            }
            i += 1;
        }
        out
    }

    /// 0.4 m/s east, then at t = 5 s a 135° corner (towards north-west) flown in 0.5 s.
    fn corner(t: f64) -> (Vec3, Vec3) {
        let v0 = Vec3::new(0.4, 0.0, 0.0);
        let v1 = Vec3::new(-0.4, 0.4, 0.0).normalize() * 0.4;
        let (t0, t1) = (5.0, 5.5);
        let p0 = Vec3::new(0.0, 0.0, 1.0);
        if t < t0 {
            (p0 + v0 * t, v0)
        } else if t < t1 {
            let s = (t - t0) / (t1 - t0);
            let v = v0 + (v1 - v0) * s;
            (p0 + v0 * t0 + (v0 + (v1 - v0) * (s / 2.0)) * (t - t0), v)
        } else {
            (
                p0 + v0 * t0 + (v0 + v1) * 0.5 * (t1 - t0) + v1 * (t - t1),
                v1,
            )
        }
    }

    #[test]
    fn the_manoeuvre_detector_fires_on_a_corner_not_on_a_steady_circle_and_catches_up() {
        // GIVEN the default filter (the IMM) told the measurement noise (r_meas below it)
        let params = EstimatorParams {
            r_meas: 1e-5,
            ..EstimatorParams::paper()
        };
        // WHEN the Carrier flies a steady circle (r = 1 m, ω = 0.4 rad/s)
        let circle = |t: f64| {
            let (s, c) = (0.4 * t).sin_cos();
            (Vec3::new(c, s, 1.0), Vec3::new(-0.4 * s, 0.4 * c, 0.0))
        };
        let steady = fly_manoeuvre(params.clone(), circle, 20.0);
        // THEN the detector stays quiet once the track has settled
        let false_alarms = steady.iter().filter(|(t, m, _)| *t > 3.0 && *m).count();
        assert_eq!(false_alarms, 0);
        // WHEN it turns a 135° corner THEN it fires within 0.5 s of the corner's start,
        // not before it, and is quiet again 3 s after it
        let run = fly_manoeuvre(params.clone(), corner, 12.0);
        let fired: Vec<f64> = run.iter().filter(|r| r.1).map(|r| r.0).collect();
        assert!(!fired.is_empty());
        assert!(fired[0] > 5.0 && fired[0] < 5.5, "{fired:?}");
        assert!(fired.iter().all(|t| *t < 8.5), "{fired:?}");
        // AND its mean velocity error over the 2 s from the corner's start is well below the
        // detector-off filter's
        let off = EstimatorParams {
            manoeuvre: crate::ManoeuvreParams {
                enabled: false,
                ..Default::default()
            },
            ..params
        };
        let base = fly_manoeuvre(off, corner, 12.0);
        let mean_err = |r: &[(f64, bool, f64)]| {
            let w: Vec<f64> = r
                .iter()
                .filter(|x| x.0 > 5.0 && x.0 < 7.0)
                .map(|x| x.2)
                .collect();
            w.iter().sum::<f64>() / w.len() as f64
        };
        let (with, without) = (mean_err(&run), mean_err(&base));
        assert!(
            with < 0.6 * without,
            "mean velocity error {with} vs {without} m/s"
        );
        assert!(base.iter().all(|r| !r.1));
    }
}
