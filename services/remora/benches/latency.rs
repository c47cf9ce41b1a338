//! The latency figures of real SITL flights, printed (the `latency` test asserts only their
//! structure): every hop (publish → receive), every stage, both end-to-end chains
//! (state_to_wire: FollowerState from the autopilot → SET_ATTITUDE_TARGET on the wire;
//! capture_to_wire: camera capture → the command using it) and the control and bridge loop
//! periods, p50 / p99 / max in µs; then the same for a flight whose control stage is delayed by
//! 3 ms (`REMORA_CONTROL_TEST_DELAY_US`), to show where a delay lands.
//!
//! Run: `cargo build --release --workspace --bins && cargo bench -p remora --bench latency`
//! (two real-time flights, ≈ 40 s; figures on a loaded machine are not the board's). Env:
//! `REMORA_BENCH_SCENARIO` (default `scenarios/paper-circle-025-vision.toml`). Asserts nothing.

use serde_json::Value;
use std::path::{Path, PathBuf};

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
    for (group, key) in [("hop", "hops"), ("stage", "stages")] {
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

fn main() {
    let scenario = std::env::var("REMORA_BENCH_SCENARIO")
        .unwrap_or_else(|_| "scenarios/paper-circle-025-vision.toml".into());
    table(&scenario, &fly(&scenario, "latency", &[]));
    table(
        "scenarios/paper-circle-025-mocap.toml, control delayed by 3000 µs",
        &fly(
            "scenarios/paper-circle-025-mocap.toml",
            "delay",
            &[("REMORA_CONTROL_TEST_DELAY_US", "3000")],
        ),
    );
}
