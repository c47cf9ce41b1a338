//! The same stream of remora's own samples, in one run, through iceoryx2 with event wake-up
//! (the graph's way: the subscriber's listener blocks until the publisher notifies), iceoryx2
//! with busy polling (a spinning `receive()`), and UDP loopback (blocking `recv`, the struct's
//! bytes as the datagram). One-way latency = receive time − `header.publish_ns`, both
//! CLOCK_MONOTONIC; sender and receiver are two threads with their own iceoryx2 nodes (the
//! transport is the same shared memory as between processes). Prints p50 / p99 / max in µs and
//! the ratios to UDP. Asserts nothing. Two more event cases: behind 4 other listeners (each
//! consumer with a listener costs the publisher one more wake-up, paid before the later
//! ones), and with the PM QoS CPU latency held at 0 (idle CPUs poll instead of halting: on a
//! VM the halt exit is most of a wake-up's tail), the latter only where
//! `/dev/cpu_dma_latency` is writable (root).
//!
//! Run: `cargo bench -p remora --bench transport` (≈ 20 s). Env: `REMORA_BENCH_N` samples per
//! case (default 3000), `REMORA_BENCH_HZ` send rate (default 1000).

// Viewing a `#[repr(C)]` sample (no padding: explicit `reserved` bytes) as its datagram bytes.
#![allow(unsafe_code)]

use remora::latency::Dist;
use remora_bus::{Bus, SubscriberOptions, now_ns};
use remora_msgs::{FollowerState, Header, Message, RateThrustCommand};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn as_bytes<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: T is a plain-old-data #[repr(C)] sample without implicit padding.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

pub fn from_bytes<T: Copy>(b: &[u8]) -> T {
    assert_eq!(b.len(), size_of::<T>());
    // SAFETY: the bytes were produced by `as_bytes::<T>` of a valid T.
    unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) }
}

/// Sends `n` copies of `sample` at `hz`, each stamped just before it is handed over.
fn pace(n: u64, hz: u64, mut send: impl FnMut()) {
    let period = Duration::from_nanos(1_000_000_000 / hz);
    let start = Instant::now();
    for k in 0..n {
        let due = start + period * (k as u32);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        send();
    }
}

#[derive(Clone, Copy, PartialEq)]
pub enum Wake {
    /// `Subscriber::wait` (the listener's own blocking wait).
    Event,
    /// remora-bus's `Waiter` (iceoryx2 WaitSet), with a 10 ms tick attached as the services
    /// have.
    WaitSet,
    BusyPoll,
}

/// Environment variable that makes a bench binary the receiving peer of
/// [`iceoryx2_other_process`]: `"<kind> <namespace> <n> <priority>"`, kind `state` or `command`.
const PEER_ENV: &str = "REMORA_BENCH_HOP_PEER";

/// One hop as the graph crosses it: publisher and subscriber in two processes, the receiver
/// waiting on remora-bus's Waiter (a 10 ms tick attached, as the services wait) at
/// SCHED_FIFO `priority` (0: normally scheduled), the publisher at `publisher_priority`. The
/// receiver is this bench binary started again as a peer (the bench's `main` calls
/// [`run_peer_if_asked`] first); it prints its latencies, µs, one per line.
pub fn iceoryx2_other_process<T: Message>(
    kind: &str,
    sample: T,
    n: u64,
    hz: u64,
    priority: u8,
    publisher_priority: u8,
    tag: &str,
) -> Dist {
    use std::io::{BufRead, BufReader};
    let ns = format!("bench-{}-{}", std::process::id(), tag.to_lowercase());
    let mut child = std::process::Command::new(std::env::current_exe().expect("current_exe"))
        .env(PEER_ENV, format!("{kind} {ns} {n} {priority}"))
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn the receiving peer");
    let mut lines = BufReader::new(child.stdout.take().expect("peer stdout")).lines();
    assert_eq!(
        lines.next().expect("peer output").expect("peer line"),
        "ready",
        "peer handshake"
    );
    set_fifo(publisher_priority);
    publish_paced(&ns, sample, n, hz);
    set_normal();
    let lat: Vec<f64> = lines
        .map(|l| l.expect("peer line").parse().expect("a latency, µs"))
        .collect();
    assert!(child.wait().expect("peer exit").success(), "peer failed");
    Dist::from_us(lat)
}

/// Runs the receiving peer of [`iceoryx2_other_process`] if this process was started as one;
/// returns whether it did (the caller then exits).
pub fn run_peer_if_asked() -> bool {
    let Ok(spec) = std::env::var(PEER_ENV) else {
        return false;
    };
    let parts: Vec<&str> = spec.split(' ').collect();
    let [kind, ns, n, priority] = parts[..] else {
        panic!("{PEER_ENV}: expected \"<kind> <namespace> <n> <priority>\", got {spec:?}")
    };
    let n: u64 = n.parse().expect("n");
    set_fifo(priority.parse().expect("priority"));
    let lat = match kind {
        "state" => receive::<FollowerState>(ns, n, Wake::WaitSet, || println!("ready")),
        "command" => receive::<RateThrustCommand>(ns, n, Wake::WaitSet, || println!("ready")),
        other => panic!("{PEER_ENV}: unknown kind {other:?}"),
    };
    let mut out = String::new();
    for v in lat {
        out.push_str(&format!("{v}\n"));
    }
    print!("{out}");
    true
}

/// The receiving side of every iceoryx2 case: subscribes on `ns`, waits as `wake` says,
/// calls `ready` once subscribed, and returns the one-way latencies (µs) of `n` samples (or of
/// what came within 60 s).
fn receive<T: Message>(ns: &str, n: u64, wake: Wake, ready: impl FnOnce()) -> Vec<f64> {
    let bus = Bus::open(ns, "rx").expect("bus");
    let sub = bus
        .subscriber::<T>(SubscriberOptions::lossless(64))
        .expect("subscriber");
    let waitset = remora_bus::WaitSet::new().expect("waitset");
    let mut waiter = waitset.waiter();
    if wake == Wake::WaitSet {
        waiter.attach(&sub).expect("attach");
        waiter.every(Duration::from_millis(10)).expect("tick");
    }
    ready();
    let mut lat = Vec::with_capacity(n as usize);
    let deadline = Instant::now() + Duration::from_secs(60);
    while (lat.len() as u64) < n && Instant::now() < deadline {
        match wake {
            Wake::Event => {
                let _ = sub.wait(Duration::from_millis(100)).expect("wait");
            }
            Wake::WaitSet => {
                let _ = waiter.wait().expect("wait");
            }
            Wake::BusyPoll => {}
        }
        while let Some(rx) = sub.receive().expect("receive") {
            let now = now_ns();
            lat.push((now - rx.sample.header().publish_ns) as f64 * 1e-3);
        }
    }
    lat
}

/// Publishes `n` copies of `sample` on `ns` at `hz`, each stamped when sent, after giving the
/// subscribers 100 ms to connect.
fn publish_paced<T: Message>(ns: &str, sample: T, n: u64, hz: u64) {
    let bus = Bus::open(ns, "tx").expect("bus");
    let mut publisher = bus.publisher::<T>().expect("publisher");
    std::thread::sleep(Duration::from_millis(100));
    pace(n, hz, || {
        let mut s = sample;
        *s.header_mut() = Header::stamped(now_ns(), 0);
        publisher.publish(s).expect("publish");
    });
}

/// SCHED_FIFO at `priority` for the calling thread (0: leave it as it is). Without the right
/// (not root) the thread stays normally scheduled and a line says so.
fn set_fifo(priority: u8) {
    if priority == 0 {
        return;
    }
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: a plain system call on the calling thread with a valid parameter block.
    if unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) } != 0 {
        eprintln!("bench: SCHED_FIFO {priority} refused: normally scheduled");
    }
}

/// Back to normal scheduling for the calling thread.
fn set_normal() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: as in `set_fifo`.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param) };
}

/// `ahead`: listeners created on the topic before the measured one (other consumers, woken
/// first: iceoryx2 notifies in connection order), each blocked on its own thread.
pub fn iceoryx2<T: Message>(
    sample: T,
    n: u64,
    hz: u64,
    wake: Wake,
    ahead: usize,
    tag: &str,
) -> Dist {
    let ns = format!("bench-{}-{}", std::process::id(), tag.to_lowercase());
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let ns_rx = ns.clone();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut others = Vec::new();
    for k in 0..ahead {
        let (tx, rx) = std::sync::mpsc::channel();
        let (ns_k, stop_k) = (ns.clone(), stop.clone());
        others.push(std::thread::spawn(move || {
            let bus = Bus::open(&ns_k, &format!("other{k}")).expect("bus");
            let sub = bus
                .subscriber::<T>(SubscriberOptions::lossless(64))
                .expect("subscriber");
            tx.send(()).unwrap();
            while !stop_k.load(std::sync::atomic::Ordering::Relaxed) {
                let _ = sub.wait(Duration::from_millis(100)).expect("wait");
                while sub.receive().expect("receive").is_some() {}
            }
        }));
        rx.recv().unwrap();
    }
    let receiver =
        std::thread::spawn(move || receive::<T>(&ns_rx, n, wake, || ready_tx.send(()).unwrap()));
    ready_rx.recv().unwrap();
    publish_paced(&ns, sample, n, hz);
    let d = Dist::from_us(receiver.join().unwrap());
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    others.into_iter().for_each(|t| t.join().unwrap());
    d
}

fn udp<T: Message>(sample: T, n: u64, hz: u64) -> Dist {
    let rx_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    rx_socket
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let addr = rx_socket.local_addr().unwrap();
    let receiver = std::thread::spawn(move || {
        let mut buf = vec![0u8; 2048];
        let mut lat = Vec::with_capacity(n as usize);
        let deadline = Instant::now() + Duration::from_secs(60);
        while (lat.len() as u64) < n && Instant::now() < deadline {
            if let Ok(len) = rx_socket.recv(&mut buf) {
                let now = now_ns();
                let s: T = from_bytes(&buf[..len]);
                lat.push((now - s.header().publish_ns) as f64 * 1e-3);
            }
        }
        lat
    });
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    tx.connect(addr).unwrap();
    pace(n, hz, || {
        let mut s = sample;
        let now = now_ns();
        *s.header_mut() = Header {
            seq: 0,
            stamp_ns: now,
            origin_ns: 0,
            publish_ns: now,
        };
        tx.send(as_bytes(&s)).unwrap();
    });
    Dist::from_us(receiver.join().unwrap())
}

fn row(name: &str, d: &Dist, udp: &Dist) {
    println!(
        "  {name:<22} n={:<6} p50 {:>7.2} µs  p99 {:>7.2} µs  max {:>8.1} µs   p50/UDP {:>5.2}  p99/UDP {:>5.2}",
        d.len(),
        d.percentile(50.0),
        d.percentile(99.0),
        d.max(),
        d.percentile(50.0) / udp.percentile(50.0),
        d.percentile(99.0) / udp.percentile(99.0),
    );
}

/// Holds the PM QoS CPU latency request at 0 µs while alive (`/dev/cpu_dma_latency`): idle
/// CPUs then poll instead of entering an idle state, so a wake-up costs no idle exit. `None`
/// if the device cannot be opened for writing (not root).
fn hold_no_idle_exit() -> Option<std::fs::File> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .ok()?;
    f.write_all(&0i32.to_ne_bytes()).ok()?;
    Some(f)
}

fn case<T: Message>(name: &str, sample: T, n: u64, hz: u64) {
    println!("{name} ({} bytes), {n} samples at {hz} Hz:", size_of::<T>());
    let u = udp(sample, n, hz);
    let e = iceoryx2(sample, n, hz, Wake::Event, 0, &format!("{name}-event"));
    let w = iceoryx2(sample, n, hz, Wake::WaitSet, 0, &format!("{name}-waitset"));
    let f = iceoryx2(sample, n, hz, Wake::Event, 4, &format!("{name}-fanout"));
    let b = iceoryx2(sample, n, hz, Wake::BusyPoll, 0, &format!("{name}-poll"));
    let q = hold_no_idle_exit().map(|qos| {
        let d = iceoryx2(sample, n, hz, Wake::Event, 0, &format!("{name}-qos"));
        let u = udp(sample, n, hz);
        drop(qos);
        (d, u)
    });
    row("iceoryx2 event wake-up", &e, &u);
    row("  via Waiter + 10 ms tick", &w, &u);
    row("  behind 4 listeners", &f, &u);
    if let Some((d, uq)) = &q {
        row("  cpu_dma_latency 0", d, uq);
        row("  UDP, cpu_dma_latency 0", uq, uq);
    } else {
        println!("  (cpu_dma_latency 0: /dev/cpu_dma_latency not writable, not measured)");
    }
    row("iceoryx2 busy-poll", &b, &u);
    row("UDP loopback", &u, &u);
}

fn main() {
    if run_peer_if_asked() {
        return;
    }
    // `cargo bench` passes --bench; nothing to parse.
    let n = env_or("REMORA_BENCH_N", 3000);
    let hz = env_or("REMORA_BENCH_HZ", 1000).max(1);
    println!(
        "transport bench: one-way latency, two threads, {} cores",
        std::thread::available_parallelism().map_or(1, |c| c.get())
    );
    let state: FollowerState = from_bytes(&vec![0u8; size_of::<FollowerState>()]);
    let command: RateThrustCommand = from_bytes(&vec![0u8; size_of::<RateThrustCommand>()]);
    case("FollowerState", state, n, hz);
    case("RateThrustCommand", command, n, hz);
}
