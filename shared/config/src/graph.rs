//! The process graph: which processes exist, what each reads and writes, in which order they
//! start, how systemd watches them. `remora sitl` starts the SITL graph from this table; the
//! systemd units, the target, the real-time drop-ins and install.sh's lists (deploy/) are
//! generated from it (`remora deploy-files`, [`crate::deploy`]; a test fails when the committed
//! files differ); every service's `--help` prints its entry.
//!
//! Each process names its ports: the topics it reads ([`InPort`]: topic and sample type,
//! subscriber buffering, the age limit of its gate) and those it writes ([`TopicInfo`]). A
//! service opens exactly these (`crate::ports::Ports`: typed publishers, subscribers with their
//! `InputGate`s; a port of the entry left unopened, or one opened that the entry lacks, is an
//! error at start), so the table cannot drift from the code.

/// How a process is started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Runtime {
    /// A Rust binary of this workspace, `target/<profile>/<binary>` or on `PATH`.
    Rust,
    /// A module of the Python vision package, run with the project's virtual environment:
    /// `python -m <binary>`.
    Python,
}

/// When a process belongs to the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// On the vehicle and in SITL.
    Flight,
    /// Only in SITL (the simulated autopilot and world, the simulated camera).
    SitlOnly,
    /// On the vehicle only (the real camera's vision process; in SITL the vision process runs
    /// on rendered frames, see [`CAMERA_RENDER`]).
    VehicleOnly,
}

/// One process of the graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessSpec {
    /// Short name: the supervisor's key, the systemd unit `remora-<name>.service`, the fault
    /// injection's `process = "..."`.
    pub name: &'static str,
    /// Binary (Rust) or module (Python).
    pub binary: &'static str,
    /// One line saying what it is: the first line of its `--help`, its unit's `Description=`.
    pub summary: &'static str,
    pub runtime: Runtime,
    pub role: Role,
    /// Topics it subscribes to, with buffering and age limit.
    pub inputs: &'static [InPort],
    /// Topics it publishes. The first one is its readiness signal: ready = first sample out.
    pub outputs: &'static [TopicInfo],
    /// Processes that must be ready before this one starts.
    pub after: &'static [&'static str],
    /// Nominal publishing rate of its first output, Hz (0: event-driven, as its inputs).
    pub rate_hz: f64,
    /// SCHED_FIFO priority when real-time scheduling is asked for (the optional systemd
    /// drop-ins in deploy/systemd/realtime, `sitl.realtime` in SITL); 0 = normal scheduling.
    /// Downstream above upstream (bridge > control > guidance > estimator), so a sample, once
    /// produced, moves on before its producer runs again; the simulated autopilot (a separate
    /// board on the vehicle) below the chain but above every normal process.
    pub realtime_priority: u8,
    /// systemd liveness: the unit's `WatchdogSec=`, s (0 = no watchdog). A process with one
    /// pings `WATCHDOG=1` from its loop (`remora_bus::sd_notify::Watchdog`; the vision process
    /// through `remora_vision.service`), so a hung loop is restarted by systemd.
    pub watchdog_s: f64,
}

impl ProcessSpec {
    /// The topics it reads, in `inputs` order.
    pub fn input_topics(&self) -> impl Iterator<Item = &'static str> + use<> {
        let inputs = self.inputs;
        inputs.iter().map(|p| p.topic.name)
    }

    /// The topics it writes, in `outputs` order.
    pub fn output_topics(&self) -> impl Iterator<Item = &'static str> + use<> {
        let outputs = self.outputs;
        outputs.iter().map(|t| t.name)
    }

    /// Its readiness signal: the first output (none for the recorder and the viewer).
    pub fn ready_topic(&self) -> Option<&'static str> {
        self.outputs.first().map(|t| t.name)
    }

    /// Whether it reads `topic`.
    pub fn reads(&self, topic: &str) -> bool {
        self.input_topics().any(|t| t == topic)
    }

    /// Whether it writes `topic`.
    pub fn writes(&self, topic: &str) -> bool {
        self.output_topics().any(|t| t == topic)
    }
}

/// The watchdog period of the flight processes, s: a loop stalled this long is killed and
/// restarted by systemd (the bridge's own setpoint timeout has handed back long before).
pub const WATCHDOG_S: f64 = 5.0;

use remora_bus::SubscriberOptions;
use remora_msgs::{TOPICS, TopicInfo, topic};

/// How old a sample of an input may be at admission (its `InputGate`'s maximum age).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MaxAge {
    /// The configuration value at this dotted key, s (`inputs.follower_state_max_age_s`):
    /// one table of limits, `[inputs]`, which users tune.
    Config(&'static str),
    /// A fixed limit, s (simulator inputs).
    Seconds(f64),
    /// No age limit: validated and ordered only (the recorder keeps whatever arrives).
    Unlimited,
}

/// One input port of a process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InPort {
    /// Topic and sample type.
    pub topic: TopicInfo,
    /// Subscriber buffering and whether it wakes the process.
    pub options: SubscriberOptions,
    /// Its gate's age limit.
    pub max_age: MaxAge,
}

/// An input with the age limit at configuration key `key`.
const fn input(topic: TopicInfo, options: SubscriberOptions, key: &'static str) -> InPort {
    InPort {
        topic,
        options,
        max_age: MaxAge::Config(key),
    }
}

const FOLLOWER_STATE: TopicInfo = topic::FOLLOWER_STATE.info();
const MARKER: TopicInfo = topic::MARKER.info();
const CARRIER_ESTIMATE: TopicInfo = topic::CARRIER_ESTIMATE.info();
const CARRIER_TELEMETRY: TopicInfo = topic::CARRIER_TELEMETRY.info();
const VELOCITY_REFERENCE: TopicInfo = topic::VELOCITY_REFERENCE.info();
const RATE_THRUST: TopicInfo = topic::RATE_THRUST.info();
const SUPERVISOR_COMMAND: TopicInfo = topic::SUPERVISOR_COMMAND.info();
const AUTOPILOT_STATUS: TopicInfo = topic::AUTOPILOT_STATUS.info();
const GROUND_TRUTH: TopicInfo = topic::GROUND_TRUTH.info();
const CAMERA_FRAME: TopicInfo = topic::CAMERA_FRAME.info();
const SETPOINT_SENT: TopicInfo = topic::SETPOINT_SENT.info();

const STATE_AGE: &str = "inputs.follower_state_max_age_s";
const ESTIMATE_AGE: &str = "inputs.carrier_estimate_max_age_s";
const REFERENCE_AGE: &str = "inputs.velocity_reference_max_age_s";
const MARKER_AGE: &str = "inputs.marker_max_age_s";
const COMMAND_AGE: &str = "inputs.supervisor_command_max_age_s";
const STATUS_AGE: &str = "inputs.autopilot_status_max_age_s";

const STREAM: SubscriberOptions = SubscriberOptions::stream();
const LATEST: SubscriberOptions = SubscriberOptions::latest();

/// The simulated autopilot and world (SITL): MAVLink endpoint + GroundTruth.
pub const SIM: ProcessSpec = ProcessSpec {
    name: "sim",
    binary: "remora-sim",
    summary: "simulated autopilot and world (SITL only): MAVLink endpoint and ground truth",
    runtime: Runtime::Rust,
    role: Role::SitlOnly,
    inputs: &[],
    outputs: &[GROUND_TRUTH],
    after: &[],
    rate_hz: 200.0,
    realtime_priority: 45,
    watchdog_s: 0.0,
};

/// The MAVLink bridge to the autopilot.
pub const MAVLINK: ProcessSpec = ProcessSpec {
    name: "mavlink",
    binary: "remora-mavlink",
    summary: "MAVLink bridge to the autopilot (serial or UDP)",
    runtime: Runtime::Rust,
    role: Role::Flight,
    inputs: &[
        // a fresh valid command goes on the wire at once; older than the bridge's own
        // setpoint timeout it is never sent
        input(RATE_THRUST, STREAM, "mavlink.setpoint_timeout_s"),
        input(SUPERVISOR_COMMAND, LATEST, COMMAND_AGE),
        // read on every wake-up (≥ 100 Hz): polled, the estimator spends no wake-up on it
        input(CARRIER_ESTIMATE, LATEST.polled(), ESTIMATE_AGE),
    ],
    outputs: &[
        FOLLOWER_STATE,
        AUTOPILOT_STATUS,
        SETPOINT_SENT,
        CARRIER_TELEMETRY,
    ],
    after: &["sim"],
    rate_hz: 200.0,
    realtime_priority: 51,
    watchdog_s: WATCHDOG_S,
};

/// The camera measurement model (SITL, `[camera] model = "measurement"`).
pub const CAMERA_MODEL: ProcessSpec = ProcessSpec {
    name: "vision",
    binary: "remora-camera-model",
    summary: "statistical camera measurement model (SITL, camera model \"measurement\")",
    runtime: Runtime::Rust,
    role: Role::SitlOnly,
    inputs: &[InPort {
        topic: GROUND_TRUTH,
        options: STREAM,
        max_age: MaxAge::Seconds(0.25),
    }],
    outputs: &[MARKER],
    after: &["sim"],
    rate_hz: 30.0,
    realtime_priority: 0,
    watchdog_s: 0.0,
};

/// The SITL camera with real pixels (`[camera] model = "render"`).
pub const CAMERA_RENDER: ProcessSpec = ProcessSpec {
    name: "camera",
    binary: "remora_vision.render",
    summary: "SITL camera rendering real pixels (camera model \"render\")",
    runtime: Runtime::Python,
    role: Role::SitlOnly,
    inputs: &[InPort {
        topic: GROUND_TRUTH,
        options: LATEST.polled(),
        max_age: MaxAge::Seconds(0.25),
    }],
    outputs: &[CAMERA_FRAME],
    after: &["sim"],
    rate_hz: 30.0,
    realtime_priority: 0,
    watchdog_s: 0.0,
};

/// The vision process: camera (or rendered frames) → ArUco → MarkerMeasurement.
pub const VISION: ProcessSpec = ProcessSpec {
    name: "vision",
    binary: "remora_vision",
    summary: "vision: camera frames to ArUco marker measurements (Python, OpenCV)",
    runtime: Runtime::Python,
    role: Role::Flight,
    inputs: &[
        InPort {
            topic: CAMERA_FRAME,
            options: SubscriberOptions::frames(),
            max_age: MaxAge::Unlimited,
        },
        // the attitude prior (IPPE disambiguation): drained once per frame by the extension's
        // `follower_state_subscriber` (buffer 16, polled)
        input(
            FOLLOWER_STATE,
            SubscriberOptions::lossless(16).polled(),
            STATE_AGE,
        ),
    ],
    outputs: &[MARKER],
    after: &[],
    rate_hz: 30.0,
    realtime_priority: 0,
    watchdog_s: WATCHDOG_S,
};

pub const ESTIMATOR: ProcessSpec = ProcessSpec {
    name: "estimator",
    binary: "remora-estimator",
    summary: "Carrier estimator (Kalman filter, latency-exact fusion)",
    runtime: Runtime::Rust,
    role: Role::Flight,
    inputs: &[
        input(MARKER, STREAM, MARKER_AGE),
        // drained on every wake-up (marker or tick): no wake-up per state
        input(FOLLOWER_STATE, STREAM.polled(), STATE_AGE),
        // the Carrier's telemetry (5-10 Hz), drained on every wake-up
        input(
            CARRIER_TELEMETRY,
            STREAM.polled(),
            "inputs.carrier_telemetry_max_age_s",
        ),
    ],
    outputs: &[CARRIER_ESTIMATE],
    after: &["mavlink"],
    rate_hz: 100.0,
    realtime_priority: 48,
    watchdog_s: WATCHDOG_S,
};

/// Steps on its 50 Hz tick and at once on an estimate carrying a new capture.
pub const GUIDANCE: ProcessSpec = ProcessSpec {
    name: "guidance",
    binary: "remora-guidance",
    summary: "guidance, the outer loop (position layer and landing automaton)",
    runtime: Runtime::Rust,
    role: Role::Flight,
    inputs: &[
        input(CARRIER_ESTIMATE, LATEST, ESTIMATE_AGE),
        // read when an estimate or the tick wakes the loop
        input(FOLLOWER_STATE, LATEST.polled(), STATE_AGE),
        input(SUPERVISOR_COMMAND, LATEST.polled(), COMMAND_AGE),
    ],
    outputs: &[VELOCITY_REFERENCE],
    after: &["estimator", "supervisor"],
    rate_hz: 50.0,
    realtime_priority: 49,
    watchdog_s: WATCHDOG_S,
};

pub const CONTROL: ProcessSpec = ProcessSpec {
    name: "control",
    binary: "remora-control",
    summary: "control, the inner loop (adaptive velocity and geometric attitude layers)",
    runtime: Runtime::Rust,
    role: Role::Flight,
    inputs: &[
        input(VELOCITY_REFERENCE, LATEST, REFERENCE_AGE),
        input(FOLLOWER_STATE, STREAM, STATE_AGE),
        // read when a state or a reference wakes the loop
        input(AUTOPILOT_STATUS, LATEST.polled(), STATUS_AGE),
    ],
    outputs: &[RATE_THRUST],
    after: &["guidance"],
    rate_hz: 0.0,
    realtime_priority: 50,
    watchdog_s: WATCHDOG_S,
};

/// Topics that flow only when their source exists: the Carrier's own telemetry (a Carrier that
/// sends it on the link; the bridge does not decode it yet). Every other topic flows in every
/// flight; a flight without telemetry records none of these.
pub const CONDITIONAL_TOPICS: &[&str] = &[remora_msgs::TOPIC_CARRIER_TELEMETRY];

/// The recorder's inputs: every topic of [`TOPICS`], lossless (the service maximum: 64
/// samples, 320 ms of a 200 Hz topic; camera frames 4), polled (no listener: the recorder
/// drains them all every `remora_recorder::DRAIN_INTERVAL`, and no publisher spends a wake-up
/// on it), no age limit.
const RECORDED: [InPort; TOPICS.len()] = {
    let lossless = InPort {
        topic: FOLLOWER_STATE,
        options: SubscriberOptions::lossless(remora_bus::SAMPLE_QOS.subscriber_max_buffer_size)
            .polled(),
        max_age: MaxAge::Unlimited,
    };
    let mut ports = [lossless; TOPICS.len()];
    let mut i = 0;
    while i < TOPICS.len() {
        ports[i].topic = TOPICS[i];
        if is_frame(TOPICS[i]) {
            ports[i].options =
                SubscriberOptions::lossless(remora_bus::FRAME_QOS.subscriber_max_buffer_size)
                    .polled();
        }
        i += 1;
    }
    ports
};

/// Whether `t` carries camera frames (pixels + FrameHeader), not fixed-size samples.
pub const fn is_frame(t: TopicInfo) -> bool {
    let (a, b) = (
        t.type_name.as_bytes(),
        remora_msgs::FRAME_TYPE_NAME.as_bytes(),
    );
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

pub const RECORDER: ProcessSpec = ProcessSpec {
    name: "recorder",
    binary: "remora-recorder",
    summary: "flight recorder: every topic into one MCAP flight log",
    runtime: Runtime::Rust,
    role: Role::Flight,
    // every topic of remora_msgs::TOPICS
    inputs: &RECORDED,
    outputs: &[],
    after: &[],
    rate_hz: 0.0,
    realtime_priority: 40,
    watchdog_s: WATCHDOG_S,
};

/// An input of the viewer: every sample between two drains (the service maximum, 64; camera
/// frames 2, newest kept), polled (it wakes on its own tick), no age limit.
const fn watched(topic: TopicInfo) -> InPort {
    InPort {
        topic,
        options: if is_frame(topic) {
            SubscriberOptions::frames().polled()
        } else {
            SubscriberOptions::lossless(remora_bus::SAMPLE_QOS.subscriber_max_buffer_size).polled()
        },
        max_age: MaxAge::Unlimited,
    }
}

/// The live Foxglove WebSocket view (`[viewer] listen`): every topic, read only while a client
/// is connected. Optional: its unit is installed, not enabled (not wanted by remora.target);
/// `remora sitl --viewer ADDR` starts it in SITL, last, ready when its port accepts.
pub const VIEWER: ProcessSpec = ProcessSpec {
    name: "viewer",
    summary: "live view: the Foxglove channels over Foxglove WebSocket on [viewer] listen (default 127.0.0.1:8765)",
    binary: "remora-viewer",
    runtime: Runtime::Rust,
    role: Role::Flight,
    // opened only while a client is connected; drained 50 times a second
    inputs: &[
        watched(FOLLOWER_STATE),
        watched(MARKER),
        watched(CARRIER_ESTIMATE),
        watched(VELOCITY_REFERENCE),
        watched(SETPOINT_SENT),
        watched(SUPERVISOR_COMMAND),
        watched(AUTOPILOT_STATUS),
        watched(GROUND_TRUTH),
        watched(CAMERA_FRAME),
    ],
    outputs: &[],
    after: &[],
    rate_hz: 0.0,
    realtime_priority: 0,
    watchdog_s: WATCHDOG_S,
};

/// The supervisor (under systemd: monitor and failsafes only).
pub const SUPERVISOR: ProcessSpec = ProcessSpec {
    name: "supervisor",
    binary: "remora-supervisor",
    summary: "supervisor (systemd mode): watches the inputs, decides the failsafes, spawns nothing",
    runtime: Runtime::Rust,
    role: Role::Flight,
    // The first output of every flight process (ready = first sample out): the policy reads
    // the first four; marker and rate_thrust tell vision and control ready and alive
    // (`remora_supervisor::supervisor`).
    // read on the tick: no listeners, publishers spend no wake-up on the supervisor
    inputs: &[
        input(CARRIER_ESTIMATE, LATEST.polled(), ESTIMATE_AGE),
        input(AUTOPILOT_STATUS, LATEST.polled(), STATUS_AGE),
        input(FOLLOWER_STATE, LATEST.polled(), STATE_AGE),
        input(VELOCITY_REFERENCE, LATEST.polled(), REFERENCE_AGE),
        input(MARKER, LATEST.polled(), MARKER_AGE),
        // a command answers a Follower state: as fresh as one
        input(RATE_THRUST, LATEST.polled(), STATE_AGE),
    ],
    outputs: &[SUPERVISOR_COMMAND],
    after: &["mavlink"],
    rate_hz: 20.0,
    realtime_priority: 0,
    watchdog_s: WATCHDOG_S,
};

/// The processes of a SITL flight in start order, with the measurement-model camera or the
/// rendering one. The supervisor is the caller of this list, not in it.
pub fn sitl_processes(render: bool) -> Vec<ProcessSpec> {
    let mut p = vec![RECORDER, SIM, MAVLINK];
    if render {
        p.push(CAMERA_RENDER);
        p.push(VISION);
    } else {
        p.push(CAMERA_MODEL);
    }
    p.extend([ESTIMATOR, GUIDANCE, CONTROL]);
    p
}

/// Processes with a unit on the vehicle that is installed but not enabled (not wanted by
/// remora.target): started by hand (`systemctl start remora-viewer`).
pub fn optional_vehicle_processes() -> Vec<ProcessSpec> {
    vec![VIEWER]
}

/// The processes on the vehicle (systemd units), the supervisor included.
pub fn vehicle_processes() -> Vec<ProcessSpec> {
    vec![
        RECORDER, MAVLINK, VISION, ESTIMATOR, SUPERVISOR, GUIDANCE, CONTROL,
    ]
}

/// The processes a scenario's `[[faults]]` may kill or stall: the flight processes SITL runs
/// (not the simulator and the camera, which stand in for the world, nor the supervisor, which
/// is `remora sitl` itself).
pub fn fault_processes() -> Vec<&'static str> {
    sitl_processes(true)
        .iter()
        .filter(|p| p.role == Role::Flight)
        .map(|p| p.name)
        .collect()
}

/// Every process spec, each once (the vision name has two binaries: the real one and the
/// SITL measurement model).
pub fn all_processes() -> [ProcessSpec; 11] {
    [
        SIM,
        MAVLINK,
        CAMERA_MODEL,
        CAMERA_RENDER,
        VISION,
        ESTIMATOR,
        GUIDANCE,
        CONTROL,
        RECORDER,
        SUPERVISOR,
        VIEWER,
    ]
}

/// The spec of a binary (`remora-estimator`) or Python module (`remora_vision`).
pub fn by_binary(binary: &str) -> Option<ProcessSpec> {
    all_processes().into_iter().find(|p| p.binary == binary)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The processes that publish `topic` in `graph`.
    fn producers(graph: &[ProcessSpec], topic: &str) -> Vec<&'static str> {
        graph
            .iter()
            .filter(|p| p.writes(topic))
            .map(|p| p.name)
            .collect()
    }

    #[test]
    fn every_input_has_one_producer_that_starts_before() {
        for render in [false, true] {
            let mut graph = sitl_processes(render);
            graph.push(SUPERVISOR);
            for p in &graph {
                for input in p.input_topics() {
                    let by = producers(&graph, input);
                    if p.name == "recorder" && by.is_empty() {
                        // the recorder records whatever is published (frames only rendered)
                        continue;
                    }
                    assert_eq!(by.len(), 1, "{}: {input} is published by {by:?}", p.name);
                }
                for dep in p.after {
                    assert!(
                        graph.iter().any(|q| q.name == *dep),
                        "{}: unknown dependency {dep}",
                        p.name
                    );
                }
            }
        }
        // on the vehicle the vision process reads its camera itself (V4L2), and the simulator's
        // ground truth does not exist
        let vehicle = vehicle_processes();
        for p in vehicle.iter().filter(|p| p.name != "recorder") {
            for input in p
                .input_topics()
                .filter(|t| *t != remora_msgs::TOPIC_CAMERA_FRAME)
            {
                let by = producers(&vehicle, input);
                assert_eq!(by.len(), 1, "{}: {input} is published by {by:?}", p.name);
            }
        }
    }

    #[test]
    fn every_topic_of_the_table_is_produced_and_recorded_and_no_other() {
        for t in TOPICS {
            assert!(
                !producers(&all_processes(), t.name).is_empty(),
                "nobody publishes {}",
                t.name
            );
            assert!(RECORDER.reads(t.name), "the recorder misses {}", t.name);
        }
        for p in all_processes() {
            for t in p
                .inputs
                .iter()
                .map(|i| i.topic)
                .chain(p.outputs.iter().copied())
            {
                assert_eq!(
                    remora_msgs::topic_info(t.name),
                    Some(t),
                    "{}: {} is not in remora_msgs::TOPICS with this type",
                    p.name,
                    t.name
                );
            }
        }
    }

    #[test]
    fn every_port_fits_its_topic_qos_and_names_a_valid_age() {
        for p in all_processes() {
            for i in p.inputs {
                let qos = if is_frame(i.topic) {
                    remora_bus::FRAME_QOS
                } else {
                    remora_bus::SAMPLE_QOS
                };
                assert!(
                    (1..=qos.subscriber_max_buffer_size).contains(&i.options.buffer_size)
                        && i.options.history <= qos.history_size,
                    "{}: {} {:?}",
                    p.name,
                    i.topic.name,
                    i.options
                );
                if let MaxAge::Seconds(s) = i.max_age {
                    assert!(s > 0.0, "{}: {}", p.name, i.topic.name);
                }
            }
            let names: Vec<_> = p.input_topics().collect();
            for (k, n) in names.iter().enumerate() {
                assert!(!names[k + 1..].contains(n), "{}: {n} twice", p.name);
            }
        }
    }

    #[test]
    fn the_supervisor_reads_the_readiness_signal_of_every_vehicle_process() {
        for p in vehicle_processes() {
            if let Some(topic) = p.ready_topic()
                && p.name != "supervisor"
            {
                assert!(SUPERVISOR.reads(topic), "{}: {topic}", p.name);
            }
        }
    }

    #[test]
    fn frames_are_told_apart_by_type() {
        assert!(is_frame(CAMERA_FRAME));
        assert!(!is_frame(FOLLOWER_STATE));
        assert!(!is_frame(SETPOINT_SENT));
    }

    #[test]
    fn faults_name_the_flight_processes() {
        assert_eq!(
            fault_processes(),
            [
                "recorder",
                "mavlink",
                "vision",
                "estimator",
                "guidance",
                "control"
            ]
        );
    }

    #[test]
    fn names_are_unique() {
        let graph = vehicle_processes();
        for (i, p) in graph.iter().enumerate() {
            assert!(
                graph[i + 1..].iter().all(|q| q.name != p.name),
                "{}",
                p.name
            );
        }
    }
}
