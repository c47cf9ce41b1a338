//! The simulated autopilot of SITL: a pure PX4-like state machine, time passed in (ns,
//! CLOCK_MONOTONIC of the host, as every remora stamp), frames ENU/FLU (the MAVLink side converts
//! at the wire: [`crate::autopilot_wire`]).
//!
//! It behaves like PX4 in the parts remora uses:
//! - **Start**: armed, in position hold ([`Mode::Hold`], PX4 AUTO.LOITER) at the initial
//!   position, in the air: as if a pilot had taken off and hovers above the Carrier.
//! - **Setpoints** (SET_ATTITUDE_TARGET, body rates + normalised thrust): refused and counted,
//!   never applied, when a field is not finite, the thrust is outside [0, 1] or a rate component
//!   beyond ±`max_body_rate_rad_s`. Applied only in [`Mode::Offboard`]; the last one is held
//!   between arrivals. Normalised thrust → specific thrust = thrust / hover_thrust · g → N with
//!   the airframe's mass.
//! - **Stream**: accepted setpoints form a stream while consecutive ones are less than
//!   1 / `offboard_min_rate_hz` apart.
//! - **OFFBOARD** is accepted only when armed, not landed, and the stream is running (its last
//!   setpoint less than 1 / `offboard_min_rate_hz` ago) and has run for at least
//!   `offboard_min_stream_s`; otherwise TEMPORARILY_REJECTED (DENIED when disarmed or landed).
//! - **Setpoint-loss failsafe**: in OFFBOARD, no accepted setpoint for
//!   `setpoint_loss_timeout_s` (PX4 COM_OF_LOSS_T) → position hold where the Follower is now.
//! - **Hold / position mode** request → position hold where the Follower is now (a hold
//!   requested while already holding keeps its target).
//! - **Disarm** (COMPONENT_ARM_DISARM param1 = 0): in the air only when forced (param2 = 21196),
//!   as PX4 refuses a plain disarm while its land detector says "in air"; on the ground always.
//!   Disarmed: zero thrust, the Follower drops. Re-arming is not simulated (DENIED).
//! - **Landed detection**: a touchdown on the deck → landed (ON_GROUND), disarmed. A ground
//!   contact is a crash: landed, disarmed, reported as [`Event::Crash`].

use crate::follower::{FollowerParams, FollowerState, RateThrustCommand};
use crate::position_hold::{HoldTarget, PositionHold, PositionHoldParams};
use crate::world::ContactEvent;
use remora_core::{GRAVITY_M_S2, Vec3};

/// Parameters of the simulated autopilot (from the configuration's `[sitl]` table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotParams {
    /// Setpoints must come faster than this for OFFBOARD, Hz, > 0. PX4: 2.
    pub offboard_min_rate_hz: f64,
    /// ... for at least this long, s, > 0. PX4: 1.
    pub offboard_min_stream_s: f64,
    /// In OFFBOARD, no setpoint for this long → position hold, s, > 0. PX4 COM_OF_LOSS_T: 1.
    pub setpoint_loss_timeout_s: f64,
    /// Normalised thrust that hovers the airframe, (0, 1).
    pub hover_thrust: f64,
    /// Bound on each setpoint body-rate component, rad/s; beyond it a setpoint is refused.
    /// Default [`MAX_BODY_RATE_RAD_S`].
    pub max_body_rate_rad_s: f64,
    /// The autopilot's own position hold.
    pub hold: PositionHoldParams,
}

/// Largest body-rate setpoint accepted, rad/s (PX4's acro rate limits are ≤ 720°/s ≈ 12.6).
pub const MAX_BODY_RATE_RAD_S: f64 = 20.0;

impl Default for AutopilotParams {
    fn default() -> Self {
        Self {
            offboard_min_rate_hz: 2.0,
            offboard_min_stream_s: 1.0,
            setpoint_loss_timeout_s: 1.0,
            hover_thrust: 0.5,
            max_body_rate_rad_s: MAX_BODY_RATE_RAD_S,
            hold: PositionHoldParams::default(),
        }
    }
}

/// Flight mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The autopilot holds a position on its own (PX4 AUTO.LOITER, "Hold").
    Hold,
    /// The autopilot follows the companion's setpoints (PX4 OFFBOARD).
    Offboard,
}

/// A mode change asked for (MAV_CMD_DO_SET_MODE, decoded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeRequest {
    Offboard,
    /// AUTO.LOITER.
    Hold,
    /// POSCTL: simulated as a hold (no sticks).
    Position,
    /// Any other mode: not simulated.
    Other,
}

/// One body-rate + thrust setpoint, in remora's frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// rad/s, FLU.
    pub body_rate_flu_rad_s: Vec3,
    /// Normalised collective thrust, [0, 1].
    pub thrust: f64,
}

/// Why a setpoint was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointRefusal {
    NonFinite,
    OutOfRange,
}

/// The answer to a command (mirrors MAV_RESULT).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    Accepted,
    TemporarilyRejected,
    Denied,
    Unsupported,
}

/// Something worth a log line, reported by the call that made it happen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// OFFBOARD engaged; `first` on the first engagement of the run (the world clock's start).
    OffboardEngaged { first: bool },
    /// Position hold at `target`, asked for by a command.
    HoldRequested { target: HoldTarget },
    /// OFFBOARD lost its setpoints: position hold at `target`.
    SetpointLossFailsafe { target: HoldTarget, silence_s: f64 },
    /// Disarmed by command.
    Disarmed { forced: bool },
    /// Touched down on the deck: landed, disarmed.
    Landed { was_armed: bool },
    /// Hit the ground.
    Crash { was_armed: bool, speed_m_s: f64 },
}

/// What the autopilot has counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AutopilotCounters {
    pub setpoints_accepted: u64,
    pub setpoints_refused_nonfinite: u64,
    pub setpoints_refused_out_of_range: u64,
    pub offboard_engaged: u64,
    pub offboard_rejected: u64,
    pub setpoint_loss_failsafes: u64,
    pub hold_requests: u64,
}

/// What the world model is to fly now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    pub command: RateThrustCommand,
    pub armed: bool,
}

/// The state machine. See the module doc.
#[derive(Debug, Clone)]
pub struct Autopilot {
    params: AutopilotParams,
    hold: PositionHold,
    mass_kg: f64,
    mode: Mode,
    hold_target: HoldTarget,
    armed: bool,
    landed: bool,
    crashed: bool,
    last_setpoint: Option<(u64, Setpoint)>,
    stream_start_ns: Option<u64>,
    engaged_once: bool,
    counters: AutopilotCounters,
}

fn secs_to_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

impl Autopilot {
    /// Armed, in the air, holding `initial`'s position and heading.
    pub fn new(
        params: AutopilotParams,
        airframe: &FollowerParams,
        initial: &FollowerState,
    ) -> Self {
        Self {
            params,
            hold: PositionHold::new(params.hold, airframe),
            mass_kg: airframe.mass_kg,
            mode: Mode::Hold,
            hold_target: HoldTarget::here(initial),
            armed: true,
            landed: false,
            crashed: false,
            last_setpoint: None,
            stream_start_ns: None,
            engaged_once: false,
            counters: AutopilotCounters::default(),
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Landed (on the deck, or crashed on the ground).
    pub fn landed(&self) -> bool {
        self.landed
    }

    pub fn crashed(&self) -> bool {
        self.crashed
    }

    /// Whether OFFBOARD has engaged at least once.
    pub fn offboard_engaged_once(&self) -> bool {
        self.engaged_once
    }

    pub fn hold_target(&self) -> HoldTarget {
        self.hold_target
    }

    pub fn counters(&self) -> AutopilotCounters {
        self.counters
    }

    fn max_gap_ns(&self) -> u64 {
        secs_to_ns(1.0 / self.params.offboard_min_rate_hz)
    }

    /// A setpoint received at `now_ns`.
    pub fn on_setpoint(&mut self, sp: &Setpoint, now_ns: u64) -> Result<(), SetpointRefusal> {
        let w = sp.body_rate_flu_rad_s;
        if !(w.iter().all(|x| x.is_finite()) && sp.thrust.is_finite()) {
            self.counters.setpoints_refused_nonfinite += 1;
            return Err(SetpointRefusal::NonFinite);
        }
        let bound = self.params.max_body_rate_rad_s;
        if !(0.0..=1.0).contains(&sp.thrust) || w.iter().any(|x| x.abs() > bound) {
            self.counters.setpoints_refused_out_of_range += 1;
            return Err(SetpointRefusal::OutOfRange);
        }
        let continues = matches!(self.last_setpoint,
            Some((last, _)) if now_ns.saturating_sub(last) < self.max_gap_ns());
        if !continues {
            self.stream_start_ns = Some(now_ns);
        }
        self.last_setpoint = Some((now_ns, *sp));
        self.counters.setpoints_accepted += 1;
        Ok(())
    }

    /// Whether the setpoint stream allows OFFBOARD at `now_ns`.
    pub fn stream_ready(&self, now_ns: u64) -> bool {
        match (self.last_setpoint, self.stream_start_ns) {
            (Some((last, _)), Some(start)) => {
                now_ns.saturating_sub(last) < self.max_gap_ns()
                    && now_ns.saturating_sub(start) >= secs_to_ns(self.params.offboard_min_stream_s)
            }
            _ => false,
        }
    }

    /// A mode change asked for at `now_ns`, with the Follower in `state`.
    pub fn on_mode_request(
        &mut self,
        request: ModeRequest,
        state: &FollowerState,
        now_ns: u64,
    ) -> (Answer, Option<Event>) {
        match request {
            ModeRequest::Offboard => {
                if !self.armed || self.landed {
                    self.counters.offboard_rejected += 1;
                    return (Answer::Denied, None);
                }
                if self.mode == Mode::Offboard {
                    return (Answer::Accepted, None);
                }
                if !self.stream_ready(now_ns) {
                    self.counters.offboard_rejected += 1;
                    return (Answer::TemporarilyRejected, None);
                }
                self.mode = Mode::Offboard;
                let first = !self.engaged_once;
                self.engaged_once = true;
                self.counters.offboard_engaged += 1;
                (Answer::Accepted, Some(Event::OffboardEngaged { first }))
            }
            ModeRequest::Hold | ModeRequest::Position => {
                self.counters.hold_requests += 1;
                if self.mode == Mode::Hold {
                    return (Answer::Accepted, None);
                }
                self.mode = Mode::Hold;
                self.hold_target = HoldTarget::here(state);
                (
                    Answer::Accepted,
                    Some(Event::HoldRequested {
                        target: self.hold_target,
                    }),
                )
            }
            ModeRequest::Other => (Answer::Unsupported, None),
        }
    }

    /// COMPONENT_ARM_DISARM: `arm` = param1 ≠ 0, `force` = param2 is the force magic.
    pub fn on_arm_disarm(&mut self, arm: bool, force: bool) -> (Answer, Option<Event>) {
        match (arm, self.armed) {
            (true, true) | (false, false) => (Answer::Accepted, None),
            (true, false) => (Answer::Denied, None),
            (false, true) => {
                if !force && !self.landed {
                    return (Answer::Denied, None);
                }
                self.armed = false;
                (Answer::Accepted, Some(Event::Disarmed { forced: force }))
            }
        }
    }

    /// A contact event of the world model.
    pub fn on_contact(&mut self, event: &ContactEvent) -> Event {
        let was_armed = self.armed;
        self.armed = false;
        self.landed = true;
        match event {
            ContactEvent::Touchdown(_) => Event::Landed { was_armed },
            ContactEvent::GroundContact(g) => {
                self.crashed = true;
                Event::Crash {
                    was_armed,
                    speed_m_s: g.velocity_m_s.norm(),
                }
            }
        }
    }

    /// Runs the failsafe check and the active controller at `now_ns` with the Follower in
    /// `state`: what the world model flies until the next tick, and the failsafe event if one
    /// fired.
    pub fn tick(&mut self, state: &FollowerState, now_ns: u64) -> (Actuation, Option<Event>) {
        let mut event = None;
        if self.mode == Mode::Offboard && self.armed {
            let silence_ns = self
                .last_setpoint
                .map_or(u64::MAX, |(t, _)| now_ns.saturating_sub(t));
            if silence_ns > secs_to_ns(self.params.setpoint_loss_timeout_s) {
                self.mode = Mode::Hold;
                self.hold_target = HoldTarget::here(state);
                self.counters.setpoint_loss_failsafes += 1;
                event = Some(Event::SetpointLossFailsafe {
                    target: self.hold_target,
                    silence_s: silence_ns as f64 * 1e-9,
                });
            }
        }
        let command = if !self.armed {
            RateThrustCommand::default()
        } else {
            match (self.mode, self.last_setpoint) {
                (Mode::Offboard, Some((_, sp))) => RateThrustCommand::from_specific_thrust(
                    sp.body_rate_flu_rad_s,
                    sp.thrust / self.params.hover_thrust * GRAVITY_M_S2,
                    self.mass_kg,
                ),
                _ => self.hold.command(state, &self.hold_target),
            }
        };
        (
            Actuation {
                command,
                armed: self.armed,
            },
            event,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{GroundContact, Touchdown};

    const MS: u64 = 1_000_000;

    fn state() -> FollowerState {
        FollowerState::hovering(Vec3::new(0.0, 0.75, 2.5), &FollowerParams::default())
    }

    fn autopilot() -> Autopilot {
        Autopilot::new(
            AutopilotParams::default(),
            &FollowerParams::default(),
            &state(),
        )
    }

    fn hover() -> Setpoint {
        Setpoint {
            body_rate_flu_rad_s: Vec3::zeros(),
            thrust: 0.5,
        }
    }

    /// Streams hover setpoints every `period_ms` from `from_ms` (inclusive) to `to_ms`.
    fn stream(ap: &mut Autopilot, from_ms: u64, to_ms: u64, period_ms: u64) {
        let mut t = from_ms;
        while t <= to_ms {
            ap.on_setpoint(&hover(), t * MS).unwrap();
            t += period_ms;
        }
    }

    #[test]
    fn starts_armed_in_hold_at_the_initial_position() {
        let ap = autopilot();
        assert!(ap.armed() && !ap.landed() && !ap.offboard_engaged_once());
        assert_eq!(ap.mode(), Mode::Hold);
        assert_eq!(ap.hold_target().position_m, state().position_m);
    }

    #[test]
    fn offboard_is_refused_without_a_stream() {
        // GIVEN no setpoint at all
        let mut ap = autopilot();
        // WHEN offboard is asked for
        let (a, e) = ap.on_mode_request(ModeRequest::Offboard, &state(), 5_000 * MS);
        // THEN it is temporarily rejected and the mode stays hold
        assert_eq!((a, e), (Answer::TemporarilyRejected, None));
        assert_eq!(ap.mode(), Mode::Hold);
        assert_eq!(ap.counters().offboard_rejected, 1);
    }

    #[test]
    fn offboard_is_refused_after_a_too_short_or_too_slow_stream() {
        let mut ap = autopilot();
        // 0.9 s at 50 Hz: too short
        stream(&mut ap, 0, 900, 20);
        assert_eq!(
            ap.on_mode_request(ModeRequest::Offboard, &state(), 900 * MS)
                .0,
            Answer::TemporarilyRejected
        );
        // 2 s at 1.9 Hz (gaps of 520 ms): never a stream
        let mut ap = autopilot();
        stream(&mut ap, 0, 2_080, 520);
        assert_eq!(
            ap.on_mode_request(ModeRequest::Offboard, &state(), 2_080 * MS)
                .0,
            Answer::TemporarilyRejected
        );
        // a long stream that stopped 0.6 s ago is no longer running
        let mut ap = autopilot();
        stream(&mut ap, 0, 2_000, 20);
        assert_eq!(
            ap.on_mode_request(ModeRequest::Offboard, &state(), 2_600 * MS)
                .0,
            Answer::TemporarilyRejected
        );
    }

    #[test]
    fn offboard_is_accepted_after_a_second_of_stream_and_flies_the_setpoint() {
        // GIVEN 1.2 s of setpoints at 50 Hz, the last one a yaw rate at 0.6 thrust
        let mut ap = autopilot();
        stream(&mut ap, 0, 1_180, 20);
        let sp = Setpoint {
            body_rate_flu_rad_s: Vec3::new(0.0, 0.0, 0.5),
            thrust: 0.6,
        };
        ap.on_setpoint(&sp, 1_200 * MS).unwrap();
        // WHEN offboard is asked for
        let (a, e) = ap.on_mode_request(ModeRequest::Offboard, &state(), 1_200 * MS);
        // THEN it engages (the first time) and the world flies the setpoint:
        // 0.6 / 0.5 · g · 1 kg
        assert_eq!(a, Answer::Accepted);
        assert_eq!(e, Some(Event::OffboardEngaged { first: true }));
        assert_eq!(ap.mode(), Mode::Offboard);
        let (act, ev) = ap.tick(&state(), 1_210 * MS);
        assert_eq!(ev, None);
        assert!(act.armed);
        assert!((act.command.thrust_n - 1.2 * GRAVITY_M_S2).abs() < 1e-12);
        assert_eq!(act.command.body_rate_flu_rad_s, Vec3::new(0.0, 0.0, 0.5));
        // AND asking again is accepted without a new engagement
        assert_eq!(
            ap.on_mode_request(ModeRequest::Offboard, &state(), 1_220 * MS),
            (Answer::Accepted, None)
        );
    }

    #[test]
    fn setpoint_loss_fails_safe_to_hold_where_it_is() {
        let mut ap = autopilot();
        stream(&mut ap, 0, 1_500, 20);
        assert_eq!(
            ap.on_mode_request(ModeRequest::Offboard, &state(), 1_500 * MS)
                .0,
            Answer::Accepted
        );
        let mut moved = state();
        moved.position_m = Vec3::new(0.3, 0.2, 1.9);
        // 1.0 s of silence: still offboard
        assert_eq!(ap.tick(&moved, 2_500 * MS).1, None);
        assert_eq!(ap.mode(), Mode::Offboard);
        // just over 1.0 s: failsafe to hold at the current position
        let (act, ev) = ap.tick(&moved, 2_501 * MS);
        let Some(Event::SetpointLossFailsafe { target, silence_s }) = ev else {
            panic!("{ev:?}")
        };
        assert_eq!(target.position_m, moved.position_m);
        assert!((silence_s - 1.001).abs() < 1e-9);
        assert_eq!(ap.mode(), Mode::Hold);
        assert_eq!(ap.counters().setpoint_loss_failsafes, 1);
        // the hold flies: hover thrust at the target
        assert!(act.armed && (act.command.thrust_n - GRAVITY_M_S2).abs() < 1e-9);
        // AND new setpoints no longer fly while in hold
        ap.on_setpoint(
            &Setpoint {
                body_rate_flu_rad_s: Vec3::new(1.0, 0.0, 0.0),
                thrust: 0.9,
            },
            2_600 * MS,
        )
        .unwrap();
        let (act, _) = ap.tick(&moved, 2_610 * MS);
        assert!((act.command.thrust_n - GRAVITY_M_S2).abs() < 1e-9);
        // AND re-engaging needs a new full stream; the second engagement is not the first
        stream(&mut ap, 2_620, 3_640, 20);
        let (a, e) = ap.on_mode_request(ModeRequest::Offboard, &moved, 3_640 * MS);
        assert_eq!(a, Answer::Accepted);
        assert_eq!(e, Some(Event::OffboardEngaged { first: false }));
    }

    #[test]
    fn hold_request_holds_the_current_position() {
        let mut ap = autopilot();
        stream(&mut ap, 0, 1_500, 20);
        ap.on_mode_request(ModeRequest::Offboard, &state(), 1_500 * MS);
        let mut here = state();
        here.position_m = Vec3::new(-1.0, 0.5, 2.0);
        let (a, e) = ap.on_mode_request(ModeRequest::Hold, &here, 1_600 * MS);
        assert_eq!(a, Answer::Accepted);
        assert!(
            matches!(e, Some(Event::HoldRequested { target }) if target.position_m == here.position_m)
        );
        assert_eq!(ap.mode(), Mode::Hold);
        // POSCTL is a hold too; other modes are not simulated
        assert_eq!(
            ap.on_mode_request(ModeRequest::Position, &state(), 0).0,
            Answer::Accepted
        );
        assert_eq!(ap.hold_target().position_m, here.position_m);
        assert_eq!(
            ap.on_mode_request(ModeRequest::Other, &state(), 0).0,
            Answer::Unsupported
        );
    }

    #[test]
    fn bad_setpoints_are_refused_counted_and_never_flown() {
        let mut ap = autopilot();
        stream(&mut ap, 0, 1_500, 20);
        ap.on_mode_request(ModeRequest::Offboard, &state(), 1_500 * MS);
        let bad = [
            (
                Vec3::new(f64::NAN, 0.0, 0.0),
                0.5,
                SetpointRefusal::NonFinite,
            ),
            (Vec3::zeros(), f64::INFINITY, SetpointRefusal::NonFinite),
            (Vec3::new(0.0, 25.0, 0.0), 0.5, SetpointRefusal::OutOfRange),
            (Vec3::zeros(), 1.5, SetpointRefusal::OutOfRange),
            (Vec3::zeros(), -0.1, SetpointRefusal::OutOfRange),
        ];
        for (w, thrust, why) in bad {
            let sp = Setpoint {
                body_rate_flu_rad_s: w,
                thrust,
            };
            assert_eq!(ap.on_setpoint(&sp, 1_510 * MS), Err(why));
        }
        let c = ap.counters();
        assert_eq!(
            (
                c.setpoints_refused_nonfinite,
                c.setpoints_refused_out_of_range
            ),
            (2, 3)
        );
        // the last good (hover) setpoint is still what flies
        let (act, _) = ap.tick(&state(), 1_520 * MS);
        assert!((act.command.thrust_n - GRAVITY_M_S2).abs() < 1e-12);
        assert_eq!(act.command.body_rate_flu_rad_s, Vec3::zeros());
        // and refused setpoints do not keep the stream alive: the failsafe fires on time
        assert!(matches!(
            ap.tick(&state(), 2_501 * MS).1,
            Some(Event::SetpointLossFailsafe { .. })
        ));
    }

    #[test]
    fn disarm_in_the_air_needs_force_and_cuts_the_thrust() {
        let mut ap = autopilot();
        assert_eq!(ap.on_arm_disarm(false, false), (Answer::Denied, None));
        assert!(ap.armed());
        assert_eq!(
            ap.on_arm_disarm(false, true),
            (Answer::Accepted, Some(Event::Disarmed { forced: true }))
        );
        let (act, _) = ap.tick(&state(), 0);
        assert!(!act.armed && act.command.thrust_n == 0.0);
        // offboard is denied while disarmed; re-arming is not simulated
        stream(&mut ap, 0, 1_500, 20);
        assert_eq!(
            ap.on_mode_request(ModeRequest::Offboard, &state(), 1_500 * MS)
                .0,
            Answer::Denied
        );
        assert_eq!(ap.on_arm_disarm(true, false).0, Answer::Denied);
        assert_eq!(ap.on_arm_disarm(false, false).0, Answer::Accepted);
    }

    fn touchdown() -> ContactEvent {
        ContactEvent::Touchdown(Touchdown {
            t_s: 5.0,
            offset_m: 0.02,
            offset_deck_m: [0.02, 0.0],
            armed: true,
            vertical_speed_m_s: -0.3,
            relative_velocity_m_s: Vec3::new(0.0, 0.0, -0.3),
        })
    }

    #[test]
    fn touchdown_lands_and_disarms() {
        let mut ap = autopilot();
        stream(&mut ap, 0, 1_500, 20);
        ap.on_mode_request(ModeRequest::Offboard, &state(), 1_500 * MS);
        // WHEN the world reports a touchdown while armed
        let e = ap.on_contact(&touchdown());
        // THEN landed, disarmed, no more thrust, offboard denied, a plain disarm accepted
        assert_eq!(e, Event::Landed { was_armed: true });
        assert!(ap.landed() && !ap.armed() && !ap.crashed());
        let (act, ev) = ap.tick(&state(), 1_510 * MS);
        assert!(!act.armed && act.command.thrust_n == 0.0 && ev.is_none());
        assert_eq!(
            ap.on_mode_request(ModeRequest::Offboard, &state(), 1_520 * MS)
                .0,
            Answer::Denied
        );
        // no failsafe while disarmed on the deck, however long the silence
        assert_eq!(ap.tick(&state(), 60_000 * MS).1, None);
    }

    #[test]
    fn ground_contact_is_a_crash() {
        let mut ap = autopilot();
        let e = ap.on_contact(&ContactEvent::GroundContact(GroundContact {
            t_s: 3.0,
            position_m: Vec3::new(0.0, 0.0, -0.01),
            velocity_m_s: Vec3::new(0.0, 0.0, -4.0),
            armed: true,
        }));
        assert_eq!(
            e,
            Event::Crash {
                was_armed: true,
                speed_m_s: 4.0
            }
        );
        assert!(ap.crashed() && ap.landed() && !ap.armed());
    }
}
