//! The recorder binary against real iceoryx2 publishers in this test process: every sample in
//! the log field for field, gaps and invalid samples counted, a SIGKILLed recorder's file
//! readable, the file valid MCAP with JSON-Schema channels.
//!
//! Each test uses its own namespace and output file, and a watchdog that kills the recorder
//! and fails the test if it hangs; no wall-clock bound is asserted.

use remora_bus::{Bus, FramePublisherOptions, now_ns};
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, FollowerState, FrameHeader, GroundTruth, Header,
    MarkerMeasurement, Message, PixelFormat, RateThrustCommand, SupervisorCommand,
    TOPIC_CAMERA_FRAME, TOPIC_FOLLOWER_STATE, TOPIC_GROUND_TRUTH, VelocityReference,
};
use remora_recorder::FlightLog;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// How long a test may hang before the watchdog ends it (a defect, never a timing check).
const WATCHDOG: Duration = Duration::from_secs(120);

fn unique(tag: &str) -> String {
    let nanos = now_ns() % 1_000_000_000;
    format!("rec-{tag}-{}-{nanos}", std::process::id())
}

/// Kills `pid` and aborts the test process if not disarmed within [`WATCHDOG`].
struct Watchdog {
    disarm: mpsc::Sender<()>,
}

impl Watchdog {
    fn new(test: &'static str, pid: u32) -> Self {
        let (disarm, rx) = mpsc::channel::<()>();
        std::thread::spawn(move || {
            if let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(WATCHDOG) {
                eprintln!("{test}: watchdog fired after {WATCHDOG:?}: killing recorder {pid}");
                let _ = Command::new("kill")
                    .args(["-KILL", &pid.to_string()])
                    .status();
                std::process::exit(101);
            }
        });
        Self { disarm }
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        let _ = self.disarm.send(());
    }
}

/// A running `remora-recorder` whose stderr is collected line by line.
struct Recorder {
    child: Child,
    lines: mpsc::Receiver<String>,
    output: PathBuf,
    _watchdog: Watchdog,
}

impl Recorder {
    /// Starts the recorder on `namespace` with `--output` and waits for its ready line.
    fn start(test: &'static str, namespace: &str) -> Self {
        let dir = std::env::temp_dir().join("remora-recorder-tests");
        std::fs::create_dir_all(&dir).unwrap();
        let output = dir.join(format!("{namespace}.mcap"));
        let _ = std::fs::remove_file(&output);
        let mut command = Command::new(env!("CARGO_BIN_EXE_remora-recorder"));
        command
            .args(["--namespace", namespace, "--output"])
            .arg(&output);
        Self::spawn(test, namespace, command)
    }

    /// Starts `command` and waits for the ready line; the output is the path it names.
    fn spawn(test: &'static str, namespace: &str, mut command: Command) -> Self {
        let mut child = command
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start remora-recorder");
        let watchdog = Watchdog::new(test, child.id());
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                eprintln!("[recorder] {line}");
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let output = loop {
            let line = lines
                .recv()
                .expect("the recorder exited before it was ready");
            if line.contains("ready") {
                assert!(line.contains(namespace), "{line}");
                let (_, path) = line.split_once("recording to ").expect("the path");
                break PathBuf::from(path);
            }
        };
        assert!(output.exists(), "the log exists once ready");
        Self {
            child,
            lines,
            output,
            _watchdog: watchdog,
        }
    }

    fn signal(&self, name: &str) {
        let ok = Command::new("kill")
            .args([&format!("-{name}"), &self.child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill -{name}");
    }

    /// Sends `signal` and waits for the exit; returns the status and the rest of stderr.
    fn stop(mut self, signal: &str) -> (ExitStatus, String, PathBuf) {
        self.signal(signal);
        let status = self.child.wait().unwrap();
        let rest: Vec<String> = self.lines.iter().collect();
        (status, rest.join("\n"), self.output.clone())
    }
}

fn header() -> Header {
    Header::stamped(now_ns(), 0)
}

fn follower(i: usize) -> FollowerState {
    let x = i as f64;
    FollowerState {
        header: header(),
        position_enu_m: [x, 2.0 * x, 3.0 + x / 7.0],
        velocity_enu_m_s: [0.1 * x, -0.2, 1e-9 * x],
        attitude_enu_flu: [0.6, 0.8, 0.0, 0.0],
        body_rate_flu_rad_s: [x / 3.0, 0.0, -x],
    }
}

fn marker(i: usize) -> MarkerMeasurement {
    if i.is_multiple_of(3) {
        return MarkerMeasurement::no_detection(header());
    }
    MarkerMeasurement {
        header: Header::stamped(now_ns(), 1_000 + i as u64),
        position_camera_m: [0.01 * i as f64, -0.02, 1.5],
        covariance_camera_m2: [1e-6, 2e-7, 0.0, 2e-7, 1e-6, 0.0, 0.0, 0.0, 4e-5],
        corners_px: [100.0, 80.0, 140.0, 80.5, 139.0, 120.0, 99.5, 119.0],
        roi_px: [60.0, 40.0, 180.0, 160.0],
        reprojection_error_px: 0.25,
        quality: 0.5,
        marker_id: 7,
        flags: 1,
        detected: 1,
        reserved: [0; 7],
    }
}

fn estimate(i: usize) -> CarrierEstimate {
    CarrierEstimate {
        header: Header::stamped(now_ns(), 99),
        position_enu_m: [i as f64, 0.5, 0.0],
        velocity_enu_m_s: [1.0, 0.0, 0.0],
        position_std_m: [0.1; 3],
        velocity_std_m_s: [0.2; 3],
        last_measurement_age_s: 0.03,
        accepted: i as u64,
        rejected: 2,
        manoeuvre_nis: 1.0,
        manoeuvre_bias: 0.5,
        status: 1,
        manoeuvring: 0,
        reserved: [0; 6],
    }
}

fn truth(i: usize) -> GroundTruth {
    let x = i as f64;
    GroundTruth {
        header: header(),
        sim_time_s: x * 0.005,
        follower_position_enu_m: [x, 0.0, 4.0],
        follower_velocity_enu_m_s: [0.0, x, 0.0],
        follower_attitude_enu_flu: [1.0, 0.0, 0.0, 0.0],
        follower_body_rate_flu_rad_s: [0.0; 3],
        carrier_position_enu_m: [2.0 * x, 0.0, 0.0],
        carrier_velocity_enu_m_s: [2.0, 0.0, 0.0],
        carrier_acceleration_enu_m_s2: [0.0, 0.1, 0.0],
        carrier_attitude_enu_flu: [0.0, 0.0, 0.0, 1.0],
        deck_radius_m: 0.5,
        armed: 1,
        contact: 0,
        reserved: [0; 6],
    }
}

fn supervisor(i: usize) -> SupervisorCommand {
    SupervisorCommand {
        header: header(),
        safe_height_m: 1.5,
        state: (i % 6) as u8,
        request_offboard: 1,
        hold_descent: (i % 2) as u8,
        abort: 0,
        reserved: [0; 4],
    }
}

fn reference() -> VelocityReference {
    VelocityReference {
        header: header(),
        velocity_ref_enu_m_s: [1.0, 2.0, 3.0],
        gamma_enu_m_s: [0.5; 3],
        jacobian: [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0],
        carrier_velocity_enu_m_s: [1.0, 0.0, 0.0],
        position_error_enu_m: [0.1, 0.2, 0.3],
        hold_height_m: 1.5,
        mode: 1,
        reserved: [0; 7],
    }
}

fn command() -> RateThrustCommand {
    RateThrustCommand {
        header: header(),
        body_rate_flu_rad_s: [0.1, -0.1, 0.0],
        thrust_specific_m_s2: 9.81,
        mode: 2,
        reserved: [0; 7],
    }
}

fn status() -> AutopilotStatus {
    AutopilotStatus {
        header: header(),
        last_heartbeat_ns: 12,
        custom_mode: 6 << 16,
        armed: 1,
        base_mode: 129,
        offboard_active: 1,
        link_alive: 1,
        landed: 2,
        reserved: [0; 7],
    }
}

/// What was published, with `seq` as the publisher stamped it; `publish_ns` is taken from the
/// log (the publisher stamps it on its own copy), after checking it is the message's
/// publish_time.
fn assert_recorded<T>(log: &FlightLog, topic: &str, published: &[T])
where
    T: Message + PartialEq + serde::de::DeserializeOwned,
{
    let logged = log.logged::<T>(topic).unwrap();
    assert_eq!(logged.len(), published.len(), "{topic}: samples in the log");
    for (i, (got, sent)) in logged.iter().zip(published).enumerate() {
        let mut expected = *sent;
        expected.header_mut().seq = i as u64 + 1;
        expected.header_mut().publish_ns = got.sample.header().publish_ns;
        assert_eq!(got.sample, expected, "{topic} sample {i}");
        assert_eq!(got.publish_time_ns, got.sample.header().publish_ns);
        assert!(got.publish_time_ns >= sent.header().stamp_ns);
        assert!(
            got.log_time_ns >= got.publish_time_ns,
            "{topic}: received after published"
        );
    }
    let typed: Vec<T> = log.samples(topic).unwrap();
    assert_eq!(typed.len(), published.len());
    let stats = log.stats().expect("stats of a finished log");
    assert_eq!(stats.lost(topic), 0, "{topic}: {}", stats.report());
    assert_eq!(stats.rejected(topic), 0, "{topic}");
    assert_eq!(stats.recorded(topic), published.len() as u64, "{topic}");
}

#[test]
fn every_sample_is_recorded_field_for_field_in_order() {
    const N: usize = 40; // below the recorder's buffer of 64: nothing can be lost
    const FRAMES: usize = 3; // below the frame buffer of 4
    let ns = unique("all");
    let recorder = Recorder::start("every_sample", &ns);
    let bus = Bus::open(&ns, "test-publisher").unwrap();
    let mut states = bus.publisher::<FollowerState>().unwrap();
    let mut markers = bus.publisher::<MarkerMeasurement>().unwrap();
    let mut estimates = bus.publisher::<CarrierEstimate>().unwrap();
    let mut truths = bus.publisher::<GroundTruth>().unwrap();
    let mut commands = bus.publisher::<SupervisorCommand>().unwrap();
    let mut frames = bus
        .frame_publisher(FramePublisherOptions {
            max_frame_bytes: 16 * 8,
        })
        .unwrap();
    let (mut sent_s, mut sent_m, mut sent_e, mut sent_t, mut sent_c) =
        (vec![], vec![], vec![], vec![], vec![]);
    let mut sent_f = vec![];
    for i in 0..N {
        let s = follower(i);
        states.publish(s).unwrap();
        sent_s.push(s);
        let m = marker(i);
        markers.publish(m).unwrap();
        sent_m.push(m);
        let e = estimate(i);
        estimates.publish(e).unwrap();
        sent_e.push(e);
        let t = truth(i);
        truths.publish(t).unwrap();
        sent_t.push(t);
        let c = supervisor(i);
        commands.publish(c).unwrap();
        sent_c.push(c);
        if i < FRAMES {
            let f = FrameHeader::packed(now_ns(), 16, 8, PixelFormat::Gray8);
            frames.publish(f, &[i as u8; 16 * 8]).unwrap();
            sent_f.push(f);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let (status, stderr, path) = recorder.stop("TERM");
    assert!(
        status.success(),
        "SIGTERM ends the recorder with 0: {status}"
    );
    assert!(stderr.contains("total: lost 0, rejected 0"), "{stderr}");

    let log = FlightLog::open(&path).unwrap();
    assert!(!log.truncated());
    assert_eq!(log.namespace(), Some(ns.as_str()));
    assert_recorded(&log, TOPIC_FOLLOWER_STATE, &sent_s);
    assert_recorded(&log, remora_msgs::TOPIC_MARKER, &sent_m);
    assert_recorded(&log, remora_msgs::TOPIC_CARRIER_ESTIMATE, &sent_e);
    assert_recorded(&log, TOPIC_GROUND_TRUTH, &sent_t);
    assert_recorded(&log, remora_msgs::TOPIC_SUPERVISOR_COMMAND, &sent_c);

    let got_f = log.frame_headers().unwrap();
    assert_eq!(got_f.len(), FRAMES);
    for (i, (got, sent)) in got_f.iter().zip(&sent_f).enumerate() {
        let mut expected = *sent;
        expected.header.seq = i as u64 + 1;
        expected.header.publish_ns = got.header.publish_ns;
        assert_eq!(*got, expected);
    }
    assert_eq!(log.stats().unwrap().lost(TOPIC_CAMERA_FRAME), 0);

    // the samples, and beside them the Foxglove channels derived from them (topics "/…")
    let samples = || log.records().filter(|r| !r.topic.starts_with('/'));
    assert_eq!(samples().count(), 5 * N + FRAMES);
    let times: Vec<u64> = samples().map(|r| r.log_time_ns).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "log-time order");
    for topic in [
        "/tf",
        "/metrics",
        "/scene",
        "/camera/annotations",
        "/events",
    ] {
        assert!(log.records().any(|r| r.topic == topic), "{topic}");
    }
    let (topic, _, _, value) = log
        .iter()
        .find(|(t, ..)| *t == TOPIC_FOLLOWER_STATE)
        .unwrap();
    assert_eq!(topic, TOPIC_FOLLOWER_STATE);
    assert_eq!(value["position_enu_m"][2], serde_json::json!(3.0));
}

#[test]
fn a_sequence_gap_and_an_invalid_sample_are_counted() {
    let ns = unique("gap");
    let recorder = Recorder::start("gap", &ns);
    let bus = Bus::open(&ns, "test-publisher").unwrap();
    let mut states = bus.publisher::<FollowerState>().unwrap();
    // seq 1, 2, 3, then 7, 8: samples 4, 5 and 6 never arrive
    for seq in [1u64, 2, 3, 7, 8] {
        let mut s = follower(seq as usize);
        s.header.seq = seq;
        s.header.publish_ns = now_ns();
        states.publish_verbatim(s).unwrap();
    }
    let mut bad = follower(9);
    bad.header.seq = 9;
    bad.header.publish_ns = now_ns();
    bad.position_enu_m[1] = f64::NAN;
    states.publish_verbatim(bad).unwrap();
    let (status, stderr, path) = recorder.stop("INT");
    assert!(status.success(), "{status}");
    assert!(stderr.contains("lost 3"), "{stderr}");

    let log = FlightLog::open(&path).unwrap();
    let stats = log.stats().unwrap();
    assert_eq!(stats.lost(TOPIC_FOLLOWER_STATE), 3, "{}", stats.report());
    assert_eq!(stats.rejected(TOPIC_FOLLOWER_STATE), 1);
    let p = stats.of(TOPIC_FOLLOWER_STATE).next().unwrap();
    assert_eq!(
        (p.received, p.recorded, p.first_seq, p.last_seq),
        (6, 5, 1, 9)
    );
    assert!(
        p.last_rejection
            .as_deref()
            .unwrap()
            .contains("position_enu_m"),
        "{:?}",
        p.last_rejection
    );
    let seqs: Vec<u64> = log
        .samples::<FollowerState>(TOPIC_FOLLOWER_STATE)
        .unwrap()
        .iter()
        .map(|s| s.header.seq)
        .collect();
    assert_eq!(seqs, [1, 2, 3, 7, 8], "the invalid sample is not recorded");
}

#[test]
fn a_killed_recorder_leaves_a_log_readable_up_to_its_last_flush() {
    const N: usize = 20;
    let ns = unique("kill");
    let recorder = Recorder::start("kill", &ns);
    let bus = Bus::open(&ns, "test-publisher").unwrap();
    let mut truths = bus.publisher::<GroundTruth>().unwrap();
    let sent: Vec<GroundTruth> = (0..N).map(truth).collect();
    for t in &sent {
        truths.publish(*t).unwrap();
    }
    // wait (watchdog-bounded) until the periodic flush has put every sample in the file
    let path = recorder.output.clone();
    loop {
        let log = FlightLog::open(&path).unwrap();
        assert!(log.truncated(), "an unfinished log reads as truncated");
        if log.topic(TOPIC_GROUND_TRUTH).count() == N {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let (status, _, path) = recorder.stop("KILL");
    assert!(!status.success());

    let log = FlightLog::open(&path).unwrap();
    assert!(log.truncated());
    assert!(log.stats().is_none(), "no stats without a clean finish");
    assert_eq!(log.namespace(), Some(ns.as_str()));
    let got: Vec<GroundTruth> = log.samples(TOPIC_GROUND_TRUTH).unwrap();
    assert_eq!(got.len(), N);
    for (i, (got, sent)) in got.iter().zip(&sent).enumerate() {
        let mut expected = *sent;
        expected.header.seq = i as u64 + 1;
        expected.header.publish_ns = got.header.publish_ns;
        assert_eq!(*got, expected);
    }
    assert!(
        log.channel(TOPIC_FOLLOWER_STATE).is_some(),
        "channels survive"
    );
}

#[test]
fn the_log_is_valid_mcap_with_a_json_schema_per_channel() {
    let ns = unique("mcap");
    let recorder = Recorder::start("mcap", &ns);
    let bus = Bus::open(&ns, "test-publisher").unwrap();
    // publishers stay alive until the recorder stopped: a dropped publisher may take its
    // undelivered samples with it
    let mut p1 = bus.publisher::<FollowerState>().unwrap();
    let mut p2 = bus.publisher::<MarkerMeasurement>().unwrap();
    let mut p3 = bus.publisher::<CarrierEstimate>().unwrap();
    let mut p4 = bus.publisher::<VelocityReference>().unwrap();
    let mut p5 = bus.publisher::<RateThrustCommand>().unwrap();
    let mut p6 = bus.publisher::<SupervisorCommand>().unwrap();
    let mut p7 = bus.publisher::<AutopilotStatus>().unwrap();
    let mut p8 = bus.publisher::<GroundTruth>().unwrap();
    let mut p9 = bus.publisher::<remora_msgs::CarrierTelemetry>().unwrap();
    p1.publish(follower(1)).unwrap();
    p2.publish(marker(1)).unwrap();
    p3.publish(estimate(1)).unwrap();
    p4.publish(reference()).unwrap();
    p5.publish(command()).unwrap();
    p6.publish(supervisor(1)).unwrap();
    p7.publish(status()).unwrap();
    p8.publish(truth(1)).unwrap();
    p9.publish(remora_msgs::CarrierTelemetry::new(
        Header::stamped(1, 0),
        &remora_core::Vec3::new(5.0, -2.0, 1.0),
        &remora_core::Vec3::new(0.4, 0.0, 0.0),
        2,
    ))
    .unwrap();
    let (status, _, path) = recorder.stop("TERM");
    assert!(status.success());
    let bytes = std::fs::read(&path).unwrap();

    // the mcap crate's strict readers accept it: magic at both ends, summary, indexes
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let foxglove = remora_recorder::foxglove::CHANNELS.len();
    assert_eq!(
        summary.channels.len(),
        remora_msgs::ALL_TOPICS.len() + foxglove
    );
    let names: Vec<&str> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert!(names.contains(&"remora.stats") && names.contains(&"remora.recording"));
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(
        stats.channel_count as usize,
        remora_msgs::ALL_TOPICS.len() + foxglove
    );
    let mut topics = Vec::new();
    let mut derived = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        if channel.topic.starts_with('/') {
            derived += 1; // the Foxglove channels: tests in src/foxglove.rs and tests/foxglove
            continue;
        }
        assert_eq!(channel.message_encoding, "json");
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(
            channel.metadata.get("type_name"),
            Some(&schema.name),
            "{}",
            channel.topic
        );
        let version = schema.name.rsplit_once(".v").map(|(_, v)| v);
        assert!(
            schema.name.starts_with("remora.")
                && version.is_some_and(|v| v.parse::<u32>().is_ok_and(|n| n >= 1)),
            "{} is a versioned type name",
            schema.name
        );
        let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        let value: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
        assert_eq!(schema["type"], "object");
        let mut fields: Vec<&String> = value.as_object().unwrap().keys().collect();
        let mut props: Vec<&String> = schema["properties"].as_object().unwrap().keys().collect();
        fields.sort();
        props.sort();
        assert_eq!(fields, props, "{}: schema and message agree", channel.topic);
        topics.push(channel.topic.clone());
    }
    topics.sort();
    let mut expected: Vec<String> = remora_msgs::ALL_TOPICS
        .iter()
        .filter(|t| **t != TOPIC_CAMERA_FRAME && **t != remora_msgs::TOPIC_SETPOINT_SENT)
        .map(|t| t.to_string())
        .collect();
    expected.sort();
    assert_eq!(topics, expected, "one message on each sample channel");
    assert_eq!(stats.message_count, 9 + derived);

    let log = FlightLog::open(&path).unwrap();
    for topic in remora_msgs::ALL_TOPICS {
        let channel = log.channel(topic).expect("a channel per topic");
        assert_eq!(channel.schema_encoding, "jsonschema");
        assert_eq!(
            channel.metadata.get("service").map(String::as_str),
            Some(format!("remora/{ns}/{topic}").as_str())
        );
    }
}

#[test]
fn without_output_the_log_is_named_after_namespace_and_start_time() {
    let ns = unique("name");
    let dir = std::env::temp_dir().join("remora-recorder-tests").join(&ns);
    let config = std::env::temp_dir()
        .join("remora-recorder-tests")
        .join(format!("{ns}.toml"));
    std::fs::create_dir_all(config.parent().unwrap()).unwrap();
    std::fs::write(
        &config,
        format!(
            "[vehicle]\nnamespace = \"{ns}\"\n[recorder]\ndirectory = {:?}\n",
            dir
        ),
    )
    .unwrap();
    let before = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs();
    let mut command = Command::new(env!("CARGO_BIN_EXE_remora-recorder"));
    command.arg("--config").arg(&config);
    let first = Recorder::spawn("name", &ns, command);
    let mut command = Command::new(env!("CARGO_BIN_EXE_remora-recorder"));
    command.arg("--config").arg(&config);
    let second = Recorder::spawn("name", &ns, command);
    let (s1, _, p1) = first.stop("TERM");
    let (s2, _, p2) = second.stop("TERM");
    assert!(s1.success() && s2.success());
    assert_ne!(p1, p2, "two recorders never share a file");
    for path in [&p1, &p2] {
        assert_eq!(path.parent(), Some(dir.as_path()));
        let name = path.file_name().unwrap().to_str().unwrap();
        let rest = name
            .strip_prefix(&format!("{ns}-"))
            .and_then(|r| r.strip_suffix(".mcap"))
            .unwrap_or_else(|| panic!("{name}"));
        let secs: u64 = rest.split('-').next().unwrap().parse().unwrap();
        assert!(secs >= before, "{name}");
        let log = FlightLog::open(path).unwrap();
        assert!(!log.truncated());
        assert_eq!(log.namespace(), Some(ns.as_str()));
    }
}

#[test]
fn the_recorder_subscribes_to_every_topic_without_a_listener() {
    // batching: no publisher spends a wake-up on the recorder (it drains every 50 ms), so on
    // each topic it is a subscriber and not a listener
    use remora_bus::iceoryx2::prelude::{PortFactory, ServiceName};
    let ns = unique("nolistener");
    let recorder = Recorder::start("no_listener", &ns);
    let bus = Bus::open(&ns, "test-observer").unwrap();
    for topic in remora_recorder::RECORDED_TOPICS {
        let name = ServiceName::new(&bus.service_name(topic).unwrap()).unwrap();
        let event = bus
            .node()
            .service_builder(&name)
            .event()
            .open_or_create()
            .unwrap();
        assert_eq!(
            event.dynamic_config().number_of_listeners(),
            0,
            "{topic}: the recorder has a listener"
        );
        let subscribers = if topic == TOPIC_CAMERA_FRAME {
            bus.node()
                .service_builder(&name)
                .publish_subscribe::<[u8]>()
                .user_header::<FrameHeader>()
                .open()
                .unwrap()
                .dynamic_config()
                .number_of_subscribers()
        } else {
            // every sample topic's service is opened with its own type by the recorder; the
            // subscriber count does not depend on the type, so read it through FollowerState's
            // topic only (the type must match to open the service)
            if topic != TOPIC_FOLLOWER_STATE {
                continue;
            }
            bus.node()
                .service_builder(&name)
                .publish_subscribe::<FollowerState>()
                .open()
                .unwrap()
                .dynamic_config()
                .number_of_subscribers()
        };
        assert_eq!(subscribers, 1, "{topic}: the recorder's subscriber");
    }
    let (status, _, _) = recorder.stop("TERM");
    assert!(status.success());
}
