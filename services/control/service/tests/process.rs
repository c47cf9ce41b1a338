//! The real remora-control process, fed over iceoryx2 by this test: no reference → no command;
//! FollowerState + VelocityReference → one RateThrustCommand per state, finite, bounded, with
//! the state's stamp and the reference's origin; a reference gone stale → silence again;
//! SIGTERM → exit 0.

use remora_bus::{Bus, SubscriberOptions, now_ns};
use remora_core::{Mat3, Quat, Vec3};
use remora_msgs::{FollowerState, GuidanceMode, Header, RateThrustCommand, VelocityReference};
use remora_testkit::{Service, namespace};
use std::collections::HashSet;
use std::time::Duration;

const MS: u64 = 1_000_000;

fn state(stamp_ns: u64) -> FollowerState {
    FollowerState::new(
        Header::stamped(stamp_ns, 0),
        &Vec3::new(0.0, 0.0, 2.0),
        &Vec3::new(0.1, 0.0, 0.0),
        &Quat::identity(),
        &Vec3::zeros(),
    )
}

fn reference(stamp_ns: u64, origin_ns: u64) -> VelocityReference {
    let u_v = Vec3::new(-0.3, 0.1, -0.2);
    VelocityReference::new(
        Header::stamped(stamp_ns, origin_ns),
        GuidanceMode::Approach,
        &u_v,
        &(-u_v),
        &(Mat3::identity() * 1.4),
        &Vec3::zeros(),
        &Vec3::new(0.2, -0.07, 0.8),
        1.5,
    )
}

#[test]
fn commands_answer_states_only_while_a_fresh_reference_exists() {
    let ns = namespace("control");
    let bus = Bus::open(&ns, "test").unwrap();
    let mut states = bus.publisher::<FollowerState>().unwrap();
    let mut references = bus.publisher::<VelocityReference>().unwrap();
    let commands = bus
        .subscriber::<RateThrustCommand>(SubscriberOptions::lossless(64))
        .unwrap();
    let mut service = Service::start(env!("CARGO_BIN_EXE_remora-control"), &ns, &[]);
    service.wait_for_line(": ready");
    let max_rate = remora_control::ControlParams::default().max_body_rate_rad_s;

    // GIVEN states but no reference THEN no command
    for _ in 0..60 {
        states.publish(state(now_ns())).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        commands.receive().unwrap().is_none(),
        "a command without reference"
    );

    // WHEN a fresh reference accompanies the states THEN commands answer them
    let origin = now_ns() - 40 * MS;
    let mut sent_stamps = HashSet::new();
    let mut got = Vec::new();
    let mut k = 0u64;
    while got.len() < 40 {
        assert!(!service.expired(), "only {} commands", got.len());
        if k.is_multiple_of(4) {
            references.publish(reference(now_ns(), origin)).unwrap();
        }
        let t = now_ns();
        states.publish(state(t)).unwrap();
        sent_stamps.insert(t);
        k += 1;
        std::thread::sleep(Duration::from_millis(5));
        while let Some(rx) = commands.receive().unwrap() {
            got.push(rx.sample);
        }
    }
    for c in &got {
        assert!(c.validate().is_ok(), "{c:?}");
        assert!(
            sent_stamps.contains(&c.header.stamp_ns),
            "stamp of no state: {c:?}"
        );
        assert_eq!(c.header.origin_ns, origin);
        assert_eq!(c.mode(), Some(GuidanceMode::Approach));
        assert!(c.body_rate().norm() <= max_rate + 1e-9, "{c:?}");
        assert!(
            c.thrust_specific_m_s2 > 1.0 && c.thrust_specific_m_s2 < 30.0,
            "{c:?}"
        );
        assert!(c.header.publish_ns >= c.header.stamp_ns);
    }

    // WHEN the reference stops THEN commands stop once it is older than its maximum age
    let last_ref = now_ns();
    references.publish(reference(last_ref, origin)).unwrap();
    let max_age = remora_config::InputLimits::default().velocity_reference_max_age_s;
    let silent_after = last_ref + (max_age * 1e9) as u64;
    let mut late = Vec::new();
    for _ in 0..80 {
        states.publish(state(now_ns())).unwrap();
        std::thread::sleep(Duration::from_millis(5));
        while let Some(rx) = commands.receive().unwrap() {
            if rx.sample.header.stamp_ns > silent_after {
                late.push(rx.sample);
            }
        }
    }
    assert!(late.is_empty(), "commands on a stale reference: {late:?}");
    assert!(
        service.lines().iter().any(|l| l.contains("silent")),
        "no notice of the lost reference"
    );

    let status = service.stop();
    assert!(status.success(), "exit status {status:?}");
}
