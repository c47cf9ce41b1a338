//! The real remora-estimator process, fed over iceoryx2 by this test: Follower states alone (and
//! frames without a marker) → the status alone, `Initializing`, at the estimator's rate (ready
//! without a marker); a consistent 200 Hz state + 30 Hz marker stream of a
//! hovering Carrier → estimates near the truth, tracking, predicted to their stamp, carrying
//! the capture time of a fused frame; SIGTERM → exit 0.

use remora_bus::{Bus, SubscriberOptions, now_ns};
use remora_core::{Mat3, Quat, Vec3};
use remora_estimator::{CameraMount, EstimatorParams, FollowerSample};
use remora_msgs::{CarrierEstimate, CarrierStatus, FollowerState, Header, MarkerMeasurement};
use remora_testkit::{Service, namespace};
use std::collections::HashSet;
use std::time::Duration;

const MS: u64 = 1_000_000;

#[test]
fn a_consistent_marker_and_state_stream_gives_the_carrier() {
    let ns = namespace("estimator");
    let bus = Bus::open(&ns, "test").unwrap();
    let mut states = bus.publisher::<FollowerState>().unwrap();
    let mut markers = bus.publisher::<MarkerMeasurement>().unwrap();
    let estimates = bus
        .subscriber::<CarrierEstimate>(SubscriberOptions::lossless(64))
        .unwrap();
    let mut service = Service::start(env!("CARGO_BIN_EXE_remora-estimator"), &ns, &[]);
    service.wait_for_line(": ready");

    let carrier = Vec3::new(0.3, -0.2, 1.0);
    let follower = Vec3::new(0.0, 0.1, 2.5);
    let attitude = Quat::from_euler_angles(0.02, -0.03, 0.4);
    let camera = CameraMount::from_params(&EstimatorParams::default());
    let state = |t: u64| {
        FollowerState::new(
            Header::stamped(t, 0),
            &follower,
            &Vec3::zeros(),
            &attitude,
            &Vec3::zeros(),
        )
    };

    // GIVEN states and frames without a marker only THEN the status alone, initializing
    for k in 0..60u64 {
        let t = now_ns();
        states.publish(state(t)).unwrap();
        if k.is_multiple_of(7) {
            let capture = t - 20 * MS;
            markers
                .publish(MarkerMeasurement::no_detection(Header::stamped(
                    capture, capture,
                )))
                .unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut before = 0;
    while let Some(rx) = estimates.receive().unwrap() {
        let e = rx.sample;
        assert!(e.validate().is_ok(), "{e:?}");
        assert_eq!(e.status(), Some(CarrierStatus::Initializing), "{e:?}");
        assert_eq!(e.header.origin_ns, 0, "{e:?}");
        assert_eq!(e.accepted, 0);
        before += 1;
    }
    // 0.3 s at 100 Hz (a loaded machine may deliver fewer ticks; none at all would be a fault)
    assert!(before >= 5, "{before} status samples before any marker");

    // WHEN markers of the hovering Carrier arrive (captured 20 ms before they are sent)
    let mut captures = HashSet::new();
    let mut converged = None;
    let mut k = 0u64;
    while converged.is_none() {
        assert!(!service.expired(), "no converged estimate");
        let t = now_ns();
        states.publish(state(t)).unwrap();
        if k.is_multiple_of(7) {
            let capture = t - 20 * MS;
            let pose = FollowerSample {
                t_s: capture as f64 * 1e-9,
                position_enu_m: follower,
                velocity_enu_m_s: Vec3::zeros(),
                attitude,
            };
            let y = camera.measure(&pose, &carrier);
            markers
                .publish(MarkerMeasurement::detection(
                    Header::stamped(capture, capture),
                    0,
                    &y,
                    // 1 mm across, 2 mm along the axis (below the r_meas floor)
                    &Mat3::from_diagonal(&Vec3::new(1e-6, 1e-6, 4e-6)),
                    0.0,
                    0.0,
                    0,
                ))
                .unwrap();
            captures.insert(capture);
        }
        k += 1;
        std::thread::sleep(Duration::from_millis(5));
        while let Some(rx) = estimates.receive().unwrap() {
            let e = rx.sample;
            // THEN every estimate is valid, stamped at or before its publication, from a frame
            assert!(e.validate().is_ok(), "{e:?}");
            assert!(e.header.stamp_ns <= e.header.publish_ns);
            if e.status() == Some(CarrierStatus::Initializing) && e.header.origin_ns == 0 {
                continue; // the status alone, before the first fusion
            }
            assert!(captures.contains(&e.header.origin_ns), "{e:?}");
            if e.status() == Some(CarrierStatus::Tracking)
                && e.accepted >= 10
                && (e.position() - carrier).norm() < 0.01
            {
                converged = Some(e);
            }
        }
    }
    let e = converged.unwrap();
    assert!(e.velocity().norm() < 0.05, "{e:?}");
    assert!(e.last_measurement_age_s >= 0.0 && e.last_measurement_age_s < 0.5);
    assert_eq!(e.rejected, 0);

    let status = service.stop();
    assert!(status.success(), "exit status {status:?}");
}
