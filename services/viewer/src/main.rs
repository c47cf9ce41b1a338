//! `remora-viewer`: serves the flight's Foxglove channels live over Foxglove WebSocket.
//!
//! ```text
//! remora-viewer [--config FILE] [--scenario FILE] [--namespace NS] [--listen IP:PORT]
//! ```
//!
//! | reads | writes |
//! |---|---|
//! | every input of its graph entry `graph::VIEWER` (opened from the entry by sample type; lossless 64, polled), only while a client is connected (camera frames with pixels) | WebSocket `foxglove.websocket.v1` on `--listen`, else `[viewer] listen` (default `127.0.0.1:8765`) |
//!
//! Binds the address (a failure names it and exits 1), prints
//! `remora-viewer: ready: namespace NS, Foxglove WebSocket on ws://ADDR` on stderr, and waits.
//! With no client it opens no subscriber (the graph's publishers do not see it) and wakes ten
//! times a second to accept; the first client opens the subscribers, the last one leaving
//! closes them. Connected, it drains its inputs 50 times a second, derives the channels
//! (`remora_recorder::foxglove`, images at `[viewer] image_rate_hz`) and sends each client what
//! it subscribed to. SIGINT/SIGTERM: closes the connections and exits 0. Exit 1: the address
//! or the bus failed; 2: bad arguments or config.

use remora_bus::{Bus, FrameSubscriber, Input};
use remora_config::Config;
use remora_config::graph;
use remora_config::ports::Ports;
use remora_msgs::{Message, Topic, topic};
use remora_recorder::Recordable;
use remora_recorder::foxglove::{Feed, FoxgloveView, Output, SceneParams};
use remora_recorder::ports::{ByType, by_type};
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

/// Where the inputs' samples go: the view that derives the channels, and what it derived,
/// paired with the receive time of the sample it came from.
struct Sink {
    view: FoxgloveView,
    out: Vec<(Output, u64)>,
    scratch: Vec<Output>,
}

impl Sink {
    /// Moves what the view just derived to `out`, stamped `received_ns`.
    fn take(&mut self, received_ns: u64) {
        self.out
            .extend(self.scratch.drain(..).map(|o| (o, received_ns)));
    }
}

/// One polled input and how its samples reach the view.
trait Tap {
    /// Feeds every buffered sample to the sink's view.
    fn drain(&self, sink: &mut Sink) -> Result<(), String>;
}

struct SampleTap<T: Message + Feed> {
    /// Read past its gate: the view draws every valid sample, of any age.
    input: Input<T>,
    topic: &'static str,
}

impl<T: Message + Feed> Tap for SampleTap<T> {
    fn drain(&self, sink: &mut Sink) -> Result<(), String> {
        while let Some(rx) = self
            .input
            .subscriber()
            .receive()
            .map_err(|e| e.to_string())?
        {
            let (view, scratch) = (&mut sink.view, &mut sink.scratch);
            view.received(self.topic, rx.publisher.0, rx.received_ns, scratch);
            // invalid samples (NaN, …) are not drawn
            if rx.sample.validate().is_ok() {
                rx.sample.feed(self.topic, view, scratch);
            }
            sink.take(rx.received_ns);
        }
        Ok(())
    }
}

struct FrameTap {
    subscriber: FrameSubscriber,
}

impl Tap for FrameTap {
    fn drain(&self, sink: &mut Sink) -> Result<(), String> {
        while let Some(frame) = self.subscriber.receive().map_err(|e| e.to_string())? {
            let header = *frame.header();
            let received_ns = frame.received_ns();
            let ok = header.validate_with_payload(frame.pixels().len()).is_ok();
            let pixels = (ok && sink.view.frame_due(header.header.stamp_ns))
                .then(|| frame.pixels().to_vec());
            drop(frame);
            if let Some(p) = pixels {
                sink.view.frame(&header, &p, &mut sink.scratch)?;
            }
            sink.take(received_ns);
        }
        Ok(())
    }
}

/// Every input of the viewer's graph entry (`graph::VIEWER`), opened by the sample type its
/// topic carries, buffered as the entry says.
fn open_taps(bus: &Bus, config: &Config) -> Result<Vec<Box<dyn Tap>>, String> {
    struct Open<'a, 'b>(&'a mut Ports<'b>);
    impl ByType for Open<'_, '_> {
        type Out = Result<Box<dyn Tap>, String>;
        fn sample<T: Message + Recordable + Feed>(self, topic: Topic<T>) -> Self::Out {
            let input = self.0.input(topic).map_err(|e| e.to_string())?;
            Ok(Box::new(SampleTap {
                input,
                topic: topic.name,
            }))
        }
        fn frame(self) -> Self::Out {
            let subscriber = self
                .0
                .frame_input(topic::CAMERA_FRAME)
                .map_err(|e| e.to_string())?;
            Ok(Box::new(FrameTap { subscriber }))
        }
    }
    let mut ports = Ports::open(bus, &graph::VIEWER, config).map_err(|e| e.to_string())?;
    let taps = graph::VIEWER
        .inputs
        .iter()
        .map(|port| by_type(port.topic, Open(&mut ports))?)
        .collect::<Result<Vec<_>, _>>()?;
    ports.finish().map_err(|e| e.to_string())?;
    Ok(taps)
}

fn run(config: &Config, addr: SocketAddr) -> Result<(), String> {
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
    let mut taps: Option<(Vec<Box<dyn Tap>>, Sink)> = None;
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
        let (inputs, sink) = match &mut taps {
            Some(t) => t,
            None => {
                let sink = Sink {
                    view: FoxgloveView::new(params.clone()),
                    out: Vec::new(),
                    scratch: Vec::new(),
                };
                taps.insert((open_taps(&bus, config)?, sink))
            }
        };
        for input in inputs.iter() {
            input.drain(sink)?;
        }
        for c in clients.iter_mut() {
            c.read();
            for (o, received_ns) in &sink.out {
                if c.wants(o.channel) {
                    c.send(o.channel, *received_ns, &o.json);
                }
            }
            c.flush();
        }
        sink.out.clear();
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
