//! Decoding of the autopilot's messages into remora's frames: NED → ENU, FRD → FLU, attitude
//! FRD→NED → FLU→ENU. Only messages from the configured target system/component are used.
//! Non-finite fields and wrong frames are rejected (the message is dropped) and counted.
//!
//! | message | gives |
//! |---|---|
//! | HEARTBEAT | armed, base_mode, custom_mode, offboard_active, hold_active, last heartbeat time |
//! | EXTENDED_SYS_STATE | landed state |
//! | SYS_STATUS | battery voltage and remaining charge |
//! | ODOMETRY (frame_id LOCAL_NED; child_frame_id BODY_FRD or LOCAL_NED) | Follower state |
//! | LOCAL_POSITION_NED + ATTITUDE_QUATERNION | Follower state, combined, stamped with the newer time |
//! | COMMAND_ACK | command and result |

use crate::encode::FlightMode;
use crate::params::{AutopilotKind, MavlinkParams};
use mavlink::MavHeader;
use mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, LOCAL_POSITION_NED_DATA, MavCmd, MavFrame, MavLandedState,
    MavMessage, MavModeFlag, MavResult, ODOMETRY_DATA,
};
use remora_core::frames::{attitude_ned_frd_to_enu_flu, frd_to_flu, ned_to_enu};
use remora_core::nalgebra::Quaternion;
use remora_core::{Quat, Vec3};

/// Largest deviation of an incoming quaternion's norm from 1 that is accepted (and then
/// renormalised). float32 quaternions of a healthy autopilot are within 1e-6.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// Where a Follower state came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateSource {
    /// One ODOMETRY message.
    Odometry,
    /// LOCAL_POSITION_NED combined with ATTITUDE_QUATERNION.
    LocalPositionAttitude,
}

/// The Follower's state from the autopilot's own estimate, in remora's frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerStateIn {
    /// Receipt time of the message that completed this state, ns, CLOCK_MONOTONIC of this host.
    pub received_ns: u64,
    /// The autopilot's time of validity, ms since its boot (the newer of the two messages when
    /// combined).
    pub time_boot_ms: u32,
    /// Position in the autopilot's local frame, ENU, m.
    pub position_enu: Vec3,
    /// Velocity, ENU, m/s.
    pub velocity_enu: Vec3,
    /// Attitude: rotates FLU body vectors into ENU.
    pub attitude: Quat,
    /// Angular velocity, body FLU, rad/s.
    pub body_rate_flu: Vec3,
    /// Which message(s) it came from.
    pub source: StateSource,
}

/// The autopilot's landed state (EXTENDED_SYS_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LandedState {
    /// Not reported (yet).
    #[default]
    Undefined,
    OnGround,
    InAir,
    Takeoff,
    Landing,
}

/// The autopilot's status, aggregated from HEARTBEAT, EXTENDED_SYS_STATE and SYS_STATUS.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AutopilotStatusIn {
    /// MAV_MODE_FLAG_SAFETY_ARMED set in the last heartbeat.
    pub armed: bool,
    /// Last HEARTBEAT.base_mode (MAV_MODE_FLAG bits).
    pub base_mode: u8,
    /// Last HEARTBEAT.custom_mode (firmware specific).
    pub custom_mode: u32,
    /// The autopilot follows remora's setpoints (PX4 OFFBOARD / ArduCopter GUIDED).
    pub offboard_active: bool,
    /// The autopilot is in remora's hold mode (PX4 AUTO.LOITER / ArduCopter BRAKE).
    pub hold_active: bool,
    /// Last EXTENDED_SYS_STATE.landed_state.
    pub landed: LandedState,
    /// Receipt time of the last heartbeat, ns (CLOCK_MONOTONIC); `None` before the first.
    pub last_heartbeat_ns: Option<u64>,
    /// Battery voltage, V (SYS_STATUS); `None` if unknown.
    pub battery_voltage_v: Option<f64>,
    /// Remaining battery, % (SYS_STATUS); `None` if unknown.
    pub battery_remaining_pct: Option<u8>,
}

/// A COMMAND_ACK from the autopilot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandAckIn {
    /// Receipt time, ns.
    pub received_ns: u64,
    pub command: MavCmd,
    pub result: MavResult,
}

/// What one message produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decoded {
    FollowerState(FollowerStateIn),
    /// The updated aggregated status (after HEARTBEAT, EXTENDED_SYS_STATE or SYS_STATUS).
    Status(AutopilotStatusIn),
    CommandAck(CommandAckIn),
}

/// Counts of what the decoder did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct DecodeCounters {
    /// Messages that produced an output.
    pub decoded: u64,
    /// Messages from another system/component than the target autopilot.
    pub ignored_foreign: u64,
    /// Messages of a kind the bridge does not use.
    pub ignored_unused: u64,
    /// Messages with a NaN/inf field, dropped.
    pub rejected_nonfinite: u64,
    /// ODOMETRY in an unsupported frame, dropped.
    pub rejected_frame: u64,
    /// Quaternions far from unit norm, dropped.
    pub rejected_quaternion: u64,
    /// LOCAL_POSITION_NED / ATTITUDE_QUATERNION pairs too far apart in time to be combined.
    pub skew_skipped: u64,
}

/// Stateful decoder: combines LOCAL_POSITION_NED with ATTITUDE_QUATERNION, aggregates status.
#[derive(Debug, Clone)]
pub struct Decoder {
    target_system: u8,
    target_component: u8,
    autopilot: AutopilotKind,
    max_skew_ms: u32,
    position: Option<LOCAL_POSITION_NED_DATA>,
    attitude: Option<ATTITUDE_QUATERNION_DATA>,
    status: AutopilotStatusIn,
    counters: DecodeCounters,
}

fn all_finite(values: &[f32]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn quat_from_wxyz(q: [f32; 4]) -> Option<Quat> {
    let q = Quaternion::new(
        f64::from(q[0]),
        f64::from(q[1]),
        f64::from(q[2]),
        f64::from(q[3]),
    );
    if (q.norm() - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return None;
    }
    Some(Quat::from_quaternion(q))
}

fn v3(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(f64::from(x), f64::from(y), f64::from(z))
}

impl Decoder {
    pub fn new(params: &MavlinkParams) -> Self {
        Self {
            target_system: params.target_system,
            target_component: params.target_component,
            autopilot: params.autopilot,
            max_skew_ms: (params.state_max_skew_s * 1000.0).round() as u32,
            position: None,
            attitude: None,
            status: AutopilotStatusIn::default(),
            counters: DecodeCounters::default(),
        }
    }

    /// The aggregated status so far.
    pub fn status(&self) -> &AutopilotStatusIn {
        &self.status
    }

    pub fn counters(&self) -> DecodeCounters {
        self.counters
    }

    /// Decodes one message received at `now_ns`. `None`: nothing to publish (foreign, unused,
    /// rejected, or half of a pair).
    pub fn decode(&mut self, header: &MavHeader, msg: &MavMessage, now_ns: u64) -> Option<Decoded> {
        if header.system_id != u32::from(self.target_system)
            || header.component_id != self.target_component
        {
            self.counters.ignored_foreign += 1;
            return None;
        }
        let out = match msg {
            MavMessage::HEARTBEAT(h) => {
                let s = &mut self.status;
                s.base_mode = h.base_mode.bits();
                s.custom_mode = h.custom_mode;
                s.armed = h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                let custom = h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
                s.offboard_active =
                    custom && FlightMode::Offboard.is_active(self.autopilot, h.custom_mode);
                s.hold_active = custom && FlightMode::Hold.is_active(self.autopilot, h.custom_mode);
                s.last_heartbeat_ns = Some(now_ns);
                Some(Decoded::Status(*s))
            }
            MavMessage::EXTENDED_SYS_STATE(e) => {
                self.status.landed = match e.landed_state {
                    MavLandedState::MAV_LANDED_STATE_UNDEFINED => LandedState::Undefined,
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND => LandedState::OnGround,
                    MavLandedState::MAV_LANDED_STATE_IN_AIR => LandedState::InAir,
                    MavLandedState::MAV_LANDED_STATE_TAKEOFF => LandedState::Takeoff,
                    MavLandedState::MAV_LANDED_STATE_LANDING => LandedState::Landing,
                };
                Some(Decoded::Status(self.status))
            }
            MavMessage::SYS_STATUS(s) => {
                self.status.battery_voltage_v =
                    (s.voltage_battery != u16::MAX).then(|| f64::from(s.voltage_battery) / 1000.0);
                self.status.battery_remaining_pct =
                    u8::try_from(s.battery_remaining).ok().filter(|p| *p <= 100);
                Some(Decoded::Status(self.status))
            }
            MavMessage::COMMAND_ACK(a) => Some(Decoded::CommandAck(CommandAckIn {
                received_ns: now_ns,
                command: a.command,
                result: a.result,
            })),
            MavMessage::ODOMETRY(o) => self.odometry(o, now_ns).map(Decoded::FollowerState),
            MavMessage::LOCAL_POSITION_NED(p) => {
                if !all_finite(&[p.x, p.y, p.z, p.vx, p.vy, p.vz]) {
                    self.counters.rejected_nonfinite += 1;
                    return None;
                }
                self.position = Some(p.clone());
                self.combine(now_ns).map(Decoded::FollowerState)
            }
            MavMessage::ATTITUDE_QUATERNION(a) => {
                if !all_finite(&[
                    a.q1,
                    a.q2,
                    a.q3,
                    a.q4,
                    a.rollspeed,
                    a.pitchspeed,
                    a.yawspeed,
                ]) {
                    self.counters.rejected_nonfinite += 1;
                    return None;
                }
                if quat_from_wxyz([a.q1, a.q2, a.q3, a.q4]).is_none() {
                    self.counters.rejected_quaternion += 1;
                    return None;
                }
                self.attitude = Some(a.clone());
                self.combine(now_ns).map(Decoded::FollowerState)
            }
            _ => {
                self.counters.ignored_unused += 1;
                return None;
            }
        };
        if out.is_some() {
            self.counters.decoded += 1;
        }
        out
    }

    fn odometry(&mut self, o: &ODOMETRY_DATA, now_ns: u64) -> Option<FollowerStateIn> {
        let fields = [
            o.x,
            o.y,
            o.z,
            o.vx,
            o.vy,
            o.vz,
            o.q[0],
            o.q[1],
            o.q[2],
            o.q[3],
            o.rollspeed,
            o.pitchspeed,
            o.yawspeed,
        ];
        if !all_finite(&fields) {
            self.counters.rejected_nonfinite += 1;
            return None;
        }
        let body_velocity = match (o.frame_id, o.child_frame_id) {
            (MavFrame::MAV_FRAME_LOCAL_NED, MavFrame::MAV_FRAME_BODY_FRD) => true,
            (MavFrame::MAV_FRAME_LOCAL_NED, MavFrame::MAV_FRAME_LOCAL_NED) => false,
            _ => {
                self.counters.rejected_frame += 1;
                return None;
            }
        };
        let Some(q_ned_frd) = quat_from_wxyz(o.q) else {
            self.counters.rejected_quaternion += 1;
            return None;
        };
        let v = v3(o.vx, o.vy, o.vz);
        // Velocity in the child frame: body FRD → NED with the attitude, or NED already.
        let v_ned = if body_velocity { q_ned_frd * v } else { v };
        Some(FollowerStateIn {
            received_ns: now_ns,
            time_boot_ms: (o.time_usec / 1000) as u32,
            position_enu: ned_to_enu(&v3(o.x, o.y, o.z)),
            velocity_enu: ned_to_enu(&v_ned),
            attitude: attitude_ned_frd_to_enu_flu(&q_ned_frd),
            body_rate_flu: frd_to_flu(&v3(o.rollspeed, o.pitchspeed, o.yawspeed)),
            source: StateSource::Odometry,
        })
    }

    fn combine(&mut self, now_ns: u64) -> Option<FollowerStateIn> {
        let (p, a) = (self.position.as_ref()?, self.attitude.as_ref()?);
        if p.time_boot_ms.abs_diff(a.time_boot_ms) > self.max_skew_ms {
            self.counters.skew_skipped += 1;
            return None;
        }
        let q_ned_frd = quat_from_wxyz([a.q1, a.q2, a.q3, a.q4])?;
        Some(FollowerStateIn {
            received_ns: now_ns,
            time_boot_ms: p.time_boot_ms.max(a.time_boot_ms),
            position_enu: ned_to_enu(&v3(p.x, p.y, p.z)),
            velocity_enu: ned_to_enu(&v3(p.vx, p.vy, p.vz)),
            attitude: attitude_ned_frd_to_enu_flu(&q_ned_frd),
            body_rate_flu: frd_to_flu(&v3(a.rollspeed, a.pitchspeed, a.yawspeed)),
            source: StateSource::LocalPositionAttitude,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode;
    use mavlink::dialects::common::{
        EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, MavAutopilot, MavState, MavType, MavVtolState,
    };
    use remora_core::frames::{attitude_enu_flu_to_ned_frd, enu_to_ned, flu_to_frd};
    use std::f64::consts::FRAC_PI_2;

    const AP: MavHeader = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };

    fn wxyz(q: &Quat) -> [f32; 4] {
        let q = q.quaternion();
        [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
    }

    fn odometry(
        pos_enu: Vec3,
        vel_enu: Vec3,
        att: Quat,
        rate_flu: Vec3,
        body_vel: bool,
    ) -> ODOMETRY_DATA {
        let p = enu_to_ned(&pos_enu);
        let q_ned = attitude_enu_flu_to_ned_frd(&att);
        let v_ned = enu_to_ned(&vel_enu);
        let v = if body_vel {
            q_ned.inverse() * v_ned
        } else {
            v_ned
        };
        let w = flu_to_frd(&rate_flu);
        ODOMETRY_DATA {
            time_usec: 123_456_789,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            q: wxyz(&q_ned),
            vx: v.x as f32,
            vy: v.y as f32,
            vz: v.z as f32,
            rollspeed: w.x as f32,
            pitchspeed: w.y as f32,
            yawspeed: w.z as f32,
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: if body_vel {
                MavFrame::MAV_FRAME_BODY_FRD
            } else {
                MavFrame::MAV_FRAME_LOCAL_NED
            },
            ..ODOMETRY_DATA::default()
        }
    }

    fn state(d: Option<Decoded>) -> FollowerStateIn {
        match d {
            Some(Decoded::FollowerState(s)) => s,
            other => panic!("expected a state, got {other:?}"),
        }
    }

    #[test]
    fn odometry_round_trips_into_enu_flu_for_both_velocity_frames() {
        // GIVEN a Follower 1 m east, 2 m north, 3 m up, moving west and up, yawed to face north,
        // pitched and rolled a little, yawing counter-clockwise.
        let pos = Vec3::new(1.0, 2.0, 3.0);
        let vel = Vec3::new(-0.5, 0.25, 0.125);
        let att = Quat::from_euler_angles(0.1, -0.2, FRAC_PI_2);
        let rate = Vec3::new(0.01, 0.02, 0.3);
        for body_vel in [true, false] {
            let mut d = Decoder::new(&MavlinkParams::default());
            let o = odometry(pos, vel, att, rate, body_vel);
            let s = state(d.decode(&AP, &MavMessage::ODOMETRY(o), 99));
            assert!((s.position_enu - pos).norm() < 1e-6);
            assert!(
                (s.velocity_enu - vel).norm() < 1e-6,
                "{body_vel}: {}",
                s.velocity_enu
            );
            assert!(s.attitude.angle_to(&att) < 1e-6);
            assert!((s.body_rate_flu - rate).norm() < 1e-6);
            assert_eq!(
                (s.time_boot_ms, s.received_ns, s.source),
                (123_456, 99, StateSource::Odometry)
            );
        }
    }

    #[test]
    fn hand_made_ned_cases() {
        // NED (north 2, east 1, down −3) is ENU (1, 2, 3); FRD yaw rate +0.5 (clockwise seen
        // from above) is FLU −0.5; NED identity attitude (nose north) is ENU yaw +90°.
        let o = ODOMETRY_DATA {
            x: 2.0,
            y: 1.0,
            z: -3.0,
            q: [1.0, 0.0, 0.0, 0.0],
            yawspeed: 0.5,
            vx: 1.0, // body FRD forward = north here
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            ..ODOMETRY_DATA::default()
        };
        let s =
            state(Decoder::new(&MavlinkParams::default()).decode(&AP, &MavMessage::ODOMETRY(o), 0));
        assert_eq!(s.position_enu, Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(s.body_rate_flu, Vec3::new(0.0, 0.0, -0.5));
        assert!((s.velocity_enu - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        let (_, _, yaw) = s.attitude.euler_angles();
        assert!((yaw - FRAC_PI_2).abs() < 1e-9);
    }

    #[test]
    fn wrong_frames_and_non_finite_fields_are_rejected_and_counted() {
        let mut d = Decoder::new(&MavlinkParams::default());
        let good = odometry(
            Vec3::zeros(),
            Vec3::zeros(),
            Quat::identity(),
            Vec3::zeros(),
            true,
        );
        let wrong_frame = ODOMETRY_DATA {
            frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
            ..good.clone()
        };
        assert!(
            d.decode(&AP, &MavMessage::ODOMETRY(wrong_frame), 0)
                .is_none()
        );
        let nan = ODOMETRY_DATA {
            vz: f32::NAN,
            ..good.clone()
        };
        assert!(d.decode(&AP, &MavMessage::ODOMETRY(nan), 0).is_none());
        let bad_q = ODOMETRY_DATA {
            q: [0.0; 4],
            ..good.clone()
        };
        assert!(d.decode(&AP, &MavMessage::ODOMETRY(bad_q), 0).is_none());
        let lpn = LOCAL_POSITION_NED_DATA {
            x: f32::INFINITY,
            ..LOCAL_POSITION_NED_DATA::default()
        };
        assert!(
            d.decode(&AP, &MavMessage::LOCAL_POSITION_NED(lpn), 0)
                .is_none()
        );
        let c = d.counters();
        assert_eq!(
            (
                c.rejected_frame,
                c.rejected_nonfinite,
                c.rejected_quaternion,
                c.decoded
            ),
            (1, 2, 1, 0)
        );
        assert!(d.decode(&AP, &MavMessage::ODOMETRY(good), 0).is_some());
        assert_eq!(d.counters().decoded, 1);
    }

    #[test]
    fn foreign_messages_are_ignored() {
        let mut d = Decoder::new(&MavlinkParams::default());
        let gcs = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert!(d.decode(&gcs, &hb, 0).is_none());
        assert_eq!(d.counters().ignored_foreign, 1);
        assert!(d.status().last_heartbeat_ns.is_none());
    }

    #[test]
    fn local_position_and_attitude_combine_with_the_newer_time() {
        let mut d = Decoder::new(&MavlinkParams::default());
        let lpn = LOCAL_POSITION_NED_DATA {
            time_boot_ms: 1000,
            x: 2.0,
            y: 1.0,
            z: -3.0,
            vx: 0.5,
            ..Default::default()
        };
        let att = ATTITUDE_QUATERNION_DATA {
            time_boot_ms: 1010,
            q1: 1.0,
            yawspeed: 0.5,
            ..Default::default()
        };
        // Half a pair publishes nothing.
        assert!(
            d.decode(&AP, &MavMessage::LOCAL_POSITION_NED(lpn.clone()), 1)
                .is_none()
        );
        let s = state(d.decode(&AP, &MavMessage::ATTITUDE_QUATERNION(att), 2));
        assert_eq!(s.time_boot_ms, 1010);
        assert_eq!(s.position_enu, Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(s.velocity_enu, Vec3::new(0.0, 0.5, 0.0));
        assert_eq!(s.body_rate_flu, Vec3::new(0.0, 0.0, -0.5));
        assert_eq!(s.source, StateSource::LocalPositionAttitude);
        // Too far apart: not combined.
        let late = LOCAL_POSITION_NED_DATA {
            time_boot_ms: 1200,
            ..lpn.clone()
        };
        assert!(
            d.decode(&AP, &MavMessage::LOCAL_POSITION_NED(late), 3)
                .is_none()
        );
        assert_eq!(d.counters().skew_skipped, 1);
    }

    #[test]
    fn heartbeat_gives_armed_and_offboard() {
        let mut d = Decoder::new(&MavlinkParams::default());
        let hb = HEARTBEAT_DATA {
            custom_mode: encode::px4::custom_mode(6, 0),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        };
        let Some(Decoded::Status(s)) = d.decode(&AP, &MavMessage::HEARTBEAT(hb.clone()), 5) else {
            panic!()
        };
        assert!(s.armed && s.offboard_active && !s.hold_active);
        assert_eq!(s.last_heartbeat_ns, Some(5));
        let hold = HEARTBEAT_DATA {
            custom_mode: encode::px4::custom_mode(4, 3),
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            ..hb.clone()
        };
        let Some(Decoded::Status(s)) = d.decode(&AP, &MavMessage::HEARTBEAT(hold), 6) else {
            panic!()
        };
        assert!(!s.armed && !s.offboard_active && s.hold_active);
        let ext = EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: MavLandedState::MAV_LANDED_STATE_ON_GROUND,
        };
        let Some(Decoded::Status(s)) = d.decode(&AP, &MavMessage::EXTENDED_SYS_STATE(ext), 7)
        else {
            panic!()
        };
        assert_eq!(s.landed, LandedState::OnGround);
        assert!(s.hold_active, "status aggregates");
    }
}
