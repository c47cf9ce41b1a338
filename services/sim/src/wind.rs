//! Wind as a disturbance acceleration a_w (m/s², ENU; f_e = m a_w in eq. (3)): a constant
//! `mean_m_s2` plus gusts, one Ornstein–Uhlenbeck process per axis,
//!
//! ```text
//! dg = −g/τ dt + σ √(2/τ) dW      (stationary: zero mean, std σ, autocorrelation e^(−|Δt|/τ))
//! ```
//!
//! discretised exactly: g ← g e^(−h/τ) + σ √(1 − e^(−2h/τ)) n, n ~ N(0, 1), so the statistics
//! do not depend on the step. The gust starts from a draw of the stationary distribution (no
//! warm-up transient). Only the generator given at construction is used.

use crate::v3;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use remora_core::Vec3;
use remora_core::check::Checker;
use serde::{Deserialize, Serialize};

/// Wind parameters. Default: no wind.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindParams {
    /// Constant disturbance acceleration, m/s², ENU. Default [0, 0, 0].
    pub mean_m_s2: [f64; 3],
    /// Stationary standard deviation of the gust acceleration per ENU axis, m/s², ≥ 0.
    /// Default [0, 0, 0].
    pub gust_std_m_s2: [f64; 3],
    /// Correlation time of the gusts, s, > 0. Default 1.0.
    pub gust_time_constant_s: f64,
}

impl Default for WindParams {
    fn default() -> Self {
        Self {
            mean_m_s2: [0.0; 3],
            gust_std_m_s2: [0.0; 3],
            gust_time_constant_s: 1.0,
        }
    }
}

impl WindParams {
    pub fn validate(&self, c: &mut Checker) {
        c.finite("mean_m_s2", &self.mean_m_s2);
        if let Some(bad) = self
            .gust_std_m_s2
            .iter()
            .find(|v| !(v.is_finite() && **v >= 0.0))
        {
            c.fail(
                "gust_std_m_s2",
                format!("every component must be a finite number >= 0 (got {bad})"),
            );
        }
        c.positive("gust_time_constant_s", self.gust_time_constant_s);
    }
}

/// The wind process.
#[derive(Debug, Clone)]
pub struct Wind {
    mean: Vec3,
    std: Vec3,
    tau_s: f64,
    gust: Vec3,
    rng: ChaCha8Rng,
}

impl Wind {
    /// A wind process drawing from `rng` (use [`crate::stream_rng`]`(seed, stream::WIND)`).
    pub fn new(params: &WindParams, mut rng: ChaCha8Rng) -> Self {
        let std = v3(params.gust_std_m_s2);
        let n = Vec3::new(
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        );
        Self {
            mean: v3(params.mean_m_s2),
            std,
            tau_s: params.gust_time_constant_s,
            gust: std.component_mul(&n),
            rng,
        }
    }

    /// Current disturbance acceleration, m/s², ENU (mean + gust).
    pub fn acceleration_m_s2(&self) -> Vec3 {
        self.mean + self.gust
    }

    /// Current gust part alone, m/s², ENU.
    pub fn gust_m_s2(&self) -> Vec3 {
        self.gust
    }

    /// Advances the gusts by `h` s. Draws three normals per call, whatever the std (so the
    /// sequence does not depend on which axes have gusts).
    pub fn step(&mut self, h: f64) {
        let decay = (-h / self.tau_s).exp();
        let spread = (1.0 - decay * decay).max(0.0).sqrt();
        for i in 0..3 {
            let n: f64 = self.rng.sample(StandardNormal);
            self.gust[i] = self.gust[i] * decay + self.std[i] * spread * n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{stream, stream_rng};

    #[test]
    fn no_gusts_is_the_constant_mean() {
        let p = WindParams {
            mean_m_s2: [0.5, -1.0, 0.1],
            ..Default::default()
        };
        let mut w = Wind::new(&p, stream_rng(1, stream::WIND));
        for _ in 0..100 {
            w.step(0.002);
        }
        assert_eq!(w.acceleration_m_s2(), Vec3::new(0.5, -1.0, 0.1));
    }

    #[test]
    fn gusts_have_the_configured_statistics() {
        // GIVEN σ = [1, 0.5, 0], τ = 0.2 s, mean [2, 0, 0]
        let tau = 0.2;
        let p = WindParams {
            mean_m_s2: [2.0, 0.0, 0.0],
            gust_std_m_s2: [1.0, 0.5, 0.0],
            gust_time_constant_s: tau,
        };
        let mut w = Wind::new(&p, stream_rng(7, stream::WIND));
        // WHEN sampled every 10 ms for 2000 s (10 000 correlation times)
        let h = 0.01;
        let lag = (tau / h).round() as usize;
        let n = 200_000;
        let mut xs = Vec::with_capacity(n);
        for _ in 0..n {
            w.step(h);
            xs.push(w.acceleration_m_s2());
        }
        let mean = xs.iter().sum::<Vec3>() / n as f64;
        let var = xs
            .iter()
            .map(|x| (x - mean).component_mul(&(x - mean)))
            .sum::<Vec3>()
            / n as f64;
        // THEN mean and std match (σ of the mean ≈ σ √(2τ/T) ≈ 0.01 σ)
        assert!(
            (mean.x - 2.0).abs() < 0.05 && mean.y.abs() < 0.025 && mean.z == 0.0,
            "{mean:?}"
        );
        assert!((var.x.sqrt() - 1.0).abs() < 0.05, "{var:?}");
        assert!((var.y.sqrt() - 0.5).abs() < 0.025, "{var:?}");
        // AND the autocorrelation at lag τ is e^(−1)
        let cov: f64 = (0..n - lag)
            .map(|k| (xs[k].x - mean.x) * (xs[k + lag].x - mean.x))
            .sum::<f64>()
            / (n - lag) as f64;
        let rho = cov / var.x;
        assert!((rho - (-1.0f64).exp()).abs() < 0.03, "{rho}");
    }

    #[test]
    fn same_seed_same_gusts() {
        let p = WindParams {
            gust_std_m_s2: [1.0, 1.0, 0.3],
            ..Default::default()
        };
        let mut a = Wind::new(&p, stream_rng(3, stream::WIND));
        let mut b = Wind::new(&p, stream_rng(3, stream::WIND));
        let mut c = Wind::new(&p, stream_rng(4, stream::WIND));
        let mut differs = false;
        for _ in 0..1000 {
            a.step(0.002);
            b.step(0.002);
            c.step(0.002);
            assert_eq!(a.acceleration_m_s2(), b.acceleration_m_s2());
            differs |= a.acceleration_m_s2() != c.acceleration_m_s2();
        }
        assert!(differs);
    }

    #[test]
    fn validation() {
        let mut c = Checker::new();
        c.section("wind", |c| {
            WindParams {
                gust_std_m_s2: [0.0, -1.0, 0.0],
                gust_time_constant_s: 0.0,
                ..Default::default()
            }
            .validate(c)
        });
        let text = c.finish().unwrap_err().to_string();
        assert!(
            text.contains("wind.gust_std_m_s2") && text.contains("wind.gust_time_constant_s"),
            "{text}"
        );
    }
}
