//! Configuration of the MAVLink bridge (`[mavlink]` table), with its defaults written once in
//! [`MavlinkParams::default`] and its valid ranges checked by [`MavlinkParams::validate`].

use remora_core::check::Checker;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::PathBuf;

/// Which autopilot firmware is on the other end: it decides how flight modes are encoded in
/// HEARTBEAT.custom_mode and MAV_CMD_DO_SET_MODE.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AutopilotKind {
    /// PX4: custom_mode = main mode << 16 | sub mode << 24. Offboard = main 6; hold = AUTO (4)
    /// sub LOITER (3).
    Px4,
    /// ArduCopter: custom_mode = mode number. Offboard = GUIDED (4); hold = BRAKE (17); after
    /// remora's land decision LAND (9), whose land detector disarms (no disarm command is
    /// sent). The state streams (LOCAL_POSITION_NED, ATTITUDE_QUATERNION, EXTENDED_SYS_STATE)
    /// are requested with SET_MESSAGE_INTERVAL. Thrust: ArduCopter with `GUID_OPTIONS` bit 3
    /// (8) set, so SET_ATTITUDE_TARGET.thrust is normalised collective thrust.
    Ardupilot,
}

/// MAVLink 2 message signing.
/// Default: no key file, not required, link id 0.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SigningParams {
    /// File holding the 32-byte secret key (raw bytes, exactly 32). `None`: no signing. The
    /// file must not be readable by group or others (mode & 0o077 == 0), or the bridge refuses
    /// to start.
    pub key_file: Option<PathBuf>,
    /// When true, every incoming frame must be signed with the key: unsigned and wrongly
    /// signed frames are dropped and counted. Requires `key_file`.
    pub require: bool,
    /// Link id written into outgoing signatures, 0..=255.
    pub link_id: u8,
}

/// Parameters of the MAVLink bridge.
///
/// Defaults:
///
/// | key | default | unit / range |
/// |---|---|---|
/// | `endpoint` | `"udpin:0.0.0.0:14540"` (PX4 SITL's onboard link) | `udpin:HOST:PORT`, `udpout:HOST:PORT`, `serial:DEVICE:BAUD` |
/// | `system_id` / `component_id` | 1 / 191 (MAV_COMP_ID_ONBOARD_COMPUTER) | 1..=255 |
/// | `target_system` / `target_component` | 1 / 1 (MAV_COMP_ID_AUTOPILOT1) | 1..=255 |
/// | `carrier_system_id` | 0 (none) | 0 or 1..=255, not `system_id` / `target_system`; the Carrier autopilot's GLOBAL_POSITION_INT on this link becomes `carrier_telemetry` |
/// | `autopilot` | `px4` | `px4` \| `ardupilot` |
/// | `hover_thrust` | 0.5 | fraction of full thrust that hovers, (0, 1) |
/// | `max_body_rate_rad_s` | 10.0 | rad/s, > 0; a command beyond it is refused, not clamped |
/// | `heartbeat_hz` | 1.0 | Hz, (0, 50] |
/// | `setpoint_timeout_s` | 0.1 | s, (0, 0.5]; an older command is never sent |
/// | `offboard_stream_s` | 1.2 | s, > 1 (PX4 wants > 1 s of setpoints before OFFBOARD) |
/// | `command_retry_s` | 0.5 | s, > 0; period of mode / disarm retries until the heartbeat shows them |
/// | `state_max_skew_s` | 0.05 | s, > 0; LOCAL_POSITION_NED and ATTITUDE_QUATERNION further apart are not combined |
/// | `heartbeat_timeout_s` | 3.0 | s, > 1/heartbeat rate; link considered lost after it |
/// | `landing_target_hz` | 0.0 | Hz, [0, 50]; 0 = LANDING_TARGET not sent |
/// | `state_rate_hz` | 50.0 | Hz, [1, 250]; ArduPilot only: LOCAL_POSITION_NED and ATTITUDE_QUATERNION rate requested (ATTITUDE_QUATERNION at most 100) |
/// | `disarm_force` | true | disarm with param2 = 21196 (see [`crate::encode::disarm`]) |
/// | `signing` | no key, not required | see [`SigningParams`] |
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MavlinkParams {
    /// Autopilot link: `udpin:HOST:PORT` (listen; replies go to the last sender),
    /// `udpout:HOST:PORT` (send to), `serial:DEVICE:BAUD`.
    pub endpoint: String,
    /// remora's MAVLink system id (normally the vehicle's own, as for any onboard component).
    pub system_id: u8,
    /// remora's MAVLink component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component_id: u8,
    /// The autopilot's system id: only its messages are decoded; commands are addressed to it.
    pub target_system: u8,
    /// The autopilot's component id (1 = MAV_COMP_ID_AUTOPILOT1).
    pub target_component: u8,
    /// The Carrier autopilot's system id: its GLOBAL_POSITION_INT arriving on this link (the
    /// same endpoint; e.g. the Carrier's telemetry radio bridged onto it) is converted to the
    /// Follower's ENU frame and published as `carrier_telemetry` ([`crate::decode`]). 0: no
    /// Carrier telemetry is decoded.
    pub carrier_system_id: u8,
    /// Firmware flavour of the autopilot (mode encoding).
    pub autopilot: AutopilotKind,
    /// Fraction of full thrust that holds the Follower in hover, (0, 1). Normalised thrust =
    /// hover_thrust · thrust_specific / g, clamped to [0, 1].
    pub hover_thrust: f64,
    /// Bound on each body-rate component, rad/s. A command beyond it is refused (not sent).
    pub max_body_rate_rad_s: f64,
    /// HEARTBEAT rate, Hz.
    pub heartbeat_hz: f64,
    /// A command older than this (now − stamp) is stale and never sent, s.
    pub setpoint_timeout_s: f64,
    /// Setpoints must have streamed without a gap for longer than this before OFFBOARD is
    /// requested, s (> 1 s for PX4).
    pub offboard_stream_s: f64,
    /// Period of retries of mode requests and of the disarm command while the autopilot's
    /// heartbeat does not yet show the result, s.
    pub command_retry_s: f64,
    /// LOCAL_POSITION_NED and ATTITUDE_QUATERNION are combined into one Follower state only if
    /// their time_boot_ms differ by at most this, s.
    pub state_max_skew_s: f64,
    /// No autopilot heartbeat for this long: link lost, s.
    pub heartbeat_timeout_s: f64,
    /// LANDING_TARGET rate, Hz; 0 disables it.
    pub landing_target_hz: f64,
    /// ArduPilot only: the rate of LOCAL_POSITION_NED and ATTITUDE_QUATERNION the bridge asks
    /// for with SET_MESSAGE_INTERVAL (ATTITUDE_QUATERNION capped at 100 Hz, ArduCopter's
    /// limit), Hz. PX4 streams ODOMETRY by itself and is not asked.
    pub state_rate_hz: f64,
    /// Disarm with the force magic (param2 = 21196) on land.
    pub disarm_force: bool,
    /// MAVLink 2 signing.
    pub signing: SigningParams,
}

impl Default for MavlinkParams {
    fn default() -> Self {
        Self {
            endpoint: "udpin:0.0.0.0:14540".to_string(),
            system_id: 1,
            component_id: 191,
            target_system: 1,
            target_component: 1,
            carrier_system_id: 0,
            autopilot: AutopilotKind::Px4,
            hover_thrust: 0.5,
            max_body_rate_rad_s: 10.0,
            heartbeat_hz: 1.0,
            setpoint_timeout_s: 0.1,
            offboard_stream_s: 1.2,
            command_retry_s: 0.5,
            state_max_skew_s: 0.05,
            heartbeat_timeout_s: 3.0,
            landing_target_hz: 0.0,
            state_rate_hz: 50.0,
            disarm_force: true,
            signing: SigningParams::default(),
        }
    }
}

/// A parsed autopilot endpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// Listen on HOST:PORT; send to whoever sent last.
    UdpIn { host: String, port: u16 },
    /// Send to HOST:PORT.
    UdpOut { host: String, port: u16 },
    /// Serial device at a baud rate.
    Serial { device: String, baud: u32 },
}

impl Endpoint {
    /// Parses `udpin:HOST:PORT`, `udpout:HOST:PORT` or `serial:DEVICE:BAUD`. The error says
    /// what is wrong and what is accepted.
    pub fn parse(s: &str) -> Result<Self, String> {
        const FORMS: &str = "expected udpin:HOST:PORT, udpout:HOST:PORT or serial:DEVICE:BAUD \
                             (e.g. udpin:0.0.0.0:14540, serial:/dev/ttyAMA0:921600)";
        let Some((scheme, rest)) = s.split_once(':') else {
            return Err(format!("{FORMS} (got {s:?})"));
        };
        let Some((left, right)) = rest.rsplit_once(':') else {
            return Err(format!("{FORMS} (got {s:?}: missing port or baud rate)"));
        };
        if left.is_empty() {
            return Err(format!("{FORMS} (got {s:?}: empty host or device)"));
        }
        match scheme {
            "udpin" | "udpout" => {
                let port: u16 = right
                    .parse()
                    .map_err(|_| format!("{FORMS} (got {s:?}: port {right:?} is not 0..=65535)"))?;
                if scheme == "udpout" && port == 0 {
                    return Err(format!("{FORMS} (got {s:?}: udpout needs a port > 0)"));
                }
                let host = left.to_string();
                Ok(if scheme == "udpin" {
                    Endpoint::UdpIn { host, port }
                } else {
                    Endpoint::UdpOut { host, port }
                })
            }
            "serial" => {
                let baud: u32 = right.parse().ok().filter(|b| *b > 0).ok_or_else(|| {
                    format!("{FORMS} (got {s:?}: baud rate {right:?} is not a positive integer)")
                })?;
                Ok(Endpoint::Serial {
                    device: left.to_string(),
                    baud,
                })
            }
            other => Err(format!("{FORMS} (got {s:?}: unknown scheme {other:?})")),
        }
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::UdpIn { host, port } => write!(f, "udpin:{host}:{port}"),
            Endpoint::UdpOut { host, port } => write!(f, "udpout:{host}:{port}"),
            Endpoint::Serial { device, baud } => write!(f, "serial:{device}:{baud}"),
        }
    }
}

impl MavlinkParams {
    /// Records every invalid value under the checker's prefix (e.g. `mavlink.hover_thrust`).
    /// Pure: the key file itself is checked when the link opens ([`crate::link::load_key`]).
    pub fn validate(&self, c: &mut Checker) {
        if let Err(e) = Endpoint::parse(&self.endpoint) {
            c.fail("endpoint", e);
        }
        for (key, v) in [
            ("system_id", self.system_id),
            ("component_id", self.component_id),
            ("target_system", self.target_system),
            ("target_component", self.target_component),
        ] {
            if v == 0 {
                c.fail(key, "must be in [1, 255] (got 0, the broadcast id)");
            }
        }
        if self.carrier_system_id != 0
            && (self.carrier_system_id == self.system_id
                || self.carrier_system_id == self.target_system)
        {
            c.fail(
                "carrier_system_id",
                format!(
                    "must be 0 (none) or differ from system_id ({}) and target_system ({}) (got {})",
                    self.system_id, self.target_system, self.carrier_system_id
                ),
            );
        }
        if self.system_id == self.target_system && self.component_id == self.target_component {
            c.fail(
                "component_id",
                "must differ from target_component when system_id == target_system",
            );
        }
        if !(self.hover_thrust.is_finite() && self.hover_thrust > 0.0 && self.hover_thrust < 1.0) {
            c.fail(
                "hover_thrust",
                format!("must be in (0, 1) (got {})", self.hover_thrust),
            );
        }
        c.positive("max_body_rate_rad_s", self.max_body_rate_rad_s);
        if !(self.heartbeat_hz.is_finite() && self.heartbeat_hz > 0.0 && self.heartbeat_hz <= 50.0)
        {
            c.fail(
                "heartbeat_hz",
                format!("must be in (0, 50] (got {})", self.heartbeat_hz),
            );
        }
        if !(self.setpoint_timeout_s.is_finite()
            && self.setpoint_timeout_s > 0.0
            && self.setpoint_timeout_s <= 0.5)
        {
            c.fail(
                "setpoint_timeout_s",
                format!("must be in (0, 0.5] (got {})", self.setpoint_timeout_s),
            );
        }
        if !(self.offboard_stream_s.is_finite() && self.offboard_stream_s > 1.0) {
            c.fail(
                "offboard_stream_s",
                format!(
                    "must be > 1 (PX4 needs more than 1 s of setpoints before OFFBOARD) (got {})",
                    self.offboard_stream_s
                ),
            );
        }
        c.positive("command_retry_s", self.command_retry_s);
        c.positive("state_max_skew_s", self.state_max_skew_s);
        if self.heartbeat_hz.is_finite() && self.heartbeat_hz > 0.0 {
            let period = 1.0 / self.heartbeat_hz;
            if !(self.heartbeat_timeout_s.is_finite() && self.heartbeat_timeout_s > period) {
                c.fail(
                    "heartbeat_timeout_s",
                    format!(
                        "must be > 1/heartbeat_hz = {period} (got {})",
                        self.heartbeat_timeout_s
                    ),
                );
            }
        }
        c.in_range("landing_target_hz", self.landing_target_hz, 0.0, 50.0);
        c.in_range("state_rate_hz", self.state_rate_hz, 1.0, 250.0);
        if self.signing.require && self.signing.key_file.is_none() {
            c.fail(
                "signing.require",
                "needs signing.key_file (got require = true and no key file)",
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let p = MavlinkParams::default();
        let mut c = Checker::new();
        p.validate(&mut c);
        assert!(c.finish().is_ok());
        let text = toml::to_string(&p).unwrap();
        let back: MavlinkParams = toml::from_str(&text).unwrap();
        assert_eq!(back, p);
        // An empty table is the defaults.
        let empty: MavlinkParams = toml::from_str("").unwrap();
        assert_eq!(empty, p);
    }

    #[test]
    fn unknown_keys_are_refused() {
        let err = toml::from_str::<MavlinkParams>("hover_trust = 0.4").unwrap_err();
        assert!(err.to_string().contains("hover_trust"), "{err}");
        let err = toml::from_str::<MavlinkParams>("[signing]\nkey = \"x\"").unwrap_err();
        assert!(err.to_string().contains("key"), "{err}");
    }

    #[test]
    fn endpoints_parse_or_say_what_is_accepted() {
        assert_eq!(
            Endpoint::parse("udpin:127.0.0.1:14540").unwrap(),
            Endpoint::UdpIn {
                host: "127.0.0.1".into(),
                port: 14540
            }
        );
        assert_eq!(
            Endpoint::parse("udpout:localhost:14550").unwrap(),
            Endpoint::UdpOut {
                host: "localhost".into(),
                port: 14550
            }
        );
        assert_eq!(
            Endpoint::parse("serial:/dev/ttyAMA0:921600").unwrap(),
            Endpoint::Serial {
                device: "/dev/ttyAMA0".into(),
                baud: 921600
            }
        );
        assert_eq!(
            Endpoint::parse("serial:/dev/ttyAMA0:921600")
                .unwrap()
                .to_string(),
            "serial:/dev/ttyAMA0:921600"
        );
        for bad in [
            "udp:1.2.3.4:5",
            "udpin:1.2.3.4",
            "udpin:1.2.3.4:99999",
            "serial:/dev/tty:fast",
            "tcpout:x:1",
            ":1:2",
            "udpout:h:0",
        ] {
            let e = Endpoint::parse(bad).unwrap_err();
            assert!(e.contains("expected udpin:HOST:PORT"), "{bad}: {e}");
        }
    }

    #[test]
    fn invalid_values_name_their_keys() {
        let p = MavlinkParams {
            endpoint: "bogus".into(),
            hover_thrust: 1.0,
            setpoint_timeout_s: 0.0,
            offboard_stream_s: 0.9,
            heartbeat_hz: f64::NAN,
            target_system: 0,
            state_rate_hz: 400.0,
            signing: SigningParams {
                key_file: None,
                require: true,
                link_id: 0,
            },
            ..MavlinkParams::default()
        };
        let mut c = Checker::new();
        c.section("mavlink", |m| p.validate(m));
        let text = c.finish().unwrap_err().to_string();
        for key in [
            "mavlink.endpoint",
            "mavlink.hover_thrust",
            "mavlink.setpoint_timeout_s",
            "mavlink.offboard_stream_s",
            "mavlink.heartbeat_hz",
            "mavlink.target_system",
            "mavlink.state_rate_hz",
            "mavlink.signing.require",
        ] {
            assert!(text.contains(key), "{key} missing in:\n{text}");
        }
    }

    #[test]
    fn the_carrier_system_id_is_none_or_another_vehicles() {
        let check = |id: u8| {
            let p = MavlinkParams {
                carrier_system_id: id,
                ..MavlinkParams::default()
            };
            let mut c = Checker::new();
            c.section("mavlink", |m| p.validate(m));
            c.finish().map_err(|e| e.to_string())
        };
        assert!(check(0).is_ok() && check(2).is_ok() && check(17).is_ok());
        // system_id and target_system are both 1 by default
        let e = check(1).unwrap_err();
        assert!(
            e.contains("mavlink.carrier_system_id") && e.contains("got 1"),
            "{e}"
        );
    }
}
