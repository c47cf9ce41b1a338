//! The Carrier's own telemetry (GNSS grade) as a second source beside the marker
//! (docs/estimator.md, "Telemetry").
//!
//! Reads [`TelemetryFix`]es (the Carrier's position and velocity in the Follower's ENU frame,
//! stamped at their time of validity) and, while the marker track is usable, the marker
//! estimate at the same instants; gives the Carrier state from telemetry alone, corrected by
//! the estimated telemetry-to-marker bias.
//!
//! - **Telemetry track**: a constant-velocity Kalman filter on the fixes alone (state
//!   [p, v] of the *reported* Carrier, bias included), latency-exact like the marker filter:
//!   the state lives at the validity time of the last fused fix, a new fix is predicted to
//!   its own stamp and fused there, an older one is rejected; the output is predicted to
//!   `now`.
//! - **Bias** b = reported − marker position, a random walk with prior σ
//!   `bias_prior_std_m`: each fix fused while the marker track is usable updates it with
//!   d = p_fix − p_marker(t_fix) (a Kalman update, R = R_fix + P_marker). So when the marker
//!   is lost again, the telemetry estimate p_tel − b continues the marker's, without the
//!   metre-sized jump of the raw telemetry.
//! - **Rejection** (counted by reason, the state unchanged): non-finite; stale (older than
//!   `max_age_s` at arrival); out of order; jump (innovation against the telemetry track
//!   beyond `gate_chi2`, 6 degrees of freedom); disagreeing with the marker (d − b beyond
//!   [`TelemetryParams::marker_gate_chi2`], 3 degrees of freedom, same tail probability).
//!   After `max_reject_streak` jumps in a row the track re-initialises from the next fix (the
//!   Carrier's source changed, not every fix).
//!
//! The marker dominates: the estimator publishes the marker track whenever it is usable;
//! this module is the estimate only when it is not (and then never lets guidance descend:
//! status `Telemetry`).

use remora_core::check::Checker;
use remora_core::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

type Vec6 = nalgebra::SVector<f64, 6>;
type Mat6 = nalgebra::SMatrix<f64, 6, 6>;

/// `[estimator.telemetry]`: the noise, latency handling and gates of the Carrier telemetry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TelemetryParams {
    /// Standard deviation of a fix's position, per ENU axis (white), m. GNSS grade: 1.0.
    /// Valid: finite, > 0.
    pub position_std_m: f64,
    /// Standard deviation of a fix's velocity, per ENU axis, m/s. Default 0.2. Valid: finite,
    /// > 0.
    pub velocity_std_m_s: f64,
    /// Power spectral density of the white acceleration of the telemetry track's constant
    /// velocity model, per axis, m²/s³. Default 0.5 (manoeuvres of ≈ 1 m/s²). Valid: finite,
    /// > 0.
    pub accel_psd_m2_s3: f64,
    /// Prior standard deviation of the telemetry-to-marker bias, per axis, m (the GNSS offset
    /// before the marker has been seen). Default 2.0. Valid: finite, > 0.
    pub bias_prior_std_m: f64,
    /// Power spectral density of the bias random walk, per axis, m²/s. Default 1e-3 (≈ 0.25 m
    /// drift in a minute). Valid: finite, > 0.
    pub bias_walk_psd_m2_s: f64,
    /// A fix older than this when it arrives (now − its stamp) is stale and rejected, s.
    /// Default 1.0. Valid: in [0.01, 10].
    pub max_age_s: f64,
    /// No fix fused for longer than this: the telemetry is not used (no estimate from it), s.
    /// Default 1.5. Valid: in [0.05, 30].
    pub lost_after_s: f64,
    /// Innovation gate of a fix against the telemetry track (6 degrees of freedom:
    /// position and velocity), dimensionless. Default 22.46 (the χ²₆ 0.999 quantile).
    /// Valid: finite, > 0. The marker agreement gate (3 degrees of freedom) is derived:
    /// [`TelemetryParams::marker_gate_chi2`].
    pub gate_chi2: f64,
    /// After this many fixes in a row rejected as jumps, the next one re-initialises the
    /// telemetry track (count). Default 5 (1 s at 5 Hz). Valid: ≥ 1.
    pub max_reject_streak: u32,
}

impl Default for TelemetryParams {
    fn default() -> Self {
        Self {
            position_std_m: 1.0,
            velocity_std_m_s: 0.2,
            accel_psd_m2_s3: 0.5,
            bias_prior_std_m: 2.0,
            bias_walk_psd_m2_s: 1e-3,
            max_age_s: 1.0,
            lost_after_s: 1.5,
            gate_chi2: 22.46,
            max_reject_streak: 5,
        }
    }
}

impl TelemetryParams {
    /// Checks every field; keys are the field names (the caller wraps them in a section).
    pub fn validate(&self, c: &mut Checker) {
        c.positive("position_std_m", self.position_std_m);
        c.positive("velocity_std_m_s", self.velocity_std_m_s);
        c.positive("accel_psd_m2_s3", self.accel_psd_m2_s3);
        c.positive("bias_prior_std_m", self.bias_prior_std_m);
        c.positive("bias_walk_psd_m2_s", self.bias_walk_psd_m2_s);
        c.in_range("max_age_s", self.max_age_s, 0.01, 10.0);
        c.in_range("lost_after_s", self.lost_after_s, 0.05, 30.0);
        c.positive("gate_chi2", self.gate_chi2);
        if self.max_reject_streak < 1 {
            c.fail(
                "max_reject_streak",
                format!("must be >= 1 (got {})", self.max_reject_streak),
            );
        }
    }

    /// The gate of the telemetry-to-marker disagreement d − b (3 degrees of freedom): the χ²₃
    /// quantile of the same tail probability as `gate_chi2` (χ²₆), by the Wilson–Hilferty
    /// approximation (22.46 → 16.3).
    pub fn marker_gate_chi2(&self) -> f64 {
        let z = wilson_hilferty_z(self.gate_chi2, 6.0);
        let k: f64 = 3.0;
        let a: f64 = 2.0 / (9.0 * k);
        k * (1.0 - a + z * a.sqrt()).powi(3)
    }
}

/// The standard normal deviate of the χ²_k value `x` (Wilson–Hilferty).
fn wilson_hilferty_z(x: f64, k: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    ((x / k).cbrt() - (1.0 - a)) / a.sqrt()
}

/// One telemetry fix: the Carrier as its autopilot reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetryFix {
    /// Time of validity, s (the host's monotonic clock), not the arrival time.
    pub valid_s: f64,
    /// Reported Carrier position, ENU, m.
    pub position_enu_m: Vec3,
    /// Reported Carrier velocity, ENU, m/s.
    pub velocity_enu_m_s: Vec3,
}

/// The marker estimate as the bias update needs it, at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerReference {
    /// Marker-track position of the deck centre, ENU, m.
    pub position_enu_m: Vec3,
    /// Its covariance (diagonal of σ², m²).
    pub position_var_m2: Vec3,
}

/// Why a fix was not used (the state is unchanged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TelemetryRejection {
    /// A non-finite number.
    NonFinite,
    /// Older than `max_age_s` when it arrived.
    Stale { age_s: f64 },
    /// Valid before the last fused fix.
    OutOfOrder,
    /// Innovation against the telemetry track beyond `gate_chi2`.
    Jump { nis: f64 },
    /// Disagrees with the marker track beyond the marker gate (d − b).
    DisagreesWithMarker { nis: f64 },
}

/// Rejected fixes, by reason (counts since construction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TelemetryCounts {
    pub accepted: u64,
    pub non_finite: u64,
    pub stale: u64,
    pub out_of_order: u64,
    pub jump: u64,
    pub disagrees_with_marker: u64,
    /// Fixes that updated the bias (the marker track usable).
    pub bias_updates: u64,
}

impl TelemetryCounts {
    /// Every rejection.
    pub fn rejected(&self) -> u64 {
        self.non_finite + self.stale + self.out_of_order + self.jump + self.disagrees_with_marker
    }
}

/// The Carrier from telemetry: position, velocity and their σ, bias-corrected, at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetryEstimate {
    /// s.
    pub t_s: f64,
    /// ENU, m: reported position predicted to `t_s`, minus the bias.
    pub position_enu_m: Vec3,
    /// ENU, m/s.
    pub velocity_enu_m_s: Vec3,
    /// m, per axis (track and bias).
    pub position_std_m: Vec3,
    /// m/s, per axis.
    pub velocity_std_m_s: Vec3,
    /// s since the validity of the last fused fix.
    pub age_s: f64,
}

/// The telemetry track and the bias.
#[derive(Debug, Clone)]
pub struct TelemetryFusion {
    params: TelemetryParams,
    /// (time of the last fused fix, x, P), reported Carrier [p, v].
    track: Option<(f64, Vec6, Mat6)>,
    bias: Vec3,
    bias_cov: Mat3,
    /// Time of the last bias update (or of the first fix), s.
    bias_t_s: Option<f64>,
    reject_streak: u32,
    counts: TelemetryCounts,
}

impl TelemetryFusion {
    /// `params` should have passed [`TelemetryParams::validate`].
    pub fn new(params: TelemetryParams) -> Self {
        let prior = params.bias_prior_std_m.powi(2);
        Self {
            params,
            track: None,
            bias: Vec3::zeros(),
            bias_cov: Mat3::identity() * prior,
            bias_t_s: None,
            reject_streak: 0,
            counts: TelemetryCounts::default(),
        }
    }

    pub fn params(&self) -> &TelemetryParams {
        &self.params
    }

    pub fn counts(&self) -> TelemetryCounts {
        self.counts
    }

    /// The estimated bias (reported − marker), ENU, m, and its σ per axis.
    pub fn bias(&self) -> (Vec3, Vec3) {
        (
            self.bias,
            Vec3::new(
                self.bias_cov[(0, 0)],
                self.bias_cov[(1, 1)],
                self.bias_cov[(2, 2)],
            )
            .map(f64::sqrt),
        )
    }

    fn transition(&self, dt: f64) -> (Mat6, Mat6) {
        let mut f = Mat6::identity();
        let mut q = Mat6::zeros();
        let a = self.params.accel_psd_m2_s3;
        for i in 0..3 {
            f[(i, i + 3)] = dt;
            q[(i, i)] = a * dt.powi(3) / 3.0;
            q[(i, i + 3)] = a * dt.powi(2) / 2.0;
            q[(i + 3, i)] = a * dt.powi(2) / 2.0;
            q[(i + 3, i + 3)] = a * dt;
        }
        (f, q)
    }

    fn predict(&self, x: &Vec6, p: &Mat6, dt: f64) -> (Vec6, Mat6) {
        let (f, q) = self.transition(dt.max(0.0));
        (f * x, f * p * f.transpose() + q)
    }

    fn fix_noise(&self) -> Mat6 {
        let (sp, sv) = (
            self.params.position_std_m.powi(2),
            self.params.velocity_std_m_s.powi(2),
        );
        Mat6::from_diagonal(&Vec6::new(sp, sp, sp, sv, sv, sv))
    }

    /// Uses one fix arriving at `now_s`; `marker`: the marker estimate at the fix's validity
    /// time, if the marker track is usable (then the fix also updates the bias, after the
    /// agreement gate). A rejected fix changes nothing but the counts.
    pub fn fuse(
        &mut self,
        fix: &TelemetryFix,
        now_s: f64,
        marker: Option<&MarkerReference>,
    ) -> Result<(), TelemetryRejection> {
        let r = self.fuse_inner(fix, now_s, marker);
        let c = &mut self.counts;
        match r {
            Ok(()) => c.accepted += 1,
            Err(TelemetryRejection::NonFinite) => c.non_finite += 1,
            Err(TelemetryRejection::Stale { .. }) => c.stale += 1,
            Err(TelemetryRejection::OutOfOrder) => c.out_of_order += 1,
            Err(TelemetryRejection::Jump { .. }) => c.jump += 1,
            Err(TelemetryRejection::DisagreesWithMarker { .. }) => c.disagrees_with_marker += 1,
        }
        r
    }

    fn fuse_inner(
        &mut self,
        fix: &TelemetryFix,
        now_s: f64,
        marker: Option<&MarkerReference>,
    ) -> Result<(), TelemetryRejection> {
        let finite = fix.valid_s.is_finite()
            && now_s.is_finite()
            && fix.position_enu_m.iter().all(|v| v.is_finite())
            && fix.velocity_enu_m_s.iter().all(|v| v.is_finite())
            && marker.is_none_or(|m| {
                m.position_enu_m.iter().all(|v| v.is_finite())
                    && m.position_var_m2.iter().all(|v| v.is_finite() && *v >= 0.0)
            });
        if !finite {
            return Err(TelemetryRejection::NonFinite);
        }
        let age_s = now_s - fix.valid_s;
        if age_s > self.params.max_age_s {
            return Err(TelemetryRejection::Stale { age_s });
        }
        let z = Vec6::new(
            fix.position_enu_m.x,
            fix.position_enu_m.y,
            fix.position_enu_m.z,
            fix.velocity_enu_m_s.x,
            fix.velocity_enu_m_s.y,
            fix.velocity_enu_m_s.z,
        );
        let r = self.fix_noise();
        let lost = self
            .track
            .as_ref()
            .is_some_and(|(t, _, _)| fix.valid_s - t > self.params.lost_after_s);
        let reinit =
            self.track.is_none() || lost || self.reject_streak >= self.params.max_reject_streak;
        if let Some((t, _, _)) = &self.track
            && fix.valid_s <= *t
            && !reinit
        {
            return Err(TelemetryRejection::OutOfOrder);
        }
        // The marker agreement gate before anything changes.
        let bias_update = match marker {
            Some(m) => Some(self.bias_innovation(fix, m)?),
            None => None,
        };
        if reinit {
            self.track = Some((fix.valid_s, z, r));
            self.reject_streak = 0;
        } else {
            let (t, x, p) = self.track.expect("not reinit: a track");
            let (xp, pp) = self.predict(&x, &p, fix.valid_s - t);
            let innovation = z - xp;
            let s = pp + r;
            let Some(s_inv) = s.try_inverse() else {
                return Err(TelemetryRejection::NonFinite);
            };
            let nis = (innovation.transpose() * s_inv * innovation)[(0, 0)];
            if !nis.is_finite() {
                return Err(TelemetryRejection::NonFinite);
            }
            if nis > self.params.gate_chi2 {
                self.reject_streak = self.reject_streak.saturating_add(1);
                return Err(TelemetryRejection::Jump { nis });
            }
            let k = pp * s_inv;
            let x_new = xp + k * innovation;
            let i_kh = Mat6::identity() - k;
            // Joseph form: stays symmetric positive definite.
            let p_new = i_kh * pp * i_kh.transpose() + k * r * k.transpose();
            if !x_new.iter().chain(p_new.iter()).all(|v| v.is_finite()) {
                return Err(TelemetryRejection::NonFinite);
            }
            self.track = Some((fix.valid_s, x_new, p_new));
            self.reject_streak = 0;
        }
        if let Some((b, pb)) = bias_update {
            self.bias = b;
            self.bias_cov = pb;
            self.bias_t_s = Some(fix.valid_s);
            self.counts.bias_updates += 1;
        }
        Ok(())
    }

    /// The bias after fusing d = p_fix − p_marker, or the agreement gate's rejection.
    fn bias_innovation(
        &self,
        fix: &TelemetryFix,
        m: &MarkerReference,
    ) -> Result<(Vec3, Mat3), TelemetryRejection> {
        let dt = self.bias_t_s.map_or(0.0, |t| (fix.valid_s - t).max(0.0));
        let pb = self.bias_cov + Mat3::identity() * (self.params.bias_walk_psd_m2_s * dt);
        let d = fix.position_enu_m - m.position_enu_m;
        let innovation = d - self.bias;
        let r = Mat3::identity() * self.params.position_std_m.powi(2)
            + Mat3::from_diagonal(&m.position_var_m2);
        let s = pb + r;
        let Some(s_inv) = s.try_inverse() else {
            return Err(TelemetryRejection::NonFinite);
        };
        let nis = (innovation.transpose() * s_inv * innovation)[(0, 0)];
        if !nis.is_finite() {
            return Err(TelemetryRejection::NonFinite);
        }
        if nis > self.params.marker_gate_chi2() {
            return Err(TelemetryRejection::DisagreesWithMarker { nis });
        }
        let k = pb * s_inv;
        let b = self.bias + k * innovation;
        let i_k = Mat3::identity() - k;
        let pb_new = i_k * pb * i_k.transpose() + k * r * k.transpose();
        Ok((b, pb_new))
    }

    /// The Carrier from telemetry at `now_s`: the track predicted to `now_s`, minus the bias;
    /// `None` before any fix, after `lost_after_s` without one, or for a non-finite `now_s`.
    pub fn estimate_at(&self, now_s: f64) -> Option<TelemetryEstimate> {
        let (t, x, p) = self.track.as_ref()?;
        if !now_s.is_finite() {
            return None;
        }
        let age_s = (now_s - t).max(0.0);
        if age_s > self.params.lost_after_s {
            return None;
        }
        let (x, p) = self.predict(x, p, age_s);
        let bias_dt = self.bias_t_s.map_or(0.0, |tb| (now_s - tb).max(0.0));
        let pb = self.bias_cov + Mat3::identity() * (self.params.bias_walk_psd_m2_s * bias_dt);
        let position = x.fixed_rows::<3>(0).into_owned() - self.bias;
        let var_p = Vec3::new(p[(0, 0)], p[(1, 1)], p[(2, 2)]) + pb.diagonal();
        Some(TelemetryEstimate {
            t_s: now_s,
            position_enu_m: position,
            velocity_enu_m_s: x.fixed_rows::<3>(3).into_owned(),
            position_std_m: var_p.map(f64::sqrt),
            velocity_std_m_s: Vec3::new(p[(3, 3)], p[(4, 4)], p[(5, 5)]).map(f64::sqrt),
            age_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use remora_testkit::Rng;

    /// A Carrier on a line at 0.6 m/s.
    fn carrier(t: f64) -> (Vec3, Vec3) {
        let v = Vec3::new(0.6, -0.2, 0.0);
        (Vec3::new(-5.0, 2.0, 1.0) + v * t, v)
    }

    const BIAS: Vec3 = Vec3::new(1.2, -0.8, 0.4);

    fn fix(t: f64, rng: &mut Rng) -> TelemetryFix {
        let (p, v) = carrier(t);
        TelemetryFix {
            valid_s: t,
            position_enu_m: p + BIAS + rng.normal3::<Vec3>(1.0),
            velocity_enu_m_s: v + rng.normal3::<Vec3>(0.1),
        }
    }

    fn marker(t: f64) -> MarkerReference {
        MarkerReference {
            position_enu_m: carrier(t).0,
            position_var_m2: Vec3::repeat(0.03f64.powi(2)),
        }
    }

    #[test]
    fn the_bias_converges_while_the_marker_is_seen_and_the_hand_back_does_not_jump() {
        // GIVEN 5 Hz fixes with 1 m σ, a constant [1.2, -0.8, 0.4] m bias, 0.2 s latency
        let mut f = TelemetryFusion::new(TelemetryParams::default());
        let mut rng = Rng(11);
        // WHEN 20 s of fixes without the marker
        for k in 0..100 {
            let t = k as f64 * 0.2;
            f.fuse(&fix(t, &mut rng), t + 0.2, None).unwrap();
        }
        // THEN the estimate is the reported (biased) Carrier, σ including the bias prior
        let e = f.estimate_at(20.0).unwrap();
        assert!(
            (e.position_enu_m - carrier(20.0).0 - BIAS).norm() < 1.0,
            "{e:?}"
        );
        assert!(e.position_std_m.x > 2.0);
        // WHEN 60 s more with the marker track usable
        for k in 100..400 {
            let t = k as f64 * 0.2;
            f.fuse(&fix(t, &mut rng), t + 0.2, Some(&marker(t)))
                .unwrap();
        }
        // THEN the bias is estimated within 0.3 m per axis and the telemetry estimate lands
        // on the Carrier (what the estimate is after the marker is lost again)
        let (b, b_std) = f.bias();
        assert!((b - BIAS).abs().max() < 0.3, "bias {b} σ {b_std}");
        assert!(b_std.max() < 0.3, "{b_std}");
        let e = f.estimate_at(80.1).unwrap();
        let err = (e.position_enu_m - carrier(80.1).0).norm();
        assert!(err < 0.5, "hand-back error {err} m");
        assert_eq!(f.counts().bias_updates, 300);
        assert_eq!(f.counts().rejected(), 0);
    }

    #[test]
    fn a_jump_stale_or_non_finite_fix_is_rejected_and_counted() {
        let mut f = TelemetryFusion::new(TelemetryParams::default());
        let mut rng = Rng(3);
        for k in 0..50 {
            let t = k as f64 * 0.2;
            f.fuse(&fix(t, &mut rng), t + 0.2, None).unwrap();
        }
        let before = f.estimate_at(10.0).unwrap();
        // a 15 m jump
        let mut jump = fix(10.0, &mut rng);
        jump.position_enu_m.x += 15.0;
        assert!(matches!(
            f.fuse(&jump, 10.2, None),
            Err(TelemetryRejection::Jump { .. })
        ));
        // stale: valid 2 s before it arrived
        assert!(matches!(
            f.fuse(&fix(10.0, &mut rng), 12.0, None),
            Err(TelemetryRejection::Stale { .. })
        ));
        // non-finite
        let mut nan = fix(10.0, &mut rng);
        nan.velocity_enu_m_s.y = f64::NAN;
        assert_eq!(f.fuse(&nan, 10.2, None), Err(TelemetryRejection::NonFinite));
        // out of order
        assert_eq!(
            f.fuse(&fix(9.5, &mut rng), 10.2, None),
            Err(TelemetryRejection::OutOfOrder)
        );
        // THEN nothing moved, and each is counted
        assert_eq!(f.estimate_at(10.0).unwrap(), before);
        let c = f.counts();
        assert_eq!(
            (c.jump, c.stale, c.non_finite, c.out_of_order),
            (1, 1, 1, 1)
        );
        assert_eq!(c.accepted, 50);
    }

    #[test]
    fn a_fix_far_from_the_marker_is_rejected_once_the_bias_is_known() {
        let mut f = TelemetryFusion::new(TelemetryParams::default());
        let mut rng = Rng(5);
        for k in 0..200 {
            let t = k as f64 * 0.2;
            f.fuse(&fix(t, &mut rng), t + 0.2, Some(&marker(t)))
                .unwrap();
        }
        // a marker 8 m away from where the telemetry and its bias put the Carrier
        let t = 40.0;
        let mut wrong = marker(t);
        wrong.position_enu_m.y += 8.0;
        assert!(matches!(
            f.fuse(&fix(t, &mut rng), t + 0.2, Some(&wrong)),
            Err(TelemetryRejection::DisagreesWithMarker { .. })
        ));
        assert_eq!(f.counts().disagrees_with_marker, 1);
    }

    #[test]
    fn telemetry_not_heard_for_lost_after_s_gives_no_estimate() {
        let mut f = TelemetryFusion::new(TelemetryParams::default());
        assert!(f.estimate_at(0.0).is_none());
        let mut rng = Rng(9);
        f.fuse(&fix(1.0, &mut rng), 1.2, None).unwrap();
        assert!(f.estimate_at(2.4).is_some());
        assert!(
            f.estimate_at(1.0 + f.params().lost_after_s + 0.01)
                .is_none()
        );
    }

    #[test]
    fn the_marker_gate_is_the_chi2_3_quantile_of_the_same_tail() {
        // χ²₆(0.999) = 22.46 ↔ χ²₃(0.999) = 16.27
        let g = TelemetryParams::default().marker_gate_chi2();
        assert!((g - 16.27).abs() < 0.3, "{g}");
    }

    #[test]
    fn invalid_params_are_named() {
        let p = TelemetryParams {
            position_std_m: -1.0,
            max_age_s: 50.0,
            max_reject_streak: 0,
            ..Default::default()
        };
        let mut c = Checker::new();
        p.validate(&mut c);
        let msg = c.finish().unwrap_err().to_string();
        assert!(msg.contains("position_std_m"), "{msg}");
        assert!(msg.contains("max_age_s: must be in [0.01, 10]"), "{msg}");
        assert!(msg.contains("max_reject_streak"), "{msg}");
    }
}
