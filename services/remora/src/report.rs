//! Landing metrics (docs/simulation.md) of one run, and their summary over a campaign of runs.
//!
//! All metrics come from ground truth, not from the estimate.

use crate::estimator_metrics::EstimatorRunMetrics;
use serde::Serialize;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Land mode reached, disarmed, touched down on the deck, no other contact.
    Landed,
    /// The supervisor aborted the landing and handed control back (position hold).
    Aborted,
    /// Contact with anything but the deck, a touchdown off the deck, or a touchdown while armed.
    Crashed,
    /// Neither landed nor crashed within the scenario's duration.
    Timeout,
}

/// The metrics of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunMetrics {
    pub seed: u64,
    pub outcome: Outcome,
    /// Why the run ended so: "landed", "crashed", "timeout", or for an abort the supervisor's
    /// reason ("marker_lost", "not_acquired", "autopilot_left_offboard", ...).
    pub reason: &'static str,
    pub success: bool,
    /// s: start of the landing algorithm → land mode (None if land mode was never reached).
    pub ttl_s: Option<f64>,
    /// m: true ‖e⊥‖ when land mode was entered.
    pub final_inplane_error_m: Option<f64>,
    /// m: mean of the true ‖e⊥‖ from the start to land mode (or the end).
    pub inplane_error_mean_m: f64,
    /// m: standard deviation of the true ‖e⊥‖ over the same interval.
    pub inplane_error_std_m: f64,
    /// Number of mode changes of the landing automaton.
    pub mode_switches: u32,
    /// Go-arounds the supervisor flew (holds entered below `supervisor.go_around_height_m`).
    pub go_arounds: u32,
    /// m: horizontal distance from the deck centre at touchdown (None without touchdown).
    pub touchdown_offset_m: Option<f64>,
    /// Carrier estimate against truth while tracking (vision only).
    pub estimator: Option<EstimatorRunMetrics>,
    /// rad/s: largest commanded body-rate norm.
    pub max_body_rate_cmd_rad_s: f64,
    /// m/s: largest true descent speed relative to the deck before land mode.
    pub max_descent_speed_m_s: f64,
    /// s: simulated time at the end of the run.
    pub end_time_s: f64,
}

/// Median, 95th percentile (nearest rank) and maximum over the runs where a metric exists.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    pub median: f64,
    pub p95: f64,
    pub max: f64,
}

impl Summary {
    /// None for an empty set.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut v: Vec<f64> = values.into_iter().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        Some(Self {
            median: quantile(&v, 0.5),
            p95: quantile(&v, 0.95),
            max: v[v.len() - 1],
        })
    }
}

/// Nearest-rank quantile of sorted values: the smallest value with at least q of the set at or
/// below it (the median of an even count is the lower middle value).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let rank = (q * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted[rank.min(sorted.len()) - 1]
}

/// Mean and standard deviation per axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    pub mean: [f64; 3],
    pub std: [f64; 3],
}

impl MeanStd {
    /// The average of per-run (mean, σ) pairs; None for no runs.
    fn average(items: impl Iterator<Item = ([f64; 3], [f64; 3])>) -> Option<Self> {
        let mut sum = MeanStd {
            mean: [0.0; 3],
            std: [0.0; 3],
        };
        let mut n = 0.0;
        for (mean, std) in items {
            for k in 0..3 {
                sum.mean[k] += mean[k];
                sum.std[k] += std[k];
            }
            n += 1.0;
        }
        (n > 0.0).then(|| MeanStd {
            mean: sum.mean.map(|x| x / n),
            std: sum.std.map(|x| x / n),
        })
    }
}

/// A campaign: `runs` runs of one scenario with seeds seed, seed + 1, ...
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignReport {
    pub scenario: String,
    pub runs: usize,
    pub seed: u64,
    pub success_rate: f64,
    pub outcomes: OutcomeCounts,
    /// Runs per ending reason ([`outcome_reasons`]).
    pub outcome_reasons: std::collections::BTreeMap<&'static str, usize>,
    /// Go-arounds flown, summed over the runs.
    pub go_arounds: u64,
    /// Runs that landed after at least one go-around.
    pub landed_after_go_around: usize,
    pub ttl_s: Option<Summary>,
    pub final_inplane_error_m: Option<Summary>,
    pub inplane_error_mean_m: Option<Summary>,
    pub inplane_error_std_m: Option<Summary>,
    pub mode_switches: Option<Summary>,
    pub touchdown_offset_m: Option<Summary>,
    pub max_body_rate_cmd_rad_s: Option<Summary>,
    pub max_descent_speed_m_s: Option<Summary>,
    /// Carrier position error, m, ENU: mean over runs of each run's mean, and of each run's σ.
    pub estimator_error_m: Option<MeanStd>,
    /// Carrier velocity error, m/s, ENU: the same.
    pub estimator_velocity_error_m_s: Option<MeanStd>,
    /// RMS of ‖position error‖ per run, m.
    pub estimator_position_rms_m: Option<Summary>,
    /// RMS of ‖velocity error‖ per run, m/s.
    pub estimator_velocity_rms_m_s: Option<Summary>,
    /// Velocity lag per run, s (the delay best aligning estimated and true velocity).
    pub velocity_lag_s: Option<Summary>,
}

/// How many runs ended for each reason ([`RunMetrics::reason`]), e.g.
/// `{"landed": 97, "marker_lost": 2, "not_acquired": 1}`: every failure says why.
pub fn outcome_reasons(runs: &[RunMetrics]) -> std::collections::BTreeMap<&'static str, usize> {
    let mut counts = std::collections::BTreeMap::new();
    for r in runs {
        *counts.entry(r.reason).or_insert(0) += 1;
    }
    counts
}

/// How many runs ended each way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct OutcomeCounts {
    pub landed: usize,
    pub aborted: usize,
    pub crashed: usize,
    pub timeout: usize,
}

impl CampaignReport {
    pub fn new(scenario: &str, seed: u64, runs: &[RunMetrics]) -> Self {
        let mut outcomes = OutcomeCounts::default();
        for r in runs {
            match r.outcome {
                Outcome::Landed => outcomes.landed += 1,
                Outcome::Aborted => outcomes.aborted += 1,
                Outcome::Crashed => outcomes.crashed += 1,
                Outcome::Timeout => outcomes.timeout += 1,
            }
        }
        let successes = runs.iter().filter(|r| r.success).count();
        let est: Vec<&EstimatorRunMetrics> =
            runs.iter().filter_map(|r| r.estimator.as_ref()).collect();
        let estimator_error_m = MeanStd::average(
            est.iter()
                .map(|e| (e.position_error_mean_m, e.position_error_std_m)),
        );
        let estimator_velocity_error_m_s = MeanStd::average(
            est.iter()
                .map(|e| (e.velocity_error_mean_m_s, e.velocity_error_std_m_s)),
        );
        Self {
            scenario: scenario.to_string(),
            runs: runs.len(),
            seed,
            success_rate: if runs.is_empty() {
                0.0
            } else {
                successes as f64 / runs.len() as f64
            },
            outcomes,
            outcome_reasons: outcome_reasons(runs),
            go_arounds: runs.iter().map(|r| u64::from(r.go_arounds)).sum(),
            landed_after_go_around: runs
                .iter()
                .filter(|r| r.success && r.go_arounds > 0)
                .count(),
            ttl_s: Summary::of(runs.iter().filter_map(|r| r.ttl_s)),
            final_inplane_error_m: Summary::of(runs.iter().filter_map(|r| r.final_inplane_error_m)),
            inplane_error_mean_m: Summary::of(runs.iter().map(|r| r.inplane_error_mean_m)),
            inplane_error_std_m: Summary::of(runs.iter().map(|r| r.inplane_error_std_m)),
            mode_switches: Summary::of(runs.iter().map(|r| r.mode_switches as f64)),
            touchdown_offset_m: Summary::of(runs.iter().filter_map(|r| r.touchdown_offset_m)),
            max_body_rate_cmd_rad_s: Summary::of(runs.iter().map(|r| r.max_body_rate_cmd_rad_s)),
            max_descent_speed_m_s: Summary::of(runs.iter().map(|r| r.max_descent_speed_m_s)),
            estimator_error_m,
            estimator_velocity_error_m_s,
            estimator_position_rms_m: Summary::of(est.iter().map(|e| e.position_error_rms_m)),
            estimator_velocity_rms_m_s: Summary::of(est.iter().map(|e| e.velocity_error_rms_m_s)),
            velocity_lag_s: Summary::of(est.iter().filter_map(|e| e.velocity_lag_s)),
        }
    }

    /// A readable table, like the paper's Table II.
    pub fn to_table(&self) -> String {
        let mut out = String::new();
        out.push_str(&format!(
            "scenario {}  runs {} (seeds {}..{})  success rate {:.3}  (landed {}, aborted {}, crashed {}, timeout {})\n",
            self.scenario,
            self.runs,
            self.seed,
            self.seed + self.runs.saturating_sub(1) as u64,
            self.success_rate,
            self.outcomes.landed,
            self.outcomes.aborted,
            self.outcomes.crashed,
            self.outcomes.timeout
        ));
        let reasons: Vec<String> = self
            .outcome_reasons
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        out.push_str(&format!(
            "reasons: {}  go-arounds: {} ({} runs landed after one)\n",
            reasons.join(", "),
            self.go_arounds,
            self.landed_after_go_around
        ));
        out.push_str(&format!(
            "{:<32} {:>10} {:>10} {:>10}\n",
            "metric", "median", "p95", "max"
        ));
        let rows: [(&str, Option<Summary>); 8] = [
            ("TTL [s]", self.ttl_s),
            ("||e_perp(t_f)|| [m]", self.final_inplane_error_m),
            ("mean ||e_perp|| [m]", self.inplane_error_mean_m),
            ("sigma ||e_perp|| [m]", self.inplane_error_std_m),
            ("mode switches", self.mode_switches),
            ("touchdown offset [m]", self.touchdown_offset_m),
            ("max body rate cmd [rad/s]", self.max_body_rate_cmd_rad_s),
            ("max descent speed [m/s]", self.max_descent_speed_m_s),
        ];
        for (name, s) in rows {
            match s {
                Some(s) => out.push_str(&format!(
                    "{name:<32} {:>10.4} {:>10.4} {:>10.4}\n",
                    s.median, s.p95, s.max
                )),
                None => out.push_str(&format!("{name:<32} {:>10} {:>10} {:>10}\n", "-", "-", "-")),
            }
        }
        for (name, s) in [
            ("estimator position RMS [m]", self.estimator_position_rms_m),
            (
                "estimator velocity RMS [m/s]",
                self.estimator_velocity_rms_m_s,
            ),
            ("estimator velocity lag [s]", self.velocity_lag_s),
        ] {
            if let Some(s) = s {
                out.push_str(&format!(
                    "{name:<32} {:>10.4} {:>10.4} {:>10.4}\n",
                    s.median, s.p95, s.max
                ));
            }
        }
        if let Some(e) = self.estimator_error_m {
            out.push_str(&format!(
                "estimator error mean [m]  x {:+.4}  y {:+.4}  z {:+.4}\nestimator error std  [m]  x {:.4}  y {:.4}  z {:.4}\n",
                e.mean[0], e.mean[1], e.mean[2], e.std[0], e.std[1], e.std[2]
            ));
        }
        out
    }
}

/// Running mean and variance (Welford), allocation-free.
#[derive(Debug, Clone, Copy, Default)]
pub struct Running {
    n: u64,
    mean: f64,
    m2: f64,
}

impl Running {
    pub fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }
    pub fn count(&self) -> u64 {
        self.n
    }
    pub fn mean(&self) -> f64 {
        self.mean
    }
    /// Population standard deviation (0 for fewer than 2 values).
    pub fn std(&self) -> f64 {
        if self.n < 2 {
            0.0
        } else {
            (self.m2 / self.n as f64).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.95), 95.0);
        assert_eq!(quantile(&[3.0], 0.95), 3.0);
        let s = Summary::of([5.0, 1.0, 3.0]).unwrap();
        assert_eq!((s.median, s.p95, s.max), (3.0, 5.0, 5.0));
        assert!(Summary::of(std::iter::empty()).is_none());
    }

    #[test]
    fn running_statistics() {
        let mut r = Running::default();
        for x in [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0] {
            r.push(x);
        }
        assert!((r.mean() - 5.0).abs() < 1e-12);
        assert!((r.std() - 2.0).abs() < 1e-12);
    }
}
