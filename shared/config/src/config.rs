//! The graph's configuration: one file, one section per process.

use crate::toml_file;
use remora_control::ControlParams;
use remora_core::check::{Checker, InvalidValues};
use remora_estimator::EstimatorParams;
use remora_guidance::GuidanceParams;
use remora_mavlink::MavlinkParams;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Identity of the vehicle the graph runs on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleConfig {
    /// Prefix of every iceoryx2 service name (`remora/<namespace>/<topic>`), so that two vehicles
    /// or two tests on one host never share a topic. Allowed: 1–32 characters of `[a-z0-9_-]`.
    pub namespace: String,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            namespace: "follower".to_string(),
        }
    }
}

impl VehicleConfig {
    fn validate(&self, c: &mut Checker) {
        let ok = !self.namespace.is_empty()
            && self.namespace.len() <= 32
            && self
                .namespace
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
        if !ok {
            c.fail(
                "namespace",
                format!(
                    "must be 1-32 characters of [a-z0-9_-] (got {:?})",
                    self.namespace
                ),
            );
        }
    }
}

/// The supervisor: startup, liveness, restarts, and the marker-loss policy (docs/supervisor.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorParams {
    /// Rate of the supervisor's decisions (SupervisorCommand), Hz, in [1, 200]. Default 20.
    pub rate_hz: f64,
    /// Marker unseen (estimator coasting) for longer than this → hold: no further descent,
    /// back to synchronize, s, > 0. Default 0.5.
    pub marker_hold_s: f64,
    /// Marker unseen for longer than this → abort: climb to `safe_height_m` above the last known
    /// deck and hand control back to the autopilot's position hold, s, > marker_hold_s.
    /// Default 3.0. The abort comes earlier when the estimator declares the Carrier lost
    /// (`estimator.lost_after_s`, 2 s): guidance stops without an estimate, and waiting longer
    /// would leave the autopilot's setpoint-loss failsafe to act first.
    pub marker_abort_s: f64,
    /// Height above the deck that hold and abort climb to, m, > 0. Default 1.5 (= h_s(0)).
    pub safe_height_m: f64,
    /// Blind descent budget (the paper's Remark 9): with the marker unseen for longer than
    /// `marker_hold_s`, the descent goes on on the estimator's prediction as long as three
    /// times the larger horizontal standard deviation of the predicted deck position stays
    /// below this, m, > 0; once it grows past it (the budget has run out above touchdown) the
    /// supervisor holds. Default 0.25 = the paper's deck radius: the Follower keeps descending
    /// blind only while the deck is still under it at 3σ. The budget is a time only through
    /// the estimate: the predicted σ grows with the velocity uncertainty (≈ 0.1 m/s per axis
    /// with the default estimator and camera, ≈ 0.6–0.8 s of blind descent).
    pub blind_error_limit_m: f64,
    /// Go-around (not in the paper): a hold in control (the marker unseen past
    /// `marker_hold_s` and the blind budget run out) climbs at a bounded rate (guidance's v_s)
    /// to this height above the predicted deck, tracking the predicted Carrier in the plane,
    /// where the camera's footprint covers the prediction's error again; once the marker is
    /// tracked again the landing resumes. m, in [0.2, 10]. Default 1.0: the QVGA image's
    /// narrow half-angle (23.4°) then covers ±0.43 m around the axis, the 3σ of a prediction
    /// a second or two old.
    pub go_around_height_m: f64,
    /// Go-arounds allowed per flight (holds entered below `go_around_height_m`); the next
    /// loss that would need one aborts with reason `marker_lost`, count in [0, 20]. Default 10:
    /// a slow camera (4 Hz, 20 % dropouts) needs up to a few per landing (envelope
    /// slow-camera-4hz, 100 runs: 0.98 landed with 3, 1.00 with 10 or 20). Each go-around is
    /// bounded by `marker_abort_s` from the last marker capture.
    pub max_go_arounds: u32,
    /// Once offboard engages without the marker in view (no tracking estimate yet), the
    /// Follower holds position (no descent) this long waiting for the Carrier, then control is
    /// handed back with reason `not_acquired`, s, in [0.001, 600]. Default 20.
    pub acquire_timeout_s: f64,
    /// With the Carrier's telemetry (a `Telemetry` estimate while acquiring), the Follower
    /// flies the rendezvous; it has arrived once within this horizontal distance of the
    /// telemetry's Carrier, and `acquire_timeout_s` counts from then, m, in [0.1, 100].
    /// Default 2.0.
    pub rendezvous_arrival_radius_m: f64,
    /// The flight to the rendezvous may take this long from offboard engaging, then control
    /// is handed back with reason `rendezvous_timeout`, s, in [1, 600]. Default 60 (≈ 90 m at
    /// the default rendezvous speed).
    pub rendezvous_timeout_s: f64,
    /// Telemetry lost (no `Telemetry` estimate) before the marker was acquired: guidance
    /// holds position this long, then control is handed back with reason `telemetry_lost`,
    /// s, in [0.1, 60]. Default 3.0.
    pub telemetry_hold_s: f64,
    /// A process not ready (first sample out) this long after its start fails the startup, s.
    /// Default 15.
    pub ready_timeout_s: f64,
    /// An output topic silent this long means its process is not alive, s, > 0. Default 0.5.
    pub liveness_timeout_s: f64,
    /// First restart delay of a crashed process, s, > 0; doubled at each restart. Default 0.2.
    pub restart_backoff_s: f64,
    /// Longest restart delay, s, ≥ restart_backoff_s. Default 5.
    pub restart_backoff_max_s: f64,
    /// Restarts allowed per process in one flight before it is given up (and the landing
    /// aborted), ≥ 0. Default 5.
    pub restart_limit: u32,
}

impl Default for SupervisorParams {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            marker_hold_s: 0.5,
            marker_abort_s: 3.0,
            safe_height_m: 1.5,
            blind_error_limit_m: 0.25,
            go_around_height_m: 1.0,
            max_go_arounds: 10,
            acquire_timeout_s: 20.0,
            rendezvous_arrival_radius_m: 2.0,
            rendezvous_timeout_s: 60.0,
            telemetry_hold_s: 3.0,
            ready_timeout_s: 15.0,
            liveness_timeout_s: 0.5,
            restart_backoff_s: 0.2,
            restart_backoff_max_s: 5.0,
            restart_limit: 5,
        }
    }
}

impl SupervisorParams {
    fn validate(&self, c: &mut Checker) {
        c.in_range("rate_hz", self.rate_hz, 1.0, 200.0);
        c.positive("marker_hold_s", self.marker_hold_s);
        c.less_than(
            "marker_hold_s",
            self.marker_hold_s,
            "marker_abort_s",
            self.marker_abort_s,
        );
        c.positive("safe_height_m", self.safe_height_m);
        c.positive("blind_error_limit_m", self.blind_error_limit_m);
        c.in_range("go_around_height_m", self.go_around_height_m, 0.2, 10.0);
        if self.max_go_arounds > 20 {
            c.fail(
                "max_go_arounds",
                format!("must be in [0, 20] (got {})", self.max_go_arounds),
            );
        }
        c.in_range("acquire_timeout_s", self.acquire_timeout_s, 1e-3, 600.0);
        c.in_range(
            "rendezvous_arrival_radius_m",
            self.rendezvous_arrival_radius_m,
            0.1,
            100.0,
        );
        c.in_range(
            "rendezvous_timeout_s",
            self.rendezvous_timeout_s,
            1.0,
            600.0,
        );
        c.in_range("telemetry_hold_s", self.telemetry_hold_s, 0.1, 60.0);
        c.positive("ready_timeout_s", self.ready_timeout_s);
        c.positive("liveness_timeout_s", self.liveness_timeout_s);
        c.positive("restart_backoff_s", self.restart_backoff_s);
        // Written so that NaN fails too.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(self.restart_backoff_max_s >= self.restart_backoff_s) {
            c.fail(
                "restart_backoff_max_s",
                format!(
                    "must be >= supervisor.restart_backoff_s = {} (got {})",
                    self.restart_backoff_s, self.restart_backoff_max_s
                ),
            );
        }
    }
}

/// How old an input may be before a consumer treats its stream as dead (stale samples are
/// rejected and counted, and nothing is computed from them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InputLimits {
    /// FollowerState, s, > 0. Default 0.05 (10 periods at 200 Hz).
    pub follower_state_max_age_s: f64,
    /// CarrierEstimate, s, > 0. Default 0.1 (10 periods at 100 Hz).
    pub carrier_estimate_max_age_s: f64,
    /// VelocityReference, s, > 0. Default 0.1 (5 periods at 50 Hz).
    pub velocity_reference_max_age_s: f64,
    /// CarrierTelemetry (its time of validity → arrival: the Carrier link's latency), s, in
    /// [1e-3, 10]. Default 1.0 (5× the 0.2 s of a GNSS-grade telemetry). The estimator's
    /// `telemetry.max_age_s` applies too.
    pub carrier_telemetry_max_age_s: f64,
    /// MarkerMeasurement (capture → arrival), s, > 0. Default 0.5.
    pub marker_max_age_s: f64,
    /// SupervisorCommand, s, > 0. Default 0.25 (5 periods at 20 Hz).
    pub supervisor_command_max_age_s: f64,
    /// AutopilotStatus, s, > 0. Default 0.5.
    pub autopilot_status_max_age_s: f64,
}

impl Default for InputLimits {
    fn default() -> Self {
        Self {
            follower_state_max_age_s: 0.05,
            carrier_estimate_max_age_s: 0.1,
            velocity_reference_max_age_s: 0.1,
            marker_max_age_s: 0.5,
            carrier_telemetry_max_age_s: 1.0,
            supervisor_command_max_age_s: 0.25,
            autopilot_status_max_age_s: 0.5,
        }
    }
}

impl InputLimits {
    fn validate(&self, c: &mut Checker) {
        c.in_range(
            "follower_state_max_age_s",
            self.follower_state_max_age_s,
            1e-3,
            10.0,
        );
        c.in_range(
            "carrier_telemetry_max_age_s",
            self.carrier_telemetry_max_age_s,
            1e-3,
            10.0,
        );
        c.in_range(
            "carrier_estimate_max_age_s",
            self.carrier_estimate_max_age_s,
            1e-3,
            10.0,
        );
        c.in_range(
            "velocity_reference_max_age_s",
            self.velocity_reference_max_age_s,
            1e-3,
            10.0,
        );
        c.in_range("marker_max_age_s", self.marker_max_age_s, 1e-3, 10.0);
        c.in_range(
            "supervisor_command_max_age_s",
            self.supervisor_command_max_age_s,
            1e-3,
            10.0,
        );
        c.in_range(
            "autopilot_status_max_age_s",
            self.autopilot_status_max_age_s,
            1e-3,
            10.0,
        );
    }

    /// Seconds → nanoseconds.
    pub fn ns(seconds: f64) -> u64 {
        (seconds * 1e9) as u64
    }
}

/// The simulated autopilot of SITL (the `sim` process): a PX4-like MAVLink endpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SitlParams {
    /// Where the simulated autopilot sends (it talks first, as PX4 does to its onboard link):
    /// `udpout:HOST:PORT`, the bridge's `mavlink.endpoint` being `udpin:HOST:PORT`.
    pub endpoint: String,
    /// Rate of the state streams (ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY), Hz,
    /// in [10, 1000]. Default 200.
    pub state_rate_hz: f64,
    /// HEARTBEAT rate, Hz. Default 1.
    pub heartbeat_hz: f64,
    /// Rate of GroundTruth on iceoryx2, Hz. Default 200.
    pub ground_truth_rate_hz: f64,
    /// Offboard engages only after setpoints faster than this for `offboard_min_stream_s`, Hz.
    /// Default 2 (PX4).
    pub offboard_min_rate_hz: f64,
    /// s. Default 1 (PX4).
    pub offboard_min_stream_s: f64,
    /// No setpoint for this long in offboard → failsafe to position hold, s. Default 1
    /// (PX4's COM_OF_LOSS_T).
    pub setpoint_loss_timeout_s: f64,
    /// Normalised thrust that hovers the simulated airframe, (0, 1). Default 0.5.
    pub hover_thrust: f64,
    /// Run the flight chain and the simulated autopilot with the graph's SCHED_FIFO priorities
    /// (`graph::ProcessSpec::realtime_priority`, as the optional systemd drop-ins do on the
    /// vehicle), so the renderer and other normal processes cannot delay a command. Needs root
    /// or CAP_SYS_NICE; without it the flight runs normally scheduled and the report's
    /// `realtime` says so. Default true.
    pub realtime: bool,
}

impl Default for SitlParams {
    fn default() -> Self {
        Self {
            endpoint: "udpout:127.0.0.1:14540".to_string(),
            state_rate_hz: 200.0,
            heartbeat_hz: 1.0,
            ground_truth_rate_hz: 200.0,
            offboard_min_rate_hz: 2.0,
            offboard_min_stream_s: 1.0,
            setpoint_loss_timeout_s: 1.0,
            hover_thrust: 0.5,
            realtime: true,
        }
    }
}

impl SitlParams {
    fn validate(&self, c: &mut Checker) {
        if !(self.endpoint.starts_with("udpout:") || self.endpoint.starts_with("udpin:")) {
            c.fail(
                "endpoint",
                format!(
                    "must be udpout:HOST:PORT or udpin:HOST:PORT (got {:?})",
                    self.endpoint
                ),
            );
        }
        c.in_range("state_rate_hz", self.state_rate_hz, 10.0, 1000.0);
        c.in_range("heartbeat_hz", self.heartbeat_hz, 0.1, 50.0);
        c.in_range(
            "ground_truth_rate_hz",
            self.ground_truth_rate_hz,
            10.0,
            1000.0,
        );
        c.positive("offboard_min_rate_hz", self.offboard_min_rate_hz);
        c.positive("offboard_min_stream_s", self.offboard_min_stream_s);
        c.positive("setpoint_loss_timeout_s", self.setpoint_loss_timeout_s);
        c.in_range("hover_thrust", self.hover_thrust, 0.05, 0.95);
    }
}

/// The flight recorder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecorderParams {
    /// Folder of the flight logs (one MCAP file per flight). Default `runs` (relative to the
    /// working directory; `/var/lib/remora/flights` on the vehicle).
    pub directory: PathBuf,
    /// Camera images written to the log's `/camera/image` channel (JPEG), Hz, in [0, 30];
    /// 0 = no images. Frames are decimated to this rate. Default 5.
    pub image_rate_hz: f64,
}

impl Default for RecorderParams {
    fn default() -> Self {
        Self {
            directory: PathBuf::from("runs"),
            image_rate_hz: 5.0,
        }
    }
}

impl RecorderParams {
    fn validate(&self, c: &mut Checker) {
        c.in_range("image_rate_hz", self.image_rate_hz, 0.0, 30.0);
    }
}

/// `[viewer]`: the live Foxglove WebSocket view (`remora-viewer`, not started by default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewerParams {
    /// Address the Foxglove WebSocket server binds, `HOST:PORT` (an IP address, not a name).
    /// Default `127.0.0.1:8765`: this host only. Any other address exposes the live flight
    /// to that network, with no authentication: the integrator's explicit choice.
    pub listen: String,
    /// Camera images sent on `/camera/image` (JPEG), Hz, in [0, 30]; 0 = none. Default 5.
    pub image_rate_hz: f64,
}

impl Default for ViewerParams {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:8765".into(),
            image_rate_hz: 5.0,
        }
    }
}

impl ViewerParams {
    fn validate(&self, c: &mut Checker) {
        if self.listen.parse::<std::net::SocketAddr>().is_err() {
            c.fail(
                "listen",
                format!(
                    "must be IP:PORT, e.g. \"127.0.0.1:8765\" (got {:?})",
                    self.listen
                ),
            );
        }
        c.in_range("image_rate_hz", self.image_rate_hz, 0.0, 30.0);
    }
}

/// The whole graph's configuration. Every section defaults to the paper's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub vehicle: VehicleConfig,
    /// Carrier estimator (paper §IV).
    pub estimator: EstimatorParams,
    /// Position layer and landing logic (paper §III-A).
    pub guidance: GuidanceParams,
    /// Velocity and attitude layers (paper §III-B, §III-C).
    pub control: ControlParams,
    /// The MAVLink bridge.
    pub mavlink: MavlinkParams,
    /// Supervisor and failsafes.
    pub supervisor: SupervisorParams,
    /// Freshness limits of every consumer's inputs.
    pub inputs: InputLimits,
    /// The simulated autopilot (SITL only).
    pub sitl: SitlParams,
    /// The flight recorder.
    pub recorder: RecorderParams,
    /// The live Foxglove view.
    pub viewer: ViewerParams,
    /// The vision process and the SITL render camera.
    pub vision: crate::vision::VisionConfig,
}

/// A configuration that cannot be used: where and why.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{origin}: invalid TOML: {message}")]
    Syntax { origin: String, message: String },
    /// A key that does not exist or a value of the wrong type, named by its dotted path.
    #[error("{origin}: {key}: {message}")]
    Key {
        origin: String,
        key: String,
        message: String,
    },
    /// Values of the right type outside their allowed range (every one found).
    #[error("{origin}: invalid values:\n{values}")]
    Values {
        origin: String,
        values: InvalidValues,
    },
}

impl Config {
    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        toml_file::load(path, Self::from_toml_str)
    }

    /// Parses and validates a configuration; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        Self::from_table(toml_file::parse_table(text, origin)?, origin)
    }

    /// Builds and validates a configuration from an already parsed TOML table.
    pub fn from_table(table: toml::Table, origin: &str) -> Result<Self, ConfigError> {
        toml_file::deserialize_valid(table, origin, Self::validate)
    }

    /// This configuration with `overrides` merged over it (tables merged key by key, other values
    /// replaced), then validated as a whole.
    pub fn with_overrides(
        &self,
        overrides: &toml::Table,
        origin: &str,
    ) -> Result<Self, ConfigError> {
        let mut base = toml::Table::try_from(self).expect("a Config always serialises to TOML");
        merge(&mut base, overrides);
        Self::from_table(base, origin)
    }

    /// Checks every value; returns all the invalid ones.
    pub fn validate(&self) -> Result<(), InvalidValues> {
        let mut c = Checker::new();
        c.section("vehicle", |s| self.vehicle.validate(s));
        c.section("estimator", |s| self.estimator.validate(s));
        c.section("guidance", |s| self.guidance.validate(s));
        c.section("control", |s| self.control.validate(s));
        c.section("mavlink", |s| self.mavlink.validate(s));
        c.section("supervisor", |s| self.supervisor.validate(s));
        c.section("inputs", |s| self.inputs.validate(s));
        c.section("sitl", |s| self.sitl.validate(s));
        c.section("recorder", |s| self.recorder.validate(s));
        c.section("viewer", |s| self.viewer.validate(s));
        c.section("vision", |s| self.vision.validate(s));
        c.finish()
    }

    /// The configuration as TOML text (all values, defaults included).
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("a Config always serialises to TOML")
    }
}

/// Deep merge of TOML tables: `over` wins, tables merge recursively.
pub(crate) fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (key, value) in over {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let config = Config::default();
        config.validate().unwrap();
        let back = Config::from_toml_str(&config.to_toml_string(), "round-trip").unwrap();
        assert_eq!(back, config);
    }

    #[test]
    fn an_empty_file_is_the_defaults() {
        assert_eq!(
            Config::from_toml_str("", "empty").unwrap(),
            Config::default()
        );
    }

    #[test]
    fn unknown_key_is_named_with_its_path() {
        let err = Config::from_toml_str("[guidance]\nr_mm = 0.1\n", "test.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("test.toml"), "{text}");
        assert!(text.contains("r_mm"), "{text}");
        assert!(matches!(err, ConfigError::Key { .. }), "{err:?}");
    }

    #[test]
    fn wrong_type_is_named_with_its_path() {
        let err = Config::from_toml_str("[guidance]\nk3 = \"fast\"\n", "t").unwrap_err();
        match err {
            ConfigError::Key { key, .. } => assert_eq!(key, "guidance.k3"),
            other => panic!("expected a key error, got {other:?}"),
        }
    }

    #[test]
    fn out_of_range_values_are_all_reported_with_key_and_range() {
        let text =
            "[guidance]\nk3 = -1.0\nr_m = 0.2\nr_t = 0.1\n[vehicle]\nnamespace = \"Bad Name\"\n";
        let err = Config::from_toml_str(text, "t").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("guidance.k3: must be"), "{msg}");
        assert!(
            msg.contains("guidance.r_m: must be < guidance.r_t"),
            "{msg}"
        );
        assert!(msg.contains("vehicle.namespace"), "{msg}");
    }

    #[test]
    fn overrides_merge_and_are_validated() {
        let base = Config::default();
        let over: toml::Table = "[guidance]\nr_m = 0.05\nr_t = 0.08\n".parse().unwrap();
        let merged = base.with_overrides(&over, "scenario").unwrap();
        assert_eq!(merged.guidance.r_m, 0.05);
        assert_eq!(merged.guidance.k_perp, base.guidance.k_perp);
        let bad: toml::Table = "[guidance]\nr_m = 0.5\n".parse().unwrap();
        let msg = base
            .with_overrides(&bad, "scenario")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("guidance.r_m"), "{msg}");
    }
}
