//! Cross-process tests of remora-bus over real iceoryx2 shared memory.
//!
//! This binary is its own peer: run with `REMORA_BUS_PEER=<role>` it plays the other process
//! (publisher, frame source, victim of SIGKILL) and exits when its stdin closes, so it never
//! outlives the test. Every test uses its own namespace (pid + test name) and runs under a
//! watchdog that fails it after [`WATCHDOG`] instead of hanging; no test asserts a duration.

use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::CallbackProgression;
use remora_bus::{
    Bus, BusError, FramePublisherOptions, InputGate, Ipc, Subscriber, SubscriberOptions, WaitSet,
    now_ns, remove_dead_nodes,
};
use remora_core::{Quat, Vec3};
use remora_msgs::{FollowerState, FrameHeader, Header, PixelFormat};
use std::io::{BufRead, Read, Write};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A test that takes longer than this is stuck, not slow: it fails.
const WATCHDOG: Duration = Duration::from_secs(60);
/// Samples sent by the publisher peer.
const N_STATES: u64 = 50;
/// Frames sent by the frame peer.
const N_FRAMES: u32 = 3;
const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

// ---------------------------------------------------------------------------------------------
// Harness

type TestFn = fn(&str);

const TESTS: &[(&str, TestFn)] = &[
    (
        "a_quiet_publish_is_received_but_wakes_no_listener",
        a_quiet_publish_is_received_but_wakes_no_listener,
    ),
    (
        "a_polled_subscriber_receives_everything_but_cannot_be_waited_on",
        a_polled_subscriber_receives_everything_but_cannot_be_waited_on,
    ),
    (
        "follower_state_crosses_processes_in_order_woken_by_events",
        follower_state_crosses_processes_in_order_woken_by_events,
    ),
    (
        "input_gate_rejects_nan_out_of_order_and_stale_samples_from_another_process",
        input_gate_rejects_nan_out_of_order_and_stale_samples_from_another_process,
    ),
    (
        "frames_with_header_cross_processes",
        frames_with_header_cross_processes,
    ),
    (
        "namespaces_do_not_see_each_other",
        namespaces_do_not_see_each_other,
    ),
    (
        "waiter_reports_interval_ticks_and_missed_deadlines",
        waiter_reports_interval_ticks_and_missed_deadlines,
    ),
    (
        "late_subscriber_with_history_gets_the_last_sample",
        late_subscriber_with_history_gets_the_last_sample,
    ),
    (
        "dead_nodes_of_a_killed_process_are_removed",
        dead_nodes_of_a_killed_process_are_removed,
    ),
];

fn main() {
    if let Ok(role) = std::env::var("REMORA_BUS_PEER") {
        let ns = std::env::var("REMORA_BUS_NS").expect("REMORA_BUS_NS");
        peer(&role, &ns);
        return;
    }
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let selected: Vec<_> = TESTS
        .iter()
        .filter(|(name, _)| filters.is_empty() || filters.iter().any(|f| name.contains(f.as_str())))
        .collect();
    let total = selected.len();
    println!("\nrunning {total} tests");
    let mut failed = Vec::new();
    for (name, test) in selected {
        let ns = format!("t{}-{}", std::process::id(), &name[..name.len().min(40)]);
        let (tx, rx) = std::sync::mpsc::channel();
        let test = *test;
        let ns2 = ns.clone();
        let handle = std::thread::spawn(move || {
            let result = std::panic::catch_unwind(|| test(&ns2));
            let _ = tx.send(());
            result
        });
        // the watchdog: a hung test fails (and the process exits, closing the peers' stdin)
        if rx.recv_timeout(WATCHDOG).is_err() {
            println!("test {name} ... FAILED (watchdog: no result after {WATCHDOG:?})");
            std::process::exit(101);
        }
        match handle.join().expect("test thread") {
            Ok(()) => println!("test {name} ... ok"),
            Err(_) => {
                println!("test {name} ... FAILED");
                failed.push(*name);
            }
        }
    }
    if failed.is_empty() {
        println!("\ntest result: ok. {total} passed");
    } else {
        println!("\ntest result: FAILED. failures: {failed:?}");
        std::process::exit(101);
    }
}

/// A peer process, killed and reaped when dropped.
struct Peer(Child);

impl Peer {
    fn spawn(role: &str, ns: &str) -> Peer {
        let child = Command::new(std::env::current_exe().expect("current_exe"))
            .env("REMORA_BUS_PEER", role)
            .env("REMORA_BUS_NS", ns)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn peer");
        Peer(child)
    }

    /// Blocks until the peer prints `line` on stdout (its readiness handshake).
    fn expect_line(&mut self, line: &str) {
        let out = self.0.stdout.as_mut().expect("peer stdout");
        let mut reader = std::io::BufReader::new(out);
        let mut got = String::new();
        reader.read_line(&mut got).expect("read peer stdout");
        assert_eq!(got.trim(), line, "peer handshake");
    }

    /// Writes one line to the peer's stdin.
    fn send_line(&mut self, line: &str) {
        let stdin = self.0.stdin.as_mut().expect("peer stdin");
        writeln!(stdin, "{line}").expect("write peer stdin");
        stdin.flush().expect("flush peer stdin");
    }

    /// Closes the peer's stdin (it exits) and waits for its exit status.
    fn finish(mut self) {
        drop(self.0.stdin.take());
        let status = self.0.wait().expect("wait peer");
        assert!(status.success(), "peer failed: {status}");
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn ready() {
    println!("ready");
    std::io::stdout().flush().expect("flush");
}

/// Peer side: waits until the test closes stdin.
fn wait_for_stdin_close() {
    let mut sink = Vec::new();
    let _ = std::io::stdin().read_to_end(&mut sink);
}

fn peer(role: &str, ns: &str) {
    let bus = Bus::open(ns, &format!("peer-{role}")).expect("peer bus");
    match role {
        "publish_states" => {
            let mut publisher = bus.publisher::<FollowerState>().expect("publisher");
            for i in 0..N_STATES {
                let seq = publisher.publish(state(i)).expect("publish");
                assert_eq!(seq, i + 1);
            }
            ready();
            wait_for_stdin_close();
        }
        "publish_quietly_then_loudly" => {
            let mut publisher = bus.publisher::<FollowerState>().expect("publisher");
            for i in 0..N_STATES {
                publisher
                    .publish_quietly(state(i))
                    .expect("publish quietly");
            }
            ready();
            let mut go = String::new();
            std::io::stdin().read_line(&mut go).expect("stdin");
            publisher.publish(state(N_STATES)).expect("publish");
            ready();
            wait_for_stdin_close();
        }
        "publish_faulty_states" => {
            let mut publisher = bus.publisher::<FollowerState>().expect("publisher");
            let now = now_ns();
            let mut good = state(0);
            good.header.stamp_ns = now;
            publisher.publish(good).expect("publish"); // seq 1: accepted
            let mut nan = good;
            nan.velocity_enu_m_s[1] = f64::NAN;
            publisher.publish(nan).expect("publish"); // seq 2: nonfinite
            let mut stale = good;
            stale.header.stamp_ns = now - 30_000_000_000;
            publisher.publish(stale).expect("publish"); // seq 3: stale (30 s old)
            let mut replayed = good;
            replayed.header.seq = 2;
            publisher.publish_verbatim(replayed).expect("publish"); // seq 2 again: out of order
            publisher.publish(good).expect("publish"); // seq 4: accepted
            ready();
            wait_for_stdin_close();
        }
        "publish_frames" => {
            let mut frames = bus
                .frame_publisher(FramePublisherOptions {
                    max_frame_bytes: (WIDTH * HEIGHT) as usize,
                })
                .expect("frame publisher");
            for k in 0..N_FRAMES - 1 {
                let pixels = pattern(k);
                frames
                    .publish(frame_header(k), &pixels)
                    .expect("publish frame");
            }
            let k = N_FRAMES - 1;
            frames
                .publish_with(frame_header(k), |buf| buf.copy_from_slice(&pattern(k)))
                .expect("publish_with frame");
            // a frame larger than the maximum is refused, not truncated
            let big = FrameHeader::packed(1, WIDTH + 1, HEIGHT, PixelFormat::Gray8);
            assert!(
                frames
                    .publish(big, &vec![0; ((WIDTH + 1) * HEIGHT) as usize])
                    .is_err()
            );
            ready();
            wait_for_stdin_close();
        }
        "linger" => {
            let _publisher = bus.publisher::<FollowerState>().expect("publisher");
            ready();
            wait_for_stdin_close();
        }
        other => panic!("unknown peer role {other}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Fixtures

fn state(i: u64) -> FollowerState {
    let x = i as f64;
    FollowerState::new(
        Header::stamped(1_000_000 + i, if i.is_multiple_of(2) { 0 } else { 500 + i }),
        &Vec3::new(x, -2.0 * x, 0.5 + x / 100.0),
        &Vec3::new(0.1 * x, 1e-9 * x, -x),
        &Quat::from_euler_angles(0.01 * x, -0.02 * x, 0.03 * x),
        &Vec3::new(x.sin(), x.cos(), 1.0 / (1.0 + x)),
    )
}

fn pattern(k: u32) -> Vec<u8> {
    (0..WIDTH * HEIGHT)
        .map(|i| ((i / WIDTH) * 7 + (i % WIDTH) + k * 31) as u8)
        .collect()
}

fn frame_header(k: u32) -> FrameHeader {
    let mut h = FrameHeader::packed(10_000 + u64::from(k), WIDTH, HEIGHT, PixelFormat::Gray8);
    h.exposure_s = 0.004 + f64::from(k) * 1e-4;
    h
}

/// Waits on `sub`'s events until `n` samples arrived (or the watchdog fires).
fn receive_n<T: remora_msgs::Message>(
    sub: &Subscriber<T>,
    n: usize,
) -> Vec<remora_bus::Received<T>> {
    let waitset = WaitSet::new().expect("waitset");
    let mut waiter = waitset.waiter();
    let source = waiter.attach(sub).expect("attach");
    let mut got = Vec::new();
    while got.len() < n {
        let wake = waiter.wait().expect("wait");
        assert!(!wake.shutdown_requested());
        assert!(wake.fired(source), "woken by the subscriber's event");
        sub.drain(|rx| got.push(rx)).expect("drain");
    }
    got
}

// ---------------------------------------------------------------------------------------------
// Tests

/// GIVEN a subscriber in this process WHEN another process publishes N FollowerStates THEN the
/// subscriber, woken by events, receives all N in order, equal field for field, with the
/// publisher's seq 1..=N and a publish stamp.
fn follower_state_crosses_processes_in_order_woken_by_events(ns: &str) {
    let bus = Bus::open(ns, "test-subscriber").expect("bus");
    let sub = bus
        .subscriber::<FollowerState>(SubscriberOptions::lossless(64))
        .expect("subscriber");
    let mut peer = Peer::spawn("publish_states", ns);
    let got = receive_n(&sub, N_STATES as usize);
    peer.expect_line("ready");
    assert_eq!(got.len(), N_STATES as usize);
    let publisher = got[0].publisher;
    let mut last_publish_ns = 0;
    for (i, rx) in got.iter().enumerate() {
        let mut expected = state(i as u64);
        expected.header.seq = i as u64 + 1;
        expected.header.publish_ns = rx.sample.header.publish_ns;
        assert_eq!(rx.sample, expected, "sample {i}");
        assert_eq!(rx.publisher, publisher);
        assert!(rx.sample.header.publish_ns >= last_publish_ns);
        assert!(
            rx.sample.header.publish_ns <= rx.received_ns,
            "one clock for both processes"
        );
        last_publish_ns = rx.sample.header.publish_ns;
        rx.sample.validate().expect("valid");
    }
    assert!(sub.receive().expect("receive").is_none());
    peer.finish();
}

/// GIVEN a subscriber with a listener WHEN another process publishes N FollowerStates quietly
/// THEN the listener is not woken (a wait times out) yet the N samples are in the buffer, in
/// order, with seq 1..=N; the next sample published normally wakes it and carries seq N + 1.
fn a_quiet_publish_is_received_but_wakes_no_listener(ns: &str) {
    let bus = Bus::open(ns, "test-quiet").expect("bus");
    let sub = bus
        .subscriber::<FollowerState>(SubscriberOptions::lossless(64))
        .expect("subscriber");
    let waitset = WaitSet::new().expect("waitset");
    let mut waiter = waitset.waiter();
    let source = waiter.attach(&sub).expect("attach");
    let mut peer = Peer::spawn("publish_quietly_then_loudly", ns);
    peer.expect_line("ready");
    // every quiet sample was sent before "ready": a notification, had one been sent, is pending
    let wake = waiter
        .wait_timeout(Duration::from_millis(200))
        .expect("wait_timeout");
    assert!(
        wake.timed_out() && !wake.fired(source),
        "a quiet publish woke the listener"
    );
    let mut seqs = Vec::new();
    sub.drain(|rx| seqs.push(rx.sample.header.seq))
        .expect("drain");
    assert_eq!(seqs, (1..=N_STATES).collect::<Vec<_>>());
    peer.send_line("go");
    peer.expect_line("ready");
    let wake = waiter.wait().expect("wait");
    assert!(wake.fired(source), "a normal publish wakes the listener");
    let rx = sub.receive().expect("receive").expect("the loud sample");
    assert_eq!(rx.sample.header.seq, N_STATES + 1);
    peer.finish();
}

/// GIVEN a polled subscriber (no listener) beside a woken one WHEN another process publishes N
/// FollowerStates THEN the polled one holds all N, the same samples in the same order; it cannot
/// be attached to a Waiter nor waited on (a clear error, not a wait that never ends).
fn a_polled_subscriber_receives_everything_but_cannot_be_waited_on(ns: &str) {
    let bus = Bus::open(ns, "test-polled").expect("bus");
    let woken = bus
        .subscriber::<FollowerState>(SubscriberOptions::lossless(64))
        .expect("subscriber");
    let polled = bus
        .subscriber::<FollowerState>(SubscriberOptions::lossless(64).polled())
        .expect("polled subscriber");
    let waitset = WaitSet::new().expect("waitset");
    let mut waiter = waitset.waiter();
    let err = waiter
        .attach(&polled)
        .expect_err("a polled subscriber has no listener");
    assert!(matches!(err, BusError::NotWakeable { .. }), "{err}");
    assert!(matches!(
        polled.wait(Duration::from_millis(1)),
        Err(BusError::NotWakeable { .. })
    ));
    let mut peer = Peer::spawn("publish_states", ns);
    let got = receive_n(&woken, N_STATES as usize);
    peer.expect_line("ready");
    let mut polled_got = Vec::new();
    polled
        .drain(|rx| polled_got.push(rx.sample))
        .expect("drain");
    let samples: Vec<_> = got.iter().map(|rx| rx.sample).collect();
    assert_eq!(polled_got, samples);
    peer.finish();
}

/// GIVEN an InputGate WHEN another process sends good, NaN, stale, replayed and good samples
/// THEN the two good ones are admitted and each fault is refused and counted under its reason.
fn input_gate_rejects_nan_out_of_order_and_stale_samples_from_another_process(ns: &str) {
    let bus = Bus::open(ns, "test-gate").expect("bus");
    let sub = bus
        .subscriber::<FollowerState>(SubscriberOptions::stream())
        .expect("subscriber");
    let mut peer = Peer::spawn("publish_faulty_states", ns);
    let got = receive_n(&sub, 5);
    peer.expect_line("ready");
    let mut gate = InputGate::new("follower_state", 5_000_000_000);
    let verdicts: Vec<bool> = got
        .iter()
        .map(|rx| gate.admit(rx, now_ns()).is_ok())
        .collect();
    assert_eq!(verdicts, [true, false, false, false, true]);
    let c = gate.counters();
    assert_eq!(
        (c.accepted, c.nonfinite, c.stale, c.out_of_order),
        (2, 1, 1, 1)
    );
    assert_eq!((c.out_of_range, c.future), (0, 0));
    assert!(gate.last_accepted_ns().is_some());
    assert!(gate.is_alive(now_ns(), 5_000_000_000));
    peer.finish();
}

/// GIVEN a frame subscriber WHEN another process publishes GRAY8 frames (copied and rendered
/// in place) THEN headers and pixels arrive intact, read straight from shared memory.
fn frames_with_header_cross_processes(ns: &str) {
    let bus = Bus::open(ns, "test-frames").expect("bus");
    let frames = bus
        .frame_subscriber(SubscriberOptions::lossless(4))
        .expect("frame subscriber");
    let mut peer = Peer::spawn("publish_frames", ns);
    let waitset = WaitSet::new().expect("waitset");
    let mut waiter = waitset.waiter();
    let source = waiter.attach(&frames).expect("attach");
    let mut k = 0;
    while k < N_FRAMES {
        let wake = waiter.wait().expect("wait");
        assert!(wake.fired(source));
        while let Some(frame) = frames.receive().expect("receive") {
            let mut expected = frame_header(k);
            expected.header.seq = u64::from(k) + 1;
            expected.header.publish_ns = frame.header().header.publish_ns;
            assert_eq!(*frame.header(), expected, "frame {k} header");
            assert!(frame.header().header.publish_ns > 0);
            assert_eq!(frame.pixels().len(), (WIDTH * HEIGHT) as usize);
            assert!(frame.pixels() == pattern(k).as_slice(), "frame {k} pixels");
            frame
                .header()
                .validate_with_payload(frame.pixels().len())
                .expect("valid");
            k += 1;
        }
    }
    peer.expect_line("ready");
    assert!(
        frames.receive().expect("receive").is_none(),
        "the oversized frame was not sent"
    );
    peer.finish();
}

/// GIVEN two buses in different namespaces, each with a publisher and a subscriber of the same
/// topic WHEN each publishes THEN each subscriber receives only its own namespace's sample.
fn namespaces_do_not_see_each_other(ns: &str) {
    let ns_a = format!("{ns}-a");
    let ns_b = format!("{ns}-b");
    let bus_a = Bus::open(&ns_a, "test-a").expect("bus a");
    let bus_b = Bus::open(&ns_b, "test-b").expect("bus b");
    let sub_a = bus_a
        .subscriber::<FollowerState>(SubscriberOptions::stream())
        .expect("sub a");
    let sub_b = bus_b
        .subscriber::<FollowerState>(SubscriberOptions::stream())
        .expect("sub b");
    let mut pub_a = bus_a.publisher::<FollowerState>().expect("pub a");
    let mut pub_b = bus_b.publisher::<FollowerState>().expect("pub b");
    assert_ne!(pub_a.service_name(), pub_b.service_name());
    pub_a.publish(state(1)).expect("publish a");
    pub_b.publish(state(2)).expect("publish b");
    pub_b.publish(state(3)).expect("publish b");
    // delivery into the subscriber's buffer is complete when send() returns
    let a: Vec<_> = std::iter::from_fn(|| sub_a.receive().expect("receive a")).collect();
    let b: Vec<_> = std::iter::from_fn(|| sub_b.receive().expect("receive b")).collect();
    assert_eq!(a.len(), 1);
    assert_eq!(a[0].sample.position_enu_m, state(1).position_enu_m);
    assert_eq!(a[0].publisher, pub_a.id());
    assert_eq!(b.len(), 2);
    assert!(b.iter().all(|rx| rx.publisher == pub_b.id()));
    assert_eq!(b[1].sample.position_enu_m, state(3).position_enu_m);
}

/// GIVEN a waiter with an interval and a silent input attached with a deadline WHEN waiting
/// THEN ticks fire and the deadline is reported missed; a notified input fires.
fn waiter_reports_interval_ticks_and_missed_deadlines(ns: &str) {
    let bus = Bus::open(ns, "test-waiter").expect("bus");
    let silent = bus
        .subscriber_on::<FollowerState>("silent", SubscriberOptions::stream())
        .expect("silent");
    let active = bus
        .subscriber::<FollowerState>(SubscriberOptions::stream())
        .expect("active");
    let mut publisher = bus.publisher::<FollowerState>().expect("publisher");
    let waitset = WaitSet::new().expect("waitset");
    let mut waiter = waitset.waiter();
    let tick = waiter.every(Duration::from_millis(5)).expect("every");
    let deadline = waiter
        .attach_with_deadline(&silent, Duration::from_millis(20))
        .expect("deadline");
    let input = waiter.attach(&active).expect("attach");

    let (mut ticks, mut missed) = (0, 0);
    let start = Instant::now();
    while ticks < 3 || missed < 1 {
        assert!(start.elapsed() < WATCHDOG, "watchdog");
        let wake = waiter.wait().expect("wait");
        ticks += usize::from(wake.fired(tick));
        missed += usize::from(wake.missed_deadline(deadline));
        assert!(
            !wake.fired(deadline) && !wake.fired(input),
            "nothing was published"
        );
    }

    publisher.publish(state(0)).expect("publish");
    loop {
        let wake = waiter.wait().expect("wait");
        if wake.fired(input) {
            break;
        }
    }
    assert!(active.receive().expect("receive").is_some());

    // nothing attached fires within a short timeout once the ticker is the only source left
    drop(waiter);
    let mut waiter = waitset.waiter();
    let _ = waiter.attach(&silent).expect("attach");
    let wake = waiter
        .wait_timeout(Duration::from_millis(10))
        .expect("wait_timeout");
    assert!(wake.timed_out());
}

/// GIVEN a sample published before a subscriber with `history: 1` connects WHEN the
/// publisher sends again THEN the subscriber receives the earlier sample first, then the new.
fn late_subscriber_with_history_gets_the_last_sample(ns: &str) {
    let bus = Bus::open(ns, "test-history").expect("bus");
    let mut publisher = bus.publisher::<FollowerState>().expect("publisher");
    publisher.publish(state(1)).expect("publish");
    publisher.publish(state(2)).expect("publish");
    let sub = bus
        .subscriber::<FollowerState>(SubscriberOptions {
            buffer_size: 4,
            history: 1,
            wake: true,
        })
        .expect("subscriber");
    let before_next_send = sub.receive().expect("receive");
    // iceoryx2 0.10 delivers history on the publisher's next send, not on connection
    assert!(
        before_next_send.is_none(),
        "iceoryx2 history delivery changed"
    );
    publisher.publish(state(3)).expect("publish");
    let mut got: Vec<_> = before_next_send.into_iter().collect();
    got.extend(std::iter::from_fn(|| sub.receive().expect("receive")));
    let seqs: Vec<u64> = got.iter().map(|rx| rx.sample.header.seq).collect();
    assert_eq!(seqs, [2, 3], "history (the last sample) then the new one");
}

/// GIVEN a peer process holding a node and a publisher WHEN it is SIGKILLed THEN a cleanup
/// pass leaves no node of that process behind.
fn dead_nodes_of_a_killed_process_are_removed(ns: &str) {
    let config = iceoryx2::config::Config::default();
    let mut peer = Peer::spawn("linger", ns);
    peer.expect_line("ready");
    let pid = peer.0.id();
    assert_eq!(nodes_of(pid, &config), (1, 0), "the peer's node is alive");
    peer.0.kill().expect("kill");
    peer.0.wait().expect("reap");
    // another process on this host may clean it first (iceoryx2 cleans dead nodes whenever a
    // node is created): what matters is that none is left afterwards
    let report = remove_dead_nodes(&config).expect("cleanup");
    assert_eq!(report.removed + report.failed, report.dead, "{report:?}");
    assert_eq!(
        nodes_of(pid, &config),
        (0, 0),
        "nothing of the killed process remains"
    );
    // and the topic is usable again
    let bus = Bus::open(ns, "test-after-kill").expect("bus");
    bus.publisher::<FollowerState>()
        .expect("publisher")
        .publish(state(0))
        .expect("publish");
}

/// (alive, dead) nodes whose process id is `pid`.
fn nodes_of(pid: u32, config: &iceoryx2::config::Config) -> (usize, usize) {
    let (mut alive, mut dead) = (0, 0);
    Node::<Ipc>::list(config, |state| {
        match &state {
            NodeState::Alive(view) if owned_by(view, pid) => alive += 1,
            NodeState::Dead(view) if owned_by(view, pid) => dead += 1,
            _ => {}
        }
        CallbackProgression::Continue
    })
    .expect("list nodes");
    (alive, dead)
}

fn owned_by(view: &impl NodeView, pid: u32) -> bool {
    view.details()
        .as_ref()
        .is_some_and(|d| d.process_id().value() as u32 == pid)
}
