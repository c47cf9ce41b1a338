//! Latency profiling, end to end: real SITL flights (every process of the graph, the real
//! detector on rendered QVGA frames) whose `remora sitl --json` report must carry the latency
//! chain complete (every hop of the graph, both end-to-end measures), CPU and memory of every
//! process, the loop jitter; and a deliberately delayed stage (the control process's test hook
//! `REMORA_CONTROL_TEST_DELAY_US`) must show up in the control stage and not elsewhere.
//!
//! Bounds are set where only a defect breaks them on this 2-core machine. Medians always (a
//! consumer that polls instead of waking on events, or a hop that queues, moves a median by
//! milliseconds). Tails (p99) when the flight chain runs with its SCHED_FIFO priorities
//! (`sitl.realtime`, granted to root, as CI runs): hop p99 < 1 ms and state_to_wire p99 < 2 ms,
//! the bounds, ≈ 4–7× what a flight measures here (docs/performance.md); normally
//! scheduled, the renderer's work delays wake-ups by milliseconds, so there only gross bounds.
//! As root the priorities must have been granted. The flights run one at a time (two at once
//! on two cores would measure each other), each in its own namespace; the flight's own watchdog
//! ends it. Needs the workspace's binaries beside this one (`cargo test --workspace --release`,
//! as scripts/test runs) and the .venv.

use remora::latency::GRAPH_HOP_TOPICS;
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

fn p(v: &Value, q: &str) -> f64 {
    v[q].as_f64()
        .unwrap_or_else(|| panic!("{q} missing in {v}"))
}

#[test]
fn a_vision_flight_reports_every_hop_both_chains_cpu_memory_and_jitter() {
    let r = fly("scenarios/paper-circle-025-vision.toml", "full", &[]);
    let l = &r["latency_us"];
    let realtime = realtime_granted(&r);
    let (hop_p99_us, s2w_p99_us) = if realtime {
        (1_000.0, 2_000.0)
    } else {
        (50_000.0, 50_000.0)
    };
    // every graph hop, and the camera's, measured on many samples
    for topic in GRAPH_HOP_TOPICS
        .iter()
        .chain(&[remora_msgs::TOPIC_CAMERA_FRAME])
    {
        let h = &l["hops"][*topic];
        assert!(h["n"].as_u64().unwrap_or(0) >= 10, "hop {topic}: {h}");
        assert!(p(h, "p50") > 0.0 && p(h, "p50") <= p(h, "p99") && p(h, "p99") <= p(h, "max"));
        assert!(p(h, "p50") < 1_000.0, "hop {topic} median ≥ 1 ms: {h}");
        assert!(
            p(h, "p99") < hop_p99_us,
            "hop {topic} p99 ≥ {hop_p99_us} µs: {h}"
        );
    }
    let s2w = &l["state_to_wire"];
    assert!(s2w["n"].as_u64().unwrap() >= 100, "{s2w}");
    assert!(
        p(s2w, "p50") < 2_000.0,
        "state_to_wire median ≥ 2 ms: {s2w}"
    );
    assert!(
        p(s2w, "p99") < s2w_p99_us,
        "state_to_wire p99 ≥ {s2w_p99_us} µs: {s2w}"
    );
    let c2w = &l["capture_to_wire"];
    assert!(c2w["n"].as_u64().unwrap() >= 10, "{c2w}");
    // a capture reaches the wire after the detector: never faster than detection, and within a few frame periods unless something is stuck
    assert!(p(c2w, "p50") > p(&l["stages"]["detection"], "p50"), "{l}");
    assert!(
        p(c2w, "p99") < 500_000.0,
        "capture_to_wire p99 ≥ 0.5 s: {c2w}"
    );
    // guidance steps on an estimate carrying a new capture, not on its next 50 Hz tick: its
    // stage (estimate published → reference published) is a hop and a step, not ≈ 10 ms
    let guidance = p(&l["stages"]["guidance"], "p50");
    assert!(
        guidance < 2_000.0,
        "guidance stage median {guidance} µs: {l}"
    );
    // … and control answers a reference with a new capture at once with the last state, not at
    // the next state (≈ 2.5 ms later on average at 200 Hz)
    let control = p(&l["stages"]["control"], "p50");
    assert!(control < 1_000.0, "control stage median {control} µs: {l}");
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
    }
    // CPU and memory of every process of the graph, and the loops' jitter
    for name in [
        "sim",
        "mavlink",
        "camera",
        "vision",
        "estimator",
        "guidance",
        "control",
        "recorder",
        "supervisor",
    ] {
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
        let period = &r["jitter"][proc_]["period_us"];
        // both loops follow the autopilot's ≈200 Hz state stream
        assert!(
            (3_000.0..8_000.0).contains(&p(period, "p50")),
            "{proc_}: {period}"
        );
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
    // … the stages before and after it do not
    assert!(p(&st["bridge_rx"], "p50") < DELAY_US / 3.0, "{st}");
    assert!(p(&st["bridge_tx"], "p50") < DELAY_US / 3.0, "{st}");
    // and the hops (publish → receive) stay transport-sized
    let hop = &r["latency_us"]["hops"]["rate_thrust"];
    assert!(p(hop, "p50") < DELAY_US / 3.0, "{hop}");
}
