//! The simulated autopilot's side of the MAVLink wire: what it sends (built from the world's
//! truth, ENU/FLU → NED/FRD) and what it understands (NED/FRD → ENU/FLU). Pure: no clock, no
//! socket. Matches the bridge's wire decisions (`remora_mavlink::encode` / `decode`): PX4
//! custom_mode encoding, SET_ATTITUDE_TARGET with ATTITUDE_IGNORE, DO_SET_MODE param2/param3 =
//! PX4 main/sub mode, forced disarm with param2 = 21196.
//!
//! | out | in |
//! |---|---|
//! | HEARTBEAT (MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, CUSTOM_MODE_ENABLED \| SAFETY_ARMED) | SET_ATTITUDE_TARGET → [`Setpoint`] |
//! | ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY (LOCAL_NED / BODY_FRD) | COMMAND_LONG → [`Command`] |
//! | EXTENDED_SYS_STATE, SYS_STATUS, COMMAND_ACK | |
//! | GPS_GLOBAL_ORIGIN ([`GEO_ORIGIN`], where the world's ENU origin is) | |
//! | the Carrier's GLOBAL_POSITION_INT, from [`CARRIER_SYSTEM_ID`] | |

use crate::autopilot::{Answer, Mode, ModeRequest, Setpoint};
use crate::follower::FollowerState;
use mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, AttitudeTargetTypemask, COMMAND_ACK_DATA, COMMAND_LONG_DATA,
    EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA, GPS_GLOBAL_ORIGIN_DATA, HEARTBEAT_DATA,
    LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd, MavEstimatorType, MavFrame, MavLandedState,
    MavModeFlag, MavResult, MavState, MavSysStatusSensor, MavType, MavVtolState, ODOMETRY_DATA,
    SET_ATTITUDE_TARGET_DATA, SYS_STATUS_DATA,
};
use remora_core::Vec3;
use remora_core::frames::{attitude_enu_flu_to_ned_frd, enu_to_ned, flu_to_frd, frd_to_flu};
use remora_mavlink::encode::{FORCE_DISARM_MAGIC, FlightMode, px4};
use remora_mavlink::geo::GeoOrigin;
use remora_mavlink::params::AutopilotKind;

/// The simulated autopilot's MAVLink system id.
pub const SYSTEM_ID: u8 = 1;
/// The simulated autopilot's MAVLink component id (MAV_COMP_ID_AUTOPILOT1).
pub const COMPONENT_ID: u8 = 1;

/// The MAVLink system id the simulated Carrier's autopilot sends its telemetry from (SITL: on
/// the Follower's link; lockstep: the samples' `source_system_id`).
pub const CARRIER_SYSTEM_ID: u8 = 2;
/// The Carrier autopilot's component id (MAV_COMP_ID_AUTOPILOT1).
pub const CARRIER_COMPONENT_ID: u8 = 1;

/// Where the world's ENU origin is on the earth: latitude, longitude (1e-7 deg), altitude AMSL
/// (m) — PX4 SITL's default home (Zürich). The simulated Follower autopilot reports it as its
/// GPS_GLOBAL_ORIGIN; the simulated Carrier's GLOBAL_POSITION_INT is its ENU position about it.
pub const GEO_ORIGIN: (i32, i32, f64) = (473_977_420, 85_455_940, 488.0);

/// The world origin as a [`GeoOrigin`].
pub fn geo_origin() -> GeoOrigin {
    GeoOrigin::new(GEO_ORIGIN.0, GEO_ORIGIN.1, GEO_ORIGIN.2).expect("a valid origin")
}

/// GPS_GLOBAL_ORIGIN of the simulated Follower autopilot ([`GEO_ORIGIN`]).
pub fn gps_global_origin(time_usec: u64) -> GPS_GLOBAL_ORIGIN_DATA {
    let o = geo_origin();
    GPS_GLOBAL_ORIGIN_DATA {
        latitude: o.lat_e7,
        longitude: o.lon_e7,
        altitude: (o.alt_m * 1e3).round() as i32,
        time_usec,
    }
}

/// GLOBAL_POSITION_INT of the Carrier at an ENU position and velocity (its reported fix), at
/// `time_boot_ms` of its autopilot's clock. Velocity saturates at the field's ±327 m/s.
pub fn carrier_global_position(
    position_m: &Vec3,
    velocity_m_s: &Vec3,
    time_boot_ms: u32,
) -> GLOBAL_POSITION_INT_DATA {
    let origin = geo_origin();
    let (lat, lon, alt_m) = origin.location(position_m);
    let v = enu_to_ned(velocity_m_s);
    let cm_s = |x: f64| {
        (x * 100.0)
            .round()
            .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    };
    GLOBAL_POSITION_INT_DATA {
        time_boot_ms,
        lat,
        lon,
        alt: (alt_m * 1e3).round() as i32,
        relative_alt: (position_m.z * 1e3).round() as i32,
        vx: cm_s(v.x),
        vy: cm_s(v.y),
        vz: cm_s(v.z),
        hdg: u16::MAX,
    }
}

/// HEARTBEAT.custom_mode of a mode, PX4 encoding (OFFBOARD = main 6; hold = AUTO.LOITER).
pub fn custom_mode(mode: Mode) -> u32 {
    match mode {
        Mode::Offboard => FlightMode::Offboard.custom_mode(AutopilotKind::Px4),
        Mode::Hold => FlightMode::Hold.custom_mode(AutopilotKind::Px4),
    }
}

/// The autopilot's HEARTBEAT.
pub fn heartbeat(mode: Mode, armed: bool) -> HEARTBEAT_DATA {
    let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    HEARTBEAT_DATA {
        custom_mode: custom_mode(mode),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode,
        system_status: if armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    }
}

fn f32s(v: &Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn wxyz(q: &remora_core::Quat) -> [f32; 4] {
    let q = q.quaternion();
    [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
}

/// ATTITUDE_QUATERNION of the Follower's state: attitude FRD → NED, body rates FRD.
pub fn attitude_quaternion(state: &FollowerState, time_boot_ms: u32) -> ATTITUDE_QUATERNION_DATA {
    let q = wxyz(&attitude_enu_flu_to_ned_frd(&state.attitude));
    let w = f32s(&flu_to_frd(&state.body_rate_flu_rad_s));
    ATTITUDE_QUATERNION_DATA {
        time_boot_ms,
        q1: q[0],
        q2: q[1],
        q3: q[2],
        q4: q[3],
        rollspeed: w[0],
        pitchspeed: w[1],
        yawspeed: w[2],
        repr_offset_q: [0.0; 4],
    }
}

/// LOCAL_POSITION_NED of the Follower's state (the local origin is the world's ENU origin).
pub fn local_position_ned(state: &FollowerState, time_boot_ms: u32) -> LOCAL_POSITION_NED_DATA {
    let p = f32s(&enu_to_ned(&state.position_m));
    let v = f32s(&enu_to_ned(&state.velocity_m_s));
    LOCAL_POSITION_NED_DATA {
        time_boot_ms,
        x: p[0],
        y: p[1],
        z: p[2],
        vx: v[0],
        vy: v[1],
        vz: v[2],
    }
}

/// Upper-triangle indices of the diagonal of a 6×6 covariance (MAVLink's 21-element form).
const COVARIANCE_DIAGONAL: [usize; 6] = [0, 6, 11, 15, 18, 20];

/// ODOMETRY as PX4 sends it: frame LOCAL_NED, child frame BODY_FRD (velocity in the body
/// frame), covariances small and finite (the state is the truth).
pub fn odometry(state: &FollowerState, time_usec: u64) -> ODOMETRY_DATA {
    let q_ned_frd = attitude_enu_flu_to_ned_frd(&state.attitude);
    let v_body = q_ned_frd.inverse() * enu_to_ned(&state.velocity_m_s);
    let p = f32s(&enu_to_ned(&state.position_m));
    let v = f32s(&v_body);
    let w = f32s(&flu_to_frd(&state.body_rate_flu_rad_s));
    let mut pose_covariance = [0.0f32; 21];
    let mut velocity_covariance = [0.0f32; 21];
    for i in COVARIANCE_DIAGONAL {
        pose_covariance[i] = 1e-6;
        velocity_covariance[i] = 1e-6;
    }
    ODOMETRY_DATA {
        time_usec,
        x: p[0],
        y: p[1],
        z: p[2],
        q: wxyz(&q_ned_frd),
        vx: v[0],
        vy: v[1],
        vz: v[2],
        rollspeed: w[0],
        pitchspeed: w[1],
        yawspeed: w[2],
        pose_covariance,
        velocity_covariance,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_AUTOPILOT,
        quality: 100,
    }
}

/// EXTENDED_SYS_STATE: multicopter, landed or in air.
pub fn extended_sys_state(landed: bool) -> EXTENDED_SYS_STATE_DATA {
    EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: if landed {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        },
    }
}

/// SYS_STATUS: gyro, accelerometer, GPS and motor outputs present, enabled and healthy; a full
/// 4S battery (16.0 V, 100 %); `drop_rate_comm` in 0.01 % from the dropped-message ratio.
pub fn sys_status(drop_rate_comm_centi_pct: u16) -> SYS_STATUS_DATA {
    let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    SYS_STATUS_DATA {
        onboard_control_sensors_present: sensors,
        onboard_control_sensors_enabled: sensors,
        onboard_control_sensors_health: sensors,
        load: 100,
        voltage_battery: 16_000,
        current_battery: -1,
        battery_remaining: 100,
        drop_rate_comm: drop_rate_comm_centi_pct,
        ..SYS_STATUS_DATA::default()
    }
}

/// COMMAND_ACK of `command` to its sender.
pub fn command_ack(
    command: MavCmd,
    answer: Answer,
    target_system: u8,
    target_component: u8,
) -> COMMAND_ACK_DATA {
    COMMAND_ACK_DATA {
        command,
        result: match answer {
            Answer::Accepted => MavResult::MAV_RESULT_ACCEPTED,
            Answer::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            Answer::Denied => MavResult::MAV_RESULT_DENIED,
            Answer::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
        },
        progress: 0,
        result_param2: 0,
        target_system,
        target_component,
    }
}

/// Whether a message addressed to (`system`, `component`) is for this autopilot (0 =
/// broadcast).
pub fn addressed_to_us(system: u8, component: u8) -> bool {
    (system == 0 || system == SYSTEM_ID) && (component == 0 || component == COMPONENT_ID)
}

/// Why a SET_ATTITUDE_TARGET is not a body-rate + thrust setpoint this autopilot flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointUnsupported {
    /// Addressed to another system or component.
    NotForUs,
    /// Attitude not ignored, or body rates / thrust ignored: only rate + thrust is simulated.
    TypeMask(u8),
}

/// SET_ATTITUDE_TARGET → [`Setpoint`]: body rates FRD → FLU, thrust as sent (normalised).
/// Values are not checked here ([`crate::Autopilot::on_setpoint`] refuses bad ones).
pub fn setpoint(m: &SET_ATTITUDE_TARGET_DATA) -> Result<Setpoint, SetpointUnsupported> {
    if !addressed_to_us(m.target_system, m.target_component) {
        return Err(SetpointUnsupported::NotForUs);
    }
    let ignored = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
        | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
        | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
        | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE;
    if !m
        .type_mask
        .contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
        || m.type_mask.intersects(ignored)
    {
        return Err(SetpointUnsupported::TypeMask(m.type_mask.bits()));
    }
    let w = Vec3::new(
        f64::from(m.body_roll_rate),
        f64::from(m.body_pitch_rate),
        f64::from(m.body_yaw_rate),
    );
    Ok(Setpoint {
        body_rate_flu_rad_s: frd_to_flu(&w),
        thrust: f64::from(m.thrust),
    })
}

/// A COMMAND_LONG, decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    SetMode(ModeRequest),
    ArmDisarm {
        arm: bool,
        force: bool,
    },
    /// MAV_CMD_REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN (id 49): answered ACCEPTED and with the
    /// message.
    RequestOrigin,
    /// Anything else: answered UNSUPPORTED.
    Other,
}

/// COMMAND_LONG → [`Command`]. `None`: addressed to someone else (no ACK is due).
///
/// DO_SET_MODE needs param1 with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; param2 = PX4 main mode,
/// param3 = sub mode: OFFBOARD (6), AUTO (4).LOITER (3), POSCTL (3) are understood.
pub fn command(m: &COMMAND_LONG_DATA) -> Option<Command> {
    if !addressed_to_us(m.target_system, m.target_component) {
        return None;
    }
    Some(match m.command {
        MavCmd::MAV_CMD_DO_SET_MODE => {
            let custom = (m.param1 as u32)
                & u32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits())
                != 0;
            let (main, sub) = (m.param2, m.param3);
            Command::SetMode(if !custom {
                ModeRequest::Other
            } else if main == f32::from(px4::MAIN_OFFBOARD) {
                ModeRequest::Offboard
            } else if main == f32::from(px4::MAIN_AUTO) && sub == f32::from(px4::SUB_AUTO_LOITER) {
                ModeRequest::Hold
            } else if main == f32::from(px4::MAIN_POSCTL) {
                ModeRequest::Position
            } else {
                ModeRequest::Other
            })
        }
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => Command::ArmDisarm {
            arm: m.param1 != 0.0,
            force: m.param2 == FORCE_DISARM_MAGIC,
        },
        MavCmd::MAV_CMD_REQUEST_MESSAGE if m.param1 == 49.0 => Command::RequestOrigin,
        _ => Command::Other,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::follower::FollowerParams;
    use mavlink::MavHeader;
    use remora_core::Quat;
    use remora_mavlink::decode::{Decoded, Decoder, LandedState};
    use remora_mavlink::encode::{self, RateThrustIn};
    use remora_mavlink::{MavMessage, MavlinkParams};
    use std::f64::consts::FRAC_PI_2;

    const AP: MavHeader = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };

    fn moving_state() -> FollowerState {
        // 1 m east, 2 m north, 3 m up, moving west and up, facing north, tilted, yawing left
        let mut s = FollowerState::hovering(Vec3::new(1.0, 2.0, 3.0), &FollowerParams::default());
        s.velocity_m_s = Vec3::new(-0.5, 0.25, 0.125);
        s.attitude = Quat::from_euler_angles(0.1, -0.2, FRAC_PI_2);
        s.body_rate_flu_rad_s = Vec3::new(0.01, 0.02, 0.3);
        s
    }

    fn decoded_state(d: Option<Decoded>) -> remora_mavlink::FollowerStateIn {
        match d {
            Some(Decoded::FollowerState(s)) => s,
            other => panic!("expected a state, got {other:?}"),
        }
    }

    #[test]
    fn hand_made_wire_frames() {
        // GIVEN a level Follower facing east (ENU identity) 1 m east, 2 m north, 3 m up,
        // moving north at 1 m/s, yawing counter-clockwise at 0.5 rad/s
        let mut s = FollowerState::hovering(Vec3::new(1.0, 2.0, 3.0), &FollowerParams::default());
        s.velocity_m_s = Vec3::new(0.0, 1.0, 0.0);
        s.body_rate_flu_rad_s = Vec3::new(0.0, 0.0, 0.5);
        // THEN NED position (2, 1, −3), velocity north (1, 0, 0), yaw rate FRD −0.5, and the
        // NED attitude is a yaw of +90° (facing east)
        let p = local_position_ned(&s, 7);
        assert_eq!(
            (p.x, p.y, p.z, p.vx, p.vy, p.vz),
            (2.0, 1.0, -3.0, 1.0, 0.0, 0.0)
        );
        let a = attitude_quaternion(&s, 7);
        assert_eq!((a.rollspeed, a.pitchspeed, a.yawspeed), (0.0, 0.0, -0.5));
        let c = std::f32::consts::FRAC_1_SQRT_2;
        assert!((a.q1 - c).abs() < 1e-6 && (a.q4 - c).abs() < 1e-6, "{a:?}");
        // AND ODOMETRY's body-FRD velocity of "north" while facing east is to the left: FRD −y
        let o = odometry(&s, 7_000);
        assert!(
            o.vx.abs() < 1e-6 && (o.vy + 1.0).abs() < 1e-6 && o.vz.abs() < 1e-6,
            "{o:?}"
        );
    }

    #[test]
    fn the_bridge_decodes_what_the_autopilot_sends_back_into_the_same_state() {
        let s = moving_state();
        let check = |d: remora_mavlink::FollowerStateIn| {
            assert!((d.position_enu - s.position_m).norm() < 1e-5);
            assert!((d.velocity_enu - s.velocity_m_s).norm() < 1e-5, "{d:?}");
            assert!(d.attitude.angle_to(&s.attitude) < 1e-5);
            assert!((d.body_rate_flu - s.body_rate_flu_rad_s).norm() < 1e-6);
        };
        let mut dec = Decoder::new(&MavlinkParams::default());
        check(decoded_state(dec.decode(
            &AP,
            &MavMessage::ODOMETRY(odometry(&s, 5_000)),
            1,
        )));
        let mut dec = Decoder::new(&MavlinkParams::default());
        assert!(
            dec.decode(
                &AP,
                &MavMessage::LOCAL_POSITION_NED(local_position_ned(&s, 5)),
                1
            )
            .is_none()
        );
        check(decoded_state(dec.decode(
            &AP,
            &MavMessage::ATTITUDE_QUATERNION(attitude_quaternion(&s, 5)),
            2,
        )));
    }

    #[test]
    fn the_bridge_reads_our_modes_armed_flag_and_landed_state() {
        let mut dec = Decoder::new(&MavlinkParams::default());
        let st = |d: Option<Decoded>| match d {
            Some(Decoded::Status(s)) => s,
            other => panic!("{other:?}"),
        };
        let s = st(dec.decode(
            &AP,
            &MavMessage::HEARTBEAT(heartbeat(Mode::Offboard, true)),
            1,
        ));
        assert!(s.armed && s.offboard_active && !s.hold_active);
        let s = st(dec.decode(&AP, &MavMessage::HEARTBEAT(heartbeat(Mode::Hold, false)), 2));
        assert!(!s.armed && !s.offboard_active && s.hold_active);
        let s = st(dec.decode(
            &AP,
            &MavMessage::EXTENDED_SYS_STATE(extended_sys_state(true)),
            3,
        ));
        assert_eq!(s.landed, LandedState::OnGround);
        let s = st(dec.decode(&AP, &MavMessage::SYS_STATUS(sys_status(0)), 4));
        assert_eq!(
            (s.battery_voltage_v, s.battery_remaining_pct),
            (Some(16.0), Some(100))
        );
    }

    #[test]
    fn the_bridges_setpoint_arrives_as_the_rates_and_thrust_it_meant() {
        // GIVEN the bridge encoding a left roll, nose-up pitch, counter-clockwise yaw (FLU)
        // at 1.2 g with hover thrust 0.5
        let cmd = RateThrustIn {
            stamp_ns: 0,
            body_rate_flu: Vec3::new(0.1, 0.2, 0.3),
            thrust_specific: 1.2 * remora_core::GRAVITY_M_S2,
            land: false,
        };
        let m = encode::set_attitude_target(&cmd, &MavlinkParams::default(), 0).unwrap();
        // THEN the autopilot reads the same FLU rates and normalised thrust 0.6
        let sp = setpoint(&m).unwrap();
        assert!((sp.body_rate_flu_rad_s - cmd.body_rate_flu).norm() < 1e-7);
        assert!((sp.thrust - 0.6).abs() < 1e-7);
        // AND an attitude setpoint, or one for another system, is not flown
        let mut att = m.clone();
        att.type_mask = AttitudeTargetTypemask::empty();
        assert_eq!(setpoint(&att), Err(SetpointUnsupported::TypeMask(0)));
        let mut other = m.clone();
        other.target_system = 2;
        assert_eq!(setpoint(&other), Err(SetpointUnsupported::NotForUs));
    }

    #[test]
    fn the_bridges_commands_are_understood() {
        let p = MavlinkParams::default();
        assert_eq!(
            command(&encode::set_mode(encode::FlightMode::Offboard, &p, 0)),
            Some(Command::SetMode(ModeRequest::Offboard))
        );
        assert_eq!(
            command(&encode::set_mode(encode::FlightMode::Hold, &p, 0)),
            Some(Command::SetMode(ModeRequest::Hold))
        );
        assert_eq!(
            command(&encode::disarm(&p, 0)),
            Some(Command::ArmDisarm {
                arm: false,
                force: true
            })
        );
        let mut other = encode::disarm(&p, 0);
        other.target_system = 9;
        assert_eq!(command(&other), None);
        other.target_system = 1;
        other.command = MavCmd::MAV_CMD_NAV_TAKEOFF;
        assert_eq!(command(&other), Some(Command::Other));
        let ack = command_ack(
            MavCmd::MAV_CMD_DO_SET_MODE,
            Answer::TemporarilyRejected,
            1,
            191,
        );
        assert_eq!(ack.result, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        assert_eq!((ack.target_system, ack.target_component), (1, 191));
    }

    #[test]
    fn heartbeat_is_a_px4_quadrotor() {
        let h = heartbeat(Mode::Offboard, true);
        assert_eq!(h.mavtype, MavType::MAV_TYPE_QUADROTOR);
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
        assert_eq!(h.custom_mode, 6 << 16);
        assert_eq!(
            heartbeat(Mode::Hold, true).custom_mode,
            (4 << 16) | (3 << 24)
        );
        assert!(h.base_mode.contains(
            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
        ));
        assert!(
            !heartbeat(Mode::Hold, false)
                .base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        );
    }
}
