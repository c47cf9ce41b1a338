//! The real remora-camera-model process, fed GroundTruth over iceoryx2 by this test: one
//! MarkerMeasurement per camera frame, stamped at the capture's host time, detected while the
//! marker is in view, `detected = 0` during the scenario's marker_loss fault and while the
//! world is frozen (sim time 0); SIGTERM → exit 0.
//! Without `--scenario` it refuses to start (exit 2).

use remora_bus::{Bus, SubscriberOptions, now_ns};
use remora_core::Vec3;
use remora_msgs::{BodyTruth, Contact, GroundTruth, Header, MarkerMeasurement};
use remora_testkit::{Service, namespace};
use std::time::Duration;

const SCENARIO: &str = r#"
name = "camera-model-process-test"
seed = 7
duration_s = 10.0
state_source = "vision"
velocity_controller = "adaptive"

[carrier]
trajectory = "hover"
center = [0.0, 0.0, 1.0]
deck_radius = 0.25

[follower]
position = [0.0, 0.0, 2.5]

[camera]
rate_hz = 30.0
latency_s = 0.03
dropout_prob = 0.0

[[faults]]
kind = "marker_loss"
at_s = 0.5
duration_s = 0.5
"#;

/// The Follower at rest 1.5 m above the deck at rest at 1 m, 5 cm off its centre.
fn truth(stamp_ns: u64, sim_time_s: f64) -> GroundTruth {
    let follower = BodyTruth::at_rest(Vec3::new(0.05, 0.0, 2.5));
    let deck = BodyTruth::at_rest(Vec3::new(0.0, 0.0, 1.0));
    let h = Header::stamped(stamp_ns, 0);
    GroundTruth::new(h, sim_time_s, &follower, &deck, 0.25, true, Contact::None)
}

#[test]
fn one_marker_sample_per_frame_and_none_detected_during_a_marker_loss() {
    let ns = namespace("camera");
    let path = std::env::temp_dir().join(format!("{ns}.toml"));
    std::fs::write(&path, SCENARIO).unwrap();
    let bus = Bus::open(&ns, "test").unwrap();
    let mut truths = bus.publisher::<GroundTruth>().unwrap();
    let markers = bus
        .subscriber::<MarkerMeasurement>(SubscriberOptions::lossless(64))
        .unwrap();
    let mut service = Service::start(
        env!("CARGO_BIN_EXE_remora-camera-model"),
        &ns,
        &["--scenario", path.to_str().unwrap()],
    );
    service.wait_for_line(": ready");

    // GIVEN 2 s of 200 Hz ground truth, the Follower 1.5 m above the deck, the world frozen
    // (sim time 0) for the first 0.3 s, as remora-sim's is until offboard engages
    let mut sent: Vec<(u64, f64)> = Vec::new();
    let mut got = Vec::new();
    for k in 0..400u64 {
        assert!(!service.expired());
        let t = (k as f64 * 0.005 - 0.3).max(0.0);
        let stamp = now_ns();
        truths.publish(truth(stamp, t)).unwrap();
        sent.push((stamp, t));
        std::thread::sleep(Duration::from_millis(5));
        while let Some(rx) = markers.receive().unwrap() {
            got.push(rx.sample);
        }
    }
    std::thread::sleep(Duration::from_millis(20));
    while let Some(rx) = markers.receive().unwrap() {
        got.push(rx.sample);
    }
    std::fs::remove_file(&path).ok();

    // THEN one sample per 30 Hz frame of the host clock the camera runs on (the feed takes a
    // little longer than its nominal 2 s), the last one or two still in flight
    let span_s = (sent.last().unwrap().0 - sent[0].0) as f64 * 1e-9;
    let frames = (span_s * 30.0).floor() as usize + 1;
    assert!(
        (frames - 2..=frames).contains(&got.len()),
        "{} samples for {frames} frames in {span_s:.3} s",
        got.len()
    );
    // simulated time of a host stamp: the ground truth sent closest to it
    let sim_time = |stamp: u64| {
        sent.iter()
            .min_by_key(|(s, _)| s.abs_diff(stamp))
            .map(|(_, t)| *t)
            .unwrap()
    };
    for m in &got {
        assert!(m.validate().is_ok(), "{m:?}");
        assert_eq!(m.header.stamp_ns, m.header.origin_ns);
        assert!(m.header.stamp_ns <= m.header.publish_ns);
        let t = sim_time(m.header.stamp_ns);
        if t <= 0.0 {
            assert!(!m.is_detected(), "detected in the frozen world");
        } else if (0.55..0.95).contains(&t) {
            assert!(!m.is_detected(), "detected during the marker loss at {t} s");
        } else if !(0.45..1.05).contains(&t) && t > 0.05 {
            assert!(m.is_detected(), "not detected at {t} s");
            let y = m.position_camera().unwrap();
            assert!((y.z - 1.5).abs() < 0.5, "{y:?}");
        }
    }
    // frames flow in the frozen world (liveness), without a detection
    let frozen = got
        .iter()
        .filter(|m| sim_time(m.header.stamp_ns) <= 0.0)
        .count();
    assert!(
        frozen >= 5,
        "{frozen} frames before the world clock started"
    );
    for w in got.windows(2) {
        assert!(w[1].header.stamp_ns > w[0].header.stamp_ns);
    }

    let status = service.stop();
    assert!(status.success(), "exit status {status:?}");
}

#[test]
fn refuses_to_start_without_a_scenario() {
    let ns = namespace("camera-noscn");
    let mut service = Service::start(env!("CARGO_BIN_EXE_remora-camera-model"), &ns, &[]);
    service.wait_for_line("--scenario");
    let status = service.wait();
    assert_eq!(status.code(), Some(2));
}
