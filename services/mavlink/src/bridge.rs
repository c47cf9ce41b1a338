//! The bridge's state machine: a pure struct, time passed in (ns, CLOCK_MONOTONIC of this
//! host). It decides which messages go to the autopilot; the service's main only moves them.
//!
//! Rules:
//! - HEARTBEAT at `heartbeat_hz`, from the first tick on.
//! - SET_ATTITUDE_TARGET only from a fresh, valid command (age = now − stamp ≤
//!   `setpoint_timeout_s`), sent once when it arrives, with exactly its values. Never stale,
//!   never invented: no fresh command → no setpoint. A refused command (non-finite, out of
//!   bounds) sends nothing and does not replace the previous one; a command not newer than the
//!   last accepted one is a duplicate and is not sent again.
//! - The stream is "running" since its first setpoint while consecutive setpoints are at most
//!   `setpoint_timeout_s` apart. OFFBOARD is requested only when the supervisor wishes it, the
//!   autopilot link is live, OFFBOARD is not already active, and the stream has run for longer
//!   than `offboard_stream_s`; re-requested every `command_retry_s` until the heartbeat shows it.
//! - While in control the stream is never stopped by the bridge: every fresh command is sent,
//!   whatever the wish or the mode; only staleness stops it.
//! - Hand back: the autopilot's hold mode (see [`FlightMode::Hold`]) is requested every
//!   `command_retry_s` until the heartbeat shows it (fresh commands are still forwarded, which
//!   the autopilot ignores outside OFFBOARD, so a refused mode switch never leaves it without
//!   setpoints).
//! - Land: a fresh, valid command whose mode is land latches the landing (terminal). Then, if
//!   the supervisor allows disarm on land, MAV_CMD_COMPONENT_ARM_DISARM (disarm) is sent at
//!   once and every `command_retry_s` until a live heartbeat shows the autopilot disarmed.
//!   OFFBOARD is no longer requested after the landing latched.
//! - ArduPilot (`autopilot = "ardupilot"`): OFFBOARD is ArduCopter's GUIDED. Land: instead of a
//!   disarm command, LAND is requested (at once, then every `command_retry_s` until the
//!   heartbeat shows LAND or disarmed): ArduCopter's own land detector touches down and disarms.
//!   State streams: while no Follower state was decoded for 1 s and the link is live,
//!   SET_MESSAGE_INTERVAL asks for LOCAL_POSITION_NED and ATTITUDE_QUATERNION at
//!   `state_rate_hz` (ATTITUDE_QUATERNION ≤ 100 Hz) and EXTENDED_SYS_STATE at 5 Hz, once a
//!   second. GUID_TIMEOUT (3 s without a setpoint → level, hold altitude) is far above
//!   `setpoint_timeout_s`: a stream the bridge keeps never reaches it.

use crate::decode::{AutopilotStatusIn, CommandAckIn};
use crate::encode::{self, EncodeError, FlightMode, RateThrustIn};
use crate::params::{AutopilotKind, MavlinkParams};
use mavlink::dialects::common::{MavCmd, MavMessage, MavModeFlag, MavResult};

/// MAVLink message ids asked of ArduPilot.
const LOCAL_POSITION_NED_ID: u32 = 32;
const ATTITUDE_QUATERNION_ID: u32 = 31;
const EXTENDED_SYS_STATE_ID: u32 = 245;
use remora_core::Vec3;

/// What the supervisor wants from the autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SupervisorWish {
    /// Request no mode (setpoints are still forwarded, e.g. to pre-stream before OFFBOARD).
    #[default]
    Standby,
    /// remora takes control: request OFFBOARD once the stream allows it.
    Offboard,
    /// Give control back: request the autopilot's hold mode.
    HandBack,
}

/// The supervisor's current command to the bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SupervisorIn {
    pub wish: SupervisorWish,
    /// Disarm when the control command's mode says land.
    pub disarm_on_land: bool,
}

impl Default for SupervisorIn {
    fn default() -> Self {
        Self {
            wish: SupervisorWish::Standby,
            disarm_on_land: true,
        }
    }
}

/// The Carrier as the estimator sees it, for LANDING_TARGET (see [`encode::landing_target`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarrierIn {
    /// Time of validity, ns.
    pub stamp_ns: u64,
    /// Deck centre minus Follower, ENU, m.
    pub carrier_rel_enu: Vec3,
    /// Follower position in the autopilot's local frame, ENU, m.
    pub follower_position_enu: Vec3,
}

/// A heartbeat received this soon after an acknowledged mode change may predate the change:
/// its mode flags are ignored, ns (100 ms).
pub const ACK_GRACE_NS: u64 = 100_000_000;

/// `s` with `mode` (offboard or hold) active.
fn assume_mode(s: &mut AutopilotStatusIn, mode: FlightMode) {
    s.offboard_active = mode == FlightMode::Offboard;
    s.hold_active = mode == FlightMode::Hold;
}

/// What the bridge did, for logs and tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct BridgeCounters {
    pub setpoints_sent: u64,
    /// Commands with a NaN/inf field, not sent.
    pub refused_nonfinite: u64,
    /// Commands outside the bounds (rate beyond max_body_rate_rad_s, negative thrust), not sent.
    pub refused_out_of_bounds: u64,
    /// Commands already older than setpoint_timeout_s on arrival, not sent.
    pub stale_skipped: u64,
    /// Commands not newer than the last accepted one, not sent again.
    pub duplicate_skipped: u64,
    /// Times a running stream ended because no fresh command came in time.
    pub stream_breaks: u64,
    pub heartbeats_sent: u64,
    pub offboard_requests: u64,
    pub hold_requests: u64,
    pub disarms_sent: u64,
    pub landing_targets_sent: u64,
    /// ArduPilot: LAND requests after the land decision.
    pub land_requests: u64,
    /// ArduPilot: rounds of SET_MESSAGE_INTERVAL requests for the state streams.
    pub stream_requests: u64,
    /// MAV_CMD_REQUEST_MESSAGE(GPS_GLOBAL_ORIGIN) sent (Carrier telemetry configured, no origin
    /// yet).
    pub origin_requests: u64,
    /// COMMAND_ACKs with a result other than ACCEPTED / IN_PROGRESS.
    pub commands_rejected: u64,
}

#[derive(Debug, Clone, Copy)]
struct Retry {
    last_ns: u64,
    confirmation: u8,
}

/// The bridge state machine. See the module documentation for its rules.
#[derive(Debug, Clone)]
pub struct Bridge {
    params: MavlinkParams,
    boot_ns: u64,
    timeout_ns: u64,
    latest: Option<RateThrustIn>,
    last_sent_ns: Option<u64>,
    stream_start_ns: Option<u64>,
    next_heartbeat_ns: u64,
    status: AutopilotStatusIn,
    /// The mode the autopilot acknowledged (COMMAND_ACK accepted for the pending DO_SET_MODE)
    /// and when: assumed active until a heartbeat received [`ACK_GRACE_NS`] after the ack
    /// tells the mode.
    acked_mode: Option<(FlightMode, u64)>,
    supervisor: SupervisorIn,
    landing: bool,
    mode_retry: Option<(FlightMode, Retry)>,
    disarm_retry: Option<Retry>,
    carrier: Option<CarrierIn>,
    next_landing_target_ns: u64,
    last_state_ns: Option<u64>,
    next_stream_request_ns: u64,
    origin_known: bool,
    next_origin_request_ns: u64,
    counters: BridgeCounters,
}

/// ArduPilot: the state streams are asked for again when no state came for this long, ns.
const STREAM_REQUEST_PERIOD_NS: u64 = 1_000_000_000;
/// MAVLink message id of GPS_GLOBAL_ORIGIN.
const GPS_GLOBAL_ORIGIN_ID: f32 = 49.0;
/// GPS_GLOBAL_ORIGIN is asked for this often until one arrives, ns.
const ORIGIN_REQUEST_PERIOD_NS: u64 = 1_000_000_000;
/// ArduCopter streams ATTITUDE_QUATERNION at most this fast, Hz.
const ARDUPILOT_MAX_ATTITUDE_HZ: f64 = 100.0;
/// EXTENDED_SYS_STATE rate asked of ArduPilot, Hz (landed state for the supervisor).
const EXTENDED_SYS_STATE_HZ: f64 = 5.0;

fn secs_to_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

impl Bridge {
    /// A bridge started at `now_ns` (its SET_ATTITUDE_TARGET time_boot_ms counts from here).
    /// `params` must have passed [`MavlinkParams::validate`].
    pub fn new(params: MavlinkParams, now_ns: u64) -> Self {
        Self {
            timeout_ns: secs_to_ns(params.setpoint_timeout_s),
            params,
            boot_ns: now_ns,
            latest: None,
            last_sent_ns: None,
            stream_start_ns: None,
            next_heartbeat_ns: now_ns,
            status: AutopilotStatusIn::default(),
            acked_mode: None,
            supervisor: SupervisorIn::default(),
            landing: false,
            mode_retry: None,
            disarm_retry: None,
            carrier: None,
            next_landing_target_ns: now_ns,
            last_state_ns: None,
            next_stream_request_ns: now_ns,
            origin_known: false,
            next_origin_request_ns: now_ns,
            counters: BridgeCounters::default(),
        }
    }

    pub fn params(&self) -> &MavlinkParams {
        &self.params
    }

    pub fn counters(&self) -> BridgeCounters {
        self.counters
    }

    /// The landing latched (a fresh land command was seen).
    pub fn landing(&self) -> bool {
        self.landing
    }

    fn time_boot_ms(&self, now_ns: u64) -> u32 {
        (now_ns.saturating_sub(self.boot_ns) / 1_000_000) as u32
    }

    fn fresh(&self, stamp_ns: u64, now_ns: u64) -> bool {
        // A stamp in the future beyond the timeout is as unusable as one too old.
        now_ns.abs_diff(stamp_ns) <= self.timeout_ns
    }

    /// Setpoints are streaming at `now_ns`: the stream started and the latest command is fresh.
    pub fn streaming(&self, now_ns: u64) -> bool {
        match (self.stream_start_ns, self.latest) {
            (Some(_), Some(c)) => self.fresh(c.stamp_ns, now_ns),
            _ => false,
        }
    }

    /// How long the stream has been running at `now_ns`, s (0 when not streaming).
    pub fn stream_age_s(&self, now_ns: u64) -> f64 {
        match self.stream_start_ns {
            Some(start) if self.streaming(now_ns) => now_ns.saturating_sub(start) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// A new command from the inner loop arrived at `now_ns`. Returns the SET_ATTITUDE_TARGET
    /// to send now, or `None` (stale, duplicate, refused).
    pub fn on_command(&mut self, cmd: RateThrustIn, now_ns: u64) -> Option<MavMessage> {
        if self.latest.is_some_and(|l| cmd.stamp_ns <= l.stamp_ns) {
            self.counters.duplicate_skipped += 1;
            return None;
        }
        if !self.fresh(cmd.stamp_ns, now_ns) {
            self.counters.stale_skipped += 1;
            return None;
        }
        let msg = match encode::set_attitude_target(&cmd, &self.params, self.time_boot_ms(now_ns)) {
            Ok(m) => m,
            Err(EncodeError::NonFinite { .. }) => {
                self.counters.refused_nonfinite += 1;
                return None;
            }
            Err(EncodeError::OutOfBounds { .. }) => {
                self.counters.refused_out_of_bounds += 1;
                return None;
            }
        };
        self.expire_stream(now_ns);
        if self.stream_start_ns.is_none() {
            self.stream_start_ns = Some(now_ns);
        }
        self.latest = Some(cmd);
        self.last_sent_ns = Some(now_ns);
        if cmd.land {
            self.landing = true;
        }
        self.counters.setpoints_sent += 1;
        Some(MavMessage::SET_ATTITUDE_TARGET(msg))
    }

    /// The supervisor's latest command.
    pub fn on_supervisor(&mut self, s: SupervisorIn) {
        self.supervisor = s;
    }

    /// A Follower state was decoded at `now_ns` (the streams are running).
    pub fn on_state(&mut self, now_ns: u64) {
        self.last_state_ns = Some(now_ns);
    }

    /// The autopilot's latest status (from [`crate::decode::Decoder`]). A heartbeat received
    /// less than [`ACK_GRACE_NS`] after an acknowledged mode change may have been sent before
    /// the change: its mode flags do not override the acknowledged mode.
    pub fn on_status(&mut self, s: &AutopilotStatusIn) {
        let mut s = *s;
        if let Some((mode, acked_ns)) = self.acked_mode {
            let before = s
                .last_heartbeat_ns
                .is_none_or(|t| t < acked_ns.saturating_add(ACK_GRACE_NS));
            if before {
                assume_mode(&mut s, mode);
            } else {
                self.acked_mode = None;
            }
        }
        self.status = s;
    }

    /// The status as the bridge knows it: the last heartbeat's, with a mode change the
    /// autopilot acknowledged since (published at once, not on the next 1 Hz heartbeat).
    pub fn status(&self) -> AutopilotStatusIn {
        self.status
    }

    /// A COMMAND_ACK: counted when a command was refused (retries continue on their period).
    /// An accepted DO_SET_MODE of the pending offboard or hold request makes that mode the
    /// status's at once; returns true then (the status changed: publish it).
    pub fn on_ack(&mut self, a: &CommandAckIn) -> bool {
        let relevant = matches!(
            a.command,
            MavCmd::MAV_CMD_DO_SET_MODE | MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
        );
        let ok = matches!(
            a.result,
            MavResult::MAV_RESULT_ACCEPTED | MavResult::MAV_RESULT_IN_PROGRESS
        );
        if relevant && !ok {
            self.counters.commands_rejected += 1;
        }
        let accepted =
            a.command == MavCmd::MAV_CMD_DO_SET_MODE && a.result == MavResult::MAV_RESULT_ACCEPTED;
        match self.mode_retry {
            Some((mode @ (FlightMode::Offboard | FlightMode::Hold), _)) if accepted => {
                self.acked_mode = Some((mode, a.received_ns));
                assume_mode(&mut self.status, mode);
                true
            }
            _ => false,
        }
    }

    /// The latest Carrier estimate, for LANDING_TARGET (only used if landing_target_hz > 0).
    pub fn on_carrier(&mut self, c: CarrierIn) {
        self.carrier = Some(c);
    }

    fn expire_stream(&mut self, now_ns: u64) {
        if let (Some(_), Some(last)) = (self.stream_start_ns, self.last_sent_ns)
            && now_ns.saturating_sub(last) > self.timeout_ns
        {
            self.stream_start_ns = None;
            self.counters.stream_breaks += 1;
        }
    }

    fn link_live(&self, now_ns: u64) -> bool {
        self.status.last_heartbeat_ns.is_some_and(|t| {
            now_ns.saturating_sub(t) <= secs_to_ns(self.params.heartbeat_timeout_s)
        })
    }

    /// The Follower autopilot's GPS_GLOBAL_ORIGIN arrived (the origin of the Carrier's
    /// telemetry): it is no longer asked for.
    pub fn on_origin(&mut self) {
        self.origin_known = true;
    }

    /// Periodic work at `now_ns`: heartbeat, mode requests, disarm, landing target. Call it at
    /// least at 50 Hz (the service loop does so on every wake-up).
    pub fn tick(&mut self, now_ns: u64) -> Vec<MavMessage> {
        let mut out = Vec::new();
        self.expire_stream(now_ns);
        let retry_ns = secs_to_ns(self.params.command_retry_s);

        if now_ns >= self.next_heartbeat_ns {
            out.push(MavMessage::HEARTBEAT(encode::heartbeat()));
            self.counters.heartbeats_sent += 1;
            let period = secs_to_ns(1.0 / self.params.heartbeat_hz);
            // Catch up without bursts after a long pause.
            self.next_heartbeat_ns = (self.next_heartbeat_ns + period).max(now_ns + period / 2);
        }

        let live = self.link_live(now_ns);

        // Mode requests.
        let ardupilot = self.params.autopilot == AutopilotKind::Ardupilot;
        let wanted = match self.supervisor.wish {
            // ArduPilot lands by itself once remora decided to land (terminal).
            _ if ardupilot && self.landing && self.supervisor.disarm_on_land => {
                Some(FlightMode::Land)
            }
            SupervisorWish::Offboard if !self.landing => Some(FlightMode::Offboard),
            SupervisorWish::HandBack => Some(FlightMode::Hold),
            _ => None,
        };
        let active = match wanted {
            Some(FlightMode::Offboard) => self.status.offboard_active,
            Some(FlightMode::Hold) => self.status.hold_active,
            Some(FlightMode::Land) => {
                let custom = self.status.base_mode
                    & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits()
                    != 0;
                !self.status.armed
                    || (custom
                        && FlightMode::Land
                            .is_active(self.params.autopilot, self.status.custom_mode))
            }
            None => true,
        };
        let allowed = match wanted {
            Some(FlightMode::Offboard) => {
                self.streaming(now_ns)
                    && self.stream_start_ns.is_some_and(|start| {
                        now_ns.saturating_sub(start) > secs_to_ns(self.params.offboard_stream_s)
                    })
            }
            _ => true,
        };
        if let Some(mode) = wanted
            && live
            && !active
            && allowed
        {
            let due = match self.mode_retry {
                Some((m, r)) if m == mode => now_ns.saturating_sub(r.last_ns) >= retry_ns,
                _ => true,
            };
            if due {
                let confirmation = match self.mode_retry {
                    Some((m, r)) if m == mode => r.confirmation.saturating_add(1),
                    _ => 0,
                };
                out.push(MavMessage::COMMAND_LONG(encode::set_mode(
                    mode,
                    &self.params,
                    confirmation,
                )));
                self.mode_retry = Some((
                    mode,
                    Retry {
                        last_ns: now_ns,
                        confirmation,
                    },
                ));
                match mode {
                    FlightMode::Offboard => self.counters.offboard_requests += 1,
                    FlightMode::Hold => self.counters.hold_requests += 1,
                    FlightMode::Land => self.counters.land_requests += 1,
                }
            }
        } else if wanted.is_none() || active {
            self.mode_retry = None;
        }

        // Disarm on land: until a live heartbeat shows disarmed.
        let disarmed_seen = live && !self.status.armed;
        if !ardupilot && self.landing && self.supervisor.disarm_on_land && !disarmed_seen {
            let due = self
                .disarm_retry
                .is_none_or(|r| now_ns.saturating_sub(r.last_ns) >= retry_ns);
            if due {
                let confirmation = self
                    .disarm_retry
                    .map_or(0, |r| r.confirmation.saturating_add(1));
                out.push(MavMessage::COMMAND_LONG(encode::disarm(
                    &self.params,
                    confirmation,
                )));
                self.disarm_retry = Some(Retry {
                    last_ns: now_ns,
                    confirmation,
                });
                self.counters.disarms_sent += 1;
            }
        }

        // ArduPilot's state streams: asked for while none arrive.
        if ardupilot
            && live
            && now_ns >= self.next_stream_request_ns
            && self
                .last_state_ns
                .is_none_or(|t| now_ns.saturating_sub(t) >= STREAM_REQUEST_PERIOD_NS)
        {
            let rate = self.params.state_rate_hz;
            for (id, hz) in [
                (LOCAL_POSITION_NED_ID, rate),
                (ATTITUDE_QUATERNION_ID, rate.min(ARDUPILOT_MAX_ATTITUDE_HZ)),
                (EXTENDED_SYS_STATE_ID, EXTENDED_SYS_STATE_HZ),
            ] {
                if let Ok(m) = encode::message_interval(id, hz, &self.params) {
                    out.push(MavMessage::COMMAND_LONG(m));
                }
            }
            self.counters.stream_requests += 1;
            self.next_stream_request_ns = now_ns + STREAM_REQUEST_PERIOD_NS;
        }

        // The Carrier's telemetry needs the Follower's GPS_GLOBAL_ORIGIN: asked for (1 Hz) until
        // it arrives, for an autopilot that does not stream it.
        if self.params.carrier_system_id != 0
            && !self.origin_known
            && live
            && now_ns >= self.next_origin_request_ns
        {
            out.push(MavMessage::COMMAND_LONG(encode::command_long(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [GPS_GLOBAL_ORIGIN_ID, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                &self.params,
                0,
            )));
            self.counters.origin_requests += 1;
            self.next_origin_request_ns = now_ns + ORIGIN_REQUEST_PERIOD_NS;
        }

        // Landing target.
        if self.params.landing_target_hz > 0.0
            && now_ns >= self.next_landing_target_ns
            && let Some(c) = self.carrier
        {
            let period = secs_to_ns(1.0 / self.params.landing_target_hz);
            if now_ns.abs_diff(c.stamp_ns) <= period.max(self.timeout_ns)
                && let Ok(t) = encode::landing_target(
                    c.stamp_ns / 1000,
                    &c.carrier_rel_enu,
                    &c.follower_position_enu,
                )
            {
                out.push(MavMessage::LANDING_TARGET(t));
                self.counters.landing_targets_sent += 1;
                self.next_landing_target_ns = now_ns + period;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn cmd(stamp_ns: u64) -> RateThrustIn {
        RateThrustIn {
            stamp_ns,
            body_rate_flu: Vec3::new(0.0, 0.0, 0.5),
            thrust_specific: 9.81,
            land: false,
        }
    }

    fn live_status(now_ns: u64, armed: bool, offboard: bool) -> AutopilotStatusIn {
        AutopilotStatusIn {
            armed,
            offboard_active: offboard,
            last_heartbeat_ns: Some(now_ns),
            ..AutopilotStatusIn::default()
        }
    }

    fn names(msgs: &[MavMessage]) -> Vec<String> {
        msgs.iter()
            .map(|m| match m {
                MavMessage::COMMAND_LONG(c) => format!("{:?}", c.command),
                other => mavlink::Message::message_name(other).to_string(),
            })
            .collect()
    }

    #[test]
    fn heartbeat_at_its_rate() {
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        let mut n = 0;
        for t in (0..=3000).step_by(10) {
            n += b
                .tick(t * MS)
                .iter()
                .filter(|m| matches!(m, MavMessage::HEARTBEAT(_)))
                .count();
        }
        assert_eq!(n, 4, "t = 0, 1, 2, 3 s");
    }

    #[test]
    fn only_fresh_new_valid_commands_are_sent_with_their_values() {
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        // Fresh: sent, FRD yaw = −FLU yaw.
        let Some(MavMessage::SET_ATTITUDE_TARGET(m)) = b.on_command(cmd(1000 * MS), 1005 * MS)
        else {
            panic!("fresh command not sent")
        };
        assert_eq!(m.body_yaw_rate, -0.5);
        // Duplicate (same stamp): not sent again.
        assert!(b.on_command(cmd(1000 * MS), 1010 * MS).is_none());
        // Stale on arrival (age 101 ms > 100 ms): not sent.
        assert!(b.on_command(cmd(1001 * MS), 1102 * MS).is_none());
        // Exactly at the timeout: sent.
        assert!(b.on_command(cmd(1002 * MS), 1102 * MS).is_some());
        // From the future beyond the timeout: not sent.
        assert!(b.on_command(cmd(5000 * MS), 1103 * MS).is_none());
        // Non-finite and out of bounds: refused.
        let nan = RateThrustIn {
            body_rate_flu: Vec3::new(f64::NAN, 0.0, 0.0),
            ..cmd(1104 * MS)
        };
        assert!(b.on_command(nan, 1104 * MS).is_none());
        let fast = RateThrustIn {
            body_rate_flu: Vec3::new(0.0, 20.0, 0.0),
            ..cmd(1105 * MS)
        };
        assert!(b.on_command(fast, 1105 * MS).is_none());
        let c = b.counters();
        assert_eq!(
            (
                c.setpoints_sent,
                c.duplicate_skipped,
                c.stale_skipped,
                c.refused_nonfinite,
                c.refused_out_of_bounds
            ),
            (2, 1, 2, 1, 1)
        );
        // tick never produces a setpoint: nothing is invented.
        for t in 1106..1500 {
            assert!(
                b.tick(t * MS)
                    .iter()
                    .all(|m| !matches!(m, MavMessage::SET_ATTITUDE_TARGET(_)))
            );
        }
        assert!(!b.streaming(1500 * MS));
    }

    /// Streams commands every 10 ms from `from_ms` to `to_ms`, ticking too; returns what was
    /// sent with its time.
    fn run(
        b: &mut Bridge,
        from_ms: u64,
        to_ms: u64,
        status: impl Fn(u64) -> AutopilotStatusIn,
    ) -> Vec<(u64, MavMessage)> {
        let mut out = Vec::new();
        for t in (from_ms..to_ms).step_by(10) {
            let now = t * MS;
            b.on_status(&status(now));
            if let Some(m) = b.on_command(cmd(now), now) {
                out.push((t, m));
            }
            out.extend(b.tick(now).into_iter().map(|m| (t, m)));
        }
        out
    }

    fn offboard_requests(sent: &[(u64, MavMessage)]) -> Vec<(u64, u8)> {
        sent.iter()
            .filter_map(|(t, m)| match m {
                MavMessage::COMMAND_LONG(c)
                    if c.command == MavCmd::MAV_CMD_DO_SET_MODE && c.param2 == 6.0 =>
                {
                    Some((*t, c.confirmation))
                }
                _ => None,
            })
            .collect()
    }

    #[test]
    fn offboard_is_requested_only_after_the_stream_ran_long_enough_and_retried() {
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        b.on_supervisor(SupervisorIn {
            wish: SupervisorWish::Offboard,
            disarm_on_land: true,
        });
        let sent = run(&mut b, 0, 2500, |now| live_status(now, true, false));
        let req = offboard_requests(&sent);
        // First request just after 1.2 s of stream, then every 0.5 s with growing confirmation.
        assert_eq!(req, vec![(1210, 0), (1710, 1), (2210, 2)]);
        // Once the heartbeat shows OFFBOARD: no more requests, stream continues.
        let sent = run(&mut b, 2500, 3500, |now| live_status(now, true, true));
        assert!(offboard_requests(&sent).is_empty());
        assert_eq!(
            sent.iter()
                .filter(|(_, m)| matches!(m, MavMessage::SET_ATTITUDE_TARGET(_)))
                .count(),
            100
        );
    }

    #[test]
    fn an_accepted_mode_request_is_the_status_at_once_until_a_later_heartbeat_tells() {
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        b.on_supervisor(SupervisorIn {
            wish: SupervisorWish::Offboard,
            disarm_on_land: true,
        });
        let ack = |t_ms: u64, result| CommandAckIn {
            received_ns: t_ms * MS,
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            result,
        };
        // an ack with nothing pending changes nothing
        assert!(!b.on_ack(&ack(10, MavResult::MAV_RESULT_ACCEPTED)));
        let sent = run(&mut b, 0, 1300, |now| live_status(now, true, false));
        assert_eq!(offboard_requests(&sent).len(), 1, "offboard requested");
        // refused: counted, the status stays as the heartbeat said
        assert!(!b.on_ack(&ack(1300, MavResult::MAV_RESULT_TEMPORARILY_REJECTED)));
        assert!(!b.status().offboard_active);
        assert_eq!(b.counters().commands_rejected, 1);
        // accepted: offboard at once, no further request
        assert!(b.on_ack(&ack(1310, MavResult::MAV_RESULT_ACCEPTED)));
        assert!(b.status().offboard_active && !b.status().hold_active);
        // a heartbeat received within the grace may predate the change: ignored
        b.on_status(&live_status(1350 * MS, true, false));
        assert!(b.status().offboard_active);
        let sent = run(&mut b, 1350, 1400, |now| live_status(now, true, false));
        assert!(offboard_requests(&sent).is_empty());
        // a later heartbeat is the autopilot's word
        b.on_status(&live_status(1500 * MS, true, false));
        assert!(!b.status().offboard_active);
    }

    #[test]
    fn a_gap_restarts_the_stream_count_and_no_request_without_a_live_link() {
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        b.on_supervisor(SupervisorIn {
            wish: SupervisorWish::Offboard,
            disarm_on_land: true,
        });
        let _ = run(&mut b, 0, 1000, |now| live_status(now, true, false));
        // 200 ms without commands: the stream breaks.
        for t in (1000..1200).step_by(10) {
            b.tick(t * MS);
        }
        assert_eq!(b.counters().stream_breaks, 1);
        let sent = run(&mut b, 1200, 2500, |now| live_status(now, true, false));
        assert_eq!(offboard_requests(&sent).first().map(|r| r.0), Some(2410));
        // No heartbeat ever: no mode request at all.
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        b.on_supervisor(SupervisorIn {
            wish: SupervisorWish::Offboard,
            disarm_on_land: true,
        });
        let sent = run(&mut b, 0, 3000, |_| AutopilotStatusIn::default());
        assert!(offboard_requests(&sent).is_empty());
    }

    #[test]
    fn hand_back_requests_hold_and_keeps_forwarding_fresh_commands() {
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        b.on_supervisor(SupervisorIn {
            wish: SupervisorWish::HandBack,
            disarm_on_land: true,
        });
        let sent = run(&mut b, 0, 1000, |now| live_status(now, true, true));
        let holds: Vec<_> = sent
            .iter()
            .filter_map(|(t, m)| match m {
                MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                    Some((*t, c.param2, c.param3))
                }
                _ => None,
            })
            .collect();
        assert_eq!(holds, vec![(0, 4.0, 3.0), (500, 4.0, 3.0)]);
        assert_eq!(b.counters().setpoints_sent, 100);
    }

    #[test]
    fn land_disarms_until_the_heartbeat_shows_disarmed() {
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        b.on_supervisor(SupervisorIn {
            wish: SupervisorWish::Offboard,
            disarm_on_land: true,
        });
        let _ = run(&mut b, 0, 2000, |now| live_status(now, true, true));
        assert_eq!(b.counters().disarms_sent, 0);
        let land = RateThrustIn {
            land: true,
            ..cmd(2000 * MS)
        };
        assert!(b.on_command(land, 2000 * MS).is_some());
        assert!(b.landing());
        let out = b.tick(2000 * MS);
        let d = out
            .iter()
            .find_map(|m| match m {
                MavMessage::COMMAND_LONG(c)
                    if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM =>
                {
                    Some(c.clone())
                }
                _ => None,
            })
            .expect("disarm sent on land");
        assert_eq!(
            (d.param1, d.param2, d.target_system, d.target_component),
            (0.0, 21196.0, 1, 1)
        );
        // Still armed: retried every 0.5 s, even when the commands stop (latched).
        for t in (2010..3100).step_by(10) {
            b.on_status(&live_status(t * MS, true, true));
            b.tick(t * MS);
        }
        assert_eq!(b.counters().disarms_sent, 3);
        // Disarmed: no more.
        for t in (3100..4000).step_by(10) {
            b.on_status(&live_status(t * MS, false, false));
            assert!(
                !names(&b.tick(t * MS))
                    .iter()
                    .any(|n| n.contains("ARM_DISARM"))
            );
        }
        // No offboard request after landing even though still wished.
        assert_eq!(b.counters().offboard_requests, 0);
    }

    #[test]
    fn no_disarm_when_the_supervisor_forbids_it_or_the_command_is_stale() {
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        b.on_supervisor(SupervisorIn {
            wish: SupervisorWish::Standby,
            disarm_on_land: false,
        });
        assert!(
            b.on_command(
                RateThrustIn {
                    land: true,
                    ..cmd(0)
                },
                0
            )
            .is_some()
        );
        assert!(
            b.tick(0)
                .iter()
                .all(|m| !matches!(m, MavMessage::COMMAND_LONG(_)))
        );
        let mut b = Bridge::new(MavlinkParams::default(), 0);
        assert!(
            b.on_command(
                RateThrustIn {
                    land: true,
                    ..cmd(0)
                },
                500 * MS
            )
            .is_none()
        );
        assert!(!b.landing());
    }

    #[test]
    fn landing_target_at_its_rate_when_fresh() {
        let p = MavlinkParams {
            landing_target_hz: 10.0,
            ..MavlinkParams::default()
        };
        let mut b = Bridge::new(p, 0);
        let mut n = 0;
        for t in (0..1000).step_by(10) {
            b.on_carrier(CarrierIn {
                stamp_ns: t * MS,
                carrier_rel_enu: Vec3::new(0.0, 0.0, -1.0),
                follower_position_enu: Vec3::zeros(),
            });
            n += b
                .tick(t * MS)
                .iter()
                .filter(|m| matches!(m, MavMessage::LANDING_TARGET(_)))
                .count();
        }
        assert_eq!(n, 10);
        // Stale estimate: none.
        let before = b.counters().landing_targets_sent;
        for t in (2000..3000).step_by(10) {
            b.tick(t * MS);
        }
        assert_eq!(b.counters().landing_targets_sent, before);
    }

    fn ardupilot() -> MavlinkParams {
        MavlinkParams {
            autopilot: AutopilotKind::Ardupilot,
            ..MavlinkParams::default()
        }
    }

    fn ardupilot_status(now_ns: u64, armed: bool, custom_mode: u32) -> AutopilotStatusIn {
        AutopilotStatusIn {
            armed,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits()
                | if armed {
                    MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED.bits()
                } else {
                    0
                },
            custom_mode,
            offboard_active: custom_mode == 4,
            hold_active: custom_mode == 17,
            last_heartbeat_ns: Some(now_ns),
            ..AutopilotStatusIn::default()
        }
    }

    #[test]
    fn ardupilot_land_requests_land_mode_and_never_disarms() {
        let mut b = Bridge::new(ardupilot(), 0);
        b.on_supervisor(SupervisorIn {
            wish: SupervisorWish::Offboard,
            disarm_on_land: true,
        });
        let sent = run(&mut b, 0, 2000, |now| ardupilot_status(now, true, 4));
        // In GUIDED already: no mode request.
        assert!(offboard_requests(&sent).is_empty());
        let land = RateThrustIn {
            land: true,
            ..cmd(2000 * MS)
        };
        assert!(b.on_command(land, 2000 * MS).is_some());
        let mut lands = Vec::new();
        for t in (2000..3100).step_by(10) {
            b.on_status(&ardupilot_status(t * MS, true, 4));
            for m in b.tick(t * MS) {
                if let MavMessage::COMMAND_LONG(c) = m {
                    assert_ne!(c.command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
                    if c.command == MavCmd::MAV_CMD_DO_SET_MODE {
                        lands.push((t, c.param2));
                    }
                }
            }
        }
        // LAND (9) at once, retried every 0.5 s while the heartbeat shows GUIDED.
        assert_eq!(lands, vec![(2000, 9.0), (2500, 9.0), (3000, 9.0)]);
        // The heartbeat shows LAND, then disarmed: no more requests, never a disarm.
        for (t0, armed, mode) in [(3100, true, 9), (3600, false, 9), (4100, false, 5)] {
            for t in (t0..t0 + 500).step_by(10) {
                b.on_status(&ardupilot_status(t * MS, armed, mode));
                assert!(b.tick(t * MS).iter().all(|m| !matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE)));
            }
        }
        assert_eq!(
            (b.counters().land_requests, b.counters().disarms_sent),
            (3, 0)
        );
    }

    #[test]
    fn ardupilot_streams_are_requested_until_states_arrive() {
        let requests = |b: &mut Bridge, from: u64, to: u64, states: bool| {
            let mut n = Vec::new();
            for t in (from..to).step_by(10) {
                b.on_status(&ardupilot_status(t * MS, true, 5));
                if states {
                    b.on_state(t * MS);
                }
                for m in b.tick(t * MS) {
                    if let MavMessage::COMMAND_LONG(c) = m
                        && c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                    {
                        n.push((t, c.param1 as u32, c.param2));
                    }
                }
            }
            n
        };
        let mut b = Bridge::new(
            MavlinkParams {
                state_rate_hz: 200.0,
                ..ardupilot()
            },
            0,
        );
        // No states: asked at once and every second; ATTITUDE_QUATERNION capped at 100 Hz.
        let r = requests(&mut b, 0, 2500, false);
        assert_eq!(r.len(), 9);
        assert_eq!(
            r[..3],
            [(0, 32, 5_000.0), (0, 31, 10_000.0), (0, 245, 200_000.0)]
        );
        assert_eq!((r[3].0, r[6].0), (1000, 2000));
        // States arrive: no more requests; they stop for 1 s: asked again.
        assert!(requests(&mut b, 2500, 5000, true).is_empty());
        let again = requests(&mut b, 5000, 6500, false);
        assert_eq!(again.first().map(|r| r.0), Some(5990));
        // PX4 is never asked (it streams ODOMETRY itself); nor without a live link.
        let mut px4 = Bridge::new(MavlinkParams::default(), 0);
        assert!(requests(&mut px4, 0, 3000, false).is_empty());
        let mut silent = Bridge::new(ardupilot(), 0);
        assert!(
            silent
                .tick(0)
                .iter()
                .all(|m| !matches!(m, MavMessage::COMMAND_LONG(_)))
        );
    }

    #[test]
    fn the_origin_is_requested_while_carrier_telemetry_waits_for_it() {
        let origin_requests = |msgs: &[MavMessage]| {
            msgs.iter()
                .filter(|m| {
                    matches!(m, MavMessage::COMMAND_LONG(c)
                    if c.command == MavCmd::MAV_CMD_REQUEST_MESSAGE && c.param1 == 49.0)
                })
                .count()
        };
        let params = MavlinkParams {
            carrier_system_id: 2,
            ..MavlinkParams::default()
        };
        let mut b = Bridge::new(params, 0);
        // no link yet: nothing asked
        assert_eq!(origin_requests(&b.tick(10 * MS)), 0);
        b.on_status(&live_status(20 * MS, true, false));
        let mut asked = 0;
        for t in (20..2_600).step_by(10) {
            if t % 500 == 0 {
                b.on_status(&live_status(t * MS, true, false));
            }
            asked += origin_requests(&b.tick(t * MS));
        }
        assert_eq!(asked, 3, "once a second while live");
        b.on_origin();
        for t in (2_600..5_000).step_by(10) {
            if t % 500 == 0 {
                b.on_status(&live_status(t * MS, true, false));
            }
            assert_eq!(origin_requests(&b.tick(t * MS)), 0);
        }
        // without Carrier telemetry it is never asked
        let mut plain = Bridge::new(MavlinkParams::default(), 0);
        for t in (0..3_000).step_by(10) {
            plain.on_status(&live_status(t * MS, true, false));
            assert_eq!(origin_requests(&plain.tick(t * MS)), 0);
        }
    }
}
