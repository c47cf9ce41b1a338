//! The process graph: which processes exist, what each reads and writes, in which order they
//! start, how systemd watches them. `remora sitl` starts the SITL graph from this table; the
//! systemd units, the target, the real-time drop-ins and install.sh's lists (deploy/) are
//! generated from it (`remora deploy-files`, [`crate::deploy`]; a test fails when the committed
//! files differ); every service's `--help` prints its entry.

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
    /// Topics it subscribes to.
    pub inputs: &'static [&'static str],
    /// Topics it publishes. The first one is its readiness signal: ready = first sample out.
    pub outputs: &'static [&'static str],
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

/// The watchdog period of the flight processes, s: a loop stalled this long is killed and
/// restarted by systemd (the bridge's own setpoint timeout has handed back long before).
pub const WATCHDOG_S: f64 = 5.0;

use remora_msgs::{
    TOPIC_AUTOPILOT_STATUS as AUTOPILOT_STATUS, TOPIC_CAMERA_FRAME as CAMERA_FRAME,
    TOPIC_CARRIER_ESTIMATE as CARRIER_ESTIMATE, TOPIC_CARRIER_TELEMETRY as CARRIER_TELEMETRY,
    TOPIC_FOLLOWER_STATE as FOLLOWER_STATE, TOPIC_GROUND_TRUTH as GROUND_TRUTH,
    TOPIC_MARKER as MARKER, TOPIC_RATE_THRUST as RATE_THRUST, TOPIC_SETPOINT_SENT as SETPOINT_SENT,
    TOPIC_SUPERVISOR_COMMAND as SUPERVISOR_COMMAND, TOPIC_VELOCITY_REFERENCE as VELOCITY_REFERENCE,
};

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
    inputs: &[RATE_THRUST, SUPERVISOR_COMMAND, CARRIER_ESTIMATE],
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
    inputs: &[GROUND_TRUTH],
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
    inputs: &[GROUND_TRUTH],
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
    inputs: &[CAMERA_FRAME],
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
    inputs: &[MARKER, FOLLOWER_STATE, CARRIER_TELEMETRY],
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
    inputs: &[CARRIER_ESTIMATE, FOLLOWER_STATE, SUPERVISOR_COMMAND],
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
    inputs: &[VELOCITY_REFERENCE, FOLLOWER_STATE, AUTOPILOT_STATUS],
    outputs: &[RATE_THRUST],
    after: &["guidance"],
    rate_hz: 0.0,
    realtime_priority: 50,
    watchdog_s: WATCHDOG_S,
};

pub const RECORDER: ProcessSpec = ProcessSpec {
    name: "recorder",
    binary: "remora-recorder",
    summary: "flight recorder: every topic into one MCAP flight log",
    runtime: Runtime::Rust,
    role: Role::Flight,
    inputs: &[
        FOLLOWER_STATE,
        MARKER,
        CARRIER_ESTIMATE,
        CARRIER_TELEMETRY,
        VELOCITY_REFERENCE,
        RATE_THRUST,
        SUPERVISOR_COMMAND,
        AUTOPILOT_STATUS,
        GROUND_TRUTH,
        CAMERA_FRAME,
        SETPOINT_SENT,
    ],
    outputs: &[],
    after: &[],
    rate_hz: 0.0,
    realtime_priority: 40,
    watchdog_s: WATCHDOG_S,
};

/// The live Foxglove WebSocket view (`[viewer] listen`): every topic, read only while a client
/// is connected. Optional: its unit is installed, not enabled (not wanted by remora.target);
/// `remora sitl --viewer ADDR` starts it in SITL, last, ready when its port accepts.
pub const VIEWER: ProcessSpec = ProcessSpec {
    name: "viewer",
    summary: "live view: the Foxglove channels over Foxglove WebSocket on [viewer] listen (default 127.0.0.1:8765)",
    binary: "remora-viewer",
    runtime: Runtime::Rust,
    role: Role::Flight,
    inputs: &[
        FOLLOWER_STATE,
        MARKER,
        CARRIER_ESTIMATE,
        VELOCITY_REFERENCE,
        SETPOINT_SENT,
        SUPERVISOR_COMMAND,
        AUTOPILOT_STATUS,
        GROUND_TRUTH,
        CAMERA_FRAME,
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
    inputs: &[
        CARRIER_ESTIMATE,
        AUTOPILOT_STATUS,
        FOLLOWER_STATE,
        VELOCITY_REFERENCE,
        MARKER,
        RATE_THRUST,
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

    #[test]
    fn every_input_is_produced_and_starts_after_a_producer() {
        for render in [false, true] {
            let graph = sitl_processes(render);
            // The recorder records whatever is published, camera frames only when rendered.
            for p in graph.iter().filter(|p| p.name != "recorder") {
                for input in p.inputs {
                    let producer = graph.iter().any(|q| q.outputs.contains(input))
                        || SUPERVISOR.outputs.contains(input);
                    assert!(producer, "{}: nobody publishes {input}", p.name);
                }
                for dep in p.after {
                    assert!(
                        graph.iter().any(|q| q.name == *dep) || *dep == "supervisor",
                        "{}: unknown dependency {dep}",
                        p.name
                    );
                }
            }
        }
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
