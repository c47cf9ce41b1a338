//! Writing one flight log: an MCAP file with one JSON channel per topic.

use crate::foxglove::{CHANNELS, ChannelKind, Output};
use crate::schema::{Recordable, json_schema};
use crate::stats::{LossTracker, RecorderStats, Verdict};
use crate::{Error, RECORDING_METADATA, STATS_METADATA};
use mcap::records::{MessageHeader, Metadata};
use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// An open flight log. Messages go into the current MCAP chunk; [`FlightLogWriter::flush`]
/// closes the chunk and hands it to the kernel (no fsync), so a process killed afterwards
/// leaves a file readable up to that point. [`FlightLogWriter::finish`] writes the stats
/// metadata and the summary (indexes, statistics) and closes the file.
pub struct FlightLogWriter {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    channels: HashMap<String, u16>,
    /// Foxglove channels: id and the last log time written (kept monotonic per channel).
    foxglove: BTreeMap<ChannelKind, (u16, u64)>,
    foxglove_written: u64,
    tracker: LossTracker,
    dirty: bool,
    written: u64,
}

impl core::fmt::Debug for FlightLogWriter {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FlightLogWriter")
            .field("path", &self.path)
            .field("channels", &self.channels)
            .field("written", &self.written)
            .finish()
    }
}

impl FlightLogWriter {
    /// Creates `path` (which must not exist yet; its folder is created if missing), writes the
    /// MCAP header and a `remora.recording` metadata record (`namespace`, `recorder`,
    /// `started_unix_s`, `started_monotonic_ns`), and flushes, so the file exists and is a
    /// valid (if empty and unfinished) log as soon as this returns.
    pub fn create(
        path: &Path,
        namespace: &str,
        started_unix_s: u64,
        started_monotonic_ns: u64,
    ) -> Result<Self, Error> {
        let io = |source| Error::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(io)?;
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(concat!("remora-recorder ", env!("CARGO_PKG_VERSION")));
        let writer = options.create(BufWriter::new(file))?;
        let mut log = Self {
            writer,
            path: path.to_path_buf(),
            channels: HashMap::new(),
            foxglove: BTreeMap::new(),
            foxglove_written: 0,
            tracker: LossTracker::new(),
            dirty: false,
            written: 0,
        };
        let recording = BTreeMap::from([
            ("namespace".to_owned(), namespace.to_owned()),
            (
                "recorder".to_owned(),
                concat!("remora-recorder ", env!("CARGO_PKG_VERSION")).to_owned(),
            ),
            ("started_unix_s".to_owned(), started_unix_s.to_string()),
            (
                "started_monotonic_ns".to_owned(),
                started_monotonic_ns.to_string(),
            ),
        ]);
        log.writer.write_metadata(&Metadata {
            name: RECORDING_METADATA.to_owned(),
            metadata: recording,
        })?;
        log.writer.flush()?;
        Ok(log)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Adds the channel of `topic` carrying `T`: message encoding `json`, schema `T::TYPE_NAME`
    /// in encoding `jsonschema`, channel metadata `type_name` and `service` (the iceoryx2
    /// service name it is recorded from).
    pub fn add_topic<T: Recordable>(&mut self, topic: &str, service: &str) -> Result<(), Error> {
        let schema = serde_json::to_vec(&json_schema::<T>())?;
        let schema_id = self
            .writer
            .add_schema(T::TYPE_NAME, "jsonschema", &schema)?;
        let metadata = BTreeMap::from([
            ("type_name".to_owned(), T::TYPE_NAME.to_owned()),
            ("service".to_owned(), service.to_owned()),
        ]);
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &metadata)?;
        self.channels.insert(topic.to_owned(), id);
        self.dirty = true;
        Ok(())
    }

    /// Adds every Foxglove channel ([`crate::foxglove::CHANNELS`]): message encoding `json`,
    /// schema encoding `jsonschema`, schema named as Foxglove's well-known schema.
    pub fn add_foxglove_channels(&mut self) -> Result<(), Error> {
        for kind in CHANNELS {
            let schema = serde_json::to_vec(&kind.schema())?;
            let schema_id = self
                .writer
                .add_schema(kind.schema_name(), "jsonschema", &schema)?;
            let id = self
                .writer
                .add_channel(schema_id, kind.topic(), "json", &BTreeMap::new())?;
            self.foxglove.insert(kind, (id, 0));
        }
        self.dirty = true;
        Ok(())
    }

    /// Writes one Foxglove message: `publish_time` = its timestamp, `log_time` = `received_ns`
    /// of the sample it was derived from (never below the channel's previous log time).
    pub fn write_foxglove(&mut self, out: &Output, received_ns: u64) -> Result<(), Error> {
        let (id, last) = self
            .foxglove
            .get_mut(&out.channel)
            .ok_or_else(|| Error::UnknownTopic(out.channel.topic().to_owned()))?;
        *last = (*last).max(received_ns);
        let header = MessageHeader {
            channel_id: *id,
            sequence: 0,
            log_time: *last,
            publish_time: out.stamp_ns,
        };
        self.writer.write_to_known_channel(&header, &out.json)?;
        self.dirty = true;
        self.foxglove_written += 1;
        Ok(())
    }

    /// Foxglove messages written so far.
    pub fn foxglove_written(&self) -> u64 {
        self.foxglove_written
    }

    /// Samples lost before the last sample [`FlightLogWriter::record`] accounted (its
    /// sequence gap).
    pub fn last_gap(&self) -> u64 {
        self.tracker.last_gap()
    }

    /// Accounts one received sample (sequence gaps, validation) and, if valid, writes it:
    /// `log_time = received_ns`, `publish_time = header.publish_ns`, `sequence = header.seq`
    /// (low 32 bits). Invalid samples are counted, not written (their NaNs have no JSON form).
    pub fn record<T: Recordable>(
        &mut self,
        topic: &str,
        publisher: u128,
        received_ns: u64,
        sample: &T,
    ) -> Result<Verdict, Error> {
        let header = *sample.common_header();
        let verdict = self
            .tracker
            .observe(topic, publisher, header.seq, sample.check());
        if verdict == Verdict::Reject {
            return Ok(verdict);
        }
        let channel_id = *self
            .channels
            .get(topic)
            .ok_or_else(|| Error::UnknownTopic(topic.to_owned()))?;
        let data = serde_json::to_vec(sample)?;
        self.writer.write_to_known_channel(
            &MessageHeader {
                channel_id,
                sequence: header.seq as u32,
                log_time: received_ns,
                publish_time: header.publish_ns,
            },
            &data,
        )?;
        self.dirty = true;
        self.written += 1;
        Ok(verdict)
    }

    /// Closes the current chunk and writes it to the file, if anything (a sample, a channel) was added
    /// since the last flush.
    pub fn flush(&mut self) -> Result<(), Error> {
        if self.dirty {
            self.writer.flush()?;
            self.dirty = false;
        }
        Ok(())
    }

    /// Samples written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// The loss accounting so far.
    pub fn stats(&self) -> &RecorderStats {
        self.tracker.stats()
    }

    /// Writes the `remora.stats` metadata and the summary, closes the file, and returns the
    /// stats. The file is synced to disk before this returns.
    pub fn finish(mut self) -> Result<RecorderStats, Error> {
        let stats = self.tracker.stats().clone();
        self.writer.write_metadata(&Metadata {
            name: STATS_METADATA.to_owned(),
            metadata: stats.to_metadata(),
        })?;
        self.writer.finish()?;
        let path = self.path.clone();
        let io = |source| Error::Io {
            path: path.clone(),
            source,
        };
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        Ok(stats)
    }
}
