//! The real remora-supervisor process, fed over iceoryx2 by this test as the flight graph would
//! feed it, asserting the SupervisorCommand it publishes: Standby without the offboard request
//! until every process of the graph published, then the request; Offboard once the autopilot
//! is in offboard; a stale estimate → Hold; an estimate declared lost → Abort; the autopilot
//! leaving offboard by itself → HandBack.

use remora_bus::{Bus, Publisher, Subscriber, SubscriberOptions, now_ns};
use remora_core::{Mat3, Quat, Vec3};
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, CarrierStatus, FollowerState, GuidanceMode, Header,
    LandedState, MarkerMeasurement, RateThrustCommand, SupervisorCommand, SupervisorState,
    VelocityReference,
};
use remora_testkit::{Service, namespace};
use std::time::Duration;

/// What the test publishes each 10 ms step.
struct Feed {
    states: Publisher<FollowerState>,
    statuses: Publisher<AutopilotStatus>,
    estimates: Publisher<CarrierEstimate>,
    references: Publisher<VelocityReference>,
    markers: Publisher<MarkerMeasurement>,
    commands: Publisher<RateThrustCommand>,
    decisions: Subscriber<SupervisorCommand>,
    /// None: no estimate published (it goes stale).
    estimate: Option<CarrierStatus>,
    offboard: bool,
    /// Whether vision publishes (its readiness).
    vision: bool,
}

impl Feed {
    fn open(bus: &Bus) -> Self {
        Self {
            states: bus.publisher().unwrap(),
            statuses: bus.publisher().unwrap(),
            estimates: bus.publisher().unwrap(),
            references: bus.publisher().unwrap(),
            markers: bus.publisher().unwrap(),
            commands: bus.publisher().unwrap(),
            decisions: bus.subscriber(SubscriberOptions::lossless(64)).unwrap(),
            estimate: Some(CarrierStatus::Tracking),
            offboard: false,
            vision: true,
        }
    }

    /// One 10 ms step; returns the commands the supervisor published meanwhile.
    fn step(&mut self) -> Vec<SupervisorCommand> {
        let t = now_ns();
        let h = Header::stamped(t, 0);
        self.states
            .publish(FollowerState::new(
                h,
                &Vec3::new(0.0, 0.0, 3.0),
                &Vec3::zeros(),
                &Quat::identity(),
                &Vec3::zeros(),
            ))
            .unwrap();
        self.statuses
            .publish(AutopilotStatus {
                header: h,
                last_heartbeat_ns: t,
                custom_mode: 0,
                armed: 1,
                base_mode: 0,
                offboard_active: self.offboard.into(),
                link_alive: 1,
                landed: LandedState::InAir as u8,
                reserved: [0; 7],
            })
            .unwrap();
        let capture = t - 30_000_000;
        if let Some(status) = self.estimate {
            self.estimates
                .publish(CarrierEstimate::new(
                    Header::stamped(t, capture),
                    status,
                    &Vec3::new(0.0, 0.0, 1.0),
                    &Vec3::zeros(),
                    &Vec3::repeat(0.01),
                    &Vec3::repeat(0.01),
                    0.03,
                    10,
                    0,
                ))
                .unwrap();
        }
        if self.vision {
            self.markers
                .publish(MarkerMeasurement::detection(
                    Header::stamped(capture, capture),
                    0,
                    &Vec3::new(0.0, 0.0, 2.0),
                    &(Mat3::identity() * 1e-4),
                    0.1,
                    1.0,
                    0,
                ))
                .unwrap();
        }
        self.references
            .publish(VelocityReference::new(
                Header::stamped(t, capture),
                GuidanceMode::Synchronize,
                &Vec3::zeros(),
                &Vec3::zeros(),
                &Mat3::identity(),
                &Vec3::zeros(),
                &Vec3::new(0.0, 0.0, 2.0),
                1.5,
            ))
            .unwrap();
        self.commands
            .publish(RateThrustCommand::new(
                Header::stamped(t, capture),
                GuidanceMode::Synchronize,
                &Vec3::zeros(),
                9.81,
            ))
            .unwrap();
        std::thread::sleep(Duration::from_millis(10));
        let mut out = Vec::new();
        while let Some(rx) = self.decisions.receive().unwrap() {
            out.push(rx.sample);
        }
        out
    }

    /// Steps until the supervisor publishes a command for which `want` holds; returns it.
    fn until(
        &mut self,
        service: &Service,
        what: &str,
        want: impl Fn(&SupervisorCommand) -> bool,
    ) -> SupervisorCommand {
        loop {
            assert!(!service.expired(), "never: {what}");
            if let Some(c) = self.step().into_iter().find(|c| want(c)) {
                assert!(c.validate().is_ok(), "{c:?}");
                return c;
            }
        }
    }
}

fn is(state: SupervisorState) -> impl Fn(&SupervisorCommand) -> bool {
    move |c| c.state() == Some(state)
}

#[test]
fn holds_on_a_stale_estimate_aborts_on_a_lost_one() {
    let ns = namespace("supervisor-loss");
    let bus = Bus::open(&ns, "test").unwrap();
    let mut feed = Feed::open(&bus);
    let mut service = Service::start(env!("CARGO_BIN_EXE_remora-supervisor"), &ns, &[]);
    service.wait_for_line(": ready");

    // GIVEN every process publishing but vision THEN Standby, no offboard request
    feed.vision = false;
    for _ in 0..30 {
        for c in feed.step() {
            assert_eq!(c.state(), Some(SupervisorState::Standby), "{c:?}");
            assert!(!c.requests_offboard() && c.holds_descent(), "{c:?}");
        }
    }
    // WHEN vision publishes too THEN the offboard request, descent still held
    feed.vision = true;
    let c = feed.until(&service, "offboard requested", |c| c.requests_offboard());
    assert_eq!(c.state(), Some(SupervisorState::Standby));
    assert!(c.holds_descent());
    // WHEN the autopilot engages offboard THEN remora is in control, descent allowed
    feed.offboard = true;
    let c = feed.until(&service, "offboard", is(SupervisorState::Offboard));
    assert!(!c.holds_descent() && !c.aborts() && c.requests_offboard());

    // WHEN the estimate goes stale (the estimator stops) THEN hold: no descent, no abort yet
    feed.estimate = None;
    let c = feed.until(&service, "hold", is(SupervisorState::Hold));
    assert!(c.holds_descent() && !c.aborts() && c.requests_offboard());

    // WHEN it comes back declared lost THEN abort: climb, offboard kept for the climb
    feed.estimate = Some(CarrierStatus::Lost);
    let c = feed.until(&service, "abort", is(SupervisorState::Abort));
    assert!(c.aborts() && c.holds_descent() && c.requests_offboard());
    assert_eq!(c.safe_height_m, 1.5);
    service.wait_for_line("MarkerLost");

    let status = service.stop();
    assert!(status.success(), "exit status {status:?}");
}

#[test]
fn the_autopilot_leaving_offboard_is_handed_back() {
    let ns = namespace("supervisor-handback");
    let bus = Bus::open(&ns, "test").unwrap();
    let mut feed = Feed::open(&bus);
    let mut service = Service::start(env!("CARGO_BIN_EXE_remora-supervisor"), &ns, &[]);
    service.wait_for_line(": ready");
    feed.until(&service, "offboard requested", |c| c.requests_offboard());
    feed.offboard = true;
    feed.until(&service, "offboard", is(SupervisorState::Offboard));
    // WHEN the pilot or a failsafe takes the autopilot out of offboard
    feed.offboard = false;
    // THEN hand back: no offboard request, no abort, and it stays handed back
    let c = feed.until(&service, "hand back", is(SupervisorState::HandBack));
    assert!(!c.requests_offboard() && !c.aborts());
    service.wait_for_line("AutopilotLeftOffboard");
    feed.offboard = true;
    for _ in 0..20 {
        for c in feed.step() {
            assert_eq!(c.state(), Some(SupervisorState::HandBack), "{c:?}");
        }
    }
    let status = service.stop();
    assert!(status.success(), "exit status {status:?}");
}
