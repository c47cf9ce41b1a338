//! Scenario files: one simulated flight (or a Monte Carlo campaign of it) — the Carrier's
//! trajectory, the Follower's start, wind, the camera, the state source, the velocity controller,
//! the seed, and `[config]` overrides of the graph's configuration.
//!
//! Keys a trajectory needs must be given (no silent default for a geometry); keys documented for
//! other trajectories are accepted and unused, so the documented block can be copied whole.

use crate::config::{Config, ConfigError};
use crate::toml_file;
use remora_control::VelocityController;
use remora_core::check::{Checker, InvalidValues};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Where the Carrier state used by guidance comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StateSource {
    /// Camera measurements fused by the Carrier estimator (the paper's §V-D flights).
    Vision,
    /// The true Carrier state, as the motion-capture runs of the paper's Table II.
    Mocap,
}

/// The shape of the Carrier's path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrajectoryKind {
    Hover,
    Line,
    Circle,
    Lemniscate,
    Waypoints,
}

/// `[carrier]`: trajectory and deck.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarrierSpec {
    pub trajectory: TrajectoryKind,
    /// m, ENU: centre of a hover, circle or lemniscate.
    pub center: Option<[f64; 3]>,
    /// m: circle radius; lemniscate half-width.
    pub radius: Option<f64>,
    /// rad/s: angular rate along a circle or lemniscate (counter-clockwise positive).
    pub omega: Option<f64>,
    /// rad: initial phase of a circle (0 = [c_x + r, c_y, c_z], counter-clockwise). Default 0.
    #[serde(default)]
    pub phase: f64,
    /// m, ENU: start of a line.
    pub start: Option<[f64; 3]>,
    /// m/s, ENU: velocity along a line.
    pub velocity: Option<[f64; 3]>,
    /// m, ENU: corners of a waypoint polyline (at least 2).
    pub points: Option<Vec<[f64; 3]>>,
    /// m/s: speed along the waypoints.
    pub speed: Option<f64>,
    /// m: radius of the landing deck (a disk centred on the Carrier position).
    pub deck_radius: f64,
    /// deg: amplitude of the deck's roll/pitch wobble. Default: the world model's.
    pub wobble_deg: Option<f64>,
    /// `[carrier.telemetry]`: the Carrier's own telemetry (GNSS grade) on the link; absent =
    /// none. Keys `rate_hz`, `latency_s`, `position_std_m`, `bias_m = [x, y, z]`,
    /// `velocity_std_m_s`, `dropout_prob` (remora_sim::telemetry::TelemetryParams; each
    /// defaults to 5 Hz, 0.2 s, 1 m, [0, 0, 0], 0.1 m/s, 0).
    pub telemetry: Option<remora_sim::telemetry::TelemetryParams>,
}

/// `[follower]`: initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FollowerSpec {
    /// m, ENU: initial position (at rest, level).
    pub position: [f64; 3],
    /// rad, ENU: initial yaw (0 = facing east). Default 0.
    #[serde(default)]
    pub yaw: f64,
}

/// `[wind]`: disturbance acting on the Follower.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindSpec {
    /// m/s², ENU: constant disturbance acceleration.
    pub mean: [f64; 3],
    /// m/s²: standard deviation of the gusts (an Ornstein–Uhlenbeck acceleration per axis).
    pub gust_std: f64,
    /// s: correlation time of the gusts.
    pub gust_tau_s: f64,
}

impl Default for WindSpec {
    fn default() -> Self {
        Self {
            mean: [0.0; 3],
            gust_std: 0.0,
            gust_tau_s: 1.0,
        }
    }
}

/// Which camera the simulation uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CameraKind {
    /// The statistical measurement model (rate, latency, bias, noise, dropouts, field of view).
    #[default]
    Measurement,
    /// Rendered pixels and the real ArUco detector (SITL only).
    Render,
}

/// `[camera]`: every value not given is the camera model's default (a QVGA camera with remora's
/// detector's bias and noise; the paper's Table I is `remora_sim::CameraModelParams::table_one`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSpec {
    pub model: CameraKind,
    /// px: [width, height].
    pub resolution: Option<[u32; 2]>,
    /// Hz: measurement (detection) rate.
    pub rate_hz: Option<f64>,
    /// s: capture → measurement available.
    pub latency_s: Option<f64>,
    /// Probability that a measurement is lost.
    pub dropout_prob: Option<f64>,
    /// deg: horizontal field of view.
    pub fov_deg: Option<f64>,
    /// m, per ENU axis: standard deviation of the measured relative position.
    pub noise_std: Option<[f64; 3]>,
    /// m, per ENU axis: bias of the measured relative position.
    pub bias: Option<[f64; 3]>,
    /// m: side of the ArUco marker.
    pub marker_size_m: Option<f64>,
    /// m: side of a smaller marker nested at the centre (close range, Remark 9); 0 = none.
    pub inner_marker_size_m: Option<f64>,
}

/// What a fault does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// SIGKILL `process` at `at_s` (the supervisor restarts it).
    Kill,
    /// The camera sees no marker from `at_s` for `duration_s`.
    MarkerLoss,
    /// `process` stops producing for `duration_s` without dying (SIGSTOP, then SIGCONT).
    Stall,
    /// The autopilot link drops from `at_s` for `duration_s`.
    LinkLoss,
    /// The Carrier's telemetry (`[carrier.telemetry]`) stops from `at_s` for `duration_s`
    /// (lockstep and SITL: fixes valid inside the interval are not sent).
    TelemetryLoss,
}

/// `[[faults]]`: one injected fault. Times are from the start of the landing (t = 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    pub kind: FaultKind,
    /// For `kill` and `stall`: "estimator" | "guidance" | "control" | "mavlink" | "vision" |
    /// "recorder".
    pub process: Option<String>,
    /// s after the landing start.
    pub at_s: f64,
    /// s; for `marker_loss`, `stall`, `link_loss`. A marker loss may be permanent:
    /// `duration_s = inf` is not TOML, so give a duration longer than the scenario.
    pub duration_s: Option<f64>,
}

impl Fault {
    fn validate(&self, c: &mut Checker) {
        c.non_negative("at_s", self.at_s);
        let needs_process = matches!(self.kind, FaultKind::Kill | FaultKind::Stall);
        match (&self.process, needs_process) {
            (Some(p), true) if !crate::graph::fault_processes().contains(&p.as_str()) => c.fail(
                "process",
                format!(
                    "must be one of {:?} (got {p:?})",
                    crate::graph::fault_processes()
                ),
            ),
            (None, true) => c.fail("process", "is required for this kind of fault"),
            (Some(_), false) => c.fail(
                "process",
                "is only allowed for kind = \"kill\" or \"stall\"",
            ),
            _ => {}
        }
        match (self.duration_s, self.kind) {
            (
                None,
                FaultKind::MarkerLoss
                | FaultKind::Stall
                | FaultKind::LinkLoss
                | FaultKind::TelemetryLoss,
            ) => c.fail("duration_s", "is required for this kind of fault"),
            (Some(d), _) => c.positive("duration_s", d),
            _ => {}
        }
    }

    /// True while the fault is active at `t_s` (a kill is an instant).
    pub fn active_at(&self, t_s: f64) -> bool {
        t_s >= self.at_s && t_s < self.at_s + self.duration_s.unwrap_or(0.0)
    }
}

/// One scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    /// Seed of the first run; run k of a campaign uses seed + k.
    pub seed: u64,
    /// s: simulated time limit; not landed by then is a timeout.
    pub duration_s: f64,
    pub state_source: StateSource,
    pub velocity_controller: VelocityController,
    pub carrier: CarrierSpec,
    pub follower: FollowerSpec,
    #[serde(default)]
    pub wind: WindSpec,
    #[serde(default)]
    pub camera: CameraSpec,
    /// Faults to inject.
    #[serde(default)]
    pub faults: Vec<Fault>,
    /// Overrides of the graph configuration, merged over it (same keys as the config file).
    #[serde(default)]
    pub config: toml::Table,
}

/// A scenario that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The scenario file itself: unreadable, not TOML, a bad key, values out of range.
    #[error(transparent)]
    File(#[from] ConfigError),
    #[error("{origin}: [config] overrides: {source}")]
    Config { origin: String, source: ConfigError },
}

impl Scenario {
    /// Reads and validates a scenario file (its `[config]` overrides included, against the
    /// default configuration).
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        toml_file::load(path, Self::from_toml_str)
    }

    /// Parses and validates a scenario; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let table = toml_file::parse_table(text, origin)?;
        let scenario: Scenario = toml_file::deserialize_valid(table, origin, Self::validate)?;
        scenario.config_over(&Config::default(), origin)?;
        Ok(scenario)
    }

    /// The configuration this scenario flies with: `base` with the `[config]` overrides, and the
    /// scenario's `velocity_controller` (which wins over `control.velocity_controller`).
    pub fn config_over(&self, base: &Config, origin: &str) -> Result<Config, ScenarioError> {
        let mut config = base
            .with_overrides(&self.config, origin)
            .map_err(|source| ScenarioError::Config {
                origin: origin.to_string(),
                source,
            })?;
        config.control.velocity_controller = self.velocity_controller;
        Ok(config)
    }

    /// Checks every value; returns all the invalid ones.
    pub fn validate(&self) -> Result<(), InvalidValues> {
        let mut c = Checker::new();
        if self.name.trim().is_empty() {
            c.fail("name", "must not be empty");
        }
        c.positive("duration_s", self.duration_s);
        c.section("carrier", |s| self.carrier.validate(s));
        let mut carrier_alone = Checker::new();
        self.carrier.validate(&mut carrier_alone);
        if carrier_alone.finish().is_ok() && self.duration_s.is_finite() && self.duration_s > 0.0 {
            c.section("carrier", |s| self.check_deck_above_ground(s));
        }
        c.section("follower", |s| {
            s.finite("position", &self.follower.position)
        });
        c.section("follower", |s| s.finite("yaw", &[self.follower.yaw]));
        c.section("wind", |s| {
            s.finite("mean", &self.wind.mean);
            s.non_negative("gust_std", self.wind.gust_std);
            s.positive("gust_tau_s", self.wind.gust_tau_s);
        });
        c.section("camera", |s| self.camera.validate(s));
        for (i, f) in self.faults.iter().enumerate() {
            c.section(&format!("faults[{i}]"), |s| f.validate(s));
        }
        c.finish()
    }
}

impl Scenario {
    /// The deck may not dip below the ground plane z = 0 at any time of the run (a deck at
    /// ground level, like ArduPilot's ship, is flat: `wobble_deg = 0`). The Follower would
    /// otherwise hit the ground through the deck's lowered rim and count as crashed.
    fn check_deck_above_ground(&self, c: &mut Checker) {
        let carrier = remora_sim::Carrier::new(&self.world_params().carrier);
        const STEP_S: f64 = 0.02;
        let steps = (self.duration_s / STEP_S).ceil() as usize;
        let lowest = (0..=steps)
            .map(|k| {
                let t = (k as f64 * STEP_S).min(self.duration_s);
                (t, carrier.lowest_deck_point_m(t))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((t, z)) = lowest.filter(|(_, z)| *z < 0.0) {
            c.fail(
                "center",
                format!(
                    "the deck dips {:.3} m below the ground plane (z = 0) at t = {t:.2} s: \
                     raise the Carrier or lower wobble_deg (a deck at ground level needs \
                     wobble_deg = 0)",
                    -z
                ),
            );
        }
    }
}

fn required<'a, T>(c: &mut Checker, key: &str, value: &'a Option<T>, kind: &str) -> Option<&'a T> {
    if value.is_none() {
        c.fail(key, format!("is required for trajectory = \"{kind}\""));
    }
    value.as_ref()
}

impl CarrierSpec {
    fn validate(&self, c: &mut Checker) {
        c.positive("deck_radius", self.deck_radius);
        c.finite("phase", &[self.phase]);
        if let Some(w) = self.wobble_deg {
            c.in_range("wobble_deg", w, 0.0, 15.0);
        }
        if let Some(t) = &self.telemetry {
            c.section("telemetry", |s| t.validate(s));
        }
        let kind = format!("{:?}", self.trajectory).to_lowercase();
        match self.trajectory {
            TrajectoryKind::Hover => {
                if let Some(p) = required(c, "center", &self.center, &kind) {
                    c.finite("center", p);
                }
            }
            TrajectoryKind::Line => {
                if let Some(p) = required(c, "start", &self.start, &kind) {
                    c.finite("start", p);
                }
                if let Some(v) = required(c, "velocity", &self.velocity, &kind) {
                    c.finite("velocity", v);
                }
            }
            TrajectoryKind::Circle | TrajectoryKind::Lemniscate => {
                if let Some(p) = required(c, "center", &self.center, &kind) {
                    c.finite("center", p);
                }
                if let Some(r) = required(c, "radius", &self.radius, &kind) {
                    c.positive("radius", *r);
                }
                if let Some(w) = required(c, "omega", &self.omega, &kind) {
                    c.in_range("omega", *w, -5.0, 5.0);
                }
            }
            TrajectoryKind::Waypoints => {
                if let Some(points) = required(c, "points", &self.points, &kind) {
                    if points.len() < 2 {
                        c.fail(
                            "points",
                            format!("needs at least 2 points (got {})", points.len()),
                        );
                    }
                    for p in points {
                        c.finite("points", p);
                    }
                }
                if let Some(s) = required(c, "speed", &self.speed, &kind) {
                    c.positive("speed", *s);
                }
            }
        }
    }
}

impl CameraSpec {
    fn validate(&self, c: &mut Checker) {
        if let Some([w, h]) = self.resolution
            && (!(16..=8192).contains(&w) || !(16..=8192).contains(&h))
        {
            c.fail(
                "resolution",
                format!("each side must be in [16, 8192] px (got [{w}, {h}])"),
            );
        }
        if let Some(v) = self.rate_hz {
            c.in_range("rate_hz", v, 0.1, 1000.0);
        }
        if let Some(v) = self.latency_s {
            c.in_range("latency_s", v, 0.0, 1.0);
        }
        if let Some(v) = self.dropout_prob {
            c.in_range("dropout_prob", v, 0.0, 1.0);
        }
        if let Some(v) = self.fov_deg {
            c.in_range("fov_deg", v, 1.0, 179.0);
        }
        if let Some(v) = self.noise_std {
            for x in v {
                c.in_range("noise_std", x, 0.0, 10.0);
            }
        }
        if let Some(v) = self.bias {
            c.finite("bias", &v);
        }
        if let Some(v) = self.marker_size_m {
            c.positive("marker_size_m", v);
        }
        if let Some(v) = self.inner_marker_size_m {
            let outer = self
                .marker_size_m
                .unwrap_or(remora_sim::CameraModelParams::default().marker_size_m);
            if !(v >= 0.0 && v < outer) {
                c.fail(
                    "inner_marker_size_m",
                    format!("must be in [0, marker_size_m = {outer}) (got {v})"),
                );
            }
        }
    }
}

impl Scenario {
    /// The world model's parameters for this scenario (the physics rate and the Follower's
    /// airframe are the world model's defaults: a 1 kg, thrust-to-weight 2 multirotor).
    pub fn world_params(&self) -> remora_sim::WorldParams {
        use remora_sim::CarrierTrajectory as T;
        let c = &self.carrier;
        let center = c.center.unwrap_or_default();
        let trajectory = match c.trajectory {
            TrajectoryKind::Hover => T::Hover { center },
            TrajectoryKind::Line => T::Line {
                start: c.start.unwrap_or_default(),
                velocity: c.velocity.unwrap_or_default(),
            },
            TrajectoryKind::Circle => T::Circle {
                center,
                radius: c.radius.unwrap_or_default(),
                omega: c.omega.unwrap_or_default(),
                phase: c.phase,
            },
            TrajectoryKind::Lemniscate => T::Lemniscate {
                center,
                half_width: c.radius.unwrap_or_default(),
                omega: c.omega.unwrap_or_default(),
            },
            TrajectoryKind::Waypoints => T::Waypoints {
                points: c.points.clone().unwrap_or_default(),
                speed: c.speed.unwrap_or_default(),
                smoothing_s: 1.0,
            },
        };
        let mut carrier = remora_sim::CarrierParams {
            trajectory,
            deck_radius_m: c.deck_radius,
            ..Default::default()
        };
        if let Some(w) = c.wobble_deg {
            carrier.wobble.roll_amplitude_rad = w.to_radians();
            carrier.wobble.pitch_amplitude_rad = w.to_radians();
        }
        let wind = remora_sim::WindParams {
            mean_m_s2: self.wind.mean,
            gust_std_m_s2: [self.wind.gust_std; 3],
            gust_time_constant_s: self.wind.gust_tau_s,
        };
        remora_sim::WorldParams {
            carrier,
            wind,
            ..Default::default()
        }
    }

    /// The camera measurement model's parameters: the scenario's `[camera]` values over the
    /// model's defaults, mounted as `estimator` assumes (a calibrated camera).
    pub fn camera_params(
        &self,
        estimator: &remora_estimator::EstimatorParams,
    ) -> remora_sim::CameraModelParams {
        let d = remora_sim::CameraModelParams::default();
        let s = &self.camera;
        remora_sim::CameraModelParams {
            resolution_px: s.resolution.unwrap_or(d.resolution_px),
            horizontal_fov_deg: s.fov_deg.unwrap_or(d.horizontal_fov_deg),
            rate_hz: s.rate_hz.unwrap_or(d.rate_hz),
            latency_s: s.latency_s.unwrap_or(d.latency_s),
            dropout_prob: s.dropout_prob.unwrap_or(d.dropout_prob),
            bias_enu_m: s.bias.unwrap_or(d.bias_enu_m),
            noise_std_enu_m: s.noise_std.unwrap_or(d.noise_std_enu_m),
            marker_size_m: s.marker_size_m.unwrap_or(d.marker_size_m),
            inner_marker_size_m: s.inner_marker_size_m.unwrap_or(d.inner_marker_size_m),
            mount: remora_sim::CameraMount {
                rotation_body_to_camera: estimator.camera_rotation_body,
                offset_body_m: estimator.camera_offset_body_m,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC_EXAMPLE: &str = r#"
name = "paper-circle-025-vision"
seed = 1
duration_s = 40.0
state_source = "vision"
velocity_controller = "adaptive"
[carrier]
trajectory = "circle"
center = [0.0, 0.0, 1.0]
radius = 1.0
omega = 0.25
start = [0.0, 0.0, 1.0]
velocity = [0.4, 0.0, 0.0]
points = [[0,0,1],[2,0,1]]
speed = 0.5
deck_radius = 0.25
[follower]
position = [0.0, 0.75, 2.5]
[wind]
mean = [0.0, 0.0, 0.0]
gust_std = 0.0
[camera]
resolution = [320, 240]
rate_hz = 30.0
latency_s = 0.03
dropout_prob = 0.0
"#;

    #[test]
    fn the_documented_example_loads() {
        let s = Scenario::from_toml_str(DOC_EXAMPLE, "doc").unwrap();
        assert_eq!(s.carrier.trajectory, TrajectoryKind::Circle);
        assert_eq!(s.state_source, StateSource::Vision);
        assert_eq!(s.camera.rate_hz, Some(30.0));
    }

    #[test]
    fn unknown_key_is_refused_with_its_path() {
        let text = DOC_EXAMPLE.replace("radius = 1.0", "radius = 1.0\nradious = 2.0");
        let err = Scenario::from_toml_str(&text, "s.toml").unwrap_err();
        match &err {
            ScenarioError::File(ConfigError::Key { key, message, .. }) => {
                assert!(key.starts_with("carrier"), "{key}");
                assert!(message.contains("radious"), "{message}");
            }
            other => panic!("expected a key error, got {other:?}"),
        }
    }

    #[test]
    fn missing_geometry_is_named() {
        let text = DOC_EXAMPLE.replace("omega = 0.25\n", "");
        let msg = Scenario::from_toml_str(&text, "s").unwrap_err().to_string();
        assert!(
            msg.contains("carrier.omega: is required for trajectory = \"circle\""),
            "{msg}"
        );
    }

    #[test]
    fn bad_values_are_all_named_with_range() {
        let text = DOC_EXAMPLE
            .replace("dropout_prob = 0.0", "dropout_prob = 1.5")
            .replace("deck_radius = 0.25", "deck_radius = -0.25");
        let msg = Scenario::from_toml_str(&text, "s").unwrap_err().to_string();
        assert!(
            msg.contains("camera.dropout_prob: must be in [0, 1] (got 1.5)"),
            "{msg}"
        );
        assert!(
            msg.contains("carrier.deck_radius: must be a finite number > 0"),
            "{msg}"
        );
    }

    #[test]
    fn carrier_telemetry_is_optional_and_checked_with_key_and_range() {
        let s = Scenario::from_toml_str(DOC_EXAMPLE, "s").unwrap();
        assert!(s.carrier.telemetry.is_none());
        let text = DOC_EXAMPLE.replace(
            "[follower]",
            "[carrier.telemetry]\nrate_hz = 5.0\nbias_m = [1.0, -1.5, 0.3]\n[follower]",
        );
        let s = Scenario::from_toml_str(&text, "s").unwrap();
        let t = s.carrier.telemetry.unwrap();
        assert_eq!(t.bias_m, [1.0, -1.5, 0.3]);
        assert_eq!((t.latency_s, t.position_std_m), (0.2, 1.0));
        let bad = DOC_EXAMPLE.replace(
            "[follower]",
            "[carrier.telemetry]\nrate_hz = 500.0\nlatency_s = -0.1\ndropout_prob = 2.0\n[follower]",
        );
        let msg = Scenario::from_toml_str(&bad, "s").unwrap_err().to_string();
        for want in [
            "carrier.telemetry.rate_hz: must be in [0.1, 100] (got 500)",
            "carrier.telemetry.latency_s: must be in [0, 2] (got -0.1)",
            "carrier.telemetry.dropout_prob: must be in [0, 1] (got 2)",
        ] {
            assert!(msg.contains(want), "{want} not in {msg}");
        }
        let unknown =
            DOC_EXAMPLE.replace("[follower]", "[carrier.telemetry]\nrate = 5.0\n[follower]");
        let msg = Scenario::from_toml_str(&unknown, "s")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("rate"), "{msg}");
    }

    #[test]
    fn a_deck_that_dips_below_the_ground_is_refused() {
        // the example's circle lowered to the ground: its 2° wobble sinks the rim
        let on_ground = DOC_EXAMPLE.replace("center = [0.0, 0.0, 1.0]", "center = [0.0, 0.0, 0.0]");
        assert_ne!(on_ground, DOC_EXAMPLE);
        let msg = Scenario::from_toml_str(&on_ground, "s")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("carrier.center: the deck dips") && msg.contains("wobble_deg = 0"),
            "{msg}"
        );
        // a flat deck at ground level (ArduPilot's ship) is fine
        let flat = on_ground.replace("deck_radius = 0.25", "deck_radius = 0.25\nwobble_deg = 0.0");
        Scenario::from_toml_str(&flat, "s").unwrap();
    }

    #[test]
    fn faults_are_parsed_and_checked() {
        let text = format!(
            "{DOC_EXAMPLE}\n[[faults]]\nkind = \"kill\"\nprocess = \"control\"\nat_s = 4.0\n[[faults]]\nkind = \"marker_loss\"\nat_s = 3.0\nduration_s = 1.0\n"
        );
        let s = Scenario::from_toml_str(&text, "s").unwrap();
        assert_eq!(s.faults.len(), 2);
        assert!(s.faults[1].active_at(3.5) && !s.faults[1].active_at(4.0));
        let bad = format!(
            "{DOC_EXAMPLE}\n[[faults]]\nkind = \"kill\"\nprocess = \"camera\"\nat_s = 4.0\n[[faults]]\nkind = \"stall\"\nprocess = \"guidance\"\nat_s = 1.0\n"
        );
        let msg = Scenario::from_toml_str(&bad, "s").unwrap_err().to_string();
        assert!(msg.contains("faults[0].process: must be one of"), "{msg}");
        assert!(msg.contains("faults[1].duration_s: is required"), "{msg}");
    }

    #[test]
    fn config_overrides_are_checked_like_the_config() {
        let text = format!("{DOC_EXAMPLE}\n[config.guidance]\nr_m = 0.05\nr_t = 0.08\n");
        let s = Scenario::from_toml_str(&text, "s").unwrap();
        let config = s.config_over(&Config::default(), "s").unwrap();
        assert_eq!(config.guidance.r_t, 0.08);
        let bad = format!("{DOC_EXAMPLE}\n[config.guidance]\nrm = 0.05\n");
        let msg = Scenario::from_toml_str(&bad, "s").unwrap_err().to_string();
        assert!(msg.contains("guidance.rm") || msg.contains("rm"), "{msg}");
    }
}
