//! Admission control of one input topic: content valid, per-publisher order, freshness.

use crate::pubsub::{PublisherId, Received};
use remora_msgs::{Message, SampleError};

/// Why [`InputGate::admit`] refused a sample. Checks run in this order; the first failure
/// counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// `header.seq` not greater than the last seen from the same publisher (duplicate or
    /// reordered delivery, or a replayed sample).
    OutOfOrder { last_seq: u64, seq: u64 },
    /// `validate()` found a NaN or infinite float.
    NonFinite(SampleError),
    /// `validate()` found a value out of range, an undefined enum or a non-unit quaternion.
    OutOfRange(SampleError),
    /// `now − header.stamp_ns` exceeds the gate's maximum age.
    Stale { age_ns: u64 },
    /// `header.stamp_ns` lies more than the gate's tolerance in the future (another clock).
    FromFuture { ahead_ns: u64 },
}

/// Counts per outcome since the gate was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GateCounters {
    /// Samples admitted.
    pub accepted: u64,
    /// Refused: NaN/inf.
    pub nonfinite: u64,
    /// Refused: out of range / undefined enum / non-unit quaternion.
    pub out_of_range: u64,
    /// Refused: duplicate or out-of-order sequence number.
    pub out_of_order: u64,
    /// Refused: too old.
    pub stale: u64,
    /// Refused: stamped in the future.
    pub future: u64,
}

impl GateCounters {
    /// Every refused sample.
    pub fn rejected(&self) -> u64 {
        self.nonfinite + self.out_of_range + self.out_of_order + self.stale + self.future
    }
}

#[derive(Debug, Clone, Copy)]
struct Track {
    publisher: PublisherId,
    last_seq: u64,
    last_seen_ns: u64,
}

/// The gate in front of one input topic of a service. Time is injected (`now_ns`), so the
/// same gate runs in a service, a replay and a unit test.
///
/// ```
/// use remora_bus::{InputGate, Received, PublisherId};
/// use remora_msgs::{FollowerState, Header};
/// use remora_core::{Quat, Vec3};
/// let mut gate = InputGate::new("follower_state", 50_000_000); // 50 ms
/// let mut s = FollowerState::new(Header::stamped(1_000, 0), &Vec3::zeros(), &Vec3::zeros(),
///                                &Quat::identity(), &Vec3::zeros());
/// s.header.seq = 1;
/// let rx = Received { sample: s, publisher: PublisherId(7), received_ns: 2_000 };
/// assert!(gate.admit(&rx, 2_000).is_ok());
/// assert!(gate.admit(&rx, 2_000).is_err()); // duplicate
/// assert_eq!(gate.counters().out_of_order, 1);
/// ```
#[derive(Debug, Clone)]
pub struct InputGate {
    topic: String,
    max_age_ns: u64,
    max_future_ns: u64,
    tracks: Vec<Track>,
    counters: GateCounters,
    last_accepted_ns: Option<u64>,
    last_accepted_stamp_ns: Option<u64>,
}

/// Publishers tracked at once; the least recently seen is forgotten beyond that.
const MAX_TRACKS: usize = 8;

impl InputGate {
    /// A gate for `topic` refusing samples whose `stamp_ns` is older than `max_age_ns` at
    /// admission, and tolerating stamps up to 1 ms in the future.
    pub fn new(topic: &str, max_age_ns: u64) -> Self {
        Self {
            topic: topic.to_owned(),
            max_age_ns,
            max_future_ns: 1_000_000,
            tracks: Vec::new(),
            counters: GateCounters::default(),
            last_accepted_ns: None,
            last_accepted_stamp_ns: None,
        }
    }

    /// Changes the tolerance for stamps ahead of `now` (default 1 ms).
    pub fn with_max_future_ns(mut self, max_future_ns: u64) -> Self {
        self.max_future_ns = max_future_ns;
        self
    }

    /// Admits or refuses one received sample at time `now_ns` (CLOCK_MONOTONIC ns), counting
    /// the outcome. Sequence numbers are tracked per publisher and advance even when the
    /// sample is then refused for content or age (they describe the transport).
    pub fn admit<T: Message>(&mut self, rx: &Received<T>, now_ns: u64) -> Result<(), Rejection> {
        let result = self.check(rx, now_ns);
        let c = &mut self.counters;
        match result {
            Ok(()) => {
                c.accepted += 1;
                self.last_accepted_ns = Some(now_ns);
                self.last_accepted_stamp_ns = Some(rx.sample.header().stamp_ns);
            }
            Err(Rejection::OutOfOrder { .. }) => c.out_of_order += 1,
            Err(Rejection::NonFinite(_)) => c.nonfinite += 1,
            Err(Rejection::OutOfRange(_)) => c.out_of_range += 1,
            Err(Rejection::Stale { .. }) => c.stale += 1,
            Err(Rejection::FromFuture { .. }) => c.future += 1,
        }
        result
    }

    fn check<T: Message>(&mut self, rx: &Received<T>, now_ns: u64) -> Result<(), Rejection> {
        let header = *rx.sample.header();
        self.check_order(rx.publisher, header.seq, now_ns)?;
        rx.sample.validate().map_err(|e| match e {
            SampleError::NonFinite { .. } => Rejection::NonFinite(e),
            _ => Rejection::OutOfRange(e),
        })?;
        if header.stamp_ns > now_ns {
            let ahead_ns = header.stamp_ns - now_ns;
            if ahead_ns > self.max_future_ns {
                return Err(Rejection::FromFuture { ahead_ns });
            }
        } else {
            let age_ns = now_ns - header.stamp_ns;
            if age_ns > self.max_age_ns {
                return Err(Rejection::Stale { age_ns });
            }
        }
        Ok(())
    }

    fn check_order(
        &mut self,
        publisher: PublisherId,
        seq: u64,
        now_ns: u64,
    ) -> Result<(), Rejection> {
        if let Some(track) = self.tracks.iter_mut().find(|t| t.publisher == publisher) {
            track.last_seen_ns = now_ns;
            if seq <= track.last_seq {
                return Err(Rejection::OutOfOrder {
                    last_seq: track.last_seq,
                    seq,
                });
            }
            track.last_seq = seq;
            return Ok(());
        }
        if self.tracks.len() == MAX_TRACKS {
            let oldest = (0..self.tracks.len())
                .min_by_key(|&i| self.tracks[i].last_seen_ns)
                .unwrap_or(0);
            self.tracks.swap_remove(oldest);
        }
        self.tracks.push(Track {
            publisher,
            last_seq: seq,
            last_seen_ns: now_ns,
        });
        Ok(())
    }

    /// The counters.
    pub fn counters(&self) -> GateCounters {
        self.counters
    }

    /// The topic this gate guards (for logs).
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The maximum age, ns.
    pub fn max_age_ns(&self) -> u64 {
        self.max_age_ns
    }

    /// `now_ns` of the last admission, `None` if nothing was admitted yet.
    pub fn last_accepted_ns(&self) -> Option<u64> {
        self.last_accepted_ns
    }

    /// `header.stamp_ns` of the last admitted sample.
    pub fn last_accepted_stamp_ns(&self) -> Option<u64> {
        self.last_accepted_stamp_ns
    }

    /// Time since the last admission at `now_ns`, ns; `None` if nothing was admitted yet.
    /// A consumer declares its input dead when this exceeds its timeout.
    pub fn age_ns(&self, now_ns: u64) -> Option<u64> {
        self.last_accepted_ns.map(|t| now_ns.saturating_sub(t))
    }

    /// Whether a sample was admitted within `timeout_ns` before `now_ns`.
    pub fn is_alive(&self, now_ns: u64, timeout_ns: u64) -> bool {
        self.age_ns(now_ns).is_some_and(|age| age <= timeout_ns)
    }
}

/// Rate-limited summary of a service's input rejections for its stderr: a line when the total
/// changed, at most once per `period_ns`.
#[derive(Debug, Clone)]
pub struct RejectionLog {
    period_ns: u64,
    last_line_ns: u64,
    reported: u64,
}

impl RejectionLog {
    /// Starting at `now_ns` (the first line comes `period_ns` later at the earliest).
    pub fn new(period_ns: u64, now_ns: u64) -> Self {
        Self {
            period_ns,
            last_line_ns: now_ns,
            reported: 0,
        }
    }

    /// `inputs rejected: <topic> <counters>; …` if the gates' total of rejections changed
    /// since the last line and the period has passed.
    pub fn line<G: core::ops::Deref<Target = InputGate>>(
        &mut self,
        gates: &[G],
        now_ns: u64,
    ) -> Option<String> {
        let total: u64 = gates.iter().map(|g| g.counters().rejected()).sum();
        if total == self.reported || now_ns.saturating_sub(self.last_line_ns) < self.period_ns {
            return None;
        }
        self.reported = total;
        self.last_line_ns = now_ns;
        let parts: Vec<String> = gates
            .iter()
            .map(|g| format!("{} {:?}", g.topic(), g.counters()))
            .collect();
        Some(format!("inputs rejected: {}", parts.join("; ")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::{Quat, Vec3};
    use remora_msgs::{FollowerState, Header, SupervisorCommand, SupervisorState};

    const MS: u64 = 1_000_000;

    fn rx(seq: u64, stamp_ns: u64, publisher: u128) -> Received<FollowerState> {
        let mut s = FollowerState::new(
            Header::stamped(stamp_ns, 0),
            &Vec3::new(1.0, 2.0, 3.0),
            &Vec3::zeros(),
            &Quat::identity(),
            &Vec3::zeros(),
        );
        s.header.seq = seq;
        Received {
            sample: s,
            publisher: PublisherId(publisher),
            received_ns: stamp_ns,
        }
    }

    #[test]
    fn the_rejection_log_speaks_only_of_changes_and_at_most_once_per_period() {
        let mut log = RejectionLog::new(5_000 * MS, 0);
        let mut gate = InputGate::new("follower_state", 20 * MS);
        let other = InputGate::new("marker", 20 * MS);
        gate.admit(&rx(1, 100 * MS, 1), 100 * MS).unwrap();
        assert_eq!(
            log.line(&[&gate, &other], 6_000 * MS),
            None,
            "nothing rejected"
        );
        assert!(gate.admit(&rx(1, 100 * MS, 1), 6_000 * MS).is_err()); // stale replay
        let line = log
            .line(&[&gate, &other], 6_000 * MS)
            .expect("a change, period passed");
        assert!(
            line.starts_with("inputs rejected: follower_state "),
            "{line}"
        );
        assert!(line.contains("; marker "), "{line}");
        assert!(gate.admit(&rx(1, 100 * MS, 1), 7_000 * MS).is_err());
        assert_eq!(
            log.line(&[&gate, &other], 7_000 * MS),
            None,
            "within the period"
        );
        assert!(log.line(&[&gate, &other], 11_000 * MS).is_some());
        assert_eq!(
            log.line(&[&gate, &other], 20_000 * MS),
            None,
            "no change since"
        );
    }

    #[test]
    fn accepts_an_ordered_fresh_valid_stream_and_tracks_liveness() {
        let mut gate = InputGate::new("follower_state", 20 * MS);
        assert_eq!(gate.age_ns(100 * MS), None);
        assert!(!gate.is_alive(100 * MS, 50 * MS));
        for i in 1..=10 {
            let t = 100 * MS + i * 5 * MS;
            gate.admit(&rx(i, t - MS, 1), t).unwrap();
        }
        assert_eq!(gate.counters().accepted, 10);
        assert_eq!(gate.counters().rejected(), 0);
        assert_eq!(gate.last_accepted_ns(), Some(150 * MS));
        assert_eq!(gate.last_accepted_stamp_ns(), Some(149 * MS));
        assert_eq!(gate.age_ns(170 * MS), Some(20 * MS));
        assert!(gate.is_alive(170 * MS, 20 * MS));
        assert!(!gate.is_alive(171 * MS, 20 * MS));
    }

    #[test]
    fn rejects_nan_out_of_order_duplicate_stale_and_future_and_counts_each() {
        let now = 1_000 * MS;
        let mut gate = InputGate::new("follower_state", 20 * MS);
        gate.admit(&rx(5, now, 1), now).unwrap();

        // duplicate and reordered
        assert_eq!(
            gate.admit(&rx(5, now, 1), now),
            Err(Rejection::OutOfOrder {
                last_seq: 5,
                seq: 5
            })
        );
        assert!(matches!(
            gate.admit(&rx(3, now, 1), now),
            Err(Rejection::OutOfOrder { .. })
        ));

        // NaN
        let mut bad = rx(6, now, 1);
        bad.sample.position_enu_m[0] = f64::NAN;
        assert!(matches!(
            gate.admit(&bad, now),
            Err(Rejection::NonFinite(_))
        ));
        // out of range: not a unit quaternion
        let mut bad = rx(7, now, 1);
        bad.sample.attitude_enu_flu = [2.0, 0.0, 0.0, 0.0];
        assert!(matches!(
            gate.admit(&bad, now),
            Err(Rejection::OutOfRange(_))
        ));

        // stale: 21 ms old; exactly 20 ms is still fine
        assert_eq!(
            gate.admit(&rx(8, now - 21 * MS, 1), now),
            Err(Rejection::Stale { age_ns: 21 * MS })
        );
        gate.admit(&rx(9, now - 20 * MS, 1), now).unwrap();

        // from the future beyond 1 ms; within 1 ms accepted
        assert!(matches!(
            gate.admit(&rx(10, now + 2 * MS, 1), now),
            Err(Rejection::FromFuture { .. })
        ));
        gate.admit(&rx(11, now + MS / 2, 1), now).unwrap();

        let c = gate.counters();
        assert_eq!(
            c,
            GateCounters {
                accepted: 3,
                nonfinite: 1,
                out_of_range: 1,
                out_of_order: 2,
                stale: 1,
                future: 1,
            }
        );
        assert_eq!(c.rejected(), 6);
        // an invalid sample still advanced the sequence: its replay is out of order
        assert!(matches!(
            gate.admit(&bad, now),
            Err(Rejection::OutOfOrder { .. })
        ));
    }

    #[test]
    fn sequence_numbers_are_tracked_per_publisher() {
        let now = 1_000 * MS;
        let mut gate = InputGate::new("follower_state", 20 * MS);
        gate.admit(&rx(100, now, 1), now).unwrap();
        // a restarted publisher (new id) starts again at 1
        gate.admit(&rx(1, now, 2), now).unwrap();
        gate.admit(&rx(2, now, 2), now).unwrap();
        gate.admit(&rx(101, now, 1), now).unwrap();
        assert!(gate.admit(&rx(2, now, 2), now).is_err());
        // many publishers: the least recently seen is forgotten, never a panic
        for p in 10..30 {
            gate.admit(&rx(1, now, p), now + p as u64).unwrap();
        }
        assert_eq!(gate.counters().accepted, 24);
    }

    #[test]
    fn enum_out_of_range_is_counted_as_out_of_range() {
        let now = 10 * MS;
        let mut gate = InputGate::new("supervisor_command", 100 * MS);
        let mut s = SupervisorCommand::new(
            Header::stamped(now, 0),
            SupervisorState::Hold,
            false,
            true,
            false,
            2.0,
        );
        s.header.seq = 1;
        s.state = 42;
        let r = Received {
            sample: s,
            publisher: PublisherId(1),
            received_ns: now,
        };
        assert!(matches!(gate.admit(&r, now), Err(Rejection::OutOfRange(_))));
        assert_eq!(gate.counters().out_of_range, 1);
    }
}
