//! The latency figures of real SITL flights, printed (the `latency` test asserts only their
//! structure): every hop (publish → receive), every stage, both end-to-end chains
//! (state_to_wire: FollowerState from the autopilot → SET_ATTITUDE_TARGET on the wire;
//! capture_to_wire: camera capture → the command using it) and the control and bridge loop
//! periods, p50 / p99 / max in µs; then the same for a flight whose control stage is delayed by
//! 3 ms (`REMORA_CONTROL_TEST_DELAY_US`), to show where a delay lands.
//!
//! Then, in the same run on the same machine, the floor of the state path: the two iceoryx2
//! wake-ups it crosses (FollowerState bridge → control, RateThrustCommand control → bridge),
//! each on remora-bus's Waiter with a tick attached as the services wait, plus the compute (the
//! flight's `bridge_rx`, decode + publish with no wait in it, and, timed here in-process, one
//! control step and the bridge's command path: checks, encode, `sendto`). The hops three ways:
//! two threads of one process at 1 kHz (the transport bench's case, issue 17's floor: p50 ≤ 2 ×
//! (hops p50 + compute), p99 ≤ 2 × (hops p99)); two processes at the flight's state rate
//! (`sitl.state_rate_hz`) at the services' SCHED_FIFO priorities (`graph::MAVLINK`,
//! `graph::CONTROL`), as the flight crosses them; and the same normally scheduled. The ratio
//! of the flight's `state_to_wire` to each floor.
//!
//! Run: `cargo build --release --workspace --bins && cargo bench -p remora --bench latency`
//! (two real-time flights, ≈ 40 s; figures on a loaded machine are not the board's). Env:
//! `REMORA_BENCH_SCENARIO` (default `scenarios/paper-circle-025-vision.toml`). Asserts nothing.

use serde_json::Value;
use std::path::{Path, PathBuf};

#[allow(dead_code)] // its own `main` and cases
#[path = "transport.rs"]
mod transport;

#[allow(dead_code)] // what the other benches use
mod common;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fly(scenario: &str, tag: &str, env: &[(&str, &str)]) -> Value {
    let namespace = format!("bench-{tag}-{}", std::process::id());
    let run_dir = std::env::temp_dir().join(&namespace);
    let out = std::process::Command::new(root().join("target/release/remora"))
        .current_dir(root())
        .args([
            "sitl",
            "--scenario",
            scenario,
            "--json",
            "--namespace",
            &namespace,
        ])
        .arg("--run-dir")
        .arg(&run_dir)
        .envs(env.iter().copied())
        .output()
        .expect("target/release/remora (cargo build --release --workspace --bins)");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "no JSON report ({e}): {}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn row(name: &str, d: &Value) {
    println!(
        "  {name:<28} n={:<6} p50 {:>9} µs  p99 {:>9} µs  max {:>9} µs",
        d["n"], d["p50"], d["p99"], d["max"]
    );
}

fn table(title: &str, r: &Value) {
    let l = &r["latency_us"];
    println!("{title} (outcome {}):", r["outcome"]);
    row("state_to_wire", &l["state_to_wire"]);
    row("capture_to_wire", &l["capture_to_wire"]);
    for (group, key) in [("stage", "stages"), ("recorder lag", "recorder_lag")] {
        if let Some(m) = l[key].as_object() {
            for (name, d) in m {
                row(&format!("{group} {name}"), d);
            }
        }
    }
    if let Some(j) = r["jitter"].as_object() {
        for (name, d) in j {
            row(&format!("period {name}"), &d["period_us"]);
        }
    }
}

/// The state path's floor and the flight's ratio to it (module doc).
fn floor(r: &Value) {
    use remora::latency::Dist;
    use remora_config::{Config, graph};
    use remora_msgs::{FollowerState, RateThrustCommand};
    use transport::{Wake, from_bytes, iceoryx2, iceoryx2_other_process};
    let config = Config::default();
    let n = 2000;
    let hz = config.sitl.state_rate_hz.round() as u64;
    let (bridge, control) = (
        graph::MAVLINK.realtime_priority,
        graph::CONTROL.realtime_priority,
    );
    let state: FollowerState = from_bytes(&vec![0u8; size_of::<FollowerState>()]);
    let command: RateThrustCommand = from_bytes(&vec![0u8; size_of::<RateThrustCommand>()]);
    // the transport bench's case: the floor
    let ts = iceoryx2(state, n, 1000, Wake::WaitSet, 0, "thread-state");
    let tc = iceoryx2(command, n, 1000, Wake::WaitSet, 0, "thread-command");
    // as the flight crosses them: two processes at the flight's rate, real-time as in flight
    let fs = iceoryx2_other_process("state", state, n, hz, control, bridge, "rt-state");
    let fc = iceoryx2_other_process("command", command, n, hz, bridge, control, "rt-command");
    // the same, normally scheduled: what the real-time classes cost a hop
    let ns = iceoryx2_other_process("state", state, n, hz, 0, 0, "cfs-state");
    let nc = iceoryx2_other_process("command", command, n, hz, 0, 0, "cfs-command");
    let (step, encode_send) = common::state_path_compute(&config, 20_000);
    let l = &r["latency_us"];
    let f = |v: &Value, q: &str| v[q].as_f64().unwrap_or(f64::NAN);
    let bridge_rx = f(&l["stages"]["bridge_rx"], "p50");
    let compute = bridge_rx + step.percentile(50.0) + encode_send.percentile(50.0);
    let s2w = &l["state_to_wire"];
    println!("state path against its floor (same run, same machine), µs:");
    let dist_row = |name: &str, d: &Dist| {
        println!(
            "  {name:<52} n={:<6} p50 {:>8.1}  p99 {:>8.1}  max {:>8.1}",
            d.len(),
            d.percentile(50.0),
            d.percentile(99.0),
            d.max()
        );
    };
    dist_row("hop FollowerState: two threads, 1 kHz", &ts);
    dist_row("hop RateThrustCommand: two threads, 1 kHz", &tc);
    dist_row(
        &format!("hop FollowerState: two processes, {hz} Hz, FIFO {bridge} → {control}"),
        &fs,
    );
    dist_row(
        &format!("hop RateThrustCommand: two processes, {hz} Hz, FIFO {control} → {bridge}"),
        &fc,
    );
    dist_row(
        &format!("hop FollowerState: two processes, {hz} Hz, normal"),
        &ns,
    );
    dist_row(
        &format!("hop RateThrustCommand: two processes, {hz} Hz, normal"),
        &nc,
    );
    dist_row("control step (in-process)", &step);
    dist_row("bridge on_command + link send (in-process)", &encode_send);
    println!("  bridge decode + publish (the flight's bridge_rx p50)  {bridge_rx:.1}");
    println!("  state_to_wire: p50 {}, p99 {}", s2w["p50"], s2w["p99"]);
    for (name, hs, hc) in [
        ("two threads, 1 kHz (target ≤ 2)", &ts, &tc),
        ("as in flight", &fs, &fc),
        ("two processes, normal", &ns, &nc),
    ] {
        let floor50 = hs.percentile(50.0) + hc.percentile(50.0) + compute;
        let floor99 = hs.percentile(99.0) + hc.percentile(99.0);
        println!(
            "  floor with the hops {name}: p50 {floor50:.1} (hops + compute {compute:.1}), p99 {floor99:.1} (hops); ratio p50 {:.2}, p99 {:.2}",
            f(s2w, "p50") / floor50,
            f(s2w, "p99") / floor99
        );
    }
    let st = &l["stages"];
    println!(
        "  stages beyond the hops as in flight (p50): control_step − hop FollowerState {:.1}, bridge_tx − hop RateThrustCommand {:.1}",
        f(&st["control_step"], "p50") - fs.percentile(50.0),
        f(&st["bridge_tx"], "p50") - fc.percentile(50.0)
    );
}

fn main() {
    if transport::run_peer_if_asked() {
        return;
    }
    let scenario = std::env::var("REMORA_BENCH_SCENARIO")
        .unwrap_or_else(|_| "scenarios/paper-circle-025-vision.toml".into());
    let flight = fly(&scenario, "latency", &[]);
    table(&scenario, &flight);
    floor(&flight);
    table(
        "scenarios/paper-circle-025-mocap.toml, control delayed by 3000 µs",
        &fly(
            "scenarios/paper-circle-025-mocap.toml",
            "delay",
            &[("REMORA_CONTROL_TEST_DELAY_US", "3000")],
        ),
    );
}
