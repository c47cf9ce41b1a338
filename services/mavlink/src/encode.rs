//! Encoding of remora's commands into MAVLink messages. remora computes in ENU (inertial) and
//! FLU (body); the autopilot speaks NED/FRD: the conversion happens here and in
//! [`crate::decode`], nowhere else.
//!
//! Pure functions: no clock, no socket. Every function refuses (returns an error, produces
//! nothing) a non-finite or out-of-bounds input; nothing is silently replaced.

use crate::params::{AutopilotKind, MavlinkParams};
use mavlink::dialects::common::{
    AttitudeTargetTypemask, COMMAND_LONG_DATA, HEARTBEAT_DATA, LANDING_TARGET_DATA,
    LandingTargetType, MavAutopilot, MavBool, MavCmd, MavFrame, MavMessage, MavModeFlag, MavState,
    MavType, SET_ATTITUDE_TARGET_DATA,
};
use remora_core::frames::{enu_to_ned, flu_to_frd};
use remora_core::{GRAVITY_M_S2, Vec3};

/// The force-disarm magic of MAV_CMD_COMPONENT_ARM_DISARM param2 (PX4 and ArduPilot).
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;

/// PX4 main mode numbers (`px4_custom_mode.h`).
pub mod px4 {
    /// POSCTL main mode.
    pub const MAIN_POSCTL: u8 = 3;
    /// AUTO main mode.
    pub const MAIN_AUTO: u8 = 4;
    /// OFFBOARD main mode.
    pub const MAIN_OFFBOARD: u8 = 6;
    /// AUTO sub mode LOITER ("Hold" in QGroundControl).
    pub const SUB_AUTO_LOITER: u8 = 3;
    /// AUTO sub mode LAND.
    pub const SUB_AUTO_LAND: u8 = 6;

    /// HEARTBEAT.custom_mode of a PX4 (main, sub) mode: bytes 2 and 3 of the little-endian u32.
    pub const fn custom_mode(main: u8, sub: u8) -> u32 {
        ((main as u32) << 16) | ((sub as u32) << 24)
    }

    /// (main, sub) of a PX4 custom_mode.
    pub const fn main_sub(custom_mode: u32) -> (u8, u8) {
        (
            ((custom_mode >> 16) & 0xff) as u8,
            ((custom_mode >> 24) & 0xff) as u8,
        )
    }
}

/// ArduCopter mode numbers.
pub mod ardupilot {
    /// GUIDED: follows SET_ATTITUDE_TARGET (body rates + thrust); no message for GUID_TIMEOUT
    /// (3 s) → levels and holds altitude.
    pub const GUIDED: u32 = 4;
    /// LOITER: position hold that follows the RC sticks (a low throttle stick descends).
    pub const LOITER: u32 = 5;
    /// BRAKE: stops and holds position, ignoring the sticks.
    pub const BRAKE: u32 = 17;
    /// LAND: descends at LAND_SPEED, its land detector disarms on touchdown.
    pub const LAND: u32 = 9;
}

/// One rate + thrust command of the inner loop, as the bridge receives it (from the
/// RateThrustCommand topic; the service's main copies the sample into this).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateThrustIn {
    /// Time of validity of the command, ns, CLOCK_MONOTONIC of this host (the sample's
    /// `header.stamp_ns`). Its age decides whether it may be sent.
    pub stamp_ns: u64,
    /// Commanded body angular velocity, FLU, rad/s.
    pub body_rate_flu: Vec3,
    /// Commanded collective thrust divided by mass, m/s² (≥ 0; g in hover).
    pub thrust_specific: f64,
    /// The command's mode is land (hybrid automaton state 2): the bridge disarms.
    pub land: bool,
}

/// What an encoder refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// A field is NaN or infinite.
    #[error("{field} is not finite ({value})")]
    NonFinite { field: &'static str, value: f64 },
    /// A field is outside its allowed range.
    #[error("{field} = {value} is outside {allowed}")]
    OutOfBounds {
        field: &'static str,
        value: f64,
        allowed: String,
    },
}

fn finite(field: &'static str, values: &[f64]) -> Result<(), EncodeError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(EncodeError::NonFinite { field, value: *v }),
        None => Ok(()),
    }
}

/// Normalised thrust of a specific thrust: hover_thrust · thrust_specific / g, clamped to
/// [0, 1] (saturation at full thrust is a legitimate outcome, not an error).
pub fn normalised_thrust(thrust_specific: f64, hover_thrust: f64) -> f64 {
    (hover_thrust * thrust_specific / GRAVITY_M_S2).clamp(0.0, 1.0)
}

/// SET_ATTITUDE_TARGET for a body-rate + thrust command: type_mask = ATTITUDE_IGNORE (128)
/// only, so body rates and thrust are used; body rates FLU → FRD; q = identity (ignored by the
/// autopilot); thrust normalised ([`normalised_thrust`]); thrust_body zeros.
///
/// Refused: any non-finite field; a rate component beyond ±`max_body_rate_rad_s`; a negative
/// specific thrust.
pub fn set_attitude_target(
    cmd: &RateThrustIn,
    params: &MavlinkParams,
    time_boot_ms: u32,
) -> Result<SET_ATTITUDE_TARGET_DATA, EncodeError> {
    let w = cmd.body_rate_flu;
    finite("body_rate_flu", &[w.x, w.y, w.z])?;
    finite("thrust_specific", &[cmd.thrust_specific])?;
    let bound = params.max_body_rate_rad_s;
    if let Some(v) = [w.x, w.y, w.z].into_iter().find(|v| v.abs() > bound) {
        return Err(EncodeError::OutOfBounds {
            field: "body_rate_flu",
            value: v,
            allowed: format!("[-{bound}, {bound}] rad/s (max_body_rate_rad_s)"),
        });
    }
    if cmd.thrust_specific < 0.0 {
        return Err(EncodeError::OutOfBounds {
            field: "thrust_specific",
            value: cmd.thrust_specific,
            allowed: "[0, inf) m/s²".to_string(),
        });
    }
    // `+ 0.0` turns the −0.0 of a negated zero into +0.0 on the wire.
    let w_frd = flu_to_frd(&w).add_scalar(0.0);
    Ok(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms,
        q: [1.0, 0.0, 0.0, 0.0],
        body_roll_rate: w_frd.x as f32,
        body_pitch_rate: w_frd.y as f32,
        body_yaw_rate: w_frd.z as f32,
        thrust: normalised_thrust(cmd.thrust_specific, params.hover_thrust) as f32,
        target_system: params.target_system,
        target_component: params.target_component,
        type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
        thrust_body: [0.0; 3],
    })
}

/// The bytes of one unsigned MAVLink 2 frame of `msg` from system 1, component 1, with
/// sequence number `sequence` (what an autopilot puts in a datagram; tests and peers).
pub fn frame_v2(sequence: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    let header = mavlink::MavHeader {
        system_id: 1,
        component_id: 1,
        sequence,
    };
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

/// remora's HEARTBEAT: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID (not a flight
/// controller), no mode flags, MAV_STATE_ACTIVE.
pub fn heartbeat() -> HEARTBEAT_DATA {
    HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    }
}

/// A flight mode remora asks the autopilot for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightMode {
    /// The autopilot follows remora's setpoints: PX4 OFFBOARD, ArduCopter GUIDED.
    Offboard,
    /// The autopilot holds position on its own: PX4 AUTO.LOITER ("Hold"), ArduCopter BRAKE.
    /// PX4 POSCTL and ArduCopter LOITER were not chosen: they follow the RC sticks (LOITER
    /// descends at full rate with the throttle stick low, as in SITL without RC) and a
    /// companion-driven landing cannot assume a pilot holding them centred.
    Hold,
    /// The autopilot lands on its own and its land detector disarms: PX4 AUTO.LAND, ArduCopter
    /// LAND. Requested by the bridge after remora's land decision with an ArduPilot autopilot
    /// (see [`crate::bridge`]).
    Land,
}

impl FlightMode {
    /// The HEARTBEAT.custom_mode that shows this mode is active.
    pub fn custom_mode(self, kind: AutopilotKind) -> u32 {
        match (kind, self) {
            (AutopilotKind::Px4, FlightMode::Offboard) => px4::custom_mode(px4::MAIN_OFFBOARD, 0),
            (AutopilotKind::Px4, FlightMode::Hold) => {
                px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER)
            }
            (AutopilotKind::Px4, FlightMode::Land) => {
                px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LAND)
            }
            (AutopilotKind::Ardupilot, FlightMode::Offboard) => ardupilot::GUIDED,
            (AutopilotKind::Ardupilot, FlightMode::Hold) => ardupilot::BRAKE,
            (AutopilotKind::Ardupilot, FlightMode::Land) => ardupilot::LAND,
        }
    }

    /// Whether a heartbeat's custom_mode shows this mode (PX4: main mode, and sub mode for
    /// hold; the reserved low 16 bits are ignored).
    pub fn is_active(self, kind: AutopilotKind, custom_mode: u32) -> bool {
        match kind {
            AutopilotKind::Px4 => {
                let (main, sub) = px4::main_sub(custom_mode);
                match self {
                    FlightMode::Offboard => main == px4::MAIN_OFFBOARD,
                    FlightMode::Hold => main == px4::MAIN_AUTO && sub == px4::SUB_AUTO_LOITER,
                    FlightMode::Land => main == px4::MAIN_AUTO && sub == px4::SUB_AUTO_LAND,
                }
            }
            AutopilotKind::Ardupilot => custom_mode == self.custom_mode(kind),
        }
    }
}

/// COMMAND_LONG MAV_CMD_DO_SET_MODE: param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1);
/// PX4: param2 = main mode, param3 = sub mode; ArduPilot: param2 = mode number.
/// `confirmation` counts retransmissions (0 first).
pub fn set_mode(mode: FlightMode, params: &MavlinkParams, confirmation: u8) -> COMMAND_LONG_DATA {
    let (p2, p3) = match params.autopilot {
        AutopilotKind::Px4 => {
            let (main, sub) = px4::main_sub(mode.custom_mode(AutopilotKind::Px4));
            (f32::from(main), f32::from(sub))
        }
        AutopilotKind::Ardupilot => (mode.custom_mode(AutopilotKind::Ardupilot) as f32, 0.0),
    };
    command_long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [
            f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits()),
            p2,
            p3,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        params,
        confirmation,
    )
}

/// COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM, param1 = 0 (disarm).
///
/// param2 = 21196 (force) when `params.disarm_force`: the paper's land mode disarms at h_a
/// (0.15 m) above a deck that moves, where the autopilot's land detector has not declared
/// "landed" (and on a moving deck may never do so); a plain disarm would be refused there and
/// the Follower would keep hovering above the deck. It is sent only on the land decision, which
/// is terminal. With `disarm_force = false`, param2 = 0 and the autopilot decides.
pub fn disarm(params: &MavlinkParams, confirmation: u8) -> COMMAND_LONG_DATA {
    let force = if params.disarm_force {
        FORCE_DISARM_MAGIC
    } else {
        0.0
    };
    command_long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [0.0, force, 0.0, 0.0, 0.0, 0.0, 0.0],
        params,
        confirmation,
    )
}

/// COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL: param1 = message id, param2 = interval, µs
/// (1e6 / `rate_hz`). ArduPilot sends nothing but HEARTBEAT on a link until asked.
///
/// Refused: a rate that is not finite and > 0.
pub fn message_interval(
    message_id: u32,
    rate_hz: f64,
    params: &MavlinkParams,
) -> Result<COMMAND_LONG_DATA, EncodeError> {
    finite("rate_hz", &[rate_hz])?;
    if rate_hz <= 0.0 {
        return Err(EncodeError::OutOfBounds {
            field: "rate_hz",
            value: rate_hz,
            allowed: "(0, inf) Hz".to_string(),
        });
    }
    Ok(command_long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [
            message_id as f32,
            (1e6 / rate_hz).round() as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        params,
        0,
    ))
}

/// COMMAND_LONG of `command` with parameters `p` (param1..7) to the autopilot of `params`
/// (`target_system` / `target_component`).
pub fn command_long(
    command: MavCmd,
    p: [f32; 7],
    params: &MavlinkParams,
    confirmation: u8,
) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: params.target_system,
        target_component: params.target_component,
        confirmation,
    }
}

/// LANDING_TARGET in MAV_FRAME_LOCAL_NED with position_valid = 1.
///
/// x, y, z is the Carrier deck centre's **absolute** position in the autopilot's local NED
/// frame (the frame of its LOCAL_POSITION_NED / ODOMETRY, as PX4's landing-target handling
/// expects for MAV_FRAME_LOCAL_NED): NED(follower_position_enu + carrier_rel_enu), where
/// `carrier_rel_enu` is the deck centre minus the Follower, ENU, and `follower_position_enu` the
/// Follower position from the autopilot's own estimate. distance = ‖carrier_rel_enu‖; the
/// angles and sizes are 0 (not measured here); q = identity (orientation unknown);
/// type = VISION_FIDUCIAL.
pub fn landing_target(
    time_usec: u64,
    carrier_rel_enu: &Vec3,
    follower_position_enu: &Vec3,
) -> Result<LANDING_TARGET_DATA, EncodeError> {
    let r = carrier_rel_enu;
    let f = follower_position_enu;
    finite("carrier_rel_enu", &[r.x, r.y, r.z])?;
    finite("follower_position_enu", &[f.x, f.y, f.z])?;
    let p = enu_to_ned(&(f + r));
    Ok(LANDING_TARGET_DATA {
        time_usec,
        angle_x: 0.0,
        angle_y: 0.0,
        distance: r.norm() as f32,
        size_x: 0.0,
        size_y: 0.0,
        target_num: 0,
        frame: MavFrame::MAV_FRAME_LOCAL_NED,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        mavtype: LandingTargetType::LANDING_TARGET_TYPE_VISION_FIDUCIAL,
        position_valid: MavBool::MAV_BOOL_TRUE,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(rate: Vec3, thrust: f64) -> RateThrustIn {
        RateThrustIn {
            stamp_ns: 0,
            body_rate_flu: rate,
            thrust_specific: thrust,
            land: false,
        }
    }

    #[test]
    fn rates_go_out_in_frd_and_thrust_is_normalised() {
        // GIVEN a counter-clockwise yaw (FLU +z), a left roll... i.e. FLU (0.1, 0.2, 0.3)
        let p = MavlinkParams {
            hover_thrust: 0.4,
            ..MavlinkParams::default()
        };
        let m = set_attitude_target(&cmd(Vec3::new(0.1, 0.2, 0.3), GRAVITY_M_S2), &p, 42).unwrap();
        // THEN FRD = (x, −y, −z), and hover thrust in g gives hover_thrust.
        assert_eq!(
            (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate),
            (0.1, -0.2, -0.3)
        );
        assert!((m.thrust - 0.4).abs() < 1e-7);
        assert_eq!(m.type_mask.bits(), 128);
        assert_eq!(m.q, [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(m.thrust_body, [0.0; 3]);
        assert_eq!(
            (m.target_system, m.target_component, m.time_boot_ms),
            (1, 1, 42)
        );
    }

    #[test]
    fn thrust_is_clamped_to_the_unit_interval() {
        assert_eq!(normalised_thrust(100.0, 0.5), 1.0);
        assert_eq!(normalised_thrust(0.0, 0.5), 0.0);
        assert!((normalised_thrust(0.5 * GRAVITY_M_S2, 0.5) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn non_finite_and_out_of_bounds_commands_are_refused() {
        let p = MavlinkParams::default();
        for (c, want_nonfinite) in [
            (cmd(Vec3::new(f64::NAN, 0.0, 0.0), 9.0), true),
            (cmd(Vec3::zeros(), f64::INFINITY), true),
            (cmd(Vec3::new(0.0, 0.0, 10.5), 9.0), false),
            (cmd(Vec3::new(-11.0, 0.0, 0.0), 9.0), false),
            (cmd(Vec3::zeros(), -0.1), false),
        ] {
            let e = set_attitude_target(&c, &p, 0).unwrap_err();
            assert_eq!(
                matches!(e, EncodeError::NonFinite { .. }),
                want_nonfinite,
                "{e}"
            );
        }
        // The bound itself is allowed.
        assert!(set_attitude_target(&cmd(Vec3::new(10.0, -10.0, 10.0), 9.0), &p, 0).is_ok());
    }

    #[test]
    fn heartbeat_is_an_onboard_controller() {
        let h = heartbeat();
        assert_eq!(h.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
    }

    #[test]
    fn px4_modes_encode_main_and_sub_mode() {
        let p = MavlinkParams::default();
        let off = set_mode(FlightMode::Offboard, &p, 0);
        assert_eq!(off.command, MavCmd::MAV_CMD_DO_SET_MODE);
        assert_eq!((off.param1, off.param2, off.param3), (1.0, 6.0, 0.0));
        let hold = set_mode(FlightMode::Hold, &p, 2);
        assert_eq!(
            (hold.param1, hold.param2, hold.param3, hold.confirmation),
            (1.0, 4.0, 3.0, 2)
        );
        assert_eq!(
            FlightMode::Offboard.custom_mode(AutopilotKind::Px4),
            0x0006_0000
        );
        assert!(FlightMode::Offboard.is_active(AutopilotKind::Px4, 0x0006_0000));
        assert!(!FlightMode::Offboard.is_active(AutopilotKind::Px4, 0x0003_0000));
        assert!(FlightMode::Hold.is_active(AutopilotKind::Px4, 0x0304_0000));
        assert!(!FlightMode::Hold.is_active(AutopilotKind::Px4, 0x0404_0000));
    }

    #[test]
    fn ardupilot_modes_are_mode_numbers() {
        let p = MavlinkParams {
            autopilot: AutopilotKind::Ardupilot,
            ..MavlinkParams::default()
        };
        let off = set_mode(FlightMode::Offboard, &p, 0);
        assert_eq!((off.param1, off.param2), (1.0, 4.0));
        assert_eq!(set_mode(FlightMode::Land, &p, 0).param2, 9.0);
        assert!(FlightMode::Hold.is_active(AutopilotKind::Ardupilot, 17));
        assert!(!FlightMode::Hold.is_active(AutopilotKind::Ardupilot, 5));
        assert!(FlightMode::Land.is_active(AutopilotKind::Ardupilot, 9));
        assert!(!FlightMode::Offboard.is_active(AutopilotKind::Ardupilot, 20));
    }

    #[test]
    fn message_intervals_are_microseconds_and_refuse_bad_rates() {
        let p = MavlinkParams::default();
        let m = message_interval(32, 50.0, &p).unwrap();
        assert_eq!(m.command, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL);
        assert_eq!((m.param1, m.param2), (32.0, 20_000.0));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(message_interval(31, bad, &p).is_err(), "{bad}");
        }
    }

    #[test]
    fn disarm_is_forced_only_when_configured() {
        let p = MavlinkParams::default();
        let d = disarm(&p, 0);
        assert_eq!(d.command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        assert_eq!((d.param1, d.param2), (0.0, 21196.0));
        let soft = disarm(
            &MavlinkParams {
                disarm_force: false,
                ..p
            },
            0,
        );
        assert_eq!((soft.param1, soft.param2), (0.0, 0.0));
    }

    #[test]
    fn landing_target_is_absolute_local_ned() {
        // Follower 1 m east, 2 m north, 3 m up; deck 0.5 m east and 2 m below it.
        let t = landing_target(7, &Vec3::new(0.5, 0.0, -2.0), &Vec3::new(1.0, 2.0, 3.0)).unwrap();
        assert_eq!(t.frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!((t.x, t.y, t.z), (2.0, 1.5, -1.0));
        assert!((t.distance - (4.25f32).sqrt()).abs() < 1e-6);
        assert_eq!(t.position_valid, MavBool::MAV_BOOL_TRUE);
        assert!(landing_target(7, &Vec3::new(f64::NAN, 0.0, 0.0), &Vec3::zeros()).is_err());
    }
}
