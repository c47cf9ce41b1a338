//! The whole graph's overhead on the state path: end-to-end latency (FollowerState received
//! from the autopilot → SET_ATTITUDE_TARGET bytes handed to the socket, from a real SITL
//! flight's log) minus the sum of the stages' own compute, measured here in-process on the
//! same code: the bridge's decode → FollowerState publish (`bridge_rx` of the log: no wait in
//! it, all compute), one control step (velocity + attitude layers), and the bridge's send path
//! (`Bridge::on_command`: checks + SET_ATTITUDE_TARGET encode; `Link::send`: MAVLink 2 bytes +
//! `sendto`). What remains is what the graph costs: iceoryx2 hops,
//! wake-ups, gates, scheduling.
//!
//! Run: `cargo build --release --workspace --bins && cargo bench -p remora --bench graph_overhead`
//! (one SITL flight, ≈ 15 s). Env: `REMORA_BENCH_SCENARIO` (default
//! `scenarios/paper-circle-025-vision.toml`), `REMORA_BENCH_LOG` (use this flight log instead of
//! flying). Asserts nothing.

mod common;

use remora::latency::{Dist, LatencyReport};
use remora_config::Config;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn flight_log() -> PathBuf {
    if let Some(p) = std::env::var_os("REMORA_BENCH_LOG") {
        return p.into();
    }
    let scenario = std::env::var("REMORA_BENCH_SCENARIO")
        .unwrap_or_else(|_| "scenarios/paper-circle-025-vision.toml".into());
    let run_dir = std::env::temp_dir().join(format!("remora-overhead-{}", std::process::id()));
    let out = std::process::Command::new(root().join("target/release/remora"))
        .current_dir(root())
        .args(["sitl", "--scenario", &scenario, "--json", "--run-dir"])
        .arg(&run_dir)
        .output()
        .expect("target/release/remora (cargo build --release --workspace --bins)");
    let report: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("remora sitl --json printed its report");
    PathBuf::from(
        report["sitl"]["flight_logs"][0]
            .as_str()
            .expect("a flight log"),
    )
}

fn row(name: &str, d: &Dist) {
    println!(
        "  {name:<40} n={:<6} p50 {:>8.2} µs  p99 {:>8.2} µs  max {:>9.1} µs",
        d.len(),
        d.percentile(50.0),
        d.percentile(99.0),
        d.max()
    );
}

fn main() {
    let (control, encode_send) = common::state_path_compute(&Config::default(), 20_000);

    let log_path = flight_log();
    let log = remora_recorder::FlightLog::open(&log_path).expect("the flight log");
    let latency = LatencyReport::from_log(&log).expect("latency report");
    let bridge_rx = latency.stages["bridge_rx"].clone();
    let e2e = &latency.state_to_wire;
    println!("graph overhead, state path, from {}", log_path.display());
    row("end to end: state_to_wire (flight)", e2e);
    row("bridge decode + FollowerState publish", &bridge_rx);
    row("control step (in-process)", &control);
    row("bridge on_command + link send (in-process)", &encode_send);
    for q in [50.0, 99.0] {
        let compute = bridge_rx.percentile(q) + control.percentile(q) + encode_send.percentile(q);
        let total = e2e.percentile(q);
        println!(
            "  p{q:<3} end to end {total:>8.1} µs − compute {compute:>6.1} µs = graph overhead {:>8.1} µs ({:.0} % of the end to end)",
            total - compute,
            100.0 * (total - compute) / total
        );
    }
}
