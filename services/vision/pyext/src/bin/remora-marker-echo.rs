//! remora-marker-echo: a Rust subscriber of `MarkerMeasurement` that prints every received
//! sample as one JSON line, field for field (the cross-language test's Rust side).
//!
//! ```text
//! remora-marker-echo --namespace NS [--count N] [--timeout-s S]
//! ```
//! Prints `{"ready": true}` once subscribed, then one line per sample (with `received_ns`),
//! and exits 0 after `count` samples (default 1), 1 when `timeout-s` (default 10) passes first.
//! Reads `remora/<NS>/marker`; writes nothing to the bus.

use remora_bus::{Bus, SubscriberOptions, now_ns};
use remora_msgs::MarkerMeasurement;
use std::io::Write;
use std::time::{Duration, Instant};

const USAGE: &str =
    "usage: remora-marker-echo --namespace NS [--count N] [--timeout-s S] [--version] [--help]";

fn main() {
    let mut namespace = None;
    let mut count: usize = 1;
    let mut timeout_s: f64 = 10.0;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || {
            args.next().unwrap_or_else(|| {
                eprintln!("remora-marker-echo: {a} needs a value");
                std::process::exit(2)
            })
        };
        match a.as_str() {
            "--help" | "-h" => {
                println!(
                    "remora-marker-echo: prints every MarkerMeasurement of remora/<NS>/marker as a JSON line\n{USAGE}"
                );
                return;
            }
            "--version" => {
                println!("remora-marker-echo {}", env!("CARGO_PKG_VERSION"));
                return;
            }
            "--namespace" => namespace = Some(value()),
            "--count" => count = value().parse().expect("--count: an integer"),
            "--timeout-s" => timeout_s = value().parse().expect("--timeout-s: seconds"),
            other => {
                eprintln!("remora-marker-echo: unexpected {other}\n{USAGE}");
                std::process::exit(2)
            }
        }
    }
    let namespace = namespace.unwrap_or_else(|| {
        eprintln!("remora-marker-echo: --namespace is required");
        std::process::exit(2)
    });
    let code = run(&namespace, count, Duration::from_secs_f64(timeout_s)).unwrap_or_else(|e| {
        eprintln!("remora-marker-echo: {e}");
        2
    });
    std::process::exit(code)
}

fn run(namespace: &str, count: usize, timeout: Duration) -> Result<i32, remora_bus::BusError> {
    let bus = Bus::open(namespace, "marker-echo")?;
    let markers = bus.subscriber::<MarkerMeasurement>(SubscriberOptions::lossless(64))?;
    let out = std::io::stdout();
    let print = |line: String| {
        let mut lock = out.lock();
        let _ = writeln!(lock, "{line}");
        let _ = lock.flush();
    };
    print(r#"{"ready": true}"#.to_owned());
    let deadline = Instant::now() + timeout;
    let mut seen = 0;
    while seen < count {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(1);
        }
        markers.wait(left.min(Duration::from_millis(100)))?;
        while let Some(rx) = markers.receive()? {
            let mut j = remora_pyext::convert::marker_json(&rx.sample);
            j["received_ns"] = rx.received_ns.into();
            j["echo_now_ns"] = now_ns().into();
            print(j.to_string());
            seen += 1;
        }
    }
    Ok(0)
}
