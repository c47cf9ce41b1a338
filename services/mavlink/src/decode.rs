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
//! | GPS_GLOBAL_ORIGIN | the common origin of the Carrier's telemetry (the Follower's EKF origin) |
//! | GLOBAL_POSITION_INT **from `carrier_system_id`** (any component) | the Carrier's telemetry, ENU about that origin ([`CarrierTelemetryIn`]) |
//!
//! **The Carrier's telemetry.** GLOBAL_POSITION_INT, not LOCAL_POSITION_NED or ODOMETRY: the
//! Carrier's local frame is its own EKF's, with an origin (and, after a reset, a yaw) the
//! Follower does not know; latitude/longitude/altitude AMSL is the one frame both autopilots
//! share. It is converted to the Follower's local ENU frame on the tangent plane at the Follower
//! autopilot's GPS_GLOBAL_ORIGIN ([`crate::geo`]), where the Follower's own LOCAL_POSITION_NED
//! is zero. Before that origin has arrived nothing is published (counted:
//! `carrier_no_origin`). Stamp: the **arrival time**. The Carrier's `time_boot_ms` is on the
//! Carrier's clock, whose offset to this host is unknown (no TIMESYNC with the Carrier), so it
//! orders the fixes (a repeated or older one is dropped, counted `carrier_out_of_order`; a jump
//! back of more than [`CARRIER_REBOOT_MS`] is a Carrier reboot and restarts the order) but does not
//! date them; the link and GNSS latency (0.1–0.3 s) is then inside the stamp's error, small
//! against the fixes' metres of noise. Positions out of range, at (0, 0) or farther than
//! [`crate::geo::MAX_RANGE_M`] from the origin are dropped (counted `carrier_rejected_range`).

use crate::encode::FlightMode;
use crate::geo::GeoOrigin;
use crate::params::{AutopilotKind, MavlinkParams};
use mavlink::MavHeader;
use mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, GLOBAL_POSITION_INT_DATA, LOCAL_POSITION_NED_DATA, MavCmd, MavFrame,
    MavLandedState, MavMessage, MavModeFlag, MavResult, ODOMETRY_DATA,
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

/// A Carrier's time_boot_ms further back than this from the last one: the Carrier autopilot
/// rebooted, its order restarts, ms.
pub const CARRIER_REBOOT_MS: u32 = 5_000;

/// The Carrier autopilot's GLOBAL_POSITION_INT in the Follower's local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarrierTelemetryIn {
    /// Arrival time, ns, CLOCK_MONOTONIC of this host: the stamp of the published sample (see
    /// the module documentation for why not the Carrier's time_boot_ms).
    pub received_ns: u64,
    /// The Carrier autopilot's time of the fix, ms since its boot (its own clock).
    pub time_boot_ms: u32,
    /// Position about the common origin, ENU, m.
    pub position_enu: Vec3,
    /// Velocity, ENU, m/s.
    pub velocity_enu: Vec3,
    /// The sender's MAVLink system id (= `carrier_system_id`).
    pub system_id: u8,
}

/// What one message produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decoded {
    FollowerState(FollowerStateIn),
    CarrierTelemetry(CarrierTelemetryIn),
    /// The Follower autopilot's GPS_GLOBAL_ORIGIN (taken as the Carrier telemetry's origin).
    Origin(GeoOrigin),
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
    /// GPS_GLOBAL_ORIGIN messages taken as the common origin.
    pub origins: u64,
    /// GPS_GLOBAL_ORIGIN messages out of range (latitude, longitude, (0, 0)), dropped.
    pub origin_rejected: u64,
    /// Carrier GLOBAL_POSITION_INT converted (published as CarrierTelemetry).
    pub carrier_decoded: u64,
    /// Carrier GLOBAL_POSITION_INT dropped: no GPS_GLOBAL_ORIGIN from the Follower yet.
    pub carrier_no_origin: u64,
    /// Carrier GLOBAL_POSITION_INT dropped: out of range, (0, 0), or too far from the origin.
    pub carrier_rejected_range: u64,
    /// Carrier GLOBAL_POSITION_INT dropped: time_boot_ms not after the last one.
    pub carrier_out_of_order: u64,
    /// Other messages from the Carrier's system id.
    pub carrier_ignored: u64,
}

/// Stateful decoder: combines LOCAL_POSITION_NED with ATTITUDE_QUATERNION, aggregates status.
#[derive(Debug, Clone)]
pub struct Decoder {
    target_system: u8,
    target_component: u8,
    carrier_system_id: u8,
    autopilot: AutopilotKind,
    max_skew_ms: u32,
    origin: Option<GeoOrigin>,
    carrier_last_ms: Option<u32>,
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
            carrier_system_id: params.carrier_system_id,
            autopilot: params.autopilot,
            max_skew_ms: (params.state_max_skew_s * 1000.0).round() as u32,
            origin: None,
            carrier_last_ms: None,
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

    /// The common origin (the Follower autopilot's last GPS_GLOBAL_ORIGIN), if any.
    pub fn origin(&self) -> Option<GeoOrigin> {
        self.origin
    }

    /// The Carrier's GLOBAL_POSITION_INT in the Follower's ENU frame (module documentation).
    fn carrier(
        &mut self,
        system_id: u8,
        g: &GLOBAL_POSITION_INT_DATA,
        now_ns: u64,
    ) -> Option<CarrierTelemetryIn> {
        let Some(origin) = self.origin else {
            self.counters.carrier_no_origin += 1;
            return None;
        };
        let Ok(position_enu) = origin.enu(g.lat, g.lon, f64::from(g.alt) * 1e-3) else {
            self.counters.carrier_rejected_range += 1;
            return None;
        };
        if let Some(last) = self.carrier_last_ms
            && g.time_boot_ms <= last
            && last - g.time_boot_ms <= CARRIER_REBOOT_MS
        {
            self.counters.carrier_out_of_order += 1;
            return None;
        }
        self.carrier_last_ms = Some(g.time_boot_ms);
        // cm/s, NED
        let v_ned = Vec3::new(f64::from(g.vx), f64::from(g.vy), f64::from(g.vz)) * 0.01;
        self.counters.carrier_decoded += 1;
        Some(CarrierTelemetryIn {
            received_ns: now_ns,
            time_boot_ms: g.time_boot_ms,
            position_enu,
            velocity_enu: ned_to_enu(&v_ned),
            system_id,
        })
    }

    /// Decodes one message received at `now_ns`. `None`: nothing to publish (foreign, unused,
    /// rejected, or half of a pair).
    pub fn decode(&mut self, header: &MavHeader, msg: &MavMessage, now_ns: u64) -> Option<Decoded> {
        if self.carrier_system_id != 0 && header.system_id == u32::from(self.carrier_system_id) {
            let MavMessage::GLOBAL_POSITION_INT(g) = msg else {
                self.counters.carrier_ignored += 1;
                return None;
            };
            return self
                .carrier(self.carrier_system_id, g, now_ns)
                .map(Decoded::CarrierTelemetry);
        }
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
            MavMessage::GPS_GLOBAL_ORIGIN(o) => {
                match GeoOrigin::new(o.latitude, o.longitude, f64::from(o.altitude) * 1e-3) {
                    Ok(origin) => {
                        self.origin = Some(origin);
                        self.counters.origins += 1;
                        Some(Decoded::Origin(origin))
                    }
                    Err(_) => {
                        self.counters.origin_rejected += 1;
                        return None;
                    }
                }
            }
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

    const CARRIER: MavHeader = MavHeader {
        system_id: 2,
        component_id: 1,
        sequence: 0,
    };

    fn with_carrier() -> Decoder {
        Decoder::new(&MavlinkParams {
            carrier_system_id: 2,
            ..MavlinkParams::default()
        })
    }

    fn origin_msg(lat: i32, lon: i32, alt_mm: i32) -> MavMessage {
        MavMessage::GPS_GLOBAL_ORIGIN(mavlink::dialects::common::GPS_GLOBAL_ORIGIN_DATA {
            latitude: lat,
            longitude: lon,
            altitude: alt_mm,
            time_usec: 0,
        })
    }

    fn global(
        time_boot_ms: u32,
        lat: i32,
        lon: i32,
        alt_mm: i32,
        v_ned_cm_s: [i16; 3],
    ) -> MavMessage {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms,
            lat,
            lon,
            alt: alt_mm,
            relative_alt: 0,
            vx: v_ned_cm_s[0],
            vy: v_ned_cm_s[1],
            vz: v_ned_cm_s[2],
            hdg: u16::MAX,
        })
    }

    #[test]
    fn the_carriers_global_position_is_metres_enu_about_the_followers_origin() {
        let mut d = with_carrier();
        let (lat0, lon0) = (473_977_420, 85_455_940);
        // GIVEN no origin yet: a Carrier fix is dropped and counted
        let fix = global(1000, lat0 + 500, lon0 - 800, 490_500, [150, -50, 20]);
        assert_eq!(d.decode(&CARRIER, &fix, 7), None);
        assert_eq!(d.counters().carrier_no_origin, 1);
        // WHEN the Follower's autopilot reports its EKF origin (488 m AMSL)
        assert!(matches!(
            d.decode(&AP, &origin_msg(lat0, lon0, 488_000), 8),
            Some(Decoded::Origin(_))
        ));
        assert_eq!(d.counters().origins, 1);
        // THEN a fix 5e-5° north, 8e-5° west, 2.5 m above the origin is, in ENU metres:
        // north 5.566 m, west 8.906·cos(47.398°) = 6.029 m, up 2.5 m; velocity NED
        // (1.5, -0.5, 0.2) m/s is ENU (-0.5, 1.5, -0.2); stamped at arrival.
        let Some(Decoded::CarrierTelemetry(t)) = d.decode(&CARRIER, &fix, 9_000) else {
            panic!("no telemetry: {:?}", d.counters());
        };
        let north: f64 = 500.0 * 0.011_131_884_502_145_034;
        let west: f64 = 800.0 * 0.011_131_884_502_145_034 * 47.397_742f64.to_radians().cos();
        assert!((north - 5.566).abs() < 1e-3 && (west - 6.029).abs() < 1e-3);
        assert!(
            (t.position_enu - Vec3::new(-west, north, 2.5)).norm() < 1e-6,
            "{}",
            t.position_enu
        );
        assert!((t.velocity_enu - Vec3::new(-0.5, 1.5, -0.2)).norm() < 1e-9);
        assert_eq!(
            (t.received_ns, t.time_boot_ms, t.system_id),
            (9_000, 1000, 2)
        );
        assert_eq!(d.counters().carrier_decoded, 1);
    }

    #[test]
    fn carrier_fixes_out_of_range_or_order_and_bad_origins_are_dropped_and_counted() {
        let mut d = with_carrier();
        let (lat0, lon0) = (-353_632_620, 1_491_652_370);
        // a (0, 0) or out-of-range origin is not taken
        d.decode(&AP, &origin_msg(0, 0, 0), 1);
        d.decode(&AP, &origin_msg(950_000_000, lon0, 0), 1);
        assert_eq!((d.counters().origins, d.counters().origin_rejected), (0, 2));
        assert!(d.origin().is_none());
        d.decode(&AP, &origin_msg(lat0, lon0, 584_000), 1);
        assert!(d.origin().is_some());
        let ok = |ms| global(ms, lat0 + 10, lon0 + 10, 584_000, [0, 0, 0]);
        for bad in [
            global(10, 0, 0, 0, [0; 3]),                         // no fix
            global(10, 910_000_000, lon0, 584_000, [0; 3]),      // latitude beyond 90°
            global(10, lat0 + 1_000_000, lon0, 584_000, [0; 3]), // 11 km away
            global(10, lat0, lon0, 20_000_000, [0; 3]),          // 19 km up
        ] {
            assert_eq!(d.decode(&CARRIER, &bad, 2), None);
        }
        assert_eq!(d.counters().carrier_rejected_range, 4);
        assert!(d.decode(&CARRIER, &ok(100), 3).is_some());
        // a repeat or an older fix is dropped; a jump back beyond 5 s is a Carrier reboot
        assert_eq!(d.decode(&CARRIER, &ok(100), 4), None);
        assert_eq!(d.decode(&CARRIER, &ok(50), 4), None);
        assert_eq!(d.counters().carrier_out_of_order, 2);
        assert!(d.decode(&CARRIER, &ok(200), 5).is_some());
        assert!(d.decode(&CARRIER, &ok(10_000), 6).is_some());
        assert!(d.decode(&CARRIER, &ok(1_000), 7).is_some(), "reboot");
        // other messages of the Carrier are not the Follower's
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert_eq!(d.decode(&CARRIER, &hb, 8), None);
        assert_eq!(d.counters().carrier_ignored, 1);
        assert!(!d.status().armed && d.status().last_heartbeat_ns.is_none());
        // with carrier_system_id = 0 (the default) the same fix is a foreign message
        let mut off = Decoder::new(&MavlinkParams::default());
        off.decode(&AP, &origin_msg(lat0, lon0, 584_000), 1);
        assert_eq!(off.decode(&CARRIER, &ok(300), 9), None);
        assert_eq!(off.counters().ignored_foreign, 1);
        assert_eq!(off.counters().carrier_decoded, 0);
    }
}
