//! The real remora-estimator process, fed over iceoryx2 by this test: the Carrier's telemetry
//! alone (no marker) → estimates of status `Telemetry` at the reported position, a stale
//! telemetry sample among them changing nothing; SIGTERM → exit 0.

use remora_bus::{Bus, SubscriberOptions, now_ns};
use remora_core::{Quat, Vec3};
use remora_msgs::{CarrierEstimate, CarrierStatus, CarrierTelemetry, FollowerState, Header};
use remora_testkit::{Service, namespace};
use std::time::Duration;

const MS: u64 = 1_000_000;

#[test]
fn telemetry_alone_gives_telemetry_estimates_over_the_bus() {
    let ns = namespace("estimator-telemetry");
    let bus = Bus::open(&ns, "test").unwrap();
    let mut states = bus.publisher::<FollowerState>().unwrap();
    let mut telemetry = bus.publisher::<CarrierTelemetry>().unwrap();
    let estimates = bus
        .subscriber::<CarrierEstimate>(SubscriberOptions::lossless(64))
        .unwrap();
    let mut service = Service::start(env!("CARGO_BIN_EXE_remora-estimator"), &ns, &[]);
    service.wait_for_line(": ready");
    let reported = Vec3::new(7.0, -3.0, 1.2);
    let mut telemetry_estimates = Vec::new();
    let mut k = 0u64;
    // GIVEN Follower states at 200 Hz and telemetry at 5 Hz, valid 0.2 s before it is sent
    while telemetry_estimates.len() < 20 {
        assert!(!service.expired(), "no telemetry estimate");
        let t = now_ns();
        states
            .publish(FollowerState::new(
                Header::stamped(t, 0),
                &Vec3::new(0.0, 0.0, 3.0),
                &Vec3::zeros(),
                &Quat::identity(),
                &Vec3::zeros(),
            ))
            .unwrap();
        if k.is_multiple_of(40) {
            let valid = t - 200 * MS;
            telemetry
                .publish(CarrierTelemetry::new(
                    Header::stamped(valid, 0),
                    &reported,
                    &Vec3::zeros(),
                    2,
                ))
                .unwrap();
            // and one stale sample (valid 5 s ago): refused (input gate, fusion)
            if k == 40 {
                telemetry
                    .publish(CarrierTelemetry::new(
                        Header::stamped(t - 5_000 * MS, 0),
                        &reported,
                        &Vec3::zeros(),
                        2,
                    ))
                    .unwrap();
            }
        }
        while let Some(rx) = estimates.receive().unwrap() {
            if rx.sample.status() == Some(CarrierStatus::Telemetry) {
                telemetry_estimates.push(rx.sample);
            }
        }
        k += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
    // THEN the estimates carry the reported Carrier, metres of σ, no marker origin
    for e in &telemetry_estimates {
        assert!(e.validate().is_ok());
        assert!((e.position() - reported).norm() < 0.3, "{e:?}");
        assert!(e.position_std_m[0] > 1.0, "{e:?}");
        assert_eq!(e.header.origin_ns, 0);
        assert_eq!(e.accepted, 0, "no marker accepted");
    }
    assert_eq!(service.stop().code(), Some(0));
}
