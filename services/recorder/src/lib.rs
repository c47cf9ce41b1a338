//! remora-recorder: every topic of the graph into one flight log per run, and the reader of
//! those logs (`remora report LOG`, the latency profiler).
//!
//! | reads (iceoryx2, `remora/<namespace>/…`)   | buffer              | writes |
//! |---|---|---|
//! | every topic of [`RECORDED_TOPICS`] (all of `ALL_TOPICS`) | `lossless(64)` | one MCAP file |
//! | `camera_frame`: the [`remora_msgs::FrameHeader`] (pixels only of the frames due on `/camera/image`) | 4 (the frame maximum) | |
//!
//! ## The log
//! An [MCAP](https://mcap.dev) file, uncompressed chunks, one channel per topic (named by its
//! bare topic, `follower_state`, …), message encoding `json` (serde's rendering of the sample,
//! field names as in remora-msgs), schema encoding `jsonschema` with a JSON Schema per type named
//! by its iceoryx2 type name (`remora.FollowerState.v1`), so Foxglove and the `mcap` CLI open it.
//! Per message: `log_time` = receive time at the recorder, `publish_time` = `header.publish_ns`
//! (both CLOCK_MONOTONIC ns of this host), `sequence` = low 32 bits of `header.seq`.
//! Beside those, Foxglove's well-known channels (`/tf`, `/scene`, `/camera/image`,
//! `/camera/annotations`, `/events`, `/metrics`), derived from the samples by [`foxglove`]
//! (the JPEG images on a thread of their own, at `recorder.image_rate_hz`): log time = receive
//! time of the sample they were derived from (monotonic per channel), publish time = the
//! message's own timestamp.
//! Metadata: `remora.recording` at the start (namespace, recorder version, start time in unix
//! seconds and monotonic ns), `remora.stats` at the end ([`RecorderStats`] as JSON under the key
//! `json`, plus one readable line per topic and publisher).
//!
//! ## Loss accounting
//! Per topic and publisher ([`PublisherStats`]): samples received, recorded, lost (sum of
//! sequence gaps; a first sequence number above 1 means the publisher started before the
//! recorder and is not a loss), out of order, and rejected by `validate()` (counted, not
//! recorded: NaN has no JSON form). Printed on stderr at exit and stored as `remora.stats`.
//!
//! What it cannot count: samples still in the recorder's buffer when their publisher port is
//! dropped are gone with it (iceoryx2 0.10, measured: a publisher created, used once and dropped
//! at once lost about half of its samples), and no later sequence number reveals the loss. A
//! process whose last samples matter keeps its publishers alive until it exits normally.
//!
//! ## Durability
//! The current chunk is closed and written every 0.5 s ([`FLUSH_INTERVAL`]), so a SIGKILL
//! loses at most that much; [`FlightLog::open`] reads such a file up to its last complete chunk
//! and reports [`FlightLog::truncated`]. SIGINT/SIGTERM: the recorder drains its buffers, writes
//! the stats and the summary, and exits 0.

pub mod foxglove;
pub mod ports;
mod reader;
mod schema;
mod stats;
mod writer;

pub use reader::{ChannelInfo, FlightLog, LogRecord, Logged};
pub use schema::{Recordable, json_schema};
pub use stats::{LossTracker, PublisherStats, RecorderStats, Verdict};
pub use writer::FlightLogWriter;

use std::path::{Path, PathBuf};
use std::time::Duration;

/// Name of the metadata record holding [`RecorderStats`].
pub const STATS_METADATA: &str = "remora.stats";
/// Name of the metadata record describing the recording (namespace, start time, recorder).
pub const RECORDING_METADATA: &str = "remora.recording";
/// Longest time recorded samples stay in memory before they are written to the file.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// The recorder drains every subscriber once per interval (20 Hz) and is woken by nothing
/// else: its subscribers have no listener, so no publisher spends a wake-up on it (each
/// listener costs the publisher one more wake-up per sample, paid before the consumers
/// connected after it; docs/performance.md). Its buffers (`graph::RECORDER`: the service
/// maxima, 64 samples and 4 frames) hold 5× one interval of the fastest topic (≈ 250 Hz), and
/// 2.6× of 30 Hz camera frames.
pub const DRAIN_INTERVAL: Duration = Duration::from_millis(50);
/// The topics the recorder subscribes to: every topic of the graph
/// (`remora_msgs::ALL_TOPICS`); camera frames by their header only.
pub const RECORDED_TOPICS: [&str; 11] = remora_msgs::ALL_TOPICS;

/// The default log file: `<directory>/<namespace>-<unix seconds>.mcap`.
pub fn default_log_path(directory: &Path, namespace: &str, unix_s: u64) -> PathBuf {
    directory.join(format!("{namespace}-{unix_s}.mcap"))
}

/// Everything that can fail writing or reading a flight log.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be created, written or read.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The MCAP library refused a record (writing) or the structure of the file (reading).
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// The file does not start with the MCAP magic.
    #[error("not an MCAP file")]
    NotMcap,
    /// A sample could not be serialised (writing).
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A sample of a topic without a channel was to be recorded.
    #[error("topic {0:?} has no channel in this log")]
    UnknownTopic(String),
    /// A message refers to a channel not defined before it.
    #[error("message on undefined channel {0}")]
    UnknownChannel(u16),
    /// A message is not valid UTF-8 JSON.
    #[error("{topic} at {log_time_ns} ns: message is not JSON")]
    NotJson { topic: String, log_time_ns: u64 },
    /// A message does not parse as the type asked for.
    #[error("{topic} at {log_time_ns} ns: {source}")]
    Sample {
        topic: String,
        log_time_ns: u64,
        source: serde_json::Error,
    },
    /// The `remora.stats` metadata does not parse.
    #[error("remora.stats metadata: {0}")]
    Stats(serde_json::Error),
}
