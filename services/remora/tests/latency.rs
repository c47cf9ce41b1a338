//! Latency profiling, end to end: real SITL flights (every process of the graph, the real
//! detector on rendered QVGA frames) whose `remora sitl --json` report must carry the latency
//! chain complete (every hop of the graph, both end-to-end measures), CPU and memory of every
//! process, the loop jitter; and a deliberately delayed stage (the control process's test hook
//! `REMORA_CONTROL_TEST_DELAY_US`) must show up in the control stage and not elsewhere.
//!
//! Structural assertions only, no wall-clock bound: every hop and stage is measured on many
//! samples, the percentiles are ordered, a capture reaches the wire after its detection, a
//! delay injected in one stage shows up as at least that delay in that stage and dominates the
//! stages around it. The figures themselves (p50/p99/max per hop and stage, the loops' periods)
//! are printed by `cargo bench -p remora --bench latency` and `remora sitl`. As root the graph's
//! SCHED_FIFO priorities must have been granted. The flights run one at a time (two at once
//! on two cores would measure each other), each in its own namespace; the flight's own watchdog
//! ends it. Needs the workspace's binaries beside this one (`cargo test --workspace --release`,
//! as scripts/test runs) and the .venv.

use remora::latency::graph_hop_topics;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// One flight at a time (the test harness runs tests in parallel threads).
static ONE_FLIGHT: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn fly(scenario: &str, tag: &str, env: &[(&str, &str)]) -> Value {
    let _one = ONE_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_remora"));
    assert!(
        bin.with_file_name("remora-mavlink").exists(),
        "the graph's binaries are not beside {}: run cargo test --workspace (or build --workspace --bins)",
        bin.display()
    );
    let namespace = format!("lat-{tag}-{}", std::process::id());
    let run_dir = std::env::temp_dir().join(&namespace);
    let mut cmd = Command::new(&bin);
    cmd.current_dir(root())
        .args(["sitl", "--scenario", scenario, "--json", "--namespace"])
        .arg(&namespace)
        .arg("--run-dir")
        .arg(&run_dir);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().expect("remora sitl runs");
    let report: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "no JSON report ({e}); stderr:\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    report
}

/// Whether every process with a graph priority got it; as root it must have.
fn realtime_granted(r: &Value) -> bool {
    let got = &r["sitl"]["realtime_priority"];
    // every process the graph gives a priority (shared/config/src/graph.rs)
    let granted = remora_config::graph::sitl_processes(true)
        .iter()
        .filter(|p| p.realtime_priority > 0)
        .all(|p| got[p.name].as_u64() == Some(u64::from(p.realtime_priority)));
    #[allow(unsafe_code)]
    // SAFETY: geteuid has no side effects
    let root = unsafe { libc::geteuid() } == 0;
    assert!(
        granted || !root,
        "running as root, yet the SCHED_FIFO priorities were not all granted: {got}"
    );
    granted
}

/// A distribution with ordered percentiles.
fn ordered(d: &Value, what: &str) {
    assert!(
        p(d, "p50") <= p(d, "p99") && p(d, "p99") <= p(d, "max"),
        "{what}: {d}"
    );
}

fn p(v: &Value, q: &str) -> f64 {
    v[q].as_f64()
        .unwrap_or_else(|| panic!("{q} missing in {v}"))
}

#[test]
fn a_vision_flight_reports_every_hop_both_chains_cpu_memory_and_jitter() {
    let r = fly("scenarios/paper-circle-025-vision.toml", "full", &[]);
    let l = &r["latency_us"];
    realtime_granted(&r);
    // every graph topic, and the camera's, recorded on many samples
    for topic in graph_hop_topics().chain([remora_msgs::TOPIC_CAMERA_FRAME]) {
        let h = &l["recorder_lag"][topic];
        assert!(h["n"].as_u64().unwrap_or(0) >= 10, "hop {topic}: {h}");
        assert!(p(h, "p50") > 0.0, "hop {topic}: {h}");
        ordered(h, topic);
    }
    let s2w = &l["state_to_wire"];
    assert!(s2w["n"].as_u64().unwrap() >= 100, "{s2w}");
    ordered(s2w, "state_to_wire");
    let c2w = &l["capture_to_wire"];
    assert!(c2w["n"].as_u64().unwrap() >= 10, "{c2w}");
    ordered(c2w, "capture_to_wire");
    // a capture reaches the wire after the detector: the chain contains the detection stage
    assert!(p(c2w, "p50") > p(&l["stages"]["detection"], "p50"), "{l}");
    for stage in [
        "camera",
        "detection",
        "estimator",
        "guidance",
        "control",
        "bridge_rx",
        "control_step",
        "bridge_tx",
    ] {
        assert!(
            l["stages"][stage]["n"].as_u64().unwrap_or(0) >= 10,
            "stage {stage}: {l}"
        );
        ordered(&l["stages"][stage], stage);
    }
    // CPU and memory of every process of the graph (and of the supervisor, `remora sitl`
    // itself), and the loops' jitter
    let graph = remora_config::graph::sitl_processes(true);
    for name in graph.iter().map(|p| p.name).chain(["supervisor"]) {
        let cpu = r["cpu"]["per_process"][name].as_f64();
        assert!(cpu.is_some_and(|c| c >= 0.0), "cpu of {name}: {}", r["cpu"]);
        let rss = r["memory"]["per_process"][name]["rss_peak_kib"].as_u64();
        assert!(
            rss.is_some_and(|k| k > 1000),
            "memory of {name}: {}",
            r["memory"]
        );
    }
    assert!(r["cpu"]["graph_percent"].as_f64().unwrap() > 0.0);
    for proc_ in ["control", "bridge"] {
        ordered(&r["jitter"][proc_]["period_us"], proc_);
        assert!(r["jitter"][proc_]["jitter_us"]["p99"].is_number());
    }
}

#[test]
fn a_delayed_control_stage_shows_up_in_the_control_stage_only() {
    const DELAY_US: f64 = 3_000.0;
    let r = fly(
        "scenarios/paper-circle-025-mocap.toml",
        "delay",
        &[("REMORA_CONTROL_TEST_DELAY_US", "3000")],
    );
    let st = &r["latency_us"]["stages"];
    // the state chain: FollowerState → command answering it carries the delay …
    let control = p(&st["control_step"], "p50");
    assert!(
        control >= DELAY_US,
        "control_step median {control} µs < the delay: {st}"
    );
    assert!(p(&r["latency_us"]["state_to_wire"], "p50") >= DELAY_US);
    // … and dominates the stages before and after it on the same chain (bridge_tx: the
    // command's hop to the bridge + its send: transport, not compute)
    for other in [&st["bridge_rx"], &st["bridge_tx"]] {
        assert!(
            p(other, "p50") < control,
            "{other} vs control_step {control} µs: {st}"
        );
    }
}
