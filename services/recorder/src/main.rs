//! `remora-recorder`: records every topic of one namespace into one MCAP flight log.
//!
//! ```text
//! remora-recorder [--config FILE] [--scenario FILE] [--namespace NS] [--output FILE]
//! ```
//!
//! | reads | writes |
//! |---|---|
//! | every `remora/<namespace>/<topic>` of its graph entry `graph::RECORDER` (all of `remora_msgs::TOPICS`, opened from the entry by sample type; camera frames: header, and the pixels of those due on `/camera/image`) | `--output FILE`, or `<recorder.directory>/<namespace>-<unix s>.mcap`: the `remora.*` channels and the Foxglove ones (`remora_recorder::foxglove`) |
//!
//! Opens every subscriber, then creates the file with its channels (an existing `--output` file
//! is refused; a default name already taken gets `-1`, `-2`, … appended), then prints one line
//! on stderr:
//! `remora-recorder: ready: namespace NS, 10 topics, recording to PATH`. It publishes nothing:
//! readiness is that line, or the file's existence. Its subscribers have no listener: it wakes
//! every `DRAIN_INTERVAL` (50 ms) and drains them all (a sample's log time is that drain, its
//! header's `publish_ns` the publish; latency comes from the headers' stamps, not from the
//! recorder), writes the current chunk every 0.5 s, stops on SIGINT/SIGTERM by draining its buffers, writing
//! the loss accounting and the summary, printing the accounting on stderr, and exiting 0.
//! Exit 1: the bus or the file failed (the message says which); 2: bad arguments or config.

use remora_bus::{Bus, FrameSubscriber, WaitSet, now_ns};
use remora_config::graph::{self, InPort};
use remora_config::ports::Ports;
use remora_msgs::{FrameHeader, Message, Topic, topic};
use remora_recorder::foxglove::{Feed, FoxgloveView, Output, SceneParams, image_message};
use remora_recorder::ports::{ByType, by_type};
use remora_recorder::{
    DRAIN_INTERVAL, FLUSH_INTERVAL, FlightLogWriter, Recordable, Verdict, default_log_path,
};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const NAME: &str = "remora-recorder";

const OUTPUT_OPTION: remora_config::service::ExtraOption = remora_config::service::ExtraOption {
    key: "output",
    value: "FILE",
    help: "the flight log to write (default: a new file under recorder.directory)",
};

fn main() -> ExitCode {
    let Some((args, setup)) = remora_config::service::start(NAME, &[OUTPUT_OPTION]) else {
        return ExitCode::SUCCESS;
    };
    let output = args.extra("output").map(PathBuf::from);
    match run(&setup.config, output) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{NAME}: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// One recorded input: a subscriber and how to move its samples into the log.
trait Input {
    /// Adds this input's channel to the log.
    fn add_channel(&self, log: &mut FlightLogWriter) -> Result<(), String>;
    /// Records every buffered sample and its Foxglove messages; returns how many samples.
    fn drain(&self, log: &mut FlightLogWriter, view: &mut View) -> Result<usize, String>;
}

/// The Foxglove channels' state and the messages waiting to be written.
struct View {
    view: FoxgloveView,
    out: Vec<Output>,
    /// Frames due on `/camera/image` go to the encoder thread (JPEG takes milliseconds: done
    /// here it would delay the drain of every other topic and hold the frame's shared-memory
    /// slot); the encoded messages come back with their receive time.
    encode: Option<mpsc::Sender<(FrameHeader, Vec<u8>, u64)>>,
    encoded: mpsc::Receiver<Result<(Output, u64), String>>,
}

impl View {
    fn new(view: FoxgloveView) -> Self {
        let (encode, jobs) = mpsc::channel::<(FrameHeader, Vec<u8>, u64)>();
        let (done, encoded) = mpsc::channel();
        std::thread::Builder::new()
            .name("jpeg".into())
            .spawn(move || {
                for (header, pixels, received_ns) in jobs {
                    let result = image_message(&header, &pixels).map(|o| (o, received_ns));
                    if done.send(result).is_err() {
                        break;
                    }
                }
            })
            .expect("a thread can be spawned");
        Self {
            view,
            out: Vec::new(),
            encode: Some(encode),
            encoded,
        }
    }

    /// Writes the images encoded so far; `wait`: first let the encoder finish every job.
    fn write_images(&mut self, log: &mut FlightLogWriter, wait: bool) -> Result<(), String> {
        if wait {
            self.encode = None; // the thread ends once its queue is empty
            for r in self.encoded.iter() {
                let (o, received_ns) = r.map_err(|e| format!("camera_frame: {e}"))?;
                log.write_foxglove(&o, received_ns)
                    .map_err(|e| e.to_string())?;
            }
            return Ok(());
        }
        while let Ok(r) = self.encoded.try_recv() {
            let (o, received_ns) = r.map_err(|e| format!("camera_frame: {e}"))?;
            log.write_foxglove(&o, received_ns)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

impl View {
    /// Accounts a recorded sample in the view (restarts, losses, rejections).
    fn account<T: Recordable>(
        &mut self,
        topic: &'static str,
        publisher: u128,
        received_ns: u64,
        sample: &T,
        verdict: Verdict,
        gap: u64,
    ) {
        self.view
            .received(topic, publisher, received_ns, &mut self.out);
        let rejection = (verdict == Verdict::Reject)
            .then(|| sample.check().err().map(|e| e.to_string()))
            .flatten();
        if gap > 0 || rejection.is_some() {
            self.view.loss(topic, gap, rejection);
        }
    }

    fn write(&mut self, log: &mut FlightLogWriter, received_ns: u64) -> Result<(), String> {
        for o in self.out.drain(..) {
            log.write_foxglove(&o, received_ns)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

struct SampleInput<T: Message + Recordable + Feed> {
    subscriber: remora_bus::Input<T>,
    topic: &'static str,
}

impl<T: Message + Recordable + Feed> Input for SampleInput<T> {
    fn add_channel(&self, log: &mut FlightLogWriter) -> Result<(), String> {
        log.add_topic::<T>(self.topic, self.subscriber.service_name())
            .map_err(|e| e.to_string())
    }
    fn drain(&self, log: &mut FlightLogWriter, view: &mut View) -> Result<usize, String> {
        let mut n = 0;
        // not through the gate: the log keeps every sample, and the writer accounts for
        // rejections (invalid samples) and sequence gaps itself
        let subscriber = self.subscriber.subscriber();
        while let Some(rx) = subscriber.receive().map_err(|e| e.to_string())? {
            let verdict = log
                .record(self.topic, rx.publisher.0, rx.received_ns, &rx.sample)
                .map_err(|e| e.to_string())?;
            let gap = log.last_gap();
            view.account(
                self.topic,
                rx.publisher.0,
                rx.received_ns,
                &rx.sample,
                verdict,
                gap,
            );
            if verdict == Verdict::Record {
                rx.sample.feed(self.topic, &mut view.view, &mut view.out);
            }
            view.write(log, rx.received_ns)?;
            n += 1;
        }
        Ok(n)
    }
}

struct FrameInput {
    subscriber: FrameSubscriber,
}

impl Input for FrameInput {
    fn add_channel(&self, log: &mut FlightLogWriter) -> Result<(), String> {
        log.add_topic::<FrameHeader>(
            <FrameHeader as Recordable>::TOPIC,
            self.subscriber.service_name(),
        )
        .map_err(|e| e.to_string())
    }
    fn drain(&self, log: &mut FlightLogWriter, view: &mut View) -> Result<usize, String> {
        let mut n = 0;
        let topic = <FrameHeader as Recordable>::TOPIC;
        while let Some(frame) = self.subscriber.receive().map_err(|e| e.to_string())? {
            // copy the header (and the pixels of a frame due on /camera/image) and release
            // the shared-memory slot before encoding and writing
            let (header, publisher, received_ns) =
                (*frame.header(), frame.publisher().0, frame.received_ns());
            let valid = header.validate_with_payload(frame.pixels().len()).is_ok();
            let pixels = (valid && view.view.take_frame(&header)).then(|| frame.pixels().to_vec());
            drop(frame);
            let verdict = log
                .record(topic, publisher, received_ns, &header)
                .map_err(|e| e.to_string())?;
            let gap = log.last_gap();
            view.account(topic, publisher, received_ns, &header, verdict, gap);
            if let (Some(pixels), Some(encode)) = (pixels, &view.encode) {
                // the encoder thread lives as long as the view: a send cannot fail
                let _ = encode.send((header, pixels, received_ns));
            }
            view.write(log, received_ns)?;
            n += 1;
        }
        Ok(n)
    }
}

/// The recorder's input on `port`, by the sample type the topic carries
/// (`remora_recorder::ports::by_type`).
fn input(ports: &mut Ports, port: &InPort) -> Result<Box<dyn Input>, String> {
    struct Open<'a, 'b>(&'a mut Ports<'b>);
    impl ByType for Open<'_, '_> {
        type Out = Result<Box<dyn Input>, String>;
        fn sample<T: Message + Recordable + Feed>(self, topic: Topic<T>) -> Self::Out {
            let subscriber = self.0.input(topic).map_err(|e| e.to_string())?;
            Ok(Box::new(SampleInput {
                subscriber,
                topic: topic.name,
            }))
        }
        fn frame(self) -> Self::Out {
            let subscriber = self
                .0
                .frame_input(topic::CAMERA_FRAME)
                .map_err(|e| e.to_string())?;
            Ok(Box::new(FrameInput { subscriber }))
        }
    }
    by_type(port.topic, Open(ports))?
}

/// `--output` as given (must not exist), else the default name, made unique with a suffix.
fn log_path(directory: &Path, namespace: &str, unix_s: u64, output: Option<PathBuf>) -> PathBuf {
    if let Some(path) = output {
        return path;
    }
    let base = default_log_path(directory, namespace, unix_s);
    let mut path = base.clone();
    let mut k = 1;
    while path.exists() {
        path = directory.join(format!("{namespace}-{unix_s}-{k}.mcap"));
        k += 1;
    }
    path
}

fn run(config: &remora_config::Config, output: Option<PathBuf>) -> Result<(), String> {
    let namespace = config.vehicle.namespace.as_str();
    let unix_s = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let path = log_path(&config.recorder.directory, namespace, unix_s, output);
    let bus = Bus::open(namespace, "recorder").map_err(|e| e.to_string())?;
    // every topic of its graph entry (all of remora_msgs::TOPICS), lossless, no age limit
    let mut ports = Ports::open(&bus, &graph::RECORDER, config).map_err(|e| e.to_string())?;
    let inputs = graph::RECORDER
        .inputs
        .iter()
        .map(|port| input(&mut ports, port))
        .collect::<Result<Vec<_>, _>>()?;
    ports.finish().map_err(|e| e.to_string())?;
    // the file is created once every subscriber is open: its existence means "recording"
    let mut log = FlightLogWriter::create(&path, namespace, unix_s, now_ns())
        .map_err(|e| format!("cannot create the flight log: {e}"))?;
    for input in &inputs {
        input.add_channel(&mut log)?;
    }
    log.add_foxglove_channels().map_err(|e| e.to_string())?;
    let mut view = View::new(FoxgloveView::new(SceneParams::from_config(
        config,
        config.recorder.image_rate_hz,
    )));
    log.flush().map_err(|e| e.to_string())?;

    let waitset = WaitSet::new().map_err(|e| e.to_string())?;
    let mut waiter = waitset.waiter();
    let tick = waiter.every(DRAIN_INTERVAL).map_err(|e| e.to_string())?;

    // Install iceoryx2's SIGINT/SIGTERM handler before announcing readiness (it is installed
    // lazily by the first wait): from here on a signal finishes the file instead of killing.
    let stopped_early = bus.node().wait(Duration::ZERO).is_err();
    eprintln!(
        "{NAME}: ready: namespace {namespace}, {} topics, recording to {}",
        inputs.len(),
        path.display()
    );
    // systemd (Type=notify): dependants start once the ports are open.
    remora_bus::sd_notify::ready();
    // systemd WatchdogSec=: one ping per half period while the loop turns (it ticks).
    let mut watchdog = remora_bus::sd_notify::Watchdog::from_env();

    let mut stop = stopped_early;
    let mut flushed = Instant::now();
    while !stop {
        watchdog.kick();
        let wake = waiter.wait().map_err(|e| e.to_string())?;
        if wake.fired(tick) {
            for input in &inputs {
                input.drain(&mut log, &mut view)?;
            }
            view.write_images(&mut log, false)?;
            if flushed.elapsed() >= FLUSH_INTERVAL {
                flushed = Instant::now();
                log.flush()
                    .map_err(|e| format!("{}: {e}", path.display()))?;
            }
        }
        stop = wake.shutdown_requested();
    }

    // what arrived before the signal is in the buffers: record it too
    for input in &inputs {
        input.drain(&mut log, &mut view)?;
    }
    view.write_images(&mut log, true)?;
    let written = log.written();
    let foxglove_written = log.foxglove_written();
    let stats = log
        .finish()
        .map_err(|e| format!("cannot finish {}: {e}", path.display()))?;
    drop(waiter);
    drop(inputs);
    eprint!("{}", stats.report());
    eprintln!(
        "{NAME}: wrote {} samples and {} Foxglove messages to {}",
        written,
        foxglove_written,
        path.display()
    );
    Ok(())
}
