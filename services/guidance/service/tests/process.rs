//! The real remora-guidance process, fed over iceoryx2 by this test: estimate and state but no
//! supervisor command → no reference; an Offboard command → references stamped with the state,
//! carrying the estimate's origin, steering towards the deck; Abort without an estimate → the
//! climb; SIGTERM → exit 0.

use remora_bus::{Bus, Publisher, SubscriberOptions, now_ns};
use remora_core::{Quat, Vec3};
use remora_msgs::{
    CarrierEstimate, CarrierStatus, FollowerState, GuidanceMode, Header, SupervisorCommand,
    SupervisorState, VelocityReference,
};
use remora_testkit::{Service, namespace};
use std::collections::HashSet;
use std::time::Duration;

const MS: u64 = 1_000_000;
const DECK: [f64; 3] = [0.0, 0.0, 1.0];
const FOLLOWER: [f64; 3] = [0.5, 0.0, 3.0];

struct Feed {
    states: Publisher<FollowerState>,
    estimates: Publisher<CarrierEstimate>,
    commands: Publisher<SupervisorCommand>,
    k: u64,
    state_stamps: HashSet<u64>,
    follower: [f64; 3],
}

impl Feed {
    /// One 5 ms step of the inputs: state every step, estimate every 2nd (if `estimate`),
    /// command every 10th (if given).
    fn step(&mut self, estimate: Option<u64>, command: Option<SupervisorState>) {
        let t = now_ns();
        self.states
            .publish(FollowerState::new(
                Header::stamped(t, 0),
                &Vec3::from(self.follower),
                &Vec3::zeros(),
                &Quat::identity(),
                &Vec3::zeros(),
            ))
            .unwrap();
        self.state_stamps.insert(t);
        if let Some(origin) = estimate
            && self.k.is_multiple_of(2)
        {
            let e = CarrierEstimate::new(
                Header::stamped(t, origin),
                CarrierStatus::Tracking,
                &Vec3::from(DECK),
                &Vec3::zeros(),
                &Vec3::repeat(0.01),
                &Vec3::repeat(0.01),
                0.03,
                10,
                0,
            );
            self.estimates.publish(e).unwrap();
        }
        if let Some(s) = command
            && self.k.is_multiple_of(10)
        {
            let abort = s == SupervisorState::Abort;
            self.commands
                .publish(SupervisorCommand::new(
                    Header::stamped(t, 0),
                    s,
                    true,
                    false,
                    abort,
                    1.5,
                ))
                .unwrap();
        }
        self.k += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn references_flow_only_under_a_fresh_supervisor_command() {
    let ns = namespace("guidance");
    let bus = Bus::open(&ns, "test").unwrap();
    let mut feed = Feed {
        states: bus.publisher().unwrap(),
        estimates: bus.publisher().unwrap(),
        commands: bus.publisher().unwrap(),
        k: 0,
        state_stamps: HashSet::new(),
        follower: FOLLOWER,
    };
    let references = bus
        .subscriber::<VelocityReference>(SubscriberOptions::lossless(64))
        .unwrap();
    let mut service = Service::start(env!("CARGO_BIN_EXE_remora-guidance"), &ns, &[]);
    service.wait_for_line(": ready");
    let origin = now_ns() - 50 * MS;

    // GIVEN a tracking estimate and a Follower state but no supervisor command THEN silence
    for _ in 0..60 {
        feed.step(Some(origin), None);
    }
    assert!(
        references.receive().unwrap().is_none(),
        "a reference without supervisor command"
    );

    // WHEN the supervisor commands offboard THEN references steer towards the deck
    let mut got = Vec::new();
    while got.len() < 10 {
        assert!(!service.expired(), "only {} references", got.len());
        feed.step(Some(origin), Some(SupervisorState::Offboard));
        while let Some(rx) = references.receive().unwrap() {
            got.push(rx.sample);
        }
    }
    for r in &got {
        assert!(r.validate().is_ok());
        assert!(feed.state_stamps.contains(&r.header.stamp_ns), "{r:?}");
        assert_eq!(r.header.origin_ns, origin);
        assert_eq!(r.mode(), Some(GuidanceMode::Synchronize));
        // east of the deck and 0.5 m above h_s: west and down, bounded by v_s
        let u = r.velocity_ref();
        assert!(u.x < 0.0 && u.z < 0.0 && u.norm() < 1.5, "{u:?}");
        assert!((r.position_error() - (Vec3::from(FOLLOWER) - Vec3::from(DECK))).norm() < 1e-3);
    }

    // WHEN it aborts, 1 m above the deck, and the estimate is gone THEN climb from the last
    // known deck
    feed.follower = [0.5, 0.0, 2.0];
    let mut climbs = 0;
    while climbs < 5 {
        assert!(!service.expired(), "no abort climb");
        feed.step(None, Some(SupervisorState::Abort));
        while let Some(rx) = references.receive().unwrap() {
            let u = rx.sample.velocity_ref();
            if u == Vec3::new(0.0, 0.0, 0.5) {
                climbs += 1;
                assert_eq!(rx.sample.header.origin_ns, origin);
                assert_eq!(rx.sample.gamma(), -u);
            }
        }
    }

    let status = service.stop();
    assert!(status.success(), "exit status {status:?}");
}
