//! Per-process CPU share and resident memory over a flight, from `/proc/<pid>/stat` (utime +
//! stime, field 14 + 15, in clock ticks of `USER_HZ` = 100 on Linux x86_64 and aarch64) and
//! `/proc/<pid>/status` (`VmRSS`, `VmHWM`).
//!
//! [`ProcSampler::sample`] is cheap and rate-limited (one read per process per
//! [`SAMPLE_PERIOD`]); call it from any loop with the current (name, pid) list. A restarted
//! process (new pid under the same name) starts a new segment; its CPU time adds up.
//! CPU share = CPU time / wall time between the first and last sample of each segment, in % of
//! one core.

use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Clock ticks per second of `/proc/<pid>/stat` times (Linux `USER_HZ`).
pub const USER_HZ: f64 = 100.0;
/// How often each process is read.
pub const SAMPLE_PERIOD: Duration = Duration::from_millis(500);

/// utime + stime in ticks, from the text of `/proc/<pid>/stat`.
pub fn cpu_ticks(stat: &str) -> Option<u64> {
    // the command name (field 2) is in parentheses and may hold spaces: split after the last ')'
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // rest starts at field 3 (state); utime is field 14, stime field 15
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some(utime + stime)
}

/// A `kB` field (`VmRSS:`, `VmHWM:`) of `/proc/<pid>/status`, KiB.
pub fn status_kib(status: &str, key: &str) -> Option<u64> {
    status
        .lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l[key.len()..].split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

#[derive(Debug, Clone)]
struct Segment {
    pid: u32,
    first: (Instant, u64),
    last: (Instant, u64),
    rss_kib_sum: u64,
    rss_samples: u64,
    hwm_kib: u64,
}

/// CPU and memory of one process over the flight.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcUsage {
    pub name: String,
    /// CPU time / wall time, % of one core.
    pub cpu_percent: f64,
    pub cpu_s: f64,
    pub wall_s: f64,
    pub rss_mean_kib: u64,
    /// Peak resident set (`VmHWM`).
    pub rss_peak_kib: u64,
    pub samples: u64,
}

/// Samples processes' /proc entries over a flight.
#[derive(Debug, Default)]
pub struct ProcSampler {
    segments: BTreeMap<String, Vec<Segment>>,
    last_sample: Option<Instant>,
}

impl ProcSampler {
    pub fn new() -> Self {
        Self::default()
    }

    /// Reads every live process of `procs` (name, pid) if [`SAMPLE_PERIOD`] has passed.
    pub fn sample<S: AsRef<str>>(&mut self, procs: &[(S, Option<u32>)]) {
        let now = Instant::now();
        if self
            .last_sample
            .is_some_and(|t| now.duration_since(t) < SAMPLE_PERIOD)
        {
            return;
        }
        self.last_sample = Some(now);
        for (name, pid) in procs {
            if let Some(pid) = pid {
                self.sample_one(name.as_ref(), *pid, now);
            }
        }
    }

    /// [`ProcSampler::sample`] over a supervisor's `ProcessSet::summary()` (name, pid,
    /// restarts, given up), plus this process as `supervisor`.
    pub fn sample_summary(&mut self, summary: &[(String, Option<u32>, u32, bool)]) {
        let mut procs: Vec<(&str, Option<u32>)> =
            summary.iter().map(|(n, p, ..)| (n.as_str(), *p)).collect();
        procs.push(("supervisor", Some(std::process::id())));
        self.sample(&procs);
    }

    /// Reads one process now, unconditionally.
    pub fn sample_one(&mut self, name: &str, pid: u32, now: Instant) {
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            return;
        };
        let Some(ticks) = cpu_ticks(&stat) else {
            return;
        };
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let rss = status_kib(&status, "VmRSS:").unwrap_or(0);
        let hwm = status_kib(&status, "VmHWM:").unwrap_or(rss);
        let segs = self.segments.entry(name.to_string()).or_default();
        match segs.last_mut() {
            Some(s) if s.pid == pid => {
                s.last = (now, ticks);
                s.rss_kib_sum += rss;
                s.rss_samples += 1;
                s.hwm_kib = s.hwm_kib.max(hwm);
            }
            _ => segs.push(Segment {
                pid,
                first: (now, ticks),
                last: (now, ticks),
                rss_kib_sum: rss,
                rss_samples: 1,
                hwm_kib: hwm,
            }),
        }
    }

    /// Usage per process name.
    pub fn usage(&self) -> Vec<ProcUsage> {
        self.segments
            .iter()
            .map(|(name, segs)| {
                let cpu_s: f64 = segs
                    .iter()
                    .map(|s| (s.last.1 - s.first.1) as f64 / USER_HZ)
                    .sum();
                let wall_s: f64 = segs
                    .iter()
                    .map(|s| s.last.0.duration_since(s.first.0).as_secs_f64())
                    .sum();
                let samples: u64 = segs.iter().map(|s| s.rss_samples).sum();
                let rss_sum: u64 = segs.iter().map(|s| s.rss_kib_sum).sum();
                ProcUsage {
                    name: name.clone(),
                    cpu_percent: if wall_s > 0.0 {
                        100.0 * cpu_s / wall_s
                    } else {
                        0.0
                    },
                    cpu_s,
                    wall_s,
                    rss_mean_kib: rss_sum / samples.max(1),
                    rss_peak_kib: segs.iter().map(|s| s.hwm_kib).max().unwrap_or(0),
                    samples,
                }
            })
            .collect()
    }

    /// `{"cpu": {...}, "memory": {...}}` for the SITL report. `simulator`: the names that stand
    /// in for the vehicle and the world (left out of the graph's total).
    pub fn to_json(&self, simulator: &[&str]) -> (Value, Value) {
        let usage = self.usage();
        let round = |v: f64| (v * 100.0).round() / 100.0;
        let graph: f64 = usage
            .iter()
            .filter(|u| !simulator.contains(&u.name.as_str()))
            .map(|u| u.cpu_percent)
            .sum();
        let sim: f64 = usage
            .iter()
            .filter(|u| simulator.contains(&u.name.as_str()))
            .map(|u| u.cpu_percent)
            .sum();
        let cpu = json!({
            "unit": "% of one core, CPU time / wall time over the flight (/proc/<pid>/stat)",
            "per_process": usage.iter().map(|u| (u.name.clone(), json!(round(u.cpu_percent)))).collect::<serde_json::Map<_, _>>(),
            "graph_percent": round(graph),
            "simulator_percent": round(sim),
            "simulator_processes": simulator,
            "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        });
        let memory = json!({
            "unit": "KiB resident (/proc/<pid>/status VmRSS mean, VmHWM peak)",
            "per_process": usage.iter().map(|u| (u.name.clone(), json!({"rss_mean_kib": u.rss_mean_kib, "rss_peak_kib": u.rss_peak_kib}))).collect::<serde_json::Map<_, _>>(),
            "graph_rss_peak_kib": usage.iter().filter(|u| !simulator.contains(&u.name.as_str())).map(|u| u.rss_peak_kib).sum::<u64>(),
        });
        (cpu, memory)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_fields_after_a_name_with_spaces() {
        let stat = "1234 (remora (x) y) S 1 1234 1234 0 -1 4194560 100 0 0 0 17 4 0 0 20 0 1 0 \
                    5 1000 50 18446744073709551615";
        assert_eq!(cpu_ticks(stat), Some(21));
        assert_eq!(cpu_ticks("garbage"), None);
    }

    #[test]
    fn status_kib_fields() {
        let s = "Name:\tx\nVmHWM:\t  2048 kB\nVmRSS:\t  1024 kB\n";
        assert_eq!(status_kib(s, "VmRSS:"), Some(1024));
        assert_eq!(status_kib(s, "VmHWM:"), Some(2048));
        assert_eq!(status_kib(s, "VmSwap:"), None);
    }

    #[test]
    fn this_process_is_sampled() {
        let mut p = ProcSampler::new();
        let t0 = Instant::now();
        p.sample_one("self", std::process::id(), t0);
        let mut x = 0u64;
        while t0.elapsed() < Duration::from_millis(50) {
            x = x.wrapping_add(std::hint::black_box(1));
        }
        p.sample_one("self", std::process::id(), Instant::now());
        let u = &p.usage()[0];
        assert_eq!(u.samples, 2);
        assert!(u.rss_peak_kib > 0 && u.rss_mean_kib > 0, "{u:?} {x}");
        assert!(u.wall_s > 0.0);
    }
}
