//! Reading a flight log back, complete or cut short by a kill.

use crate::stats::RecorderStats;
use crate::{Error, STATS_METADATA};
use mcap::read::{ChunkReader, LinearReader, Options};
use mcap::records::Record;
use remora_msgs::{FrameHeader, Message, TOPIC_CAMERA_FRAME};
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::path::Path;

/// One channel of the log.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// The topic (`TOPIC_*`).
    pub topic: String,
    /// Message encoding (`json`).
    pub message_encoding: String,
    /// Schema name (the iceoryx2 type name, `remora.<Name>.v1`); empty without a schema.
    pub schema_name: String,
    /// Schema encoding (`jsonschema`); empty without a schema.
    pub schema_encoding: String,
    /// The schema (a JSON Schema document for `jsonschema`).
    pub schema: Vec<u8>,
    /// Channel metadata (`type_name`, `service`).
    pub metadata: BTreeMap<String, String>,
}

/// One recorded sample, borrowed from a [`FlightLog`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRecord<'a> {
    /// The topic it was recorded from.
    pub topic: &'a str,
    /// When the recorder took it out of its buffer, CLOCK_MONOTONIC ns.
    pub log_time_ns: u64,
    /// When it was published (`header.publish_ns`), CLOCK_MONOTONIC ns.
    pub publish_time_ns: u64,
    /// The sample as JSON text (checked to be valid JSON when the log was opened).
    pub json: &'a str,
}

impl LogRecord<'_> {
    /// The sample as a JSON value.
    pub fn value(&self) -> serde_json::Value {
        serde_json::from_str(self.json).expect("checked when the log was opened")
    }
    /// The sample as `T`.
    pub fn parse<T: DeserializeOwned>(&self) -> Result<T, Error> {
        serde_json::from_str(self.json).map_err(|source| Error::Sample {
            topic: self.topic.to_owned(),
            log_time_ns: self.log_time_ns,
            source,
        })
    }
}

/// A typed sample with the times the log stores for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Logged<T> {
    /// Receive time at the recorder, CLOCK_MONOTONIC ns.
    pub log_time_ns: u64,
    /// `header.publish_ns`, CLOCK_MONOTONIC ns.
    pub publish_time_ns: u64,
    /// The sample.
    pub sample: T,
}

#[derive(Debug, Clone)]
struct Entry {
    channel: usize,
    log_time_ns: u64,
    publish_time_ns: u64,
    json: Box<str>,
}

/// A flight log read into memory (the JSON text of every sample, ≈ 0.3–0.6 kB each), records in
/// log-time order.
///
/// ```no_run
/// use remora_recorder::FlightLog;
/// use remora_msgs::{FollowerState, TOPIC_FOLLOWER_STATE};
/// let log = FlightLog::open("runs/follower-1765500000.mcap")?;
/// for (topic, log_time_ns, publish_time_ns, value) in log.iter() { /* … */ }
/// let states: Vec<FollowerState> = log.samples(TOPIC_FOLLOWER_STATE)?;
/// if log.truncated() { eprintln!("the recorder was killed: log read up to its last flush"); }
/// # Ok::<(), remora_recorder::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct FlightLog {
    channels: Vec<ChannelInfo>,
    entries: Vec<Entry>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    stats: Option<RecorderStats>,
    truncated: bool,
}

impl FlightLog {
    /// Reads the log at `path`. A file cut short (recorder killed, disk full) is read up to its
    /// last complete chunk and reported by [`FlightLog::truncated`]; a file that is not MCAP at
    /// all is an error.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, Error> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }

    /// Reads a log held in memory; see [`FlightLog::open`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, Error> {
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(Error::NotMcap);
        }
        let mut log = FlightLog {
            channels: Vec::new(),
            entries: Vec::new(),
            metadata: BTreeMap::new(),
            stats: None,
            truncated: false,
        };
        let mut state = ParseState::default();
        let reader = LinearReader::new_with_options(bytes, Options::IgnoreEndMagic.into())?;
        let mut complete = true;
        'records: for record in reader {
            let Ok(record) = record else {
                complete = false;
                break;
            };
            match record {
                Record::Chunk { header, data } => {
                    // a chunk is used whole or not at all: a damaged one ends the readable part
                    let Ok(inner) = ChunkReader::new(header, &data) else {
                        complete = false;
                        break;
                    };
                    let mut pending = Vec::new();
                    for record in inner {
                        match record {
                            Ok(r) => pending.push(r.into_owned()),
                            Err(_) => {
                                complete = false;
                                break 'records;
                            }
                        }
                    }
                    for r in pending {
                        state.take(&mut log, r)?;
                    }
                }
                Record::DataEnd(_) => {
                    state.data_end = true;
                }
                other => state.take(&mut log, other)?,
            }
        }
        log.truncated = !complete || !state.data_end || mcap::read::footer(bytes).is_err();
        if let Some(map) = log.metadata.get(STATS_METADATA) {
            log.stats = Some(RecorderStats::from_metadata(map).map_err(Error::Stats)?);
        }
        // the recorder writes in receive order already; a stable sort keeps ties in file order
        log.entries.sort_by_key(|e| e.log_time_ns);
        Ok(log)
    }

    /// Whether the file is not a complete MCAP file (no data end, summary or footer): the
    /// recorder did not finish it. Everything up to the last complete chunk is still here;
    /// [`FlightLog::stats`] is then `None`.
    pub fn truncated(&self) -> bool {
        self.truncated
    }

    /// Recorded samples, every topic.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no sample was recorded.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Every record in log-time order.
    pub fn records(&self) -> impl Iterator<Item = LogRecord<'_>> + '_ {
        self.entries.iter().map(|e| self.record(e))
    }

    /// Every record in log-time order as `(topic, log_time_ns, publish_time_ns, value)`.
    pub fn iter(&self) -> impl Iterator<Item = (&str, u64, u64, serde_json::Value)> + '_ {
        self.records()
            .map(|r| (r.topic, r.log_time_ns, r.publish_time_ns, r.value()))
    }

    /// The records of one topic, in log-time order.
    pub fn topic<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = LogRecord<'a>> + 'a {
        let channels: Vec<usize> = (0..self.channels.len())
            .filter(|&i| self.channels[i].topic == topic)
            .collect();
        self.entries
            .iter()
            .filter(move |e| channels.contains(&e.channel))
            .map(|e| self.record(e))
    }

    /// The samples of `topic` as `T`, in log-time order. An empty topic (or one absent from
    /// the log) gives an empty vector; a sample that does not parse as `T` is an error.
    pub fn samples<T: Message + DeserializeOwned>(&self, topic: &str) -> Result<Vec<T>, Error> {
        self.topic(topic).map(|r| r.parse()).collect()
    }

    /// The samples of `topic` as `T` with their log and publish times.
    pub fn logged<T: DeserializeOwned>(&self, topic: &str) -> Result<Vec<Logged<T>>, Error> {
        self.topic(topic)
            .map(|r| {
                Ok(Logged {
                    log_time_ns: r.log_time_ns,
                    publish_time_ns: r.publish_time_ns,
                    sample: r.parse()?,
                })
            })
            .collect()
    }

    /// The headers of the recorded camera frames (the pixels are not logged).
    pub fn frame_headers(&self) -> Result<Vec<FrameHeader>, Error> {
        self.topic(TOPIC_CAMERA_FRAME).map(|r| r.parse()).collect()
    }

    /// The channels (one per recorded topic).
    pub fn channels(&self) -> &[ChannelInfo] {
        &self.channels
    }

    /// The channel of `topic`.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }

    /// The topics with a channel, in channel order.
    pub fn topics(&self) -> Vec<&str> {
        self.channels.iter().map(|c| c.topic.as_str()).collect()
    }

    /// A metadata record by name (`remora.recording`, `remora.stats`).
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata.get(name)
    }

    /// The recorder's loss accounting, written when it finished the file; `None` for a
    /// truncated log.
    pub fn stats(&self) -> Option<&RecorderStats> {
        self.stats.as_ref()
    }

    /// The namespace recorded (from `remora.recording`).
    pub fn namespace(&self) -> Option<&str> {
        self.metadata(crate::RECORDING_METADATA)
            .and_then(|m| m.get("namespace"))
            .map(String::as_str)
    }

    /// First and last log time, CLOCK_MONOTONIC ns.
    pub fn time_range_ns(&self) -> Option<(u64, u64)> {
        Some((
            self.entries.first()?.log_time_ns,
            self.entries.last()?.log_time_ns,
        ))
    }

    fn record<'a>(&'a self, e: &'a Entry) -> LogRecord<'a> {
        LogRecord {
            topic: &self.channels[e.channel].topic,
            log_time_ns: e.log_time_ns,
            publish_time_ns: e.publish_time_ns,
            json: &e.json,
        }
    }
}

#[derive(Default)]
struct ParseState {
    /// MCAP schema id → (name, encoding, data).
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    /// MCAP channel id → index into `FlightLog::channels`.
    channels: BTreeMap<u16, usize>,
    data_end: bool,
}

impl ParseState {
    fn take(&mut self, log: &mut FlightLog, record: Record<'_>) -> Result<(), Error> {
        match record {
            Record::Schema { header, data } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(c) => {
                if self.channels.contains_key(&c.id) {
                    return Ok(()); // repeated in the summary
                }
                let (schema_name, schema_encoding, schema) =
                    self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                log.channels.push(ChannelInfo {
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    schema_name,
                    schema_encoding,
                    schema,
                    metadata: c.metadata,
                });
                self.channels.insert(c.id, log.channels.len() - 1);
            }
            Record::Message { header, data } if !self.data_end => {
                let channel = *self
                    .channels
                    .get(&header.channel_id)
                    .ok_or(Error::UnknownChannel(header.channel_id))?;
                let json = std::str::from_utf8(&data)
                    .ok()
                    .filter(|text| serde_json::from_str::<serde::de::IgnoredAny>(text).is_ok());
                let Some(json) = json else {
                    return Err(Error::NotJson {
                        topic: log.channels[channel].topic.clone(),
                        log_time_ns: header.log_time,
                    });
                };
                log.entries.push(Entry {
                    channel,
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    json: json.into(),
                });
            }
            Record::Metadata(m) => {
                log.metadata.insert(m.name, m.metadata);
            }
            _ => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FlightLogWriter;
    use remora_msgs::{FollowerState, Header, TOPIC_FOLLOWER_STATE};

    fn state(seq: u64) -> FollowerState {
        FollowerState {
            header: Header {
                seq,
                stamp_ns: 10 * seq,
                origin_ns: 0,
                publish_ns: 10 * seq + 1,
            },
            position_enu_m: [seq as f64, 0.5, -1.0],
            velocity_enu_m_s: [0.0; 3],
            attitude_enu_flu: [1.0, 0.0, 0.0, 0.0],
            body_rate_flu_rad_s: [0.0; 3],
        }
    }

    /// Writes `flushes` chunks of 3 samples each and returns the bytes (finished or not).
    fn log_bytes(name: &str, flushes: u64, finish: bool) -> Vec<u8> {
        let path = std::env::temp_dir().join(format!(
            "remora-recorder-unit-{name}-{}.mcap",
            std::process::id()
        ));
        let _ = std::fs::remove_file(&path);
        let mut w = FlightLogWriter::create(&path, "unit", 1, 2).unwrap();
        w.add_topic::<FollowerState>(TOPIC_FOLLOWER_STATE, "remora/unit/follower_state")
            .unwrap();
        w.flush().unwrap();
        for seq in 1..=3 * flushes {
            w.record(TOPIC_FOLLOWER_STATE, 7, 10 * seq + 5, &state(seq))
                .unwrap();
            if seq % 3 == 0 {
                w.flush().unwrap();
            }
        }
        if finish {
            w.finish().unwrap();
        } else {
            std::mem::forget(w); // as if killed: no summary written by Drop
        }
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        bytes
    }

    #[test]
    fn a_finished_log_reads_back_typed_and_with_stats() {
        let log = FlightLog::from_bytes(&log_bytes("finished", 2, true)).unwrap();
        assert!(!log.truncated());
        let got: Vec<FollowerState> = log.samples(TOPIC_FOLLOWER_STATE).unwrap();
        assert_eq!(got, (1..=6).map(state).collect::<Vec<_>>());
        let first = log.records().next().unwrap();
        assert_eq!((first.log_time_ns, first.publish_time_ns), (15, 11));
        assert_eq!(log.stats().unwrap().recorded(TOPIC_FOLLOWER_STATE), 6);
        assert_eq!(log.namespace(), Some("unit"));
        assert_eq!(log.time_range_ns(), Some((15, 65)));
    }

    #[test]
    fn every_prefix_of_a_log_reads_as_truncated_with_complete_chunks_only() {
        let bytes = log_bytes("prefix", 3, false);
        let full = FlightLog::from_bytes(&bytes).unwrap();
        assert!(full.truncated());
        assert_eq!(full.len(), 9);
        let mut last = 0;
        for cut in mcap::MAGIC.len()..=bytes.len() {
            let log = FlightLog::from_bytes(&bytes[..cut]).unwrap();
            assert!(log.truncated());
            assert!(
                log.len() >= last && log.len().is_multiple_of(3),
                "cut {cut}: {}",
                log.len()
            );
            last = log.len();
            let got: Vec<FollowerState> = log.samples(TOPIC_FOLLOWER_STATE).unwrap();
            assert_eq!(got, (1..=log.len() as u64).map(state).collect::<Vec<_>>());
        }
        assert!(FlightLog::from_bytes(b"not an mcap file").is_err());
    }
}
