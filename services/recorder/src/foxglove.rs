//! Foxglove's well-known channels, derived from the graph's samples: what the flight log holds
//! beside the `remora.*` channels, and what `remora-viewer` serves live.
//!
//! | channel | schema | from | rate |
//! |---|---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | follower_state (world → `follower` → `camera`), ground_truth (world → `deck_truth`, world → `follower_truth`), carrier_estimate (world → `deck_estimate`) | [`TF_RATE_HZ`] |
//! | `/scene` | `foxglove.SceneUpdate` | deck disk and marker squares (truth and estimate), the approach cylinders r_m / r_t up to h_s, the commit disk (r_t at h_a), the predicted touchdown point | [`SCENE_RATE_HZ`] |
//! | `/camera/image` | `foxglove.CompressedImage` | camera_frame pixels, JPEG | `image_rate_hz` (0 = none) |
//! | `/camera/annotations` | `foxglove.ImageAnnotations` | marker: its four detected corners (an outline, the first corner ringed), the region it was found in (an orange outline), marker id, range z and reprojection error; without corners (a v2 log) the measured deck centre reprojected (ring and cross); "no marker" otherwise | every processed frame |
//! | `/events` | `foxglove.Log` | supervisor state, guidance phase, estimator status, autopilot and contact changes with their context; new publishers (restarts); sample losses and rejections (summarised once per second per topic) | on change |
//! | `/metrics` | `remora.FlightMetrics.v1` | ‖e⊥‖ true and estimated, phase, Carrier velocity estimate and truth, state_to_wire (max since the last message) | [`TF_RATE_HZ`] |
//!
//! Encoding: JSON messages, schema encoding `jsonschema`, schema names Foxglove's own
//! (`foxglove.FrameTransforms`, …), so Foxglove draws them as it draws its SDK's protobuf
//! channels; `bytes` fields (the image) are base64, times `{sec, nsec}` on this host's
//! CLOCK_MONOTONIC. The JSON Schemas shipped in each log ([`ChannelKind::schema`]) describe
//! exactly the fields written here. Frames: `world` is ENU, `follower` and `follower_truth`
//! FLU, `camera` OpenCV (x right, y down, z optical axis), the deck frames ENU-aligned at the
//! deck centre (`deck_truth` with the Carrier's attitude).
//!
//! The corners and the region are `MarkerMeasurement::corners_px` / `roi_px` as the detector
//! published them; without them the centre is reprojected from `position_camera_m` with the
//! pin-hole camera of `[vision] fov_deg` and the frame size.

use remora_config::Config;
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, CarrierStatus, CarrierTelemetry, Contact, FollowerState,
    FrameHeader, GroundTruth, GuidanceMode, MarkerMeasurement, PixelFormat, RateThrustCommand,
    SupervisorCommand, SupervisorState, VelocityReference,
};
use serde_json::{Value, json};
use std::collections::{BTreeMap, VecDeque};

/// Rate of `/tf` and `/metrics`, Hz (every Follower state beyond it is skipped).
pub const TF_RATE_HZ: f64 = 50.0;
/// Rate of `/scene`, Hz.
pub const SCENE_RATE_HZ: f64 = 10.0;
/// JPEG quality of `/camera/image`, 1..=100.
pub const JPEG_QUALITY: u8 = 80;
/// Period of the loss and rejection summaries on `/events`, ns.
pub const SUMMARY_PERIOD_NS: u64 = 1_000_000_000;

/// One Foxglove channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ChannelKind {
    Tf,
    Scene,
    Image,
    Annotations,
    Events,
    Metrics,
}

/// Every Foxglove channel, in the order they are added to a log or advertised.
pub const CHANNELS: [ChannelKind; 6] = [
    ChannelKind::Tf,
    ChannelKind::Scene,
    ChannelKind::Image,
    ChannelKind::Annotations,
    ChannelKind::Events,
    ChannelKind::Metrics,
];

impl ChannelKind {
    /// The channel's topic.
    pub fn topic(self) -> &'static str {
        match self {
            ChannelKind::Tf => "/tf",
            ChannelKind::Scene => "/scene",
            ChannelKind::Image => "/camera/image",
            ChannelKind::Annotations => "/camera/annotations",
            ChannelKind::Events => "/events",
            ChannelKind::Metrics => "/metrics",
        }
    }

    /// The schema name (Foxglove's well-known name, or remora's own for `/metrics`).
    pub fn schema_name(self) -> &'static str {
        match self {
            ChannelKind::Tf => "foxglove.FrameTransforms",
            ChannelKind::Scene => "foxglove.SceneUpdate",
            ChannelKind::Image => "foxglove.CompressedImage",
            ChannelKind::Annotations => "foxglove.ImageAnnotations",
            ChannelKind::Events => "foxglove.Log",
            ChannelKind::Metrics => "remora.FlightMetrics.v1",
        }
    }

    /// The JSON Schema (draft 2020-12) of the messages written on this channel.
    pub fn schema(self) -> Value {
        let body = match self {
            ChannelKind::Tf => object(&[(
                "transforms",
                array_of(object(&[
                    ("timestamp", time_schema()),
                    ("parent_frame_id", string()),
                    ("child_frame_id", string()),
                    ("translation", vector3()),
                    ("rotation", quaternion()),
                ])),
            )]),
            ChannelKind::Scene => object(&[
                ("deletions", json!({"type": "array", "maxItems": 0})),
                ("entities", array_of(scene_entity())),
            ]),
            ChannelKind::Image => object(&[
                ("timestamp", time_schema()),
                ("frame_id", string()),
                (
                    "data",
                    json!({"type": "string", "contentEncoding": "base64"}),
                ),
                ("format", json!({"type": "string", "enum": ["jpeg"]})),
            ]),
            ChannelKind::Annotations => object(&[
                (
                    "circles",
                    array_of(object(&[
                        ("timestamp", time_schema()),
                        ("position", point2()),
                        ("diameter", number()),
                        ("thickness", number()),
                        ("fill_color", color()),
                        ("outline_color", color()),
                    ])),
                ),
                (
                    "points",
                    array_of(object(&[
                        ("timestamp", time_schema()),
                        ("type", json!({"type": "integer", "enum": [0, 1, 2, 3, 4]})),
                        ("points", array_of(point2())),
                        ("outline_color", color()),
                        ("outline_colors", array_of(color())),
                        ("fill_color", color()),
                        ("thickness", number()),
                    ])),
                ),
                (
                    "texts",
                    array_of(object(&[
                        ("timestamp", time_schema()),
                        ("position", point2()),
                        ("text", string()),
                        ("font_size", number()),
                        ("text_color", color()),
                        ("background_color", color()),
                    ])),
                ),
            ]),
            ChannelKind::Events => object(&[
                ("timestamp", time_schema()),
                (
                    "level",
                    json!({"type": "integer", "enum": [0, 1, 2, 3, 4, 5],
                           "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"}),
                ),
                ("message", string()),
                ("name", string()),
                ("file", string()),
                ("line", json!({"type": "integer", "minimum": 0})),
            ]),
            ChannelKind::Metrics => {
                let mut m = object(&[
                    ("timestamp", time_schema()),
                    (
                        "phase",
                        json!({"type": "integer", "enum": [0, 1, 2],
                               "description": "guidance mode: 0 synchronize, 1 approach, 2 land"}),
                    ),
                    ("phase_name", string()),
                    (
                        "supervisor_state",
                        json!({"type": "integer", "minimum": 0, "maximum": 5}),
                    ),
                    (
                        "inplane_error_estimated_m",
                        json!({"type": "number", "minimum": 0,
                               "description": "‖e⊥‖ of guidance (Follower minus estimated deck), m"}),
                    ),
                    (
                        "inplane_error_true_m",
                        json!({"type": "number", "minimum": 0,
                               "description": "‖e⊥‖ from ground truth (SITL), m"}),
                    ),
                    ("carrier_velocity_estimate_m_s", vector3()),
                    ("carrier_velocity_true_m_s", vector3()),
                    (
                        "state_to_wire_ms",
                        json!({"type": "number", "minimum": 0,
                               "description": "largest Follower state → setpoint on the wire since the previous message, ms"}),
                    ),
                ]);
                // only the timestamp is always there: the rest appears once its input has
                m["required"] = json!(["timestamp"]);
                m
            }
        };
        let mut schema = body;
        schema["$schema"] = json!("https://json-schema.org/draft/2020-12/schema");
        schema["title"] = json!(self.schema_name());
        schema
    }
}

fn object(fields: &[(&str, Value)]) -> Value {
    let properties: serde_json::Map<String, Value> = fields
        .iter()
        .map(|(k, v)| ((*k).to_owned(), v.clone()))
        .collect();
    let required: Vec<&str> = fields.iter().map(|(k, _)| *k).collect();
    json!({"type": "object", "properties": properties, "required": required, "additionalProperties": false})
}
fn array_of(item: Value) -> Value {
    json!({"type": "array", "items": item})
}
fn number() -> Value {
    json!({"type": "number"})
}
fn string() -> Value {
    json!({"type": "string"})
}
fn time_schema() -> Value {
    object(&[
        ("sec", json!({"type": "integer", "minimum": 0})),
        (
            "nsec",
            json!({"type": "integer", "minimum": 0, "maximum": 999_999_999}),
        ),
    ])
}
fn vector3() -> Value {
    object(&[("x", number()), ("y", number()), ("z", number())])
}
fn point2() -> Value {
    object(&[("x", number()), ("y", number())])
}
fn quaternion() -> Value {
    object(&[
        ("x", number()),
        ("y", number()),
        ("z", number()),
        ("w", number()),
    ])
}
fn color() -> Value {
    object(&[
        ("r", number()),
        ("g", number()),
        ("b", number()),
        ("a", number()),
    ])
}
fn pose() -> Value {
    object(&[("position", vector3()), ("orientation", quaternion())])
}
fn scene_entity() -> Value {
    let shape = |extra: &[(&str, Value)]| {
        let mut f = vec![("pose", pose()), ("size", vector3()), ("color", color())];
        f.extend(extra.iter().cloned());
        array_of(object(&f))
    };
    object(&[
        ("timestamp", time_schema()),
        ("frame_id", string()),
        ("id", string()),
        ("lifetime", time_schema()),
        ("frame_locked", json!({"type": "boolean"})),
        ("metadata", json!({"type": "array", "maxItems": 0})),
        ("cubes", shape(&[])),
        ("spheres", shape(&[])),
        (
            "cylinders",
            shape(&[("bottom_scale", number()), ("top_scale", number())]),
        ),
        (
            "texts",
            array_of(object(&[
                ("pose", pose()),
                ("billboard", json!({"type": "boolean"})),
                ("font_size", number()),
                ("scale_invariant", json!({"type": "boolean"})),
                ("color", color()),
                ("text", string()),
            ])),
        ),
    ])
}

/// One message for a Foxglove channel: its JSON and its time (CLOCK_MONOTONIC ns).
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    pub channel: ChannelKind,
    /// The message's own timestamp (validity time of its content), ns.
    pub stamp_ns: u64,
    pub json: Vec<u8>,
}

/// The fixed facts the channels are drawn with, from the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneParams {
    /// C_bc, body (FLU) → camera (OpenCV), row-major.
    pub camera_rotation_body: [[f64; 3]; 3],
    /// Camera centre in the body frame, m.
    pub camera_offset_body_m: [f64; 3],
    /// Guidance r_m, r_t, h_a, m.
    pub r_m: f64,
    pub r_t: f64,
    pub h_a: f64,
    /// Horizontal field of view, rad (the pin-hole camera of the annotations).
    pub fov_rad: f64,
    /// Image size used before the first frame is seen, px.
    pub resolution: [u32; 2],
    /// Markers on the deck: (side m, centre offset m in the deck frame).
    pub markers: Vec<(f64, [f64; 2])>,
    /// Images per second on `/camera/image`; 0 = none.
    pub image_rate_hz: f64,
}

impl SceneParams {
    /// From the graph configuration; `image_rate_hz` is the recorder's or the viewer's.
    pub fn from_config(config: &Config, image_rate_hz: f64) -> Self {
        let v = &config.vision;
        let markers = match &v.markers {
            Some(list) => list.iter().map(|m| (m.size_m, m.offset_m)).collect(),
            None if v.layout == "nested" => vec![
                (v.marker_size_m, [0.0, 0.0]),
                (v.small_marker_size_m, [0.0, 0.0]),
            ],
            None => vec![(v.marker_size_m, [0.0, 0.0])],
        };
        Self {
            camera_rotation_body: config.estimator.camera_rotation_body,
            camera_offset_body_m: config.estimator.camera_offset_body_m,
            r_m: config.guidance.r_m,
            r_t: config.guidance.r_t,
            h_a: config.guidance.h_a,
            fov_rad: v.fov_deg.to_radians(),
            resolution: v.resolution,
            markers,
            image_rate_hz,
        }
    }
}

/// Turns the graph's samples into the Foxglove channels' messages. Pure: feed it what was
/// received, in order, with the receive time; it returns the messages to write or send.
#[derive(Debug)]
pub struct FoxgloveView {
    params: SceneParams,
    follower: Option<FollowerState>,
    truth: Option<GroundTruth>,
    estimate: Option<CarrierEstimate>,
    reference: Option<VelocityReference>,
    supervisor: Option<SupervisorCommand>,
    autopilot: Option<AutopilotStatus>,
    image_size: [u32; 2],
    next_tf_ns: Option<u64>,
    next_scene_ns: Option<u64>,
    next_image_ns: Option<u64>,
    /// Stamps of recent Follower states (what setpoints answer).
    state_stamps: VecDeque<u64>,
    state_to_wire_max_ns: Option<u64>,
    publishers: BTreeMap<&'static str, Vec<u128>>,
    /// Per topic: (lost, rejected, last reason) since the last summary.
    pending: BTreeMap<&'static str, (u64, u64, String)>,
    last_summary_ns: u64,
    estimator_rejected: Option<u64>,
}

/// Foxglove `Log` levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info = 2,
    Warning = 3,
    Error = 4,
}

fn time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}
fn v3(a: &[f64; 3]) -> Value {
    json!({"x": a[0], "y": a[1], "z": a[2]})
}
/// `[w, x, y, z]` → Foxglove's `{x, y, z, w}`.
fn q(a: &[f64; 4]) -> Value {
    json!({"x": a[1], "y": a[2], "z": a[3], "w": a[0]})
}
const IDENTITY: [f64; 4] = [1.0, 0.0, 0.0, 0.0];
fn rgba(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}
fn at(position: [f64; 3]) -> Value {
    json!({"position": v3(&position), "orientation": q(&IDENTITY)})
}
fn transform(ns: u64, parent: &str, child: &str, t: &[f64; 3], r: &[f64; 4]) -> Value {
    json!({"timestamp": time(ns), "parent_frame_id": parent, "child_frame_id": child,
           "translation": v3(t), "rotation": q(r)})
}
fn norm2(a: f64, b: f64) -> f64 {
    (a * a + b * b).sqrt()
}

/// The rotation matrix (row-major, rotating child vectors into the parent frame) as `[w, x, y, z]`.
pub fn quaternion_of(m: &[[f64; 3]; 3]) -> [f64; 4] {
    let r = remora_core::Mat3::from_fn(|i, j| m[i][j]);
    let rot = remora_core::nalgebra::Rotation3::from_matrix_unchecked(r);
    let uq = remora_core::Quat::from_rotation_matrix(&rot);
    let qq = uq.quaternion();
    [qq.w, qq.i, qq.j, qq.k]
}

fn mode_name(mode: u8) -> &'static str {
    match GuidanceMode::try_from(mode) {
        Ok(GuidanceMode::Synchronize) => "synchronize",
        Ok(GuidanceMode::Approach) => "approach",
        Ok(GuidanceMode::Land) => "land",
        Err(_) => "undefined",
    }
}
fn supervisor_name(state: u8) -> &'static str {
    match SupervisorState::try_from(state) {
        Ok(SupervisorState::Idle) => "idle",
        Ok(SupervisorState::Standby) => "standby",
        Ok(SupervisorState::Offboard) => "offboard",
        Ok(SupervisorState::Hold) => "hold",
        Ok(SupervisorState::Abort) => "abort",
        Ok(SupervisorState::HandBack) => "hand_back",
        Err(_) => "undefined",
    }
}
fn status_name(status: u8) -> &'static str {
    match CarrierStatus::try_from(status) {
        Ok(CarrierStatus::Initializing) => "initializing",
        Ok(CarrierStatus::Tracking) => "tracking",
        Ok(CarrierStatus::Coasting) => "coasting",
        Ok(CarrierStatus::Lost) => "lost",
        Ok(CarrierStatus::Telemetry) => "telemetry",
        Err(_) => "undefined",
    }
}

impl FoxgloveView {
    pub fn new(params: SceneParams) -> Self {
        let image_size = params.resolution;
        Self {
            params,
            follower: None,
            truth: None,
            estimate: None,
            reference: None,
            supervisor: None,
            autopilot: None,
            image_size,
            next_tf_ns: None,
            next_scene_ns: None,
            next_image_ns: None,
            state_stamps: VecDeque::with_capacity(64),
            state_to_wire_max_ns: None,
            publishers: BTreeMap::new(),
            pending: BTreeMap::new(),
            last_summary_ns: 0,
            estimator_rejected: None,
        }
    }

    /// The parameters drawn with.
    pub fn params(&self) -> &SceneParams {
        &self.params
    }

    fn log(out: &mut Vec<Output>, ns: u64, level: Level, name: &str, message: String) {
        let msg = json!({"timestamp": time(ns), "level": level as u8, "message": message,
                         "name": name, "file": "", "line": 0});
        out.push(Output {
            channel: ChannelKind::Events,
            stamp_ns: ns,
            json: msg.to_string().into_bytes(),
        });
    }

    /// A sample of `topic` from `publisher` was received at `received_ns` (valid or not):
    /// a publisher other than the first on a topic is reported once on `/events` (a
    /// restarted process), and due loss/rejection summaries are emitted.
    pub fn received(
        &mut self,
        topic: &'static str,
        publisher: u128,
        received_ns: u64,
        out: &mut Vec<Output>,
    ) {
        let known = self.publishers.entry(topic).or_default();
        if !known.contains(&publisher) {
            known.push(publisher);
            if known.len() > 1 {
                Self::log(
                    out,
                    received_ns,
                    Level::Warning,
                    topic,
                    format!(
                        "{topic}: new publisher {publisher:032x} (publisher #{} on this topic: its process restarted)",
                        known.len()
                    ),
                );
            }
        }
        if received_ns >= self.last_summary_ns + SUMMARY_PERIOD_NS {
            self.last_summary_ns = received_ns;
            for (topic, (lost, rejected, reason)) in std::mem::take(&mut self.pending) {
                let mut parts = Vec::new();
                if lost > 0 {
                    parts.push(format!("{lost} lost (sequence gaps)"));
                }
                if rejected > 0 {
                    parts.push(format!("{rejected} rejected (last: {reason})"));
                }
                Self::log(
                    out,
                    received_ns,
                    Level::Warning,
                    topic,
                    format!("{topic}: {} in the last second", parts.join(", ")),
                );
            }
        }
    }

    /// Samples of `topic` lost (a sequence gap) or rejected by validation: summarised on
    /// `/events` at most once per [`SUMMARY_PERIOD_NS`].
    pub fn loss(&mut self, topic: &'static str, lost: u64, rejection: Option<String>) {
        let e = self.pending.entry(topic).or_default();
        e.0 += lost;
        if let Some(why) = rejection {
            e.1 += 1;
            e.2 = why;
        }
    }

    pub fn follower_state(&mut self, s: &FollowerState, out: &mut Vec<Output>) {
        let ns = s.header.stamp_ns;
        self.follower = Some(*s);
        if self.state_stamps.len() == 64 {
            self.state_stamps.pop_front();
        }
        self.state_stamps.push_back(ns);
        if due(&mut self.next_tf_ns, ns, TF_RATE_HZ) {
            self.emit_tf(ns, out);
            self.emit_metrics(ns, out);
        }
        if due(&mut self.next_scene_ns, ns, SCENE_RATE_HZ) {
            self.emit_scene(ns, out);
        }
    }

    pub fn ground_truth(&mut self, g: &GroundTruth, out: &mut Vec<Output>) {
        if let Some(prev) = &self.truth
            && prev.contact != g.contact
        {
            let (level, what) = match Contact::try_from(g.contact) {
                Ok(Contact::Deck) => (Level::Info, "contact with the deck"),
                Ok(Contact::Ground) => (Level::Error, "contact with the ground"),
                _ => (Level::Info, "contact ended"),
            };
            let e = [
                g.follower_position_enu_m[0] - g.carrier_position_enu_m[0],
                g.follower_position_enu_m[1] - g.carrier_position_enu_m[1],
            ];
            Self::log(
                out,
                g.header.stamp_ns,
                level,
                "ground_truth",
                format!(
                    "{what} (true ‖e⊥‖ {:.3} m, deck radius {:.3} m)",
                    norm2(e[0], e[1]),
                    g.deck_radius_m
                ),
            );
        }
        self.truth = Some(*g);
    }

    pub fn carrier_estimate(&mut self, e: &CarrierEstimate, out: &mut Vec<Output>) {
        if let Some(prev) = &self.estimate {
            if prev.status != e.status {
                let level = match CarrierStatus::try_from(e.status) {
                    Ok(CarrierStatus::Tracking) => Level::Info,
                    Ok(CarrierStatus::Lost) => Level::Error,
                    _ => Level::Warning,
                };
                Self::log(
                    out,
                    e.header.stamp_ns,
                    level,
                    "estimator",
                    format!(
                        "estimator: {} → {} (last measurement {:.2} s ago; {} accepted, {} rejected)",
                        status_name(prev.status),
                        status_name(e.status),
                        e.last_measurement_age_s,
                        e.accepted,
                        e.rejected
                    ),
                );
            }
            let before = self.estimator_rejected.unwrap_or(prev.rejected);
            if e.rejected > before && e.header.stamp_ns >= self.last_summary_ns {
                // gated measurements: folded into the per-second summary of the topic
                let n = e.rejected - before;
                let entry = self.pending.entry("carrier_estimate").or_default();
                entry.1 += n;
                entry.2 = "measurements refused by the estimator's gate".into();
            }
        }
        self.estimator_rejected = Some(e.rejected);
        self.estimate = Some(*e);
    }

    pub fn velocity_reference(&mut self, r: &VelocityReference, out: &mut Vec<Output>) {
        if let Some(prev) = &self.reference
            && prev.mode != r.mode
        {
            let e = &r.position_error_enu_m;
            let p = &self.params;
            Self::log(
                out,
                r.header.stamp_ns,
                Level::Info,
                "guidance",
                format!(
                    "guidance: {} → {} (‖e⊥‖ {:.3} m, e_z {:.3} m; r_m {} m, r_t {} m, h_a {} m)",
                    mode_name(prev.mode),
                    mode_name(r.mode),
                    norm2(e[0], e[1]),
                    e[2],
                    p.r_m,
                    p.r_t,
                    p.h_a
                ),
            );
        }
        self.reference = Some(*r);
    }

    pub fn supervisor_command(&mut self, c: &SupervisorCommand, out: &mut Vec<Output>) {
        let prev = self.supervisor.map(|p| p.state);
        if prev != Some(c.state) {
            let level = match SupervisorState::try_from(c.state) {
                Ok(SupervisorState::Hold) => Level::Warning,
                Ok(SupervisorState::Abort) => Level::Error,
                _ => Level::Info,
            };
            let mut context = Vec::new();
            if let Some(e) = &self.estimate {
                context.push(format!(
                    "estimate {}, last measurement {:.2} s ago",
                    status_name(e.status),
                    e.last_measurement_age_s
                ));
            }
            if let Some(a) = &self.autopilot {
                context.push(format!(
                    "autopilot offboard {}, armed {}, link {}",
                    a.offboard_active, a.armed, a.link_alive
                ));
            }
            if c.hold_descent == 1 {
                context.push("descent held".into());
            }
            if c.abort == 1 {
                context.push(format!(
                    "abort: climb to {} m above the deck",
                    c.safe_height_m
                ));
            }
            Self::log(
                out,
                c.header.stamp_ns,
                level,
                "supervisor",
                format!(
                    "supervisor: {} → {} ({})",
                    prev.map(supervisor_name).unwrap_or("start"),
                    supervisor_name(c.state),
                    context.join("; ")
                ),
            );
        }
        self.supervisor = Some(*c);
    }

    pub fn autopilot_status(&mut self, a: &AutopilotStatus, out: &mut Vec<Output>) {
        if let Some(prev) = &self.autopilot {
            let ns = a.header.stamp_ns;
            let changes: [(&str, u8, u8, Level); 4] = [
                ("armed", prev.armed, a.armed, Level::Info),
                (
                    "offboard",
                    prev.offboard_active,
                    a.offboard_active,
                    Level::Info,
                ),
                ("link alive", prev.link_alive, a.link_alive, Level::Error),
                ("landed state", prev.landed, a.landed, Level::Info),
            ];
            for (what, before, now, level) in changes {
                if before != now {
                    let level = if what == "link alive" && now == 1 {
                        Level::Info
                    } else {
                        level
                    };
                    Self::log(
                        out,
                        ns,
                        level,
                        "autopilot",
                        format!("autopilot: {what} {before} → {now}"),
                    );
                }
            }
        }
        self.autopilot = Some(*a);
    }

    /// A setpoint as put on the wire (`setpoint_sent`): its state_to_wire time if it answers
    /// a Follower state (same stamp).
    pub fn setpoint_sent(&mut self, s: &RateThrustCommand) {
        let h = &s.header;
        if self.state_stamps.contains(&h.stamp_ns) && h.publish_ns >= h.stamp_ns {
            let d = h.publish_ns - h.stamp_ns;
            self.state_to_wire_max_ns = Some(self.state_to_wire_max_ns.map_or(d, |m| m.max(d)));
        }
    }

    /// A processed camera frame's result: annotations for the image panel.
    pub fn marker(&mut self, m: &MarkerMeasurement, out: &mut Vec<Output>) {
        let ns = m.header.stamp_ns;
        let [w, h] = self.image_size.map(f64::from);
        let f = 0.5 * w / (0.5 * self.params.fov_rad).tan();
        let mut circles = Vec::new();
        let mut texts = Vec::new();
        let mut points = Vec::new();
        if m.is_detected() {
            let [x, y, z] = m.position_camera_m;
            let green = rgba(0.1, 1.0, 0.2, 1.0);
            let none = rgba(0.0, 0.0, 0.0, 0.0);
            let label = format!(
                "id {} · z {:.2} m · {:.2} px",
                m.marker_id, z, m.reprojection_error_px
            );
            let (u, v) = if let Some(corners) = m.corners() {
                // the detected corners (a closed outline), the first (the marker's top-left)
                // ringed, and the region the detector found them in
                let pts: Vec<Value> = corners
                    .iter()
                    .map(|[u, v]| json!({"x": u, "y": v}))
                    .collect();
                points.push(json!({"timestamp": time(ns), "type": 2, "points": pts,
                    "outline_color": green, "outline_colors": [], "fill_color": none, "thickness": 2.0}));
                circles.push(json!({"timestamp": time(ns), "position": {"x": corners[0][0], "y": corners[0][1]},
                    "diameter": 6.0, "thickness": 1.5, "fill_color": none, "outline_color": green}));
                if let Some([x0, y0, x1, y1]) = m.roi() {
                    let orange = rgba(1.0, 0.6, 0.1, 0.8);
                    points.push(json!({"timestamp": time(ns), "type": 2,
                        "points": [{"x": x0, "y": y0}, {"x": x1, "y": y0}, {"x": x1, "y": y1}, {"x": x0, "y": y1}],
                        "outline_color": orange, "outline_colors": [], "fill_color": none, "thickness": 1.0}));
                }
                let top = corners.iter().map(|c| c[1]).fold(f64::INFINITY, f64::min);
                let left = corners.iter().map(|c| c[0]).fold(f64::INFINITY, f64::min);
                (left, top - 4.0)
            } else {
                let (u, v) = (f * x / z + 0.5 * w, f * y / z + 0.5 * h);
                circles.push(json!({"timestamp": time(ns), "position": {"x": u, "y": v},
                    "diameter": 14.0, "thickness": 2.0, "fill_color": none, "outline_color": green}));
                let c = 6.0;
                points.push(json!({"timestamp": time(ns), "type": 4,
                    "points": [{"x": u - c, "y": v}, {"x": u + c, "y": v}, {"x": u, "y": v - c}, {"x": u, "y": v + c}],
                    "outline_color": green, "outline_colors": [], "fill_color": none, "thickness": 2.0}));
                (u + 8.0, v - 8.0)
            };
            texts.push(json!({"timestamp": time(ns), "position": {"x": u, "y": v},
                "text": format!("deck centre · {label}"),
                "font_size": 12.0, "text_color": green, "background_color": rgba(0.0, 0.0, 0.0, 0.5)}));
        } else {
            texts.push(
                json!({"timestamp": time(ns), "position": {"x": 4.0, "y": 14.0},
                "text": "no marker", "font_size": 12.0, "text_color": rgba(1.0, 0.3, 0.2, 1.0),
                "background_color": rgba(0.0, 0.0, 0.0, 0.5)}),
            );
        }
        let msg = json!({"circles": circles, "points": points, "texts": texts});
        out.push(Output {
            channel: ChannelKind::Annotations,
            stamp_ns: ns,
            json: msg.to_string().into_bytes(),
        });
    }

    /// Whether a frame captured at `capture_ns` is due on `/camera/image` (decimation to
    /// `image_rate_hz`; never with a rate of 0). Call before [`FoxgloveView::frame`] to skip
    /// the encoding of frames that are not due.
    pub fn frame_due(&self, capture_ns: u64) -> bool {
        if self.params.image_rate_hz <= 0.0 {
            return false;
        }
        let mut next = self.next_image_ns;
        due(&mut next, capture_ns, self.params.image_rate_hz)
    }

    /// A camera frame: remembered for its size; if due, returns whether it is (and counts it
    /// as sent): the caller then encodes it with [`image_message`], here or on another thread
    /// (the recorder does, so that the encoding never delays its receive times).
    pub fn take_frame(&mut self, header: &FrameHeader) -> bool {
        self.image_size = [header.width_px, header.height_px];
        let ns = header.header.stamp_ns;
        if !self.frame_due(ns) {
            return false;
        }
        due(&mut self.next_image_ns, ns, self.params.image_rate_hz);
        true
    }

    /// [`FoxgloveView::take_frame`] and, if due, the `/camera/image` message into `out`.
    pub fn frame(
        &mut self,
        header: &FrameHeader,
        pixels: &[u8],
        out: &mut Vec<Output>,
    ) -> Result<(), String> {
        if self.take_frame(header) {
            out.push(image_message(header, pixels)?);
        }
        Ok(())
    }

    fn emit_tf(&mut self, ns: u64, out: &mut Vec<Output>) {
        let mut t = Vec::new();
        if let Some(s) = &self.follower {
            t.push(transform(
                s.header.stamp_ns,
                "world",
                "follower",
                &s.position_enu_m,
                &s.attitude_enu_flu,
            ));
            // camera = C_bc · body: the camera's orientation in the body is C_bcᵀ
            let c = &self.params.camera_rotation_body;
            let c_t = [
                [c[0][0], c[1][0], c[2][0]],
                [c[0][1], c[1][1], c[2][1]],
                [c[0][2], c[1][2], c[2][2]],
            ];
            t.push(transform(
                s.header.stamp_ns,
                "follower",
                "camera",
                &self.params.camera_offset_body_m,
                &quaternion_of(&c_t),
            ));
        }
        if let Some(g) = &self.truth {
            t.push(transform(
                g.header.stamp_ns,
                "world",
                "deck_truth",
                &g.carrier_position_enu_m,
                &g.carrier_attitude_enu_flu,
            ));
            t.push(transform(
                g.header.stamp_ns,
                "world",
                "follower_truth",
                &g.follower_position_enu_m,
                &g.follower_attitude_enu_flu,
            ));
        }
        if let Some(e) = &self.estimate {
            t.push(transform(
                e.header.stamp_ns,
                "world",
                "deck_estimate",
                &e.position_enu_m,
                &IDENTITY,
            ));
        }
        out.push(Output {
            channel: ChannelKind::Tf,
            stamp_ns: ns,
            json: json!({ "transforms": t }).to_string().into_bytes(),
        });
    }

    fn emit_metrics(&mut self, ns: u64, out: &mut Vec<Output>) {
        let mut m = serde_json::Map::new();
        m.insert("timestamp".into(), time(ns));
        if let Some(r) = &self.reference {
            m.insert("phase".into(), json!(r.mode));
            m.insert("phase_name".into(), json!(mode_name(r.mode)));
            let e = &r.position_error_enu_m;
            m.insert("inplane_error_estimated_m".into(), json!(norm2(e[0], e[1])));
        }
        if let Some(c) = &self.supervisor {
            m.insert("supervisor_state".into(), json!(c.state));
        }
        if let Some(g) = &self.truth {
            let f = &g.follower_position_enu_m;
            let c = &g.carrier_position_enu_m;
            m.insert(
                "inplane_error_true_m".into(),
                json!(norm2(f[0] - c[0], f[1] - c[1])),
            );
            m.insert(
                "carrier_velocity_true_m_s".into(),
                v3(&g.carrier_velocity_enu_m_s),
            );
        }
        if let Some(e) = &self.estimate {
            m.insert(
                "carrier_velocity_estimate_m_s".into(),
                v3(&e.velocity_enu_m_s),
            );
        }
        if let Some(d) = self.state_to_wire_max_ns.take() {
            m.insert("state_to_wire_ms".into(), json!(d as f64 * 1e-6));
        }
        out.push(Output {
            channel: ChannelKind::Metrics,
            stamp_ns: ns,
            json: Value::Object(m).to_string().into_bytes(),
        });
    }

    fn deck_entity(&self, ns: u64, frame: &str, radius: f64, alpha: f64) -> Value {
        let cubes: Vec<Value> = self
            .params
            .markers
            .iter()
            .enumerate()
            .map(|(i, (side, off))| {
                // the nested centre marker drawn white on the black outer one
                let shade = if i == 0 { 0.05 } else { 0.95 };
                json!({"pose": at([off[0], off[1], 0.004 + 0.001 * i as f64]),
                       "size": v3(&[*side, *side, 0.002]),
                       "color": rgba(shade, shade, shade, alpha)})
            })
            .collect();
        json!({"timestamp": time(ns), "frame_id": frame, "id": frame, "lifetime": time(0),
               "frame_locked": true, "metadata": [], "cubes": cubes, "spheres": [],
               "cylinders": [{"pose": at([0.0, 0.0, 0.0]), "size": v3(&[2.0 * radius, 2.0 * radius, 0.006]),
                              "bottom_scale": 1.0, "top_scale": 1.0,
                              "color": if frame == "deck_truth" { rgba(0.55, 0.6, 0.65, alpha) } else { rgba(0.2, 0.5, 1.0, alpha) }}],
               "texts": []})
    }

    fn emit_scene(&mut self, ns: u64, out: &mut Vec<Output>) {
        let p = &self.params;
        let marker_extent = p
            .markers
            .iter()
            .map(|(s, o)| norm2(o[0], o[1]) + s * std::f64::consts::FRAC_1_SQRT_2)
            .fold(0.0, f64::max);
        let radius = self.truth.map_or(marker_extent, |g| g.deck_radius_m);
        let mut entities = Vec::new();
        if self.truth.is_some() {
            entities.push(self.deck_entity(ns, "deck_truth", radius, 1.0));
        }
        if self.estimate.is_some() {
            entities.push(self.deck_entity(ns, "deck_estimate", radius, 0.35));
            let hold = self.reference.map_or(0.0, |r| r.hold_height_m).max(p.h_a);
            let cylinder = |r: f64, height: f64, z: f64, color: Value| {
                json!({"pose": at([0.0, 0.0, z]), "size": v3(&[2.0 * r, 2.0 * r, height]),
                       "bottom_scale": 1.0, "top_scale": 1.0, "color": color})
            };
            let mut spheres = Vec::new();
            let mut texts = Vec::new();
            if let (Some(f), Some(e)) = (&self.follower, &self.estimate) {
                let rel: Vec<f64> = (0..3)
                    .map(|i| f.position_enu_m[i] - e.position_enu_m[i])
                    .collect();
                let vrel: Vec<f64> = (0..3)
                    .map(|i| f.velocity_enu_m_s[i] - e.velocity_enu_m_s[i])
                    .collect();
                // time to reach the deck plane at the current relative descent, capped at 10 s;
                // not descending: straight below
                let t = if vrel[2] < -0.05 {
                    (rel[2] / -vrel[2]).clamp(0.0, 10.0)
                } else {
                    0.0
                };
                let point = [rel[0] + vrel[0] * t, rel[1] + vrel[1] * t, 0.01];
                spheres.push(json!({"pose": at(point), "size": v3(&[0.03, 0.03, 0.03]),
                                    "color": rgba(1.0, 0.2, 0.8, 1.0)}));
                texts.push(
                    json!({"pose": at([point[0], point[1], 0.06]), "billboard": true,
                    "font_size": 12.0, "scale_invariant": true, "color": rgba(1.0, 0.2, 0.8, 1.0),
                    "text": format!("touchdown in {t:.1} s")}),
                );
            }
            entities.push(
                json!({"timestamp": time(ns), "frame_id": "deck_estimate", "id": "landing",
                "lifetime": time(0), "frame_locked": true, "metadata": [], "cubes": [],
                "spheres": spheres,
                "cylinders": [
                    cylinder(p.r_m, hold, 0.5 * hold, rgba(0.1, 0.9, 0.3, 0.15)),
                    cylinder(p.r_t, hold, 0.5 * hold, rgba(1.0, 0.6, 0.1, 0.10)),
                    cylinder(p.r_t, 0.004, p.h_a, rgba(1.0, 0.1, 0.1, 0.5)),
                ],
                "texts": texts}),
            );
        }
        out.push(Output {
            channel: ChannelKind::Scene,
            stamp_ns: ns,
            json: json!({"deletions": [], "entities": entities})
                .to_string()
                .into_bytes(),
        });
    }
}

/// The `/camera/image` message of a frame: JPEG, base64, stamped with the capture time.
pub fn image_message(header: &FrameHeader, pixels: &[u8]) -> Result<Output, String> {
    let ns = header.header.stamp_ns;
    let jpeg = encode_jpeg(header, pixels)?;
    let msg = json!({"timestamp": time(ns), "frame_id": "camera",
                     "data": base64(&jpeg), "format": "jpeg"});
    Ok(Output {
        channel: ChannelKind::Image,
        stamp_ns: ns,
        json: msg.to_string().into_bytes(),
    })
}

/// Whether a message of a channel at `rate_hz` is due at `ns`; `next` is the time the next
/// one is due (`None` before the first). Keeps the phase (one message per period on average
/// whatever the input rate) and takes an input up to 10 % of a period early (jitter).
fn due(next: &mut Option<u64>, ns: u64, rate_hz: f64) -> bool {
    let period = (1e9 / rate_hz) as u64;
    if next.is_some_and(|n| ns + period / 10 < n) {
        return false;
    }
    *next = Some(match *next {
        Some(n) if ns < n + period => n + period,
        _ => ns + period,
    });
    true
}

/// JPEG of a camera frame (grey stays grey; RGB and BGR become colour JPEGs).
pub fn encode_jpeg(header: &FrameHeader, pixels: &[u8]) -> Result<Vec<u8>, String> {
    header
        .validate_with_payload(pixels.len())
        .map_err(|e| format!("camera frame: {e}"))?;
    let format = header
        .format()
        .ok_or_else(|| "camera frame: undefined pixel format".to_owned())?;
    let row = header.width_px as usize * format.bytes_per_pixel() as usize;
    let stride = header.stride_bytes as usize;
    let packed: Vec<u8>;
    let data = if stride == row {
        &pixels[..row * header.height_px as usize]
    } else {
        packed = pixels
            .chunks(stride)
            .take(header.height_px as usize)
            .flat_map(|r| &r[..row])
            .copied()
            .collect();
        &packed
    };
    let color = match format {
        PixelFormat::Gray8 => jpeg_encoder::ColorType::Luma,
        PixelFormat::Rgb8 => jpeg_encoder::ColorType::Rgb,
        PixelFormat::Bgr8 => jpeg_encoder::ColorType::Bgr,
    };
    let (w, h) = (
        u16::try_from(header.width_px).map_err(|_| "camera frame wider than 65535 px")?,
        u16::try_from(header.height_px).map_err(|_| "camera frame taller than 65535 px")?,
    );
    let mut jpeg = Vec::with_capacity(data.len() / 8);
    jpeg_encoder::Encoder::new(&mut jpeg, JPEG_QUALITY)
        .encode(data, w, h, color)
        .map_err(|e| format!("JPEG: {e}"))?;
    Ok(jpeg)
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        s.push(A[(n >> 18) as usize & 63] as char);
        s.push(A[(n >> 12) as usize & 63] as char);
        s.push(if c.len() > 1 {
            A[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        s.push(if c.len() > 2 {
            A[n as usize & 63] as char
        } else {
            '='
        });
    }
    s
}

/// A sample type the view draws from.
pub trait Feed {
    /// Hands the sample, received on `topic`, to the view's method for its type.
    fn feed(&self, topic: &str, view: &mut FoxgloveView, out: &mut Vec<Output>);
}

impl Feed for FollowerState {
    fn feed(&self, _: &str, view: &mut FoxgloveView, out: &mut Vec<Output>) {
        view.follower_state(self, out);
    }
}
impl Feed for GroundTruth {
    fn feed(&self, _: &str, view: &mut FoxgloveView, out: &mut Vec<Output>) {
        view.ground_truth(self, out);
    }
}
impl Feed for CarrierEstimate {
    fn feed(&self, _: &str, view: &mut FoxgloveView, out: &mut Vec<Output>) {
        view.carrier_estimate(self, out);
    }
}
/// Recorded on its own channel; no Foxglove view of it (yet).
impl Feed for CarrierTelemetry {
    fn feed(&self, _: &str, _: &mut FoxgloveView, _: &mut Vec<Output>) {}
}

impl Feed for VelocityReference {
    fn feed(&self, _: &str, view: &mut FoxgloveView, out: &mut Vec<Output>) {
        view.velocity_reference(self, out);
    }
}
impl Feed for SupervisorCommand {
    fn feed(&self, _: &str, view: &mut FoxgloveView, out: &mut Vec<Output>) {
        view.supervisor_command(self, out);
    }
}
impl Feed for AutopilotStatus {
    fn feed(&self, _: &str, view: &mut FoxgloveView, out: &mut Vec<Output>) {
        view.autopilot_status(self, out);
    }
}
impl Feed for MarkerMeasurement {
    fn feed(&self, _: &str, view: &mut FoxgloveView, out: &mut Vec<Output>) {
        view.marker(self, out);
    }
}
/// Commands to control's output draw nothing; the bridge's record of the wire
/// (`setpoint_sent`) gives state_to_wire.
impl Feed for RateThrustCommand {
    fn feed(&self, topic: &str, view: &mut FoxgloveView, _: &mut Vec<Output>) {
        if topic == remora_msgs::TOPIC_SETPOINT_SENT {
            view.setpoint_sent(self);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_msgs::Header;

    /// Checks `v` against the subset of JSON Schema the channel schemas use.
    fn conforms(v: &Value, s: &Value, path: &str) -> Result<(), String> {
        let ty = s["type"].as_str();
        let fail = |what: &str| Err(format!("{path}: {what}: {v}"));
        match ty {
            Some("object") => {
                let Some(o) = v.as_object() else {
                    return fail("not an object");
                };
                let props = s["properties"].as_object().unwrap();
                for r in s["required"].as_array().unwrap() {
                    if !o.contains_key(r.as_str().unwrap()) {
                        return fail(&format!("missing {r}"));
                    }
                }
                for (k, x) in o {
                    let Some(ps) = props.get(k) else {
                        return fail(&format!("unknown field {k}"));
                    };
                    conforms(x, ps, &format!("{path}.{k}"))?;
                }
            }
            Some("array") => {
                let Some(a) = v.as_array() else {
                    return fail("not an array");
                };
                if let Some(max) = s["maxItems"].as_u64()
                    && a.len() as u64 > max
                {
                    return fail("too many items");
                }
                for (i, x) in a.iter().enumerate() {
                    conforms(x, &s["items"], &format!("{path}[{i}]"))?;
                }
            }
            Some("number") if !v.is_number() => return fail("not a number"),
            Some("integer") if !(v.is_u64() || v.is_i64()) => return fail("not an integer"),
            Some("string") if !v.is_string() => return fail("not a string"),
            Some("boolean") if !v.is_boolean() => return fail("not a boolean"),
            _ => {}
        }
        if let (Some(min), Some(x)) = (s["minimum"].as_f64(), v.as_f64())
            && x < min
        {
            return fail("below minimum");
        }
        if let Some(allowed) = s["enum"].as_array()
            && !allowed.contains(v)
        {
            return fail("not an allowed value");
        }
        Ok(())
    }

    fn h(seq: u64, ns: u64) -> Header {
        Header {
            seq,
            stamp_ns: ns,
            origin_ns: 0,
            publish_ns: ns + 1000,
        }
    }

    fn params() -> SceneParams {
        SceneParams::from_config(&Config::default(), 5.0)
    }

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (raw, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(raw.as_bytes()), enc);
        }
        assert_eq!(base64(&[0xff, 0xfe, 0x00]), "//4A");
    }

    #[test]
    fn the_camera_frame_looks_down_from_the_follower() {
        // down camera: its z axis (optical) is the body's −z, its x axis the body's −y
        let p = params();
        let c = &p.camera_rotation_body;
        let c_t = [
            [c[0][0], c[1][0], c[2][0]],
            [c[0][1], c[1][1], c[2][1]],
            [c[0][2], c[1][2], c[2][2]],
        ];
        let q = quaternion_of(&c_t);
        let rot = remora_msgs::quat(&q);
        let z = rot * remora_core::Vec3::z();
        let x = rot * remora_core::Vec3::x();
        assert!(
            (z - remora_core::Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
            "{z}"
        );
        assert!(
            (x - remora_core::Vec3::new(0.0, -1.0, 0.0)).norm() < 1e-9,
            "{x}"
        );
    }

    #[test]
    fn every_channel_is_produced_and_conforms_to_its_schema() {
        let mut view = FoxgloveView::new(params());
        let mut out = Vec::new();
        let frame = FrameHeader::packed(0, 32, 24, PixelFormat::Bgr8);
        let pixels: Vec<u8> = (0..32 * 24 * 3).map(|i| (i % 251) as u8).collect();
        for k in 0..200u64 {
            let ns = 1_000_000_000 + k * 5_000_000; // 200 Hz for 1 s
            let mut truth = GroundTruth {
                header: h(k + 1, ns),
                sim_time_s: k as f64 * 0.005,
                follower_position_enu_m: [0.1, 0.0, 1.5 - k as f64 * 0.005],
                follower_velocity_enu_m_s: [0.0, 0.0, -1.0],
                follower_attitude_enu_flu: IDENTITY,
                follower_body_rate_flu_rad_s: [0.0; 3],
                carrier_position_enu_m: [0.0, 0.0, 1.0],
                carrier_velocity_enu_m_s: [0.25, 0.0, 0.0],
                carrier_acceleration_enu_m_s2: [0.0; 3],
                carrier_attitude_enu_flu: IDENTITY,
                deck_radius_m: 0.25,
                armed: 1,
                contact: 0,
                reserved: [0; 6],
            };
            if k == 150 {
                truth.contact = 1;
            }
            truth.feed("ground_truth", &mut view, &mut out);
            let state = FollowerState {
                header: h(k + 1, ns),
                position_enu_m: truth.follower_position_enu_m,
                velocity_enu_m_s: [0.2, 0.0, -0.3],
                attitude_enu_flu: IDENTITY,
                body_rate_flu_rad_s: [0.0; 3],
            };
            state.feed("follower_state", &mut view, &mut out);
            let mut sent = RateThrustCommand {
                header: h(k + 1, ns),
                body_rate_flu_rad_s: [0.0; 3],
                thrust_specific_m_s2: 9.81,
                mode: 0,
                reserved: [0; 7],
            };
            sent.header.publish_ns = ns + 2_000_000;
            sent.feed(remora_msgs::TOPIC_SETPOINT_SENT, &mut view, &mut out);
            if k % 2 == 0 {
                let est = CarrierEstimate {
                    header: h(k / 2 + 1, ns),
                    position_enu_m: [0.01, 0.0, 1.0],
                    velocity_enu_m_s: [0.24, 0.0, 0.0],
                    position_std_m: [0.01; 3],
                    velocity_std_m_s: [0.05; 3],
                    last_measurement_age_s: 0.03,
                    accepted: k,
                    rejected: k / 40,
                    manoeuvre_nis: 1.0,
                    manoeuvre_bias: 0.5,
                    status: if k < 20 { 0 } else { 1 },
                    manoeuvring: 0,
                    reserved: [0; 6],
                };
                est.feed("carrier_estimate", &mut view, &mut out);
            }
            if k % 4 == 0 {
                let r = VelocityReference {
                    header: h(k / 4 + 1, ns),
                    velocity_ref_enu_m_s: [0.0; 3],
                    gamma_enu_m_s: [0.0; 3],
                    jacobian: [0.0; 9],
                    carrier_velocity_enu_m_s: [0.24, 0.0, 0.0],
                    position_error_enu_m: [0.09, 0.0, 0.5],
                    hold_height_m: 1.5,
                    mode: if k < 100 { 0 } else { 1 },
                    reserved: [0; 7],
                };
                r.feed("velocity_reference", &mut view, &mut out);
            }
            if k % 7 == 0 {
                let mut f = frame;
                f.header = h(k / 7 + 1, ns);
                view.frame(&f, &pixels, &mut out).unwrap();
                let m = if k % 14 == 0 {
                    MarkerMeasurement::detection(
                        h(k / 7 + 1, ns),
                        3,
                        &remora_core::Vec3::new(0.05, -0.02, 0.5),
                        &remora_core::Mat3::from_diagonal(&remora_core::Vec3::new(
                            1e-6, 1e-6, 1e-4,
                        )),
                        0.3,
                        0.9,
                        0,
                    )
                } else {
                    MarkerMeasurement::no_detection(h(k / 7 + 1, ns))
                };
                // every other detection carries its corners and region (v3), the others not
                let m = if k % 28 == 14 {
                    m.with_image(
                        [[10.0, 2.0], [14.0, 2.0], [14.0, 6.0], [10.0, 6.0]],
                        [6.0, 0.0, 18.0, 8.0],
                    )
                } else {
                    m
                };
                m.feed("marker", &mut view, &mut out);
            }
            if k % 10 == 0 {
                let c = SupervisorCommand {
                    header: h(k / 10 + 1, ns),
                    safe_height_m: 1.5,
                    state: if k < 50 { 1 } else { 2 },
                    request_offboard: u8::from(k >= 50),
                    hold_descent: 0,
                    abort: 0,
                    reserved: [0; 4],
                };
                c.feed("supervisor_command", &mut view, &mut out);
            }
            view.received("marker", if k < 100 { 1 } else { 2 }, ns, &mut out);
        }
        let mut by: BTreeMap<ChannelKind, Vec<&Output>> = BTreeMap::new();
        for o in &out {
            by.entry(o.channel).or_default().push(o);
        }
        for kind in CHANNELS {
            let msgs = by.get(&kind).unwrap_or_else(|| panic!("no {kind:?}"));
            let schema = kind.schema();
            let mut last = 0;
            for o in msgs {
                let v: Value = serde_json::from_slice(&o.json).unwrap();
                conforms(&v, &schema, kind.topic()).unwrap();
                if kind != ChannelKind::Events {
                    assert!(o.stamp_ns >= last, "{kind:?} time goes back");
                }
                last = o.stamp_ns;
            }
        }
        // rates: states every 5 ms over 0..0.995 s → 50 tf; 11 scenes (0.995 s is within 10 %
        // of the period before 1 s); frames every 35 ms over 0..0.98 s
        // → one every 200 ms from the first: 0, 0.21, 0.385, 0.595, 0.805, 0.98 s
        assert_eq!(by[&ChannelKind::Tf].len(), 50);
        assert_eq!(by[&ChannelKind::Metrics].len(), 50);
        assert_eq!(by[&ChannelKind::Scene].len(), 11);
        assert_eq!(by[&ChannelKind::Image].len(), 6);
        let events: Vec<String> = by[&ChannelKind::Events]
            .iter()
            .map(|o| serde_json::from_slice::<Value>(&o.json).unwrap()["message"].to_string())
            .collect();
        let has = |s: &str| events.iter().any(|e| e.contains(s));
        assert!(has("supervisor: standby → offboard"), "{events:?}");
        assert!(has("guidance: synchronize → approach"), "{events:?}");
        assert!(has("estimator: initializing → tracking"), "{events:?}");
        assert!(has("contact with the deck"), "{events:?}");
        assert!(has("new publisher"), "{events:?}");
        assert!(has("rejected"), "{events:?}");
        let metric: Value = serde_json::from_slice(&by[&ChannelKind::Metrics][49].json).unwrap();
        assert!((metric["inplane_error_true_m"].as_f64().unwrap() - 0.1).abs() < 1e-12);
        assert!((metric["inplane_error_estimated_m"].as_f64().unwrap() - 0.09).abs() < 1e-12);
        assert!((metric["state_to_wire_ms"].as_f64().unwrap() - 2.0).abs() < 1e-9);
        let tf: Value = serde_json::from_slice(&by[&ChannelKind::Tf][49].json).unwrap();
        let children: Vec<&str> = tf["transforms"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["child_frame_id"].as_str().unwrap())
            .collect();
        assert_eq!(
            children,
            [
                "follower",
                "camera",
                "deck_truth",
                "follower_truth",
                "deck_estimate"
            ]
        );
        // a detected marker at (0.05, −0.02, 0.5) m: centre at f·x/z + w/2 with f = 16/tan(30°)
        let ann: Value = serde_json::from_slice(&by[&ChannelKind::Annotations][0].json).unwrap();
        let f = 16.0 / 30f64.to_radians().tan();
        let u = ann["circles"][0]["position"]["x"].as_f64().unwrap();
        assert!((u - (f * 0.1 + 16.0)).abs() < 1e-9, "{u}");
    }

    /// GIVEN a detection with its corners and region WHEN annotated THEN the outline is the four
    /// corners in their order (a closed loop), the region is a second loop, and the first
    /// corner is ringed; no reprojected centre is drawn.
    #[test]
    fn a_detection_with_corners_is_drawn_as_its_outline_and_region() {
        let mut view = FoxgloveView::new(params());
        let corners = [[100.5, 80.0], [140.0, 81.0], [139.0, 120.0], [99.0, 119.5]];
        let m = MarkerMeasurement::detection(
            Header::stamped(5, 5),
            0,
            &remora_core::Vec3::new(0.0, 0.0, 1.0),
            &remora_core::Mat3::zeros(),
            0.2,
            0.8,
            0,
        )
        .with_image(corners, [60.0, 40.0, 180.0, 160.0]);
        let mut out = Vec::new();
        view.marker(&m, &mut out);
        let ann: Value = serde_json::from_slice(&out[0].json).unwrap();
        conforms(&ann, &ChannelKind::Annotations.schema(), "annotations").unwrap();
        let loops = ann["points"].as_array().unwrap();
        assert_eq!(loops.len(), 2);
        assert!(loops.iter().all(|l| l["type"] == 2), "LINE_LOOPs");
        let xy = |p: &Value| [p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap()];
        let outline: Vec<[f64; 2]> = loops[0]["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(xy)
            .collect();
        assert_eq!(outline, corners);
        let roi: Vec<[f64; 2]> = loops[1]["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(xy)
            .collect();
        assert_eq!(
            roi,
            [[60.0, 40.0], [180.0, 40.0], [180.0, 160.0], [60.0, 160.0]]
        );
        let ring = &ann["circles"][0];
        assert_eq!(xy(&ring["position"]), corners[0]);
        assert_eq!(ann["circles"].as_array().unwrap().len(), 1);
    }

    #[test]
    fn images_are_jpeg_and_a_rate_of_zero_sends_none() {
        let header = FrameHeader::packed(5, 16, 8, PixelFormat::Gray8);
        let mut padded = header;
        padded.stride_bytes = 20;
        let jpeg = encode_jpeg(&padded, &[128u8; 20 * 8]).unwrap();
        assert_eq!(&jpeg[..2], &[0xff, 0xd8]);
        assert_eq!(&jpeg[jpeg.len() - 2..], &[0xff, 0xd9]);
        assert!(encode_jpeg(&header, &[0u8; 10]).is_err(), "short payload");
        let mut p = params();
        p.image_rate_hz = 0.0;
        let mut view = FoxgloveView::new(p);
        let mut out = Vec::new();
        view.frame(&header, &[0u8; 128], &mut out).unwrap();
        assert!(out.is_empty());
    }
}
