//! `remora-viewer`: serves the flight's Foxglove channels live over Foxglove WebSocket.
//!
//! ```text
//! remora-viewer [--config FILE] [--scenario FILE] [--namespace NS] [--listen IP:PORT]
//! ```
//!
//! | reads | writes |
//! |---|---|
//! | every `remora/<namespace>/<topic>` the recorder records, polled, only while a client is connected (camera frames with pixels) | WebSocket `foxglove.websocket.v1` on `--listen`, else `[viewer] listen` (default `127.0.0.1:8765`) |
//!
//! Binds the address (a failure names it and exits 1), prints
//! `remora-viewer: ready: namespace NS, Foxglove WebSocket on ws://ADDR` on stderr, and waits.
//! With no client it opens no subscriber (the graph's publishers do not see it) and wakes ten
//! times a second to accept; the first client opens the subscribers, the last one leaving
//! closes them. Connected, it drains its inputs 50 times a second, derives the channels
//! (`remora_recorder::foxglove`, images at `[viewer] image_rate_hz`) and sends each client what
//! it subscribed to. SIGINT/SIGTERM: closes the connections and exits 0. Exit 1: the address
//! or the bus failed; 2: bad arguments or config.

use remora_bus::{Bus, FrameSubscriber, Subscriber, SubscriberOptions};
use remora_msgs::Message;
use remora_recorder::foxglove::{Feed, FoxgloveView, Output, SceneParams};
use remora_viewer::protocol::Client;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener};
use std::process::ExitCode;
use std::time::Duration;

const NAME: &str = "remora-viewer";
/// Wait between two accepts with no client.
const IDLE_TICK: Duration = Duration::from_millis(100);
/// Period of the drain-and-send loop with a client.
const ACTIVE_TICK: Duration = Duration::from_millis(20);

const LISTEN_OPTION: remora_config::service::ExtraOption = remora_config::service::ExtraOption {
    key: "listen",
    value: "IP:PORT",
    help: "where to serve Foxglove WebSocket (default: [viewer] listen, 127.0.0.1:8765)",
};

fn main() -> ExitCode {
    let Some((args, setup)) = remora_config::service::start(NAME, &[LISTEN_OPTION]) else {
        return ExitCode::SUCCESS;
    };
    let listen = args
        .extra("listen")
        .unwrap_or(&setup.config.viewer.listen)
        .to_owned();
    let addr: SocketAddr = match listen.parse() {
        Ok(a) => a,
        Err(_) => {
            eprintln!(
                "{NAME}: error: --listen / [viewer] listen: must be IP:PORT (got {listen:?})"
            );
            return ExitCode::from(2);
        }
    };
    match run(&setup.config, addr) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{NAME}: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// One polled input and how its samples reach the view.
trait Tap {
    /// Feeds every buffered sample to the view; the outputs are paired with the receive time.
    fn drain(
        &self,
        view: &mut FoxgloveView,
        out: &mut Vec<(Output, u64)>,
        scratch: &mut Vec<Output>,
    ) -> Result<(), String>;
}

struct SampleTap<T: Message + Feed> {
    subscriber: Subscriber<T>,
    topic: &'static str,
}

impl<T: Message + Feed> Tap for SampleTap<T> {
    fn drain(
        &self,
        view: &mut FoxgloveView,
        out: &mut Vec<(Output, u64)>,
        scratch: &mut Vec<Output>,
    ) -> Result<(), String> {
        while let Some(rx) = self.subscriber.receive().map_err(|e| e.to_string())? {
            view.received(self.topic, rx.publisher.0, rx.received_ns, scratch);
            // invalid samples (NaN, …) are not drawn
            if rx.sample.validate().is_ok() {
                rx.sample.feed(self.topic, view, scratch);
            }
            out.extend(scratch.drain(..).map(|o| (o, rx.received_ns)));
        }
        Ok(())
    }
}

struct FrameTap {
    subscriber: FrameSubscriber,
}

impl Tap for FrameTap {
    fn drain(
        &self,
        view: &mut FoxgloveView,
        out: &mut Vec<(Output, u64)>,
        scratch: &mut Vec<Output>,
    ) -> Result<(), String> {
        while let Some(frame) = self.subscriber.receive().map_err(|e| e.to_string())? {
            let header = *frame.header();
            let received_ns = frame.received_ns();
            let ok = header.validate_with_payload(frame.pixels().len()).is_ok();
            let pixels =
                (ok && view.frame_due(header.header.stamp_ns)).then(|| frame.pixels().to_vec());
            drop(frame);
            if let Some(p) = pixels {
                view.frame(&header, &p, scratch)?;
            }
            out.extend(scratch.drain(..).map(|o| (o, received_ns)));
        }
        Ok(())
    }
}

fn tap<T: Message + Feed>(bus: &Bus, topic: &'static str) -> Result<Box<dyn Tap>, String> {
    let subscriber = bus
        .subscriber_on::<T>(topic, SubscriberOptions::lossless(64).polled())
        .map_err(|e| e.to_string())?;
    Ok(Box::new(SampleTap { subscriber, topic }))
}

fn open_taps(bus: &Bus) -> Result<Vec<Box<dyn Tap>>, String> {
    use remora_msgs::*;
    let frames = bus
        .frame_subscriber(SubscriberOptions::frames().polled())
        .map_err(|e| e.to_string())?;
    Ok(vec![
        tap::<GroundTruth>(bus, TOPIC_GROUND_TRUTH)?,
        tap::<FollowerState>(bus, TOPIC_FOLLOWER_STATE)?,
        tap::<CarrierEstimate>(bus, TOPIC_CARRIER_ESTIMATE)?,
        tap::<VelocityReference>(bus, TOPIC_VELOCITY_REFERENCE)?,
        tap::<SupervisorCommand>(bus, TOPIC_SUPERVISOR_COMMAND)?,
        tap::<AutopilotStatus>(bus, TOPIC_AUTOPILOT_STATUS)?,
        tap::<MarkerMeasurement>(bus, TOPIC_MARKER)?,
        tap::<RateThrustCommand>(bus, TOPIC_SETPOINT_SENT)?,
        Box::new(FrameTap { subscriber: frames }),
    ])
}

fn run(config: &remora_config::Config, addr: SocketAddr) -> Result<(), String> {
    let namespace = config.vehicle.namespace.as_str();
    let listener = TcpListener::bind(addr).map_err(|e| format!("cannot listen on {addr}: {e}"))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| format!("{addr}: {e}"))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    let bus = Bus::open(namespace, "viewer").map_err(|e| e.to_string())?;
    let params = SceneParams::from_config(config, config.viewer.image_rate_hz);
    // install iceoryx2's signal handler before announcing readiness
    let mut stop = bus.node().wait(Duration::ZERO).is_err();
    eprintln!("{NAME}: ready: namespace {namespace}, Foxglove WebSocket on ws://{addr}");
    remora_bus::sd_notify::ready();
    let mut watchdog = remora_bus::sd_notify::Watchdog::from_env();

    let mut clients: Vec<Client> = Vec::new();
    let mut taps: Option<(Vec<Box<dyn Tap>>, FoxgloveView)> = None;
    let mut out = Vec::new();
    let mut scratch = Vec::new();
    while !stop {
        watchdog.kick();
        loop {
            match listener.accept() {
                Ok((stream, _)) => match Client::accept(stream, namespace) {
                    Ok(c) => {
                        eprintln!("{NAME}: client {} connected", c.peer);
                        clients.push(c);
                    }
                    Err(e) => eprintln!("{NAME}: connection refused: {e}"),
                },
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) => {
                    eprintln!("{NAME}: accept: {e}");
                    break;
                }
            }
        }
        if clients.is_empty() {
            if taps.take().is_some() {
                eprintln!("{NAME}: no client: inputs closed");
            }
            stop = bus.node().wait(IDLE_TICK).is_err();
            continue;
        }
        let (inputs, view) = match &mut taps {
            Some(t) => t,
            None => taps.insert((open_taps(&bus)?, FoxgloveView::new(params.clone()))),
        };
        for input in inputs.iter() {
            input.drain(view, &mut out, &mut scratch)?;
        }
        for c in clients.iter_mut() {
            c.read();
            for (o, received_ns) in &out {
                if c.wants(o.channel) {
                    c.send(o.channel, *received_ns, &o.json);
                }
            }
            c.flush();
        }
        out.clear();
        clients.retain(|c| {
            if c.is_closed() {
                eprintln!("{NAME}: client {} disconnected", c.peer);
            }
            !c.is_closed()
        });
        stop = bus.node().wait(ACTIVE_TICK).is_err();
    }
    drop(clients);
    eprintln!("{NAME}: stopped");
    Ok(())
}
