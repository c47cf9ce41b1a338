//! The latency figures of real SITL flights, printed (the `latency` test asserts only their
//! structure): every hop (publish → receive), every stage, both end-to-end chains
//! (state_to_wire: FollowerState from the autopilot → SET_ATTITUDE_TARGET on the wire;
//! capture_to_wire: camera capture → the command using it) and the control and bridge loop
//! periods, p50 / p99 / max in µs; then the same for a flight whose control stage is delayed by
//! 3 ms (`REMORA_CONTROL_TEST_DELAY_US`), to show where a delay lands.
//!
//! Then, in the same run on the same machine, the transport floor of the state path: the two
//! iceoryx2 wake-ups it crosses (FollowerState bridge → control, RateThrustCommand control →
//! bridge), each as the services wait (remora-bus's Waiter, a tick attached), measured by the
//! transport bench's code, plus the flight's `bridge_rx` (decode + publish: compute, no wait);
//! and the ratio of the flight's `state_to_wire` to that floor (issue 17's targets: p50 ≤ 2 ×
//! (hops p50 + compute), p99 ≤ 2 × (hops p99)). The control step and the encode are not in the
//! floor's compute (≈ 2–4 µs, `cargo bench -p remora --bench graph_overhead`), so the ratio
//! errs high.
//!
//! Run: `cargo build --release --workspace --bins && cargo bench -p remora --bench latency`
//! (two real-time flights, ≈ 40 s; figures on a loaded machine are not the board's). Env:
//! `REMORA_BENCH_SCENARIO` (default `scenarios/paper-circle-025-vision.toml`). Asserts nothing.

use serde_json::Value;
use std::path::{Path, PathBuf};

#[allow(dead_code)] // its own `main` and cases
#[path = "transport.rs"]
mod transport;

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

/// The state path's transport floor and the flight's ratio to it (module doc).
fn floor(r: &Value) {
    use remora_msgs::{FollowerState, RateThrustCommand};
    use transport::{Wake, from_bytes, iceoryx2};
    let (n, hz) = (3000, 1000);
    let state: FollowerState = from_bytes(&vec![0u8; size_of::<FollowerState>()]);
    let command: RateThrustCommand = from_bytes(&vec![0u8; size_of::<RateThrustCommand>()]);
    let hs = iceoryx2(state, n, hz, Wake::WaitSet, 0, "floor-state");
    let hc = iceoryx2(command, n, hz, Wake::WaitSet, 0, "floor-command");
    let l = &r["latency_us"];
    let f = |v: &Value, q: &str| v[q].as_f64().unwrap_or(f64::NAN);
    let compute = f(&l["stages"]["bridge_rx"], "p50");
    let floor50 = hs.percentile(50.0) + hc.percentile(50.0) + compute;
    let floor99 = hs.percentile(99.0) + hc.percentile(99.0);
    let s2w = &l["state_to_wire"];
    println!("state path against its transport floor (same run, same machine), µs:");
    for (name, d) in [
        ("hop FollowerState (Waiter)", &hs),
        ("hop RateThrustCommand (Waiter)", &hc),
    ] {
        println!(
            "  {name:<32} n={:<6} p50 {:>9.1} µs  p99 {:>9.1} µs  max {:>9.1} µs",
            d.len(),
            d.percentile(50.0),
            d.percentile(99.0),
            d.max()
        );
    }
    println!("  compute (flight's bridge_rx p50)  {compute:.1} µs");
    println!("  floor: p50 {floor50:.1} µs (hops p50 + compute), p99 {floor99:.1} µs (hops p99)");
    println!(
        "  state_to_wire: p50 {} µs, p99 {} µs",
        s2w["p50"], s2w["p99"]
    );
    println!(
        "  ratio state_to_wire / floor: p50 {:.2}, p99 {:.2} (target ≤ 2)",
        f(s2w, "p50") / floor50,
        f(s2w, "p99") / floor99
    );
    let st = &l["stages"];
    println!(
        "  stages beyond their hop (p50): control_step − hop FollowerState {:.1} µs, bridge_tx − hop RateThrustCommand {:.1} µs",
        f(&st["control_step"], "p50") - hs.percentile(50.0),
        f(&st["bridge_tx"], "p50") - hc.percentile(50.0)
    );
}

fn main() {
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
