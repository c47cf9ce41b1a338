//! Loss accounting: per topic and publisher, sequence gaps and samples refused by validation.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What the recorder saw from one publisher on one topic.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PublisherStats {
    /// The topic (`TOPIC_*`).
    pub topic: String,
    /// iceoryx2 publisher id (`UniquePublisherId`), 32 hex digits: a restarted process is a
    /// new publisher, whose sequence numbers start again at 1.
    pub publisher: String,
    /// Samples taken out of the subscriber buffer.
    pub received: u64,
    /// Samples written to the log (received minus rejected).
    pub recorded: u64,
    /// `header.seq` of the first sample received. A value above 1 means the publisher was
    /// publishing before the recorder connected: those samples are not counted as lost.
    pub first_seq: u64,
    /// Highest `header.seq` received.
    pub last_seq: u64,
    /// Samples lost between two received ones: the sum of the gaps `seq − last_seq − 1`
    /// (buffer overflow at the recorder, or a publisher that skipped numbers).
    pub lost: u64,
    /// Samples whose `seq` was not above `last_seq` (duplicates, reordering, replays); they
    /// are recorded all the same.
    pub out_of_order: u64,
    /// Samples refused by `validate()` (NaN, out of range, undefined enum): counted, not
    /// recorded.
    pub rejected: u64,
    /// Why the last refused sample was refused.
    pub last_rejection: Option<String>,
}

/// Everything the recorder counted in one run; written as MCAP metadata `remora.stats`
/// (key `json`) at the end of the log.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecorderStats {
    /// One entry per (topic, publisher), in first-seen order.
    pub publishers: Vec<PublisherStats>,
}

impl RecorderStats {
    /// Samples lost on `topic`, every publisher.
    pub fn lost(&self, topic: &str) -> u64 {
        self.of(topic).map(|p| p.lost).sum()
    }
    /// Samples refused by validation on `topic`, every publisher.
    pub fn rejected(&self, topic: &str) -> u64 {
        self.of(topic).map(|p| p.rejected).sum()
    }
    /// Samples recorded on `topic`, every publisher.
    pub fn recorded(&self, topic: &str) -> u64 {
        self.of(topic).map(|p| p.recorded).sum()
    }
    /// Samples lost on every topic.
    pub fn total_lost(&self) -> u64 {
        self.publishers.iter().map(|p| p.lost).sum()
    }
    /// Samples refused on every topic.
    pub fn total_rejected(&self) -> u64 {
        self.publishers.iter().map(|p| p.rejected).sum()
    }
    /// The entries of `topic`.
    pub fn of<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a PublisherStats> + 'a {
        self.publishers.iter().filter(move |p| p.topic == topic)
    }

    /// The metadata record's map: `json` (this struct), plus one human-readable line per
    /// entry (`<topic> <publisher>` → `received … recorded … lost … rejected …`) for viewers.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut map = BTreeMap::new();
        map.insert(
            "json".to_owned(),
            serde_json::to_string(self).expect("stats serialise"),
        );
        map.insert("format".to_owned(), "remora.stats.v1".to_owned());
        for p in &self.publishers {
            map.insert(format!("{} {}", p.topic, p.publisher), p.summary());
        }
        map
    }

    /// Parses the map written by [`RecorderStats::to_metadata`].
    pub fn from_metadata(map: &BTreeMap<String, String>) -> Result<Self, serde_json::Error> {
        let json = map.get("json").map(String::as_str).unwrap_or("{}");
        serde_json::from_str(json)
    }

    /// One line per entry, for the exit report.
    pub fn report(&self) -> String {
        let mut out = String::new();
        for p in &self.publishers {
            out.push_str(&format!(
                "{:<20} {}  {}\n",
                p.topic,
                p.publisher,
                p.summary()
            ));
        }
        out.push_str(&format!(
            "total: lost {}, rejected {}\n",
            self.total_lost(),
            self.total_rejected()
        ));
        out
    }
}

impl PublisherStats {
    fn summary(&self) -> String {
        let mut s = format!(
            "received {} recorded {} lost {} rejected {} out_of_order {} seq {}..{}",
            self.received,
            self.recorded,
            self.lost,
            self.rejected,
            self.out_of_order,
            self.first_seq,
            self.last_seq
        );
        if let Some(why) = &self.last_rejection {
            s.push_str(&format!(" (last rejection: {why})"));
        }
        s
    }
}

/// What [`LossTracker::observe`] decided about one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Valid: record it.
    Record,
    /// Refused by validation: do not record it.
    Reject,
}

/// Counts, per (topic, publisher), what [`PublisherStats`] describes. Pure: the recorder
/// feeds it every received sample.
#[derive(Debug, Clone, Default)]
pub struct LossTracker {
    index: BTreeMap<(String, u128), usize>,
    stats: RecorderStats,
    last_gap: u64,
}

impl LossTracker {
    /// An empty tracker.
    pub fn new() -> Self {
        Self::default()
    }

    /// Accounts one sample of `topic` from `publisher` with sequence number `seq`;
    /// `validation` is its `validate()` result.
    pub fn observe<E: core::fmt::Display>(
        &mut self,
        topic: &str,
        publisher: u128,
        seq: u64,
        validation: Result<(), E>,
    ) -> Verdict {
        let i = *self
            .index
            .entry((topic.to_owned(), publisher))
            .or_insert_with(|| {
                self.stats.publishers.push(PublisherStats {
                    topic: topic.to_owned(),
                    publisher: format!("{publisher:032x}"),
                    received: 0,
                    recorded: 0,
                    first_seq: seq,
                    last_seq: seq.saturating_sub(1),
                    lost: 0,
                    out_of_order: 0,
                    rejected: 0,
                    last_rejection: None,
                });
                self.stats.publishers.len() - 1
            });
        let p = &mut self.stats.publishers[i];
        p.received += 1;
        self.last_gap = 0;
        if seq > p.last_seq {
            self.last_gap = seq - p.last_seq - 1;
            p.lost += self.last_gap;
            p.last_seq = seq;
        } else {
            p.out_of_order += 1;
        }
        match validation {
            Ok(()) => {
                p.recorded += 1;
                Verdict::Record
            }
            Err(e) => {
                p.rejected += 1;
                p.last_rejection = Some(e.to_string());
                Verdict::Reject
            }
        }
    }

    /// The sequence gap (samples lost) before the last observed sample.
    pub fn last_gap(&self) -> u64 {
        self.last_gap
    }

    /// The counts so far.
    pub fn stats(&self) -> &RecorderStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: Result<(), &str> = Ok(());

    #[test]
    fn gaps_are_counted_per_publisher_and_late_joins_are_not_losses() {
        let mut t = LossTracker::new();
        for seq in [5, 6, 7, 10, 11] {
            assert_eq!(t.observe("a", 1, seq, OK), Verdict::Record);
        }
        for seq in [1, 2, 3] {
            t.observe("a", 2, seq, OK);
        }
        t.observe("b", 1, 1, OK);
        assert_eq!(
            t.observe("b", 1, 2, Err("x is not finite")),
            Verdict::Reject
        );
        t.observe("b", 1, 2, OK); // duplicate
        let s = t.stats();
        assert_eq!(s.lost("a"), 2);
        assert_eq!(s.of("a").next().unwrap().first_seq, 5);
        assert_eq!(s.recorded("a"), 8);
        assert_eq!(s.rejected("b"), 1);
        assert_eq!(s.recorded("b"), 2);
        let b = s.of("b").next().unwrap();
        assert_eq!((b.out_of_order, b.lost, b.last_seq), (1, 0, 2));
        assert_eq!(b.last_rejection.as_deref(), Some("x is not finite"));
        let back = RecorderStats::from_metadata(&s.to_metadata()).unwrap();
        assert_eq!(&back, s);
        assert!(s.report().contains("total: lost 2, rejected 1"));
    }
}
