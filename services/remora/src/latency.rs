//! The latency chain of one flight, read from its flight log (docs/architecture.md: every sample's
//! header carries `stamp_ns`, `origin_ns` and `publish_ns` on CLOCK_MONOTONIC of this host).
//!
//! | measure | from | to | joined on |
//! |---|---|---|---|
//! | `recorder_lag[topic]` | `header.publish_ns` | the recorder's drain (`log_time`) | the sample itself |
//! | `state_to_wire` | FollowerState stamp (bridge's receipt of the autopilot's message) | `setpoint_sent.publish_ns` (bytes handed to the socket) | the setpoint answering each state (same stamp; control's re-answers on a new capture, stamped 1 ns later, are not answers) |
//! | `capture_to_wire` | camera capture (`origin_ns`) | `setpoint_sent.publish_ns` | the first setpoint carrying a new capture |
//! | `frame_to_wire` | camera frame in shared memory (`camera_frame.publish_ns`) | `setpoint_sent.publish_ns` | the first setpoint carrying that frame's capture (the graph's part, without the camera's own) |
//! | `information_age` | camera capture | `setpoint_sent.publish_ns` | every setpoint with a capture (age of the vision information behind each command) |
//! | `stages[..]` | one stage's input published | its output published | stamp (state chain) or origin (vision chain) |
//!
//! The recorder has no listener (it drains every subscriber every 50 ms, so no publisher
//! spends a wake-up on it): `recorder_lag` is how long a sample waited for the recording
//! (0–50 ms by design), not transport. Transport is in the stages, measured consumer-side from
//! the samples' own stamps: a stage's time runs from the publish of its input to the publish
//! of its output, so it is the hop into the stage + its wait for its own trigger + its compute.
//!
//! Vision chain stages: `camera` capture → frame published (exposure-to-memory, in SITL the
//! renderer's time); `detection` frame published → MarkerMeasurement published (frame hop +
//! ArUco + pose); `vision` capture → MarkerMeasurement published (the two); `estimator`
//! marker → first CarrierEstimate carrying that capture; `guidance` → first VelocityReference
//! carrying it (guidance steps at once on an estimate with a new capture); `control` → first
//! RateThrustCommand carrying it (control re-answers the last state at once on a new
//! capture); `bridge` → its setpoint on the wire. State chain stages: `bridge_rx` autopilot message received →
//! FollowerState published; `control_step` FollowerState → RateThrustCommand answering it;
//! `bridge_tx` RateThrustCommand published → on the wire.
//!
//! Distributions are exact (every value kept, nearest-rank percentiles), in µs.

use remora_msgs::{
    CarrierEstimate, FollowerState, MarkerMeasurement, RateThrustCommand, TOPIC_CARRIER_ESTIMATE,
    TOPIC_FOLLOWER_STATE, TOPIC_MARKER, TOPIC_RATE_THRUST, TOPIC_SETPOINT_SENT,
    TOPIC_VELOCITY_REFERENCE, VelocityReference,
};
use remora_recorder::FlightLog;
use serde_json::{Value, json};
use std::collections::{BTreeMap, HashMap};

/// An exact distribution of durations, µs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Dist {
    sorted_us: Vec<f64>,
}

impl Dist {
    pub fn from_us(mut values: Vec<f64>) -> Self {
        values.retain(|v| v.is_finite());
        values.sort_by(f64::total_cmp);
        Self { sorted_us: values }
    }

    /// From (later, earlier) CLOCK_MONOTONIC ns pairs; a negative difference (clock misuse,
    /// never expected on one host) is kept as a negative value so it shows.
    pub fn from_ns_pairs(pairs: impl IntoIterator<Item = (u64, u64)>) -> Self {
        Self::from_us(
            pairs
                .into_iter()
                .map(|(to, from)| (to as i128 - from as i128) as f64 * 1e-3)
                .collect(),
        )
    }

    pub fn len(&self) -> usize {
        self.sorted_us.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sorted_us.is_empty()
    }

    /// Nearest-rank percentile, `q` in [0, 100]; NaN if empty.
    pub fn percentile(&self, q: f64) -> f64 {
        if self.sorted_us.is_empty() {
            return f64::NAN;
        }
        let n = self.sorted_us.len();
        let rank = ((q / 100.0) * n as f64).ceil() as usize;
        self.sorted_us[rank.clamp(1, n) - 1]
    }

    pub fn max(&self) -> f64 {
        self.sorted_us.last().copied().unwrap_or(f64::NAN)
    }

    pub fn mean(&self) -> f64 {
        if self.sorted_us.is_empty() {
            return f64::NAN;
        }
        self.sorted_us.iter().sum::<f64>() / self.sorted_us.len() as f64
    }

    pub fn values_us(&self) -> &[f64] {
        &self.sorted_us
    }

    /// `{"n", "p50", "p99", "max", "mean"}`, µs rounded to 0.1 (null when empty).
    pub fn to_json(&self) -> Value {
        let r = |v: f64| {
            if v.is_finite() {
                json!((v * 10.0).round() / 10.0)
            } else {
                Value::Null
            }
        };
        json!({
            "n": self.len(),
            "p50": r(self.percentile(50.0)),
            "p99": r(self.percentile(99.0)),
            "max": r(self.max()),
            "mean": r(self.mean()),
        })
    }
}

/// Period and period jitter of one periodic output (µs).
#[derive(Debug, Clone, Default)]
pub struct Jitter {
    /// Intervals between consecutive publishes.
    pub period: Dist,
    /// |interval − median interval|.
    pub jitter: Dist,
}

impl Jitter {
    /// From publish times (ns, ascending); intervals longer than `gap_ns` (the loop not
    /// running, e.g. before the first reference) are left out.
    pub fn from_times(times_ns: &[u64], gap_ns: u64) -> Self {
        let intervals: Vec<f64> = times_ns
            .windows(2)
            .filter(|w| w[1] > w[0] && w[1] - w[0] <= gap_ns)
            .map(|w| (w[1] - w[0]) as f64 * 1e-3)
            .collect();
        let period = Dist::from_us(intervals);
        let median = period.percentile(50.0);
        let jitter = Dist::from_us(
            period
                .values_us()
                .iter()
                .map(|p| (p - median).abs())
                .collect(),
        );
        Self { period, jitter }
    }

    pub fn to_json(&self) -> Value {
        json!({"period_us": self.period.to_json(), "jitter_us": self.jitter.to_json()})
    }
}

/// The latency report of one flight log.
#[derive(Debug, Clone, Default)]
pub struct LatencyReport {
    /// publish → recorder drain, per topic (the recording's delay, not transport).
    pub recorder_lag: BTreeMap<String, Dist>,
    pub state_to_wire: Dist,
    pub capture_to_wire: Dist,
    pub frame_to_wire: Dist,
    pub information_age: Dist,
    /// Consumer-side stages, see the module doc.
    pub stages: BTreeMap<&'static str, Dist>,
    /// Period jitter of the control process (rate_thrust) and the bridge (setpoint_sent).
    pub jitter: BTreeMap<&'static str, Jitter>,
}

/// The graph's topics every complete flight log has: every topic the recorder records
/// (`graph::RECORDER.inputs`) but camera frames (only with a rendering camera) and the
/// `graph::CONDITIONAL_TOPICS` (only when their source exists).
pub fn graph_hop_topics() -> impl Iterator<Item = &'static str> {
    remora_config::graph::RECORDER
        .input_topics()
        .filter(|t| *t != remora_msgs::TOPIC_CAMERA_FRAME)
        .filter(|t| !remora_config::graph::CONDITIONAL_TOPICS.contains(t))
}

/// First publish time of each origin (capture) in a stream of (origin, publish) pairs.
fn first_by_origin(pairs: impl IntoIterator<Item = (u64, u64)>) -> HashMap<u64, u64> {
    let mut m = HashMap::new();
    for (origin, publish) in pairs {
        if origin != 0 {
            m.entry(origin)
                .and_modify(|p: &mut u64| *p = (*p).min(publish))
                .or_insert(publish);
        }
    }
    m
}

fn stage(to: &HashMap<u64, u64>, from: &HashMap<u64, u64>) -> Dist {
    Dist::from_ns_pairs(
        to.iter()
            .filter_map(|(k, t)| from.get(k).map(|f| (*t, *f)))
            .collect::<Vec<_>>(),
    )
}

impl LatencyReport {
    /// Reads every measure off the log.
    pub fn from_log(log: &FlightLog) -> anyhow::Result<Self> {
        let mut recorder_lag = BTreeMap::new();
        // the sample topics; the Foxglove channels ("/tf", …) are derived, not transported
        for topic in log.topics().into_iter().filter(|t| !t.starts_with('/')) {
            let d = Dist::from_ns_pairs(
                log.topic(topic)
                    .filter(|r| r.publish_time_ns > 0)
                    .map(|r| (r.log_time_ns, r.publish_time_ns))
                    .collect::<Vec<_>>(),
            );
            if !d.is_empty() {
                recorder_lag.insert(topic.to_string(), d);
            }
        }
        let states = log.logged::<FollowerState>(TOPIC_FOLLOWER_STATE)?;
        let markers = log.logged::<MarkerMeasurement>(TOPIC_MARKER)?;
        let estimates = log.logged::<CarrierEstimate>(TOPIC_CARRIER_ESTIMATE)?;
        let references = log.logged::<VelocityReference>(TOPIC_VELOCITY_REFERENCE)?;
        let commands = log.logged::<RateThrustCommand>(TOPIC_RATE_THRUST)?;
        let mut sent = log.logged::<RateThrustCommand>(TOPIC_SETPOINT_SENT)?;
        sent.sort_by_key(|s| s.sample.header.publish_ns);

        let with_origin = || sent.iter().filter(|s| s.sample.header.origin_ns != 0);
        let information_age = Dist::from_ns_pairs(
            with_origin()
                .map(|s| (s.sample.header.publish_ns, s.sample.header.origin_ns))
                .collect::<Vec<_>>(),
        );
        let wire_first = first_by_origin(
            with_origin().map(|s| (s.sample.header.origin_ns, s.sample.header.publish_ns)),
        );
        let capture_to_wire = Dist::from_ns_pairs(
            wire_first
                .iter()
                .map(|(origin, wire)| (*wire, *origin))
                .collect::<Vec<_>>(),
        );

        let h = |s: &remora_msgs::Header| (s.origin_ns, s.publish_ns);
        let marker_first = first_by_origin(markers.iter().map(|m| h(&m.sample.header)));
        let estimate_first = first_by_origin(estimates.iter().map(|m| h(&m.sample.header)));
        let reference_first = first_by_origin(references.iter().map(|m| h(&m.sample.header)));
        let command_first = first_by_origin(commands.iter().map(|m| h(&m.sample.header)));
        let captures: HashMap<u64, u64> = marker_first.keys().map(|o| (*o, *o)).collect();
        let frames = log.frame_headers().unwrap_or_default();
        let frame_first = first_by_origin(frames.iter().map(|f| h(&f.header)));
        let frame_captures: HashMap<u64, u64> = frame_first.keys().map(|o| (*o, *o)).collect();
        let frame_to_wire = stage(&wire_first, &frame_first);

        let by_stamp = |v: &mut dyn Iterator<Item = (u64, u64)>| -> HashMap<u64, u64> {
            let mut m = HashMap::new();
            for (stamp, publish) in v {
                m.entry(stamp).or_insert(publish);
            }
            m
        };
        let state_pub = by_stamp(
            &mut states
                .iter()
                .map(|s| (s.sample.header.stamp_ns, s.sample.header.publish_ns)),
        );
        let command_pub = by_stamp(
            &mut commands
                .iter()
                .map(|s| (s.sample.header.stamp_ns, s.sample.header.publish_ns)),
        );
        let wire_by_stamp = by_stamp(
            &mut sent
                .iter()
                .map(|s| (s.sample.header.stamp_ns, s.sample.header.publish_ns)),
        );
        let state_stamp: HashMap<u64, u64> = state_pub.keys().map(|s| (*s, *s)).collect();
        let state_to_wire = stage(&wire_by_stamp, &state_stamp);

        let mut stages = BTreeMap::new();
        stages.insert("vision", stage(&marker_first, &captures));
        if !frame_first.is_empty() {
            stages.insert("camera", stage(&frame_first, &frame_captures));
            stages.insert("detection", stage(&marker_first, &frame_first));
        }
        stages.insert("estimator", stage(&estimate_first, &marker_first));
        stages.insert("guidance", stage(&reference_first, &estimate_first));
        stages.insert("control", stage(&command_first, &reference_first));
        stages.insert("bridge", stage(&wire_first, &command_first));
        stages.insert("bridge_rx", stage(&state_pub, &state_stamp));
        stages.insert("control_step", stage(&command_pub, &state_pub));
        stages.insert("bridge_tx", stage(&wire_by_stamp, &command_pub));

        let times = |v: &mut dyn Iterator<Item = u64>| {
            let mut t: Vec<u64> = v.collect();
            t.sort_unstable();
            t
        };
        let mut jitter = BTreeMap::new();
        jitter.insert(
            "control",
            Jitter::from_times(
                &times(&mut commands.iter().map(|c| c.sample.header.publish_ns)),
                100_000_000,
            ),
        );
        jitter.insert(
            "bridge",
            Jitter::from_times(
                &times(&mut sent.iter().map(|c| c.sample.header.publish_ns)),
                100_000_000,
            ),
        );
        Ok(Self {
            recorder_lag,
            state_to_wire,
            capture_to_wire,
            frame_to_wire,
            information_age,
            stages,
            jitter,
        })
    }

    /// Graph topics (of [`graph_hop_topics`]) without a single sample recorded.
    pub fn missing_hops(&self) -> Vec<&'static str> {
        graph_hop_topics()
            .filter(|t| !self.recorder_lag.contains_key(*t))
            .collect()
    }

    /// The `latency_us` object of the SITL report.
    pub fn to_json(&self) -> Value {
        let map = |m: &BTreeMap<&'static str, Dist>| -> Value {
            m.iter()
                .map(|(k, d)| (k.to_string(), d.to_json()))
                .collect()
        };
        json!({
            "capture_to_wire": self.capture_to_wire.to_json(),
            "state_to_wire": self.state_to_wire.to_json(),
            "frame_to_wire": self.frame_to_wire.to_json(),
            "information_age": self.information_age.to_json(),
            "recorder_lag": self.recorder_lag.iter().map(|(k, d)| (k.clone(), d.to_json())).collect::<serde_json::Map<_, _>>(),
            "stages": map(&self.stages),
            "measured": "stages and end to end: consumer-side publish times (the samples' stamps); recorder_lag: header.publish_ns -> recorder drain (every 50 ms), not transport; see remora::latency",
        })
    }

    /// The `jitter` object of the SITL report.
    pub fn jitter_json(&self) -> Value {
        self.jitter
            .iter()
            .map(|(k, j)| (k.to_string(), j.to_json()))
            .collect::<serde_json::Map<_, _>>()
            .into()
    }

    /// A human-readable table.
    pub fn to_table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let row = |s: &mut String, name: &str, d: &Dist| {
            let _ = writeln!(
                s,
                "  {name:<22} {:>7} {:>10.1} {:>10.1} {:>10.1}",
                d.len(),
                d.percentile(50.0),
                d.percentile(99.0),
                d.max()
            );
        };
        let _ = writeln!(
            s,
            "latency, µs               {:>7} {:>10} {:>10} {:>10}",
            "n", "p50", "p99", "max"
        );
        row(&mut s, "capture_to_wire", &self.capture_to_wire);
        row(&mut s, "state_to_wire", &self.state_to_wire);
        row(&mut s, "frame_to_wire", &self.frame_to_wire);
        row(&mut s, "information_age", &self.information_age);
        let _ = writeln!(s, " recorder lag (publish -> recorder drain, every 50 ms)");
        for (k, d) in &self.recorder_lag {
            row(&mut s, k, d);
        }
        let _ = writeln!(s, " stages (consumer side)");
        for (k, d) in &self.stages {
            row(&mut s, k, d);
        }
        let _ = writeln!(s, " loop period");
        for (k, j) in &self.jitter {
            row(&mut s, &format!("{k} period"), &j.period);
            row(&mut s, &format!("{k} jitter"), &j.jitter);
        }
        s
    }
}

/// Adds `latency_us`, `jitter`, `cpu` and `memory` to the SITL report's `extra` object: the
/// latency chain from the newest of `logs` (the recorder's, finished), CPU and memory from
/// `procstat`; the graph's SITL-only processes count as the simulator.
pub fn add_to_sitl_report(
    extra: &mut Value,
    logs: &[std::path::PathBuf],
    procstat: &crate::procstat::ProcSampler,
    graph: &[remora_config::graph::ProcessSpec],
) {
    let simulator: Vec<&str> = graph
        .iter()
        .filter(|p| p.role == remora_config::graph::Role::SitlOnly)
        .map(|p| p.name)
        .collect();
    let (cpu, memory) = procstat.to_json(&simulator);
    let latency = logs
        .last()
        .ok_or_else(|| anyhow::anyhow!("no flight log"))
        .and_then(|p| Ok(FlightLog::open(p)?))
        .and_then(|log| LatencyReport::from_log(&log));
    let Some(obj) = extra.as_object_mut() else {
        return;
    };
    match latency {
        Ok(l) => {
            obj.insert("latency_us".into(), l.to_json());
            obj.insert("jitter".into(), l.jitter_json());
        }
        Err(e) => {
            obj.insert("latency_us".into(), json!({"error": format!("{e:#}")}));
        }
    }
    obj.insert("cpu".into(), cpu);
    obj.insert("memory".into(), memory);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        // GIVEN 1..=100 µs WHEN percentiles are read THEN they are the ranks themselves
        let d = Dist::from_us((1..=100).rev().map(f64::from).collect());
        assert_eq!(d.percentile(50.0), 50.0);
        assert_eq!(d.percentile(99.0), 99.0);
        assert_eq!(d.percentile(0.0), 1.0);
        assert_eq!(d.max(), 100.0);
        assert!(Dist::default().percentile(50.0).is_nan());
        assert_eq!(Dist::default().to_json()["p50"], Value::Null);
    }

    #[test]
    fn jitter_of_a_regular_loop_with_one_late_tick() {
        // GIVEN a 5 ms loop with one tick 1 ms late and a 1 s pause
        let mut t: Vec<u64> = (0..100).map(|k| k * 5_000_000).collect();
        t[50] += 1_000_000;
        t.push(t[99] + 1_000_000_000);
        let j = Jitter::from_times(&t, 100_000_000);
        // THEN the pause is not a period, the median period is 5 ms, the worst jitter 1 ms
        assert_eq!(j.period.len(), 99);
        assert_eq!(j.period.percentile(50.0), 5000.0);
        assert_eq!(j.jitter.max(), 1000.0);
    }

    #[test]
    fn first_by_origin_keeps_the_earliest_publish() {
        let m = first_by_origin([(7, 30), (7, 20), (0, 5), (9, 40)]);
        assert_eq!(m.get(&7), Some(&20));
        assert_eq!(m.get(&9), Some(&40));
        assert!(!m.contains_key(&0));
    }
}
