//! The decisions of the `remora-mavlink` service, kept pure (time passed in) so that they are
//! unit-tested here and the binary (`src/main.rs`) only moves samples and bytes.
//!
//! - [`SupervisorTracker`]: what the bridge does with the supervisor's commands, including when
//!   they stop coming (see its documentation for the stale-supervisor policy).
//! - [`StatusSchedule`]: when an AutopilotStatus sample is due (on change, and at a minimum rate).
//! - Conversions between remora-msgs samples and the bridge's inputs/outputs.
//! - [`ardupilot_world`]: the world of an ArduCopter SITL flight (binary
//!   `remora-ardupilot-world`).

pub mod ardupilot_world;

use remora_core::Vec3;
use remora_mavlink::{
    AutopilotStatusIn, CarrierIn, FollowerStateIn, LandedState, RateThrustIn, SupervisorIn,
    SupervisorWish,
};
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, CarrierStatus, FollowerState, GuidanceMode, Header,
    RateThrustCommand, SupervisorCommand, SupervisorState,
};

/// The bridge input of one admitted RateThrustCommand: `stamp_ns` is the sample's time of
/// validity (its age decides whether it may be sent), land = mode is [`GuidanceMode::Land`].
pub fn rate_thrust_in(c: &RateThrustCommand) -> RateThrustIn {
    RateThrustIn {
        stamp_ns: c.header.stamp_ns,
        body_rate_flu: c.body_rate(),
        thrust_specific: c.thrust_specific_m_s2,
        land: c.mode() == Some(GuidanceMode::Land),
    }
}

/// The FollowerState sample of one decoded autopilot state: `stamp_ns` = the receipt time on
/// this host (the autopilot's own clock is not synchronised with ours; receipt is the closest
/// upper bound of the time of validity), `origin_ns` = 0 (no camera information).
pub fn follower_state(s: &FollowerStateIn) -> FollowerState {
    FollowerState::new(
        Header::stamped(s.received_ns, 0),
        &s.position_enu,
        &s.velocity_enu,
        &s.attitude,
        &s.body_rate_flu,
    )
}

/// The Carrier for LANDING_TARGET, from an admitted estimate and the latest Follower position
/// (ENU, the autopilot's local frame). `None` while the estimator is initialising or has lost
/// the marker: no target is better than a wrong one.
pub fn carrier_in(e: &CarrierEstimate, follower_position_enu: &Vec3) -> Option<CarrierIn> {
    match e.status()? {
        CarrierStatus::Tracking | CarrierStatus::Coasting => Some(CarrierIn {
            stamp_ns: e.header.stamp_ns,
            carrier_rel_enu: e.position() - follower_position_enu,
            follower_position_enu: *follower_position_enu,
        }),
        _ => None,
    }
}

fn landed_u8(l: LandedState) -> u8 {
    let m = match l {
        LandedState::Undefined => remora_msgs::LandedState::Undefined,
        LandedState::OnGround => remora_msgs::LandedState::OnGround,
        LandedState::InAir => remora_msgs::LandedState::InAir,
        LandedState::Takeoff => remora_msgs::LandedState::Takeoff,
        LandedState::Landing => remora_msgs::LandedState::Landing,
    };
    m.into()
}

/// Whether the autopilot's heartbeat is recent at `now_ns`: at most `heartbeat_timeout_ns` old.
pub fn link_alive(s: &AutopilotStatusIn, now_ns: u64, heartbeat_timeout_ns: u64) -> bool {
    s.last_heartbeat_ns
        .is_some_and(|t| now_ns.saturating_sub(t) <= heartbeat_timeout_ns)
}

/// The AutopilotStatus sample at `now_ns` (`stamp_ns` = now; `link_alive` from the heartbeat
/// age).
pub fn autopilot_status(
    s: &AutopilotStatusIn,
    now_ns: u64,
    heartbeat_timeout_ns: u64,
) -> AutopilotStatus {
    AutopilotStatus {
        header: Header::stamped(now_ns, 0),
        last_heartbeat_ns: s.last_heartbeat_ns.unwrap_or(0),
        custom_mode: s.custom_mode,
        armed: s.armed.into(),
        base_mode: s.base_mode,
        offboard_active: s.offboard_active.into(),
        link_alive: link_alive(s, now_ns, heartbeat_timeout_ns).into(),
        landed: landed_u8(s.landed),
        reserved: [0; 7],
    }
}

/// When an AutopilotStatus sample is due: whenever its content (everything but the header)
/// differs from the last one published, and otherwise every `period_ns`.
#[derive(Debug, Clone)]
pub struct StatusSchedule {
    period_ns: u64,
    last: Option<(AutopilotStatus, u64)>,
}

impl StatusSchedule {
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns,
            last: None,
        }
    }

    /// Whether `status` should be published at `now_ns`; if so it is recorded as published.
    pub fn due(&mut self, status: &AutopilotStatus, now_ns: u64) -> bool {
        let same = |a: &AutopilotStatus, b: &AutopilotStatus| {
            AutopilotStatus {
                header: b.header,
                ..*a
            } == *b
        };
        let due = match &self.last {
            None => true,
            Some((last, t)) => !same(last, status) || now_ns.saturating_sub(*t) >= self.period_ns,
        };
        if due {
            self.last = Some((*status, now_ns));
        }
        due
    }
}

/// How the supervisor's command stream currently stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisorHealth {
    /// No command yet, within the grace period after start.
    Waiting,
    /// The latest admitted command is at most the maximum age old.
    Fresh,
    /// No admitted command for longer than the maximum age (or none ever, after the grace
    /// period).
    Stale,
}

/// The supervisor's commands as the bridge uses them.
///
/// Fresh command (admitted by the input gate, stamp at most `max_age_ns` old):
/// - `state == HandBack` → [`SupervisorWish::HandBack`] (request the autopilot's hold mode);
/// - else `request_offboard` → [`SupervisorWish::Offboard`];
/// - else [`SupervisorWish::Standby`] (no mode request; setpoints are still forwarded).
/// - Disarm on land only while `state == Offboard`, `request_offboard`, not `abort` and not
///   `hold_descent`: a land command that arrives while remora is not flying the landing (hold,
///   abort, standby, hand back) never disarms the vehicle.
///
/// **Stale supervisor** (nothing admitted for `max_age_ns`; also when none ever came, once
/// `max_age_ns` passed since start): the supervisor is the one that watches marker loss and
/// every process's liveness, so remora must not keep flying a landing without it. While the
/// autopilot shows OFFBOARD the wish is HandBack (the autopilot's own hold mode, requested
/// every `command_retry_s`); as soon as it shows any other mode the wish is Standby, so the
/// bridge never fights a mode the pilot or the autopilot chose. Disarm on land is off.
/// Setpoints keep flowing meanwhile (while control's commands are fresh), so the switch
/// happens without a setpoint gap; if control is gone too, the autopilot's own setpoint-loss
/// failsafe (PX4 COM_OF_LOSS_T) is the floor. A supervisor that comes back (fresh commands)
/// takes over again at once.
///
/// Grace: in the first `max_age_ns` after start, without any command yet, the wish is Standby
/// even in OFFBOARD, so that a restarted bridge (killed mid-approach) does not abort a landing
/// that a live supervisor is still running; its next command (20 Hz) arrives well within it.
#[derive(Debug, Clone)]
pub struct SupervisorTracker {
    max_age_ns: u64,
    start_ns: u64,
    latest: Option<SupervisorCommand>,
}

impl SupervisorTracker {
    pub fn new(max_age_ns: u64, start_ns: u64) -> Self {
        Self {
            max_age_ns,
            start_ns,
            latest: None,
        }
    }

    /// A command admitted by the input gate (valid, in order, fresh at admission).
    pub fn on_command(&mut self, c: SupervisorCommand) {
        self.latest = Some(c);
    }

    /// The latest admitted command, if any.
    pub fn latest(&self) -> Option<&SupervisorCommand> {
        self.latest.as_ref()
    }

    pub fn health(&self, now_ns: u64) -> SupervisorHealth {
        match &self.latest {
            Some(c) if now_ns.saturating_sub(c.header.stamp_ns) <= self.max_age_ns => {
                SupervisorHealth::Fresh
            }
            None if now_ns.saturating_sub(self.start_ns) <= self.max_age_ns => {
                SupervisorHealth::Waiting
            }
            _ => SupervisorHealth::Stale,
        }
    }

    /// What the bridge is told at `now_ns`, given whether the autopilot shows OFFBOARD.
    pub fn current(&self, now_ns: u64, offboard_active: bool) -> SupervisorIn {
        let off = |wish| SupervisorIn {
            wish,
            disarm_on_land: false,
        };
        match (self.health(now_ns), &self.latest) {
            (SupervisorHealth::Fresh, Some(c)) => {
                let state = c.state();
                let wish = if state == Some(SupervisorState::HandBack) {
                    SupervisorWish::HandBack
                } else if c.requests_offboard() {
                    SupervisorWish::Offboard
                } else {
                    SupervisorWish::Standby
                };
                SupervisorIn {
                    wish,
                    disarm_on_land: state == Some(SupervisorState::Offboard)
                        && c.requests_offboard()
                        && !c.aborts()
                        && !c.holds_descent(),
                }
            }
            (SupervisorHealth::Stale, _) if offboard_active => off(SupervisorWish::HandBack),
            _ => off(SupervisorWish::Standby),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::Quat;

    const MS: u64 = 1_000_000;

    fn sup(stamp_ns: u64, state: SupervisorState, offboard: bool) -> SupervisorCommand {
        SupervisorCommand::new(
            Header::stamped(stamp_ns, 0),
            state,
            offboard,
            false,
            false,
            1.5,
        )
    }

    #[test]
    fn fresh_supervisor_commands_map_to_wishes_and_disarm_only_while_flying_the_landing() {
        let t0 = 1_000 * MS;
        let mut s = SupervisorTracker::new(250 * MS, t0);
        let now = t0 + 10 * MS;
        s.on_command(sup(now, SupervisorState::Offboard, true));
        assert_eq!(
            s.current(now, false),
            SupervisorIn {
                wish: SupervisorWish::Offboard,
                disarm_on_land: true
            }
        );
        s.on_command(sup(now, SupervisorState::Standby, false));
        assert_eq!(s.current(now, true).wish, SupervisorWish::Standby);
        assert!(!s.current(now, true).disarm_on_land);
        // Hand back wins over a (contradictory) offboard request.
        s.on_command(sup(now, SupervisorState::HandBack, true));
        assert_eq!(s.current(now, true).wish, SupervisorWish::HandBack);
        assert!(!s.current(now, true).disarm_on_land);
        // Hold and abort keep offboard but never disarm.
        let mut hold = sup(now, SupervisorState::Hold, true);
        hold.hold_descent = 1;
        s.on_command(hold);
        assert_eq!(
            s.current(now, true),
            SupervisorIn {
                wish: SupervisorWish::Offboard,
                disarm_on_land: false
            }
        );
        let mut abort = sup(now, SupervisorState::Abort, true);
        abort.abort = 1;
        s.on_command(abort);
        assert!(!s.current(now, true).disarm_on_land);
        // Offboard state but abort flag: no disarm either.
        let mut odd = sup(now, SupervisorState::Offboard, true);
        odd.abort = 1;
        s.on_command(odd);
        assert!(!s.current(now, true).disarm_on_land);
    }

    #[test]
    fn a_stale_supervisor_hands_back_only_while_offboard_and_never_disarms() {
        let t0 = 1_000 * MS;
        let mut s = SupervisorTracker::new(250 * MS, t0);
        s.on_command(sup(t0, SupervisorState::Offboard, true));
        assert_eq!(s.health(t0 + 250 * MS), SupervisorHealth::Fresh);
        let late = t0 + 251 * MS;
        assert_eq!(s.health(late), SupervisorHealth::Stale);
        assert_eq!(
            s.current(late, true),
            SupervisorIn {
                wish: SupervisorWish::HandBack,
                disarm_on_land: false
            }
        );
        // Not (or no longer) in offboard: ask for nothing, never fight the pilot's mode.
        assert_eq!(s.current(late, false).wish, SupervisorWish::Standby);
        // The supervisor comes back: its command applies at once.
        s.on_command(sup(late, SupervisorState::Offboard, true));
        assert_eq!(s.current(late, true).wish, SupervisorWish::Offboard);
    }

    #[test]
    fn a_restarted_bridge_waits_one_max_age_for_the_supervisor_before_handing_back() {
        let t0 = 1_000 * MS;
        let s = SupervisorTracker::new(250 * MS, t0);
        assert_eq!(s.health(t0 + 100 * MS), SupervisorHealth::Waiting);
        assert_eq!(s.current(t0 + 100 * MS, true).wish, SupervisorWish::Standby);
        assert!(!s.current(t0 + 100 * MS, true).disarm_on_land);
        assert_eq!(s.health(t0 + 300 * MS), SupervisorHealth::Stale);
        assert_eq!(
            s.current(t0 + 300 * MS, true).wish,
            SupervisorWish::HandBack
        );
        assert_eq!(
            s.current(t0 + 300 * MS, false).wish,
            SupervisorWish::Standby
        );
    }

    #[test]
    fn status_is_due_on_change_and_at_the_minimum_rate() {
        let mut sched = StatusSchedule::new(100 * MS);
        let mut s = AutopilotStatusIn::default();
        let st = |s: &AutopilotStatusIn, t| autopilot_status(s, t, 3_000 * MS);
        assert!(sched.due(&st(&s, 0), 0));
        assert!(!sched.due(&st(&s, 10 * MS), 10 * MS), "same content");
        s.armed = true;
        assert!(sched.due(&st(&s, 20 * MS), 20 * MS), "armed changed");
        assert!(!sched.due(&st(&s, 119 * MS), 119 * MS));
        assert!(sched.due(&st(&s, 120 * MS), 120 * MS), "period elapsed");
    }

    #[test]
    fn status_sample_reports_link_alive_from_the_heartbeat_age_and_validates() {
        let s = AutopilotStatusIn {
            armed: true,
            offboard_active: true,
            landed: LandedState::InAir,
            last_heartbeat_ns: Some(1_000 * MS),
            custom_mode: 6 << 16,
            base_mode: 129,
            ..AutopilotStatusIn::default()
        };
        let a = autopilot_status(&s, 4_000 * MS, 3_000 * MS);
        assert_eq!(
            (a.armed, a.offboard_active, a.link_alive, a.landed),
            (1, 1, 1, 2)
        );
        assert_eq!(a.last_heartbeat_ns, 1_000 * MS);
        assert_eq!(a.header.stamp_ns, 4_000 * MS);
        a.validate().unwrap();
        let b = autopilot_status(&s, 4_001 * MS, 3_000 * MS);
        assert_eq!(b.link_alive, 0);
        let none = autopilot_status(&AutopilotStatusIn::default(), 5, 3_000 * MS);
        assert_eq!((none.link_alive, none.last_heartbeat_ns), (0, 0));
        none.validate().unwrap();
    }

    #[test]
    fn conversions_keep_stamps_frames_and_the_land_mode() {
        let c = RateThrustCommand::new(
            Header::stamped(42, 7),
            GuidanceMode::Land,
            &Vec3::new(0.1, -0.2, 0.3),
            9.0,
        );
        let r = rate_thrust_in(&c);
        assert_eq!(r.stamp_ns, 42);
        assert_eq!(r.body_rate_flu, Vec3::new(0.1, -0.2, 0.3));
        assert_eq!(r.thrust_specific, 9.0);
        assert!(r.land);
        let c = RateThrustCommand::new(
            Header::stamped(1, 0),
            GuidanceMode::Approach,
            &Vec3::zeros(),
            9.0,
        );
        assert!(!rate_thrust_in(&c).land);

        let s = FollowerStateIn {
            received_ns: 99,
            time_boot_ms: 5,
            position_enu: Vec3::new(1.0, 2.0, 3.0),
            velocity_enu: Vec3::new(0.0, 1.0, 0.0),
            attitude: Quat::identity(),
            body_rate_flu: Vec3::new(0.0, 0.0, -0.5),
            source: remora_mavlink::StateSource::Odometry,
        };
        let f = follower_state(&s);
        assert_eq!((f.header.stamp_ns, f.header.origin_ns), (99, 0));
        assert_eq!(f.position_enu_m, [1.0, 2.0, 3.0]);
        assert_eq!(f.attitude_enu_flu, [1.0, 0.0, 0.0, 0.0]);
        f.validate().unwrap();

        let mut e = CarrierEstimate::new(
            Header::stamped(50, 0),
            CarrierStatus::Tracking,
            &Vec3::new(1.0, 0.0, 1.0),
            &Vec3::zeros(),
            &Vec3::zeros(),
            &Vec3::zeros(),
            0.0,
            1,
            0,
        );
        let ci = carrier_in(&e, &Vec3::new(1.0, 0.5, 2.5)).unwrap();
        assert_eq!(ci.carrier_rel_enu, Vec3::new(0.0, -0.5, -1.5));
        assert_eq!(ci.stamp_ns, 50);
        e.status = CarrierStatus::Lost.into();
        assert!(carrier_in(&e, &Vec3::zeros()).is_none());
    }
}
