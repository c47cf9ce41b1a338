//! The estimator process's decisions, kept out of `main.rs` so they can be tested without a
//! bus: how FollowerState and MarkerMeasurement samples feed [`remora_estimator::CarrierFilter`],
//! how CarrierTelemetry samples feed [`remora_estimator::telemetry::TelemetryFusion`], and when
//! and what CarrierEstimate is published (the marker track while it is usable, else the
//! bias-corrected telemetry with status `Telemetry`, else the marker track's status).
//!
//! Times: the filter runs on CLOCK_MONOTONIC seconds (ns · 1e-9); a marker is fused at its
//! capture time (`stamp_ns`), the published estimate is predicted to `now`. Nothing here reads a
//! clock or a port.

use remora_core::check::InvalidValues;
use remora_estimator::telemetry::{
    MarkerReference, TelemetryFix, TelemetryFusion, TelemetryRejection,
};
use remora_estimator::{
    CarrierFilter, EstimatorParams, EstimatorStatus, FollowerSample, Fused, MarkerObservation,
    Rejection,
};
use remora_msgs::{
    CarrierEstimate, CarrierStatus, CarrierTelemetry, FollowerState, Header, MarkerMeasurement,
};

/// CLOCK_MONOTONIC ns → the filter's seconds.
pub fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// The Follower sample of a FollowerState (time = its stamp).
pub fn follower_sample(s: &FollowerState) -> FollowerSample {
    FollowerSample {
        t_s: seconds(s.header.stamp_ns),
        position_enu_m: s.position(),
        velocity_enu_m_s: s.velocity(),
        attitude: s.attitude(),
    }
}

/// What one marker sample did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MarkerOutcome {
    /// A processed frame without a marker (`detected == 0`): counted, not fused.
    NoMarker,
    /// Fused (or used to initialise the filter).
    Accepted(Fused),
    /// Refused by the filter (gate, order, no Follower pose, non-finite).
    Rejected(Rejection),
}

/// The status byte of the published sample.
pub fn status_of(s: EstimatorStatus) -> CarrierStatus {
    match s {
        EstimatorStatus::Initializing => CarrierStatus::Initializing,
        EstimatorStatus::Tracking => CarrierStatus::Tracking,
        EstimatorStatus::Coasting => CarrierStatus::Coasting,
        EstimatorStatus::Lost => CarrierStatus::Lost,
    }
}

/// The filter, the origin of its newest accepted measurement, and the frame counts.
#[derive(Debug, Clone)]
pub struct EstimatorService {
    filter: CarrierFilter,
    telemetry: TelemetryFusion,
    /// `origin_ns` of the last accepted measurement (its capture time), 0 before any.
    origin_ns: u64,
    frames_without_marker: u64,
    follower_states: u64,
}

impl EstimatorService {
    /// The model `params.model` names; refuses invalid parameters.
    pub fn new(params: EstimatorParams) -> Result<Self, InvalidValues> {
        Ok(Self {
            telemetry: TelemetryFusion::new(params.telemetry.clone()),
            filter: CarrierFilter::new(params)?,
            origin_ns: 0,
            frames_without_marker: 0,
            follower_states: 0,
        })
    }

    pub fn filter(&self) -> &CarrierFilter {
        &self.filter
    }

    /// The telemetry track and bias.
    pub fn telemetry(&self) -> &TelemetryFusion {
        &self.telemetry
    }

    /// Uses an admitted telemetry sample arriving at `now_ns`, valid at its `stamp_ns`. While
    /// the marker track is tracking, it also updates the telemetry-to-marker bias against the
    /// marker estimate at the fix's validity time (the estimate at `now_ns` taken back at its
    /// velocity). A rejection is counted by the fusion.
    pub fn on_telemetry(
        &mut self,
        t: &CarrierTelemetry,
        now_ns: u64,
    ) -> Result<(), TelemetryRejection> {
        let now_s = seconds(now_ns);
        let valid_s = seconds(t.header.stamp_ns);
        let e = self.filter.estimate_at(now_s);
        let marker = (e.status == EstimatorStatus::Tracking).then(|| MarkerReference {
            position_enu_m: e.position_enu_m - e.velocity_enu_m_s * (now_s - valid_s),
            position_var_m2: e.position_std_m.component_mul(&e.position_std_m),
        });
        self.telemetry.fuse(
            &TelemetryFix {
                valid_s,
                position_enu_m: t.position(),
                velocity_enu_m_s: t.velocity(),
            },
            now_s,
            marker.as_ref(),
        )
    }

    /// Frames received with `detected == 0`.
    pub fn frames_without_marker(&self) -> u64 {
        self.frames_without_marker
    }

    /// Records an admitted Follower state; false if the history refused it (not newer than the
    /// previous one; counted by the filter).
    pub fn on_follower_state(&mut self, s: &FollowerState) -> bool {
        self.follower_states += 1;
        self.filter.push_follower(follower_sample(s)).is_ok()
    }

    /// Uses an admitted marker sample: counts a frame without a marker, fuses a detection at
    /// its capture time (`header.stamp_ns`).
    pub fn on_marker(&mut self, m: &MarkerMeasurement) -> MarkerOutcome {
        let Some(position_camera_m) = m.position_camera() else {
            self.frames_without_marker += 1;
            return MarkerOutcome::NoMarker;
        };
        let capture_ns = m.header.stamp_ns;
        match self.filter.fuse(&MarkerObservation {
            capture_s: seconds(capture_ns),
            position_camera_m,
            covariance_camera_m2: m.covariance_camera().unwrap_or_default(),
        }) {
            Ok(f) => {
                self.origin_ns = if m.header.origin_ns != 0 {
                    m.header.origin_ns
                } else {
                    capture_ns
                };
                MarkerOutcome::Accepted(f)
            }
            Err(r) => MarkerOutcome::Rejected(r),
        }
    }

    /// The estimate predicted to `now_ns`, as the sample to publish; `None` if the sample would
    /// not validate (never NaN on the bus). Before the filter is initialised (no marker seen
    /// yet, e.g. the Carrier not in view) the sample says `Initializing`, with position,
    /// velocity, their σ and the age 0 (not an estimate: no consumer steers by it), so that
    /// the estimator is seen alive and ready from the start.
    /// `input_rejections`: markers refused before the filter (invalid, stale, out of order),
    /// added to the filter's rejections.
    pub fn estimate(&self, now_ns: u64, input_rejections: u64) -> Option<CarrierEstimate> {
        let e = self.filter.estimate_at(seconds(now_ns));
        let marker_usable = matches!(
            e.status,
            EstimatorStatus::Tracking | EstimatorStatus::Coasting
        );
        if !marker_usable && let Some(t) = self.telemetry.estimate_at(seconds(now_ns)) {
            let msg = CarrierEstimate::new(
                Header::stamped(now_ns, self.origin_ns),
                CarrierStatus::Telemetry,
                &t.position_enu_m,
                &t.velocity_enu_m_s,
                &t.position_std_m,
                &t.velocity_std_m_s,
                // the marker's age (what the supervisor reads), 0 if never seen
                if e.age_s.is_finite() { e.age_s } else { 0.0 },
                e.accepted,
                e.rejected + input_rejections,
            );
            return msg.validate().ok().map(|()| msg);
        }
        if e.status == EstimatorStatus::Initializing {
            let zero = remora_core::Vec3::zeros();
            let msg = CarrierEstimate::new(
                Header::stamped(now_ns, self.origin_ns),
                CarrierStatus::Initializing,
                &zero,
                &zero,
                &zero,
                &zero,
                0.0,
                e.accepted,
                e.rejected + input_rejections,
            );
            return msg.validate().ok().map(|()| msg);
        }
        let finite = e
            .position_enu_m
            .iter()
            .chain(e.velocity_enu_m_s.iter())
            .chain(e.position_std_m.iter())
            .chain(e.velocity_std_m_s.iter())
            .all(|v| v.is_finite())
            && e.age_s.is_finite()
            && e.manoeuvre_nis.is_finite()
            && e.manoeuvre_bias.is_finite();
        if !finite {
            return None;
        }
        let msg = CarrierEstimate::new(
            Header::stamped(now_ns, self.origin_ns),
            status_of(e.status),
            &e.position_enu_m,
            &e.velocity_enu_m_s,
            &e.position_std_m,
            &e.velocity_std_m_s,
            e.age_s.max(0.0),
            e.accepted,
            e.rejected + input_rejections,
        )
        .with_manoeuvre(
            e.manoeuvre_nis.max(0.0),
            e.manoeuvre_bias.max(0.0),
            e.manoeuvring,
        );
        msg.validate().ok().map(|()| msg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::{Mat3, Quat, Vec3};
    use remora_estimator::CameraMount;

    const MS: u64 = 1_000_000;
    /// A plausible CLOCK_MONOTONIC: a host up for 3 days.
    const T0: u64 = 3 * 86_400 * 1_000_000_000;

    fn state(stamp_ns: u64, position: Vec3) -> FollowerState {
        FollowerState::new(
            Header::stamped(stamp_ns, 0),
            &position,
            &Vec3::zeros(),
            &Quat::identity(),
            &Vec3::zeros(),
        )
    }

    /// The marker as the camera at `capture_ns` sees it from `follower`, through `s`: accepted.
    fn see_marker(
        s: &mut EstimatorService,
        camera: &CameraMount,
        capture_ns: u64,
        follower: Vec3,
        carrier: Vec3,
    ) {
        let y = camera.measure(&follower_sample(&state(capture_ns, follower)), &carrier);
        let m = MarkerMeasurement::detection(
            Header::stamped(capture_ns, capture_ns),
            0,
            &y,
            &Mat3::zeros(),
            0.0,
            0.0,
            0,
        );
        assert!(matches!(s.on_marker(&m), MarkerOutcome::Accepted(_)));
    }

    #[test]
    fn the_status_alone_before_initialisation_then_an_estimate_near_the_truth() {
        let params = EstimatorParams::default();
        let camera = CameraMount::from_params(&params);
        let mut s = EstimatorService::new(params).unwrap();
        let carrier = Vec3::new(0.3, -0.2, 1.0);
        let follower = Vec3::new(0.0, 0.0, 2.5);
        // GIVEN no measurement THEN the status alone: initializing, no origin, zeros
        let init = s.estimate(T0, 2).expect("published from the start");
        assert!(init.validate().is_ok());
        assert_eq!(init.status(), Some(CarrierStatus::Initializing));
        assert_eq!(init.header.stamp_ns, T0);
        assert_eq!(init.header.origin_ns, 0);
        assert_eq!(init.position(), Vec3::zeros());
        assert_eq!(init.rejected, 2);
        // AND a frame without a marker is only counted
        assert_eq!(
            s.on_marker(&MarkerMeasurement::no_detection(Header::stamped(T0, T0))),
            MarkerOutcome::NoMarker
        );
        assert_eq!(s.frames_without_marker(), 1);
        assert_eq!(
            s.estimate(T0, 0).unwrap().status(),
            Some(CarrierStatus::Initializing)
        );
        // WHEN 200 Hz states and 30 Hz exact markers arrive for 1 s
        let mut last_capture = 0;
        for k in 0..200u64 {
            let t = T0 + k * 5 * MS;
            assert!(s.on_follower_state(&state(t, follower)));
            if k % 7 == 6 {
                let capture = t - 10 * MS;
                see_marker(&mut s, &camera, capture, follower, carrier);
                last_capture = capture;
            }
        }
        // THEN the estimate at now is the Carrier, tracking, with the chain's origin
        let now = T0 + 1_000 * MS;
        let e = s.estimate(now, 3).unwrap();
        assert!(e.validate().is_ok());
        assert_eq!(e.status(), Some(CarrierStatus::Tracking));
        assert!((e.position() - carrier).norm() < 1e-3, "{e:?}");
        assert!(e.velocity().norm() < 1e-2);
        assert_eq!(e.header.stamp_ns, now);
        assert_eq!(e.header.origin_ns, last_capture);
        assert!((e.last_measurement_age_s - seconds(now - last_capture)).abs() < 1e-6);
        assert_eq!(e.rejected, 3);
        assert!(e.accepted >= 28);
        // AND the manoeuvre detector's state of a resting Carrier: quiet, its statistics
        // published
        assert!(!e.is_manoeuvring() && e.manoeuvring == 0);
        assert!(e.manoeuvre_nis >= 0.0 && e.manoeuvre_nis < 6.0, "{e:?}");
        assert!(e.manoeuvre_bias >= 0.0 && e.manoeuvre_bias < 16.3, "{e:?}");
        // WHEN the Carrier sets off sideways at 0.5 m/s (a velocity step; measured: β passes
        // 16.3 at the 5th marker after it, the NIS average peaking at 2.2)
        let mut declared = 0;
        for k in 200..300u64 {
            let t = T0 + k * 5 * MS;
            assert!(s.on_follower_state(&state(t, follower)));
            if k % 7 == 6 {
                let moved = carrier + Vec3::new(0.5 * (k - 200) as f64 * 5e-3, 0.0, 0.0);
                see_marker(&mut s, &camera, t - 10 * MS, follower, moved);
                let e = s.estimate(t, 0).unwrap();
                assert!(e.validate().is_ok());
                declared += usize::from(e.is_manoeuvring());
            }
        }
        // THEN the published estimates declare a manoeuvre
        assert!(declared > 0);
        let now = T0 + 1_500 * MS;
        // AND a state not newer than the previous is refused
        assert!(!s.on_follower_state(&state(T0, follower)));
        // AND a marker captured when no Follower pose is known is rejected
        let m = MarkerMeasurement::detection(
            Header::stamped(now + 10_000 * MS, now + 10_000 * MS),
            0,
            &Vec3::new(0.0, 0.0, 1.5),
            &Mat3::zeros(),
            0.0,
            0.0,
            0,
        );
        assert!(matches!(s.on_marker(&m), MarkerOutcome::Rejected(_)));
    }

    #[test]
    fn telemetry_alone_gives_a_telemetry_estimate_and_the_marker_takes_over_when_seen() {
        let params = EstimatorParams::default();
        let camera = CameraMount::from_params(&params);
        let mut s = EstimatorService::new(params).unwrap();
        let carrier = Vec3::new(6.0, -2.0, 1.0);
        let reported = carrier + Vec3::new(1.5, 0.5, 0.2); // a constant GNSS offset
        let follower = Vec3::new(6.0, -2.0, 5.0);
        let telemetry = |valid_ns: u64| {
            CarrierTelemetry::new(Header::stamped(valid_ns, 0), &reported, &Vec3::zeros(), 2)
        };
        // GIVEN 5 Hz telemetry, 0.2 s late, for 2 s and no marker
        for k in 0..10u64 {
            let valid = T0 + k * 200 * MS;
            assert_eq!(s.on_telemetry(&telemetry(valid), valid + 200 * MS), Ok(()));
        }
        // THEN the estimate is the reported Carrier, status Telemetry, metres of σ
        let now = T0 + 2_000 * MS;
        let e = s.estimate(now, 0).unwrap();
        assert_eq!(e.status(), Some(CarrierStatus::Telemetry));
        assert!((e.position() - reported).norm() < 0.05, "{e:?}");
        assert!(e.position_std_m[0] > 1.0);
        assert_eq!(e.header.origin_ns, 0);
        // AND a non-finite or stale fix is refused and counted
        let mut nan = telemetry(now);
        nan.position_enu_m[0] = f64::NAN;
        assert_eq!(
            s.on_telemetry(&nan, now),
            Err(TelemetryRejection::NonFinite)
        );
        assert!(matches!(
            s.on_telemetry(&telemetry(now - 1_800 * MS), now + 200 * MS),
            Err(TelemetryRejection::Stale { .. })
        ));
        assert_eq!(s.telemetry().counts().rejected(), 2);
        // WHEN the marker is seen at 30 Hz for 1 s (with telemetry on)
        for k in 0..200u64 {
            let t = now + k * 5 * MS;
            assert!(s.on_follower_state(&state(t, follower)));
            if k % 7 == 6 {
                see_marker(&mut s, &camera, t - 10 * MS, follower, carrier);
            }
            if k % 40 == 39 {
                assert_eq!(s.on_telemetry(&telemetry(t - 200 * MS), t), Ok(()));
            }
        }
        // THEN the marker dominates: tracking, on the true Carrier
        let e = s.estimate(now + 1_000 * MS, 0).unwrap();
        assert_eq!(e.status(), Some(CarrierStatus::Tracking));
        assert!((e.position() - carrier).norm() < 1e-2, "{e:?}");
        // AND the bias moved towards the offset
        assert!(s.telemetry().counts().bias_updates >= 3);
        assert!(s.telemetry().bias().0.x > 0.3, "{:?}", s.telemetry().bias());
    }

    #[test]
    fn ns_to_seconds_keeps_sub_microsecond_resolution_after_days() {
        let a = seconds(T0);
        let b = seconds(T0 + 1_000);
        assert!(((b - a) - 1e-6).abs() < 1e-9);
    }
}
