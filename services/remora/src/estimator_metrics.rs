//! Carrier-estimator metrics of one run, against ground truth: position and velocity error
//! (mean and σ per axis, RMS of the norm) and the velocity lag — the delay τ that best aligns
//! the estimated velocity with the true one, v̂(t) ≈ v(t − τ) (the paper's Fig. 5 shows ≈ 1 s).

use crate::report::Running;
use remora_core::Vec3;
use serde::Serialize;

/// Largest lag searched, s.
pub const MAX_LAG_S: f64 = 2.0;

/// Summary of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EstimatorRunMetrics {
    /// m, ENU: mean of estimated − true Carrier position.
    pub position_error_mean_m: [f64; 3],
    /// m, ENU: σ of the same.
    pub position_error_std_m: [f64; 3],
    /// m: RMS of ‖estimated − true position‖.
    pub position_error_rms_m: f64,
    /// m/s, ENU: mean of estimated − true Carrier velocity.
    pub velocity_error_mean_m_s: [f64; 3],
    /// m/s, ENU: σ of the same.
    pub velocity_error_std_m_s: [f64; 3],
    /// m/s: RMS of ‖estimated − true velocity‖.
    pub velocity_error_rms_m_s: f64,
    /// s: the delay in [0, MAX_LAG_S] minimising the RMS of v̂(t) − v(t − τ), sampled at the
    /// estimator period. None when the run is shorter than twice the largest lag.
    pub velocity_lag_s: Option<f64>,
}

/// Collects estimator samples at a fixed period `period_s` (the estimator's rate).
#[derive(Debug, Clone)]
pub struct EstimatorMetrics {
    period_s: f64,
    position: [Running; 3],
    velocity: [Running; 3],
    position_sq: f64,
    velocity_sq: f64,
    count: u64,
    /// (estimated, true) velocity at each period, contiguous in time.
    series: Vec<(Vec3, Vec3)>,
}

impl EstimatorMetrics {
    /// `capacity_s`: expected duration, to size the series once.
    pub fn new(period_s: f64, capacity_s: f64) -> Self {
        let capacity = (capacity_s / period_s).ceil().max(0.0) as usize + 1;
        Self {
            period_s,
            position: [Running::default(); 3],
            velocity: [Running::default(); 3],
            position_sq: 0.0,
            velocity_sq: 0.0,
            count: 0,
            series: Vec::with_capacity(capacity),
        }
    }

    /// One estimator period with a usable estimate (an unusable one breaks the series: call
    /// [`EstimatorMetrics::gap`]).
    pub fn push(
        &mut self,
        est_position: Vec3,
        est_velocity: Vec3,
        true_position: Vec3,
        true_velocity: Vec3,
    ) {
        let dp = est_position - true_position;
        let dv = est_velocity - true_velocity;
        for k in 0..3 {
            self.position[k].push(dp[k]);
            self.velocity[k].push(dv[k]);
        }
        self.position_sq += dp.norm_squared();
        self.velocity_sq += dv.norm_squared();
        self.count += 1;
        self.series.push((est_velocity, true_velocity));
    }

    /// A period without a usable estimate: the lag is computed on the longest stretch only.
    pub fn gap(&mut self) {
        // Keep the series contiguous: restart it unless it is already the longest one seen.
        if self.series.len() < (2.0 * MAX_LAG_S / self.period_s) as usize {
            self.series.clear();
        }
    }

    pub fn finish(&self) -> Option<EstimatorRunMetrics> {
        if self.count == 0 {
            return None;
        }
        let n = self.count as f64;
        Some(EstimatorRunMetrics {
            position_error_mean_m: std::array::from_fn(|k| self.position[k].mean()),
            position_error_std_m: std::array::from_fn(|k| self.position[k].std()),
            position_error_rms_m: (self.position_sq / n).sqrt(),
            velocity_error_mean_m_s: std::array::from_fn(|k| self.velocity[k].mean()),
            velocity_error_std_m_s: std::array::from_fn(|k| self.velocity[k].std()),
            velocity_error_rms_m_s: (self.velocity_sq / n).sqrt(),
            velocity_lag_s: velocity_lag(&self.series, self.period_s),
        })
    }
}

/// The lag τ = k·period in [0, MAX_LAG_S] minimising mean ‖v̂(t) − v(t − τ)‖² over the samples
/// where both exist. None if the series is shorter than 2·MAX_LAG_S.
pub fn velocity_lag(series: &[(Vec3, Vec3)], period_s: f64) -> Option<f64> {
    let max_k = (MAX_LAG_S / period_s).round() as usize;
    if series.len() < 2 * max_k || max_k == 0 {
        return None;
    }
    let mut best = (f64::INFINITY, 0usize);
    for k in 0..=max_k {
        // Compare over the same window for every k: samples i in [max_k, len).
        let cost: f64 = (max_k..series.len())
            .map(|i| (series[i].0 - series[i - k].1).norm_squared())
            .sum();
        if cost < best.0 {
            best = (cost, k);
        }
    }
    Some(best.1 as f64 * period_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_of_a_delayed_sinusoid_is_found() {
        // GIVEN a true velocity on a circle and an estimate that is the truth 0.63 s late
        let period = 0.01;
        let v = |t: f64| Vec3::new(-(0.25 * t).sin(), (0.25 * t).cos(), 0.0) * 0.25;
        let series: Vec<_> = (0..3000)
            .map(|i| i as f64 * period)
            .map(|t| (v(t - 0.63), v(t)))
            .collect();
        // THEN the lag is 0.63 s to one period
        let lag = velocity_lag(&series, period).unwrap();
        assert!((lag - 0.63).abs() < 1e-9 + period, "{lag}");
        // and an undelayed estimate has no lag
        let series: Vec<_> = (0..3000)
            .map(|i| i as f64 * period)
            .map(|t| (v(t), v(t)))
            .collect();
        assert_eq!(velocity_lag(&series, period), Some(0.0));
    }

    #[test]
    fn too_short_a_series_has_no_lag() {
        let series = vec![(Vec3::zeros(), Vec3::zeros()); 10];
        assert_eq!(velocity_lag(&series, 0.01), None);
    }

    #[test]
    fn errors_and_rms() {
        let mut m = EstimatorMetrics::new(0.01, 1.0);
        m.push(
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::zeros(),
            Vec3::zeros(),
        );
        m.push(
            Vec3::new(-1.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::zeros(),
            Vec3::zeros(),
        );
        let r = m.finish().unwrap();
        assert_eq!(r.position_error_mean_m, [0.0, 0.0, 0.0]);
        assert_eq!(r.position_error_std_m[0], 1.0);
        assert_eq!(r.position_error_rms_m, 1.0);
        assert_eq!(r.velocity_error_mean_m_s[1], 2.0);
        assert_eq!(r.velocity_error_rms_m_s, 2.0);
    }
}
