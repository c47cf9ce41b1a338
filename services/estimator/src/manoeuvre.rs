//! The manoeuvre detector: a fading-memory average of the normalised innovations squared (NIS)
//! of the marker measurements, and the manoeuvre process noise it switches on.
//!
//! Reads: the NIS zᵀ Z⁻¹ z of each measurement against the nominal prediction (gated ones
//! included). Writes: whether the Carrier manoeuvres, and so whether the prediction to the next
//! measurement adds the manoeuvre noise ([`crate::TrackFilter::add_manoeuvre_noise`]).
//!
//! With a consistent filter the NIS is χ² with 3 degrees of freedom (mean 3). A Carrier that
//! turns a corner, brakes or climbs faster than the motion model's noise allows gives a run of
//! large innovations; the average ε̄ then rises past `nis_threshold` within a few measurements,
//! while one outlier (capped at `nis_cap` in the average) does not. While ε̄ is above the
//! threshold the filter predicts with a white acceleration of spectral density
//! `accel_psd_m2_s3` added on each axis, so its gain rises and the estimate catches up with the
//! manoeuvre; as it does, the nominal innovations shrink and ε̄ decays below the threshold.
//! (Bar-Shalom, Li, Kirubarajan, *Estimation with Applications to Tracking and Navigation*,
//! §11.2: manoeuvre detection and noise level switching.)
//!
//! A second statistic reads the direction of the innovations: the fading mean ū of the
//! whitened innovations u = L⁻¹ z (S = L Lᵀ, so u is N(0, I) for a consistent filter), with the
//! same weights, and its variance v under that hypothesis, v ← (1 − w)² v + w², exact for any
//! sequence of intervals. β = ‖ū‖² / v is then χ²(3). A corner makes small innovations that
//! all point the same way: the NIS average hardly moves (the filter's R is pessimistic), but
//! β rises past `bias_threshold` within a few measurements. The Carrier is declared
//! manoeuvring while either statistic is above its threshold.

use remora_core::check::Checker;
use serde::{Deserialize, Serialize};

/// `[estimator.manoeuvre]`: the manoeuvre detector and its process noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ManoeuvreParams {
    /// Whether the detector runs (false: the paper's fixed process noise). Default true.
    pub enabled: bool,
    /// Time constant of the fading NIS average, s, in [0.01, 10]: each measurement of age dt
    /// after the previous one weighs 1 − exp(−dt/τ). Default 0.3 s (≈ 9 measurements at 30 Hz,
    /// ≈ 1 at 4 Hz).
    pub nis_time_constant_s: f64,
    /// ε̄ above which the Carrier is declared manoeuvring (dimensionless, > 0). Default 6:
    /// twice the mean of χ²(3).
    pub nis_threshold: f64,
    /// Largest NIS one measurement contributes to the average (dimensionless, ≥ nis_threshold):
    /// an outlier alone cannot declare a manoeuvre. Default 20.
    pub nis_cap: f64,
    /// Spectral density of the white acceleration added on each axis while manoeuvring,
    /// m²/s³, > 0. Default 1.0.
    pub accel_psd_m2_s3: f64,
    /// Spectral density of the white acceleration the *published* prediction adds on each
    /// axis from the last accepted measurement to the estimate's time when the detector is
    /// not firing, m²/s³, ≥ 0 (0: none). The Carrier may start a manoeuvre while unseen: the
    /// published σ then grows as √(q τ³ / 3) with the blind time τ (3σ = 0.08 m at 0.2 s,
    /// 0.20 m at 0.35 s with the default q = 0.3), which ends the blind descent (land commit,
    /// blind budget) before a prediction that may have run off the deck. The filter's own
    /// state and the fused measurements are unchanged. Default 0.3 (README "Landing
    /// envelope", 100 runs: 1.0 ends too many blind descents, hover wind 0.74 landed; 0.1
    /// leaves 9–15 crashes in the climbing corners; 0.3 none).
    pub unseen_accel_psd_m2_s3: f64,
    /// β (χ²(3)-distributed for a consistent filter) above which the innovations' fading mean
    /// declares a manoeuvre, dimensionless, ≥ 0 (0: this statistic off). Default 16.3, the
    /// χ²(3) 0.999 quantile.
    pub bias_threshold: f64,
}

impl Default for ManoeuvreParams {
    fn default() -> Self {
        Self {
            enabled: true,
            nis_time_constant_s: 0.3,
            nis_threshold: 6.0,
            nis_cap: 20.0,
            accel_psd_m2_s3: 1.0,
            unseen_accel_psd_m2_s3: 0.3,
            bias_threshold: 16.3,
        }
    }
}

impl ManoeuvreParams {
    /// Records every invalid value in `c`, keyed by field name.
    pub fn validate(&self, c: &mut Checker) {
        c.in_range("nis_time_constant_s", self.nis_time_constant_s, 0.01, 10.0);
        c.positive("nis_threshold", self.nis_threshold);
        c.positive("nis_cap", self.nis_cap);
        c.positive("accel_psd_m2_s3", self.accel_psd_m2_s3);
        c.in_range(
            "unseen_accel_psd_m2_s3",
            self.unseen_accel_psd_m2_s3,
            0.0,
            1e3,
        );
        c.in_range("bias_threshold", self.bias_threshold, 0.0, 1e6);
        if self.nis_cap.is_finite()
            && self.nis_threshold.is_finite()
            && self.nis_cap < self.nis_threshold
        {
            c.fail(
                "nis_cap",
                format!(
                    "must be >= nis_threshold = {} (got {})",
                    self.nis_threshold, self.nis_cap
                ),
            );
        }
    }
}

/// The detector's state: the fading NIS average and the fading mean of the whitened
/// innovations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManoeuvreDetector {
    /// ε̄ (dimensionless); starts at the χ²(3) mean.
    average: f64,
    /// ū, the fading mean of the whitened innovations (dimensionless).
    bias: [f64; 3],
    /// The variance of each component of ū for a consistent filter (dimensionless); 0 before
    /// the first innovation.
    bias_var: f64,
    /// The slow NIS average (time constant [`SCALE_TIME_CONSTANTS`] × `nis_time_constant_s`):
    /// the filter's innovation scale over the last seconds, which β is normalised by (a
    /// pessimistic R makes every NIS small). Starts at the χ²(3) mean.
    scale: f64,
}

/// The mean NIS of a consistent filter with a 3-D measurement.
const CONSISTENT_NIS: f64 = 3.0;

/// Smallest innovation scale the bias statistic is normalised by (dimensionless).
const MIN_NIS_SCALE: f64 = 0.1;

/// The slow NIS average's time constant in units of `nis_time_constant_s`.
pub const SCALE_TIME_CONSTANTS: f64 = 10.0;

impl Default for ManoeuvreDetector {
    fn default() -> Self {
        Self {
            average: CONSISTENT_NIS,
            bias: [0.0; 3],
            bias_var: 0.0,
            scale: CONSISTENT_NIS,
        }
    }
}

impl ManoeuvreDetector {
    /// ε̄ (dimensionless).
    pub fn average(&self) -> f64 {
        self.average
    }

    /// β = ‖ū‖² / v (dimensionless, χ²(3) for a consistent filter); 0 before the first
    /// innovation.
    pub fn bias_statistic(&self) -> f64 {
        if self.bias_var > 0.0 {
            let scale = CONSISTENT_NIS / self.scale.max(MIN_NIS_SCALE);
            scale * self.bias.iter().map(|b| b * b).sum::<f64>() / self.bias_var
        } else {
            0.0
        }
    }

    /// Whether the Carrier is declared manoeuvring: ε̄ above `nis_threshold` or β above
    /// `bias_threshold` (> 0); always false when disabled.
    pub fn manoeuvring(&self, p: &ManoeuvreParams) -> bool {
        p.enabled
            && (self.average > p.nis_threshold
                || p.bias_threshold > 0.0 && self.bias_statistic() > p.bias_threshold)
    }

    /// Takes one whitened innovation `u` = L⁻¹ z (its squared norm the NIS), taken `dt_s` ≥ 0
    /// after the previous one: both statistics. A non-finite `u` counts as the NIS cap and
    /// leaves ū unchanged; `u` is scaled down to the norm √nis_cap (one outlier's weight).
    pub fn observe_innovation(&mut self, p: &ManoeuvreParams, u: [f64; 3], dt_s: f64) {
        let nis: f64 = u.iter().map(|c| c * c).sum();
        self.observe(p, nis, dt_s);
        if !nis.is_finite() {
            return;
        }
        let scale = if nis > p.nis_cap {
            (p.nis_cap / nis).sqrt()
        } else {
            1.0
        };
        let w = 1.0 - (-dt_s.max(0.0) / p.nis_time_constant_s).exp();
        let w_scale = 1.0 - (-dt_s.max(0.0) / (SCALE_TIME_CONSTANTS * p.nis_time_constant_s)).exp();
        self.scale += w_scale * (nis.min(p.nis_cap) - self.scale);
        for (b, c) in self.bias.iter_mut().zip(u) {
            *b += w * (scale * c - *b);
        }
        self.bias_var = (1.0 - w).powi(2) * self.bias_var + w * w;
    }

    /// Takes the NIS of one measurement taken `dt_s` ≥ 0 after the previous one. A non-finite
    /// NIS counts as the cap.
    pub fn observe(&mut self, p: &ManoeuvreParams, nis: f64, dt_s: f64) {
        let x = if nis.is_finite() {
            nis.clamp(0.0, p.nis_cap)
        } else {
            p.nis_cap
        };
        let w = 1.0 - (-dt_s.max(0.0) / p.nis_time_constant_s).exp();
        self.average += w * (x - self.average);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_of_large_innovations_fires_and_one_outlier_does_not() {
        let p = ManoeuvreParams::default();
        let dt = 1.0 / 30.0;
        // GIVEN consistent innovations (NIS ≈ 3): no manoeuvre
        let mut d = ManoeuvreDetector::default();
        for k in 0..300 {
            d.observe(&p, [1.0, 3.0, 5.0][k % 3], dt);
            assert!(!d.manoeuvring(&p));
        }
        // WHEN one outlier of any size arrives THEN still none
        d.observe(&p, 1e9, dt);
        assert!(!d.manoeuvring(&p), "{}", d.average());
        // WHEN a run of large innovations (a corner) arrives THEN it fires within 5 frames
        let mut d = ManoeuvreDetector::default();
        let fired = (0..30).position(|_| {
            d.observe(&p, 20.0, dt);
            d.manoeuvring(&p)
        });
        assert!(fired.is_some_and(|k| k < 5), "{fired:?}");
        // AND decays once the innovations are consistent again
        let cleared = (0..60).position(|_| {
            d.observe(&p, 3.0, dt);
            !d.manoeuvring(&p)
        });
        assert!(cleared.is_some_and(|k| k < 30), "{cleared:?}");
        // Disabled: never.
        let off = ManoeuvreParams {
            enabled: false,
            ..p.clone()
        };
        assert!(
            !d.manoeuvring(&off)
                && !ManoeuvreDetector {
                    average: 1e9,
                    ..Default::default()
                }
                .manoeuvring(&off)
        );
    }

    #[test]
    fn small_innovations_that_point_one_way_fire_the_bias_statistic() {
        let p = ManoeuvreParams::default();
        let dt = 1.0 / 30.0;
        // GIVEN white innovations of unit size, signs alternating (a consistent filter)
        let mut d = ManoeuvreDetector::default();
        assert_eq!(d.bias_statistic(), 0.0);
        for k in 0..300 {
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            d.observe_innovation(&p, [s * 0.6, -s * 0.6, s * 0.5], dt);
            assert!(!d.manoeuvring(&p), "{k}: {}", d.bias_statistic());
        }
        // WHEN innovations as small (NIS 0.5, far below nis_threshold) all point one way
        let fired = (0..60).position(|_| {
            d.observe_innovation(&p, [0.5, 0.5, 0.0], dt);
            d.manoeuvring(&p)
        });
        // THEN β fires within half a second, while ε̄ stays low
        assert!(fired.is_some_and(|k| k < 15), "{fired:?}");
        assert!(d.average() < p.nis_threshold && d.bias_statistic() > p.bias_threshold);
        // AND one outlier alone (capped at √nis_cap) does not fire it
        let mut d = ManoeuvreDetector::default();
        for k in 0..300 {
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            d.observe_innovation(&p, [s, 0.0, 0.0], dt);
        }
        d.observe_innovation(&p, [1e6, 0.0, 0.0], dt);
        assert!(!d.manoeuvring(&p), "{}", d.bias_statistic());
        // AND a non-finite innovation leaves ū unchanged
        let before = d.bias_statistic();
        d.observe_innovation(&p, [f64::NAN, 0.0, 0.0], dt);
        assert!(d.bias_statistic().is_finite() && d.bias_statistic() <= before);
        // The bias statistic off (threshold 0): only ε̄ decides.
        let off = ManoeuvreParams {
            bias_threshold: 0.0,
            ..p.clone()
        };
        let mut d = ManoeuvreDetector::default();
        for _ in 0..60 {
            d.observe_innovation(&off, [0.8, 0.8, 0.0], dt);
        }
        assert!(!d.manoeuvring(&off) && d.bias_statistic() > p.bias_threshold);
    }

    #[test]
    fn validate_names_bad_keys() {
        let p = ManoeuvreParams {
            nis_time_constant_s: 0.0,
            nis_threshold: 10.0,
            nis_cap: 5.0,
            accel_psd_m2_s3: f64::NAN,
            unseen_accel_psd_m2_s3: -1.0,
            enabled: true,
            bias_threshold: -1.0,
        };
        let mut c = Checker::new();
        p.validate(&mut c);
        let err = c.finish().unwrap_err();
        let keys: Vec<&str> = err.0.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "nis_time_constant_s",
                "accel_psd_m2_s3",
                "unseen_accel_psd_m2_s3",
                "bias_threshold",
                "nis_cap"
            ]
        );
        let mut c = Checker::new();
        ManoeuvreParams::default().validate(&mut c);
        assert!(c.finish().is_ok());
    }
}
