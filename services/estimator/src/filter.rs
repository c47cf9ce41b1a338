//! The filter core behind the estimator's front end: a state, its prediction over dt, the fusion
//! of one position measurement, and the moments the estimate is published from.
//!
//! [`crate::Estimator`] owns everything that does not depend on the motion model (Follower
//! history, latency-exact timing, gate, re-initialisation, status); a [`TrackFilter`] owns the
//! numbers. Two implementations:
//! - [`Kalman`]: one (extended) Kalman filter on any [`MotionModel`];
//! - [`Imm`]: the interacting-multiple-model filter (Blom & Bar-Shalom 1988; Bar-Shalom, Li,
//!   Kirubarajan, *Estimation with Applications to Tracking and Navigation*, §11.6) of two
//!   models on one state layout, with a Markov mode chain given over one second.
//!
//! Symbols (inside the algorithm only): x state, P covariance, F transition, Q process noise,
//! H measurement Jacobian, R measurement noise, z innovation, S its covariance, K gain, μ mode
//! probabilities, Π mode transition matrix.

use crate::model::MotionModel;
use nalgebra::{SMatrix, SVector};
use remora_core::{Mat3, Vec3};

/// One marker measurement made linear in the Carrier position: y = H p + c + noise(R), with
/// H = C_bc R_fᵀ and c the measurement of a Carrier at the ENU origin, both from the Follower
/// pose at the capture time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionMeasurement {
    /// The measured marker position (camera frame, m).
    pub y: Vec3,
    /// ∂y/∂p (camera ← ENU).
    pub h: Mat3,
    /// y at p = 0 (camera frame, m).
    pub offset: Vec3,
    /// Measurement noise covariance (m²).
    pub r: Mat3,
}

impl PositionMeasurement {
    /// Innovation y − (H p + c).
    fn innovation(&self, position: &Vec3) -> Vec3 {
        self.y - (self.h * position + self.offset)
    }
}

/// Position and velocity moments of a filter state: mean [p, v] and its 6 × 6 covariance.
pub type Moments = (SVector<f64, 6>, SMatrix<f64, 6, 6>);

/// A filter: its state type and the operations the estimator front end needs. Every operation
/// works on fixed-size values (no heap allocation).
pub trait TrackFilter {
    /// The filter state at one time.
    type State: Copy + std::fmt::Debug;

    /// The state after one position fix (ENU, m) with `position_var_m2` per axis, velocity 0
    /// with `velocity_var_m2_s2` per axis.
    fn initial(
        &self,
        position_enu_m: &Vec3,
        position_var_m2: f64,
        velocity_var_m2_s2: f64,
    ) -> Self::State;

    /// The state predicted `dt_s` ≥ 0 seconds ahead (dt = 0 returns `s`).
    fn predict(&self, s: &Self::State, dt_s: f64) -> Self::State;

    /// Normalised innovation squared zᵀ S⁻¹ z of `m` against the (combined) prediction `s`, for
    /// the gate; None if S is not positive definite.
    fn nis(&self, s: &Self::State, m: &PositionMeasurement) -> Option<f64>;

    /// The whitened innovation L⁻¹ z of `m` against the (combined) prediction `s`, with
    /// S = L Lᵀ (Cholesky): N(0, I) for a consistent filter, its squared norm the NIS (the
    /// manoeuvre detector's bias statistic); None if S is not positive definite.
    fn whitened_innovation(&self, s: &Self::State, m: &PositionMeasurement) -> Option<Vec3>;

    /// The state after fusing `m`; None if the result is not finite.
    fn update(&self, s: &Self::State, m: &PositionMeasurement) -> Option<Self::State>;

    /// The (combined) position and velocity mean and covariance.
    fn moments(&self, s: &Self::State) -> Moments;

    /// `s` with the covariance of a white acceleration of spectral density `psd_m2_s3`
    /// (m²/s³, per axis) over `dt_s` added to its position and velocity (every mode of an IMM):
    /// the manoeuvre noise of [`crate::manoeuvre`].
    fn add_manoeuvre_noise(&self, s: &Self::State, psd_m2_s3: f64, dt_s: f64) -> Self::State;
}

/// P + q·[[dt³/3, dt²/2], [dt²/2, dt]] on each axis's position and velocity.
fn gaussian_add_accel_noise<const N: usize>(g: &Gaussian<N>, q: f64, dt: f64) -> Gaussian<N> {
    let mut out = *g;
    if dt <= 0.0 || q <= 0.0 || !q.is_finite() {
        return out;
    }
    for i in 0..3 {
        out.p[(i, i)] += q * dt.powi(3) / 3.0;
        out.p[(i, i + 3)] += q * dt * dt / 2.0;
        out.p[(i + 3, i)] += q * dt * dt / 2.0;
        out.p[(i + 3, i + 3)] += q * dt;
    }
    out
}

/// A Kalman filter's state: mean and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian<const N: usize> {
    /// x̂ (position ENU m, velocity ENU m/s, the model's further states).
    pub x: SVector<f64, N>,
    /// P.
    pub p: SMatrix<f64, N, N>,
}

/// One (extended) Kalman filter with motion model `M` of state dimension `N` (≥ 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kalman<M, const N: usize> {
    /// The motion model.
    pub model: M,
}

/// H = [H_p, 0] for an N-state.
fn full_h<const N: usize>(m: &PositionMeasurement) -> SMatrix<f64, 3, N> {
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&m.h);
    h
}

/// z, S = H P Hᵀ + R and its Cholesky factor.
fn innovation<const N: usize>(
    g: &Gaussian<N>,
    m: &PositionMeasurement,
) -> Option<(Vec3, nalgebra::Cholesky<f64, nalgebra::Const<3>>)> {
    let position: Vec3 = g.x.fixed_rows::<3>(0).into_owned();
    let z = m.innovation(&position);
    let pp: Mat3 = g.p.fixed_view::<3, 3>(0, 0).into_owned();
    let s = m.h * pp * m.h.transpose() + m.r;
    s.cholesky().map(|chol| (z, chol))
}

/// NIS of one Gaussian.
fn gaussian_nis<const N: usize>(g: &Gaussian<N>, m: &PositionMeasurement) -> Option<f64> {
    let (z, chol) = innovation(g, m)?;
    let nis = z.dot(&chol.solve(&z));
    nis.is_finite().then_some(nis)
}

/// L⁻¹ z of one Gaussian (S = L Lᵀ).
fn gaussian_whitened<const N: usize>(g: &Gaussian<N>, m: &PositionMeasurement) -> Option<Vec3> {
    let (z, chol) = innovation(g, m)?;
    let u = chol.l_dirty().solve_lower_triangular(&z)?;
    u.iter().all(|v| v.is_finite()).then_some(u)
}

/// Kalman update of one Gaussian (Joseph form, symmetrised); also returns NIS and ln det S.
fn gaussian_update<const N: usize>(
    g: &Gaussian<N>,
    m: &PositionMeasurement,
) -> Option<(Gaussian<N>, f64, f64)> {
    let (z, chol) = innovation(g, m)?;
    let nis = z.dot(&chol.solve(&z));
    let ln_det_s = 2.0 * chol.l_dirty().diagonal().map(f64::ln).sum();
    let h = full_h::<N>(m);
    // K = P Hᵀ S⁻¹, x⁺ = x + K z, P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ.
    let pht = g.p * h.transpose();
    let k = pht * chol.inverse();
    let x = g.x + k * z;
    let i_kh = SMatrix::<f64, N, N>::identity() - k * h;
    let p = i_kh * g.p * i_kh.transpose() + k * m.r * k.transpose();
    let p = (p + p.transpose()) * 0.5;
    let ok = nis.is_finite()
        && ln_det_s.is_finite()
        && x.iter().all(|v| v.is_finite())
        && p.iter().all(|v| v.is_finite());
    ok.then_some((Gaussian { x, p }, nis, ln_det_s))
}

/// x⁺ = f(x), P⁺ = F P Fᵀ + Q.
fn gaussian_predict<M: MotionModel<N>, const N: usize>(
    model: &M,
    g: &Gaussian<N>,
    dt_s: f64,
) -> Gaussian<N> {
    if dt_s <= 0.0 {
        return *g;
    }
    let (x, f) = model.predict(&g.x, dt_s);
    let p = f * g.p * f.transpose() + model.process_noise(&g.x, dt_s);
    Gaussian { x, p }
}

fn gaussian_moments<const N: usize>(g: &Gaussian<N>) -> Moments {
    (
        g.x.fixed_rows::<6>(0).into_owned(),
        g.p.fixed_view::<6, 6>(0, 0).into_owned(),
    )
}

impl<M: MotionModel<N>, const N: usize> TrackFilter for Kalman<M, N> {
    type State = Gaussian<N>;

    fn initial(&self, position: &Vec3, position_var: f64, velocity_var: f64) -> Gaussian<N> {
        let (x, p) = self.model.initial(position, position_var, velocity_var);
        Gaussian { x, p }
    }

    fn predict(&self, s: &Gaussian<N>, dt_s: f64) -> Gaussian<N> {
        gaussian_predict(&self.model, s, dt_s)
    }

    fn nis(&self, s: &Gaussian<N>, m: &PositionMeasurement) -> Option<f64> {
        gaussian_nis(s, m)
    }

    fn whitened_innovation(&self, s: &Gaussian<N>, m: &PositionMeasurement) -> Option<Vec3> {
        gaussian_whitened(s, m)
    }

    fn update(&self, s: &Gaussian<N>, m: &PositionMeasurement) -> Option<Gaussian<N>> {
        gaussian_update(s, m).map(|(g, _, _)| g)
    }

    fn moments(&self, s: &Gaussian<N>) -> Moments {
        gaussian_moments(s)
    }

    fn add_manoeuvre_noise(&self, s: &Gaussian<N>, psd: f64, dt_s: f64) -> Gaussian<N> {
        gaussian_add_accel_noise(s, psd, dt_s)
    }
}

/// The IMM's state: one Gaussian per mode and the mode probabilities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImmState<const N: usize> {
    /// Mode-conditioned estimates [mode 0, mode 1].
    pub modes: [Gaussian<N>; 2],
    /// Mode probabilities μ (sum 1).
    pub probabilities: [f64; 2],
}

impl<const N: usize> ImmState<N> {
    /// The moment-matched single Gaussian of the mixture.
    pub fn combined(&self) -> Gaussian<N> {
        let [a, b] = &self.modes;
        let [ma, mb] = self.probabilities;
        let x = a.x * ma + b.x * mb;
        let (da, db) = (a.x - x, b.x - x);
        let p = (a.p + da * da.transpose()) * ma + (b.p + db * db.transpose()) * mb;
        Gaussian { x, p }
    }
}

/// Interacting multiple models: two motion models `A`, `B` on the same N-state, a Markov mode
/// chain with transition matrix Π over one second (Π^dt for a step of dt, exact for two modes:
/// Π^t = 1 π̄ᵀ + λ^t (I − 1 π̄ᵀ), λ = 1 − Π₀₁ − Π₁₀, π̄ the stationary distribution).
///
/// Cycle (at each fusion): mixing (μ_{i|j} = Π_ij μ_i / c_j, c_j = Σ_i Π_ij μ_i) → prediction
/// of each mode → Kalman update of each mode → μ_j ∝ Λ_j c_j, Λ_j = N(z_j; 0, S_j). The
/// predicted state holds the mixed-and-predicted modes and c as its probabilities, so the gate
/// and the published estimate use the moment-matched mixture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Imm<A, B, const N: usize> {
    /// Mode 0.
    pub a: A,
    /// Mode 1.
    pub b: B,
    /// Π over one second (row-stochastic, Π₀₁ + Π₁₀ < 1).
    pub transition_per_s: [[f64; 2]; 2],
    /// μ at initialisation.
    pub initial_probabilities: [f64; 2],
}

impl<A, B, const N: usize> Imm<A, B, N> {
    /// Π^dt (row-stochastic).
    pub fn transition(&self, dt_s: f64) -> [[f64; 2]; 2] {
        let t = &self.transition_per_s;
        let (p01, p10) = (t[0][1], t[1][0]);
        let lambda = 1.0 - p01 - p10;
        let stat = [p10 / (p01 + p10), p01 / (p01 + p10)];
        let l = lambda.powf(dt_s);
        let mut m = [[0.0; 2]; 2];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                let delta = if i == j { 1.0 } else { 0.0 };
                *v = stat[j] + l * (delta - stat[j]);
            }
        }
        m
    }
}

impl<A: MotionModel<N>, B: MotionModel<N>, const N: usize> TrackFilter for Imm<A, B, N> {
    type State = ImmState<N>;

    fn initial(&self, position: &Vec3, position_var: f64, velocity_var: f64) -> ImmState<N> {
        let (xa, pa) = self.a.initial(position, position_var, velocity_var);
        let (xb, pb) = self.b.initial(position, position_var, velocity_var);
        ImmState {
            modes: [Gaussian { x: xa, p: pa }, Gaussian { x: xb, p: pb }],
            probabilities: self.initial_probabilities,
        }
    }

    fn predict(&self, s: &ImmState<N>, dt_s: f64) -> ImmState<N> {
        if dt_s <= 0.0 {
            return *s;
        }
        let pi = self.transition(dt_s);
        let mu = s.probabilities;
        let c = [
            pi[0][0] * mu[0] + pi[1][0] * mu[1],
            pi[0][1] * mu[0] + pi[1][1] * mu[1],
        ];
        // Mixing: the initial condition of mode j is the mixture of the modes with weights
        // μ_{i|j}.
        let mut mixed = s.modes;
        for (j, out) in mixed.iter_mut().enumerate() {
            let w = [pi[0][j] * mu[0] / c[j], pi[1][j] * mu[1] / c[j]];
            *out = ImmState {
                modes: s.modes,
                probabilities: w,
            }
            .combined();
        }
        ImmState {
            modes: [
                gaussian_predict(&self.a, &mixed[0], dt_s),
                gaussian_predict(&self.b, &mixed[1], dt_s),
            ],
            probabilities: c,
        }
    }

    fn nis(&self, s: &ImmState<N>, m: &PositionMeasurement) -> Option<f64> {
        gaussian_nis(&s.combined(), m)
    }

    fn whitened_innovation(&self, s: &ImmState<N>, m: &PositionMeasurement) -> Option<Vec3> {
        gaussian_whitened(&s.combined(), m)
    }

    fn update(&self, s: &ImmState<N>, m: &PositionMeasurement) -> Option<ImmState<N>> {
        let (ga, nis_a, ld_a) = gaussian_update(&s.modes[0], m)?;
        let (gb, nis_b, ld_b) = gaussian_update(&s.modes[1], m)?;
        // ln Λ_j + ln c_j up to a common constant; normalised after subtracting the largest.
        let la = -0.5 * (nis_a + ld_a) + s.probabilities[0].ln();
        let lb = -0.5 * (nis_b + ld_b) + s.probabilities[1].ln();
        let top = la.max(lb);
        let (wa, wb) = ((la - top).exp(), (lb - top).exp());
        // A floor keeps a mode from being ruled out for good by one unlucky measurement.
        const FLOOR: f64 = 1e-6;
        let pa = (wa / (wa + wb)).clamp(FLOOR, 1.0 - FLOOR);
        let probabilities = [pa, 1.0 - pa];
        probabilities[0].is_finite().then_some(ImmState {
            modes: [ga, gb],
            probabilities,
        })
    }

    fn moments(&self, s: &ImmState<N>) -> Moments {
        gaussian_moments(&s.combined())
    }

    fn add_manoeuvre_noise(&self, s: &ImmState<N>, psd: f64, dt_s: f64) -> ImmState<N> {
        ImmState {
            modes: s.modes.map(|g| gaussian_add_accel_noise(&g, psd, dt_s)),
            probabilities: s.probabilities,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ConstantVelocity;

    fn imm() -> Imm<ConstantVelocity, ConstantVelocity, 6> {
        let cv = ConstantVelocity {
            q_v: 1e-4,
            nominal_dt_s: 0.01,
        };
        Imm {
            a: cv,
            b: cv,
            transition_per_s: [[0.9, 0.1], [0.3, 0.7]],
            initial_probabilities: [0.5, 0.5],
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn transition_over_dt_is_the_matrix_power() {
        // GIVEN Π over 1 s
        let f = imm();
        // THEN Π^1 = Π, Π^0 = I, Π^2 = Π·Π, Π^0.5 · Π^0.5 = Π, rows sum to 1
        let p1 = f.transition(1.0);
        for i in 0..2 {
            for j in 0..2 {
                assert!((p1[i][j] - f.transition_per_s[i][j]).abs() < 1e-15);
            }
        }
        let p0 = f.transition(0.0);
        assert!((p0[0][0] - 1.0).abs() < 1e-15 && p0[0][1].abs() < 1e-15);
        let mul = |a: [[f64; 2]; 2], b: [[f64; 2]; 2]| {
            let mut m = [[0.0; 2]; 2];
            for i in 0..2 {
                for j in 0..2 {
                    m[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j];
                }
            }
            m
        };
        let p2 = f.transition(2.0);
        let pp = mul(p1, p1);
        let h = mul(f.transition(0.5), f.transition(0.5));
        for i in 0..2 {
            for j in 0..2 {
                assert!((p2[i][j] - pp[i][j]).abs() < 1e-14);
                assert!((h[i][j] - p1[i][j]).abs() < 1e-14);
            }
            assert!((f.transition(0.033)[i].iter().sum::<f64>() - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn an_imm_of_two_equal_models_is_that_model() {
        // GIVEN an IMM whose two modes are the same CV model, and the CV Kalman filter
        let f = imm();
        let kf = Kalman { model: f.a };
        let p0 = Vec3::new(1.0, 2.0, 0.5);
        let mut s = f.initial(&p0, 1e-2, 1.0);
        let mut g = kf.initial(&p0, 1e-2, 1.0);
        let m = |t: f64| PositionMeasurement {
            y: Vec3::new(1.0 + 0.3 * t, 2.0 - 0.1 * t, 0.5 + 0.05 * (7.0 * t).sin()),
            h: Mat3::new(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0),
            offset: Vec3::new(0.0, 0.0, 0.0),
            r: Mat3::identity() * 1e-2,
        };
        // WHEN both fuse the same measurements
        for k in 1..400 {
            let t = k as f64 / 30.0;
            let mut mm = m(t);
            mm.y = mm.h * mm.y;
            s = f.update(&f.predict(&s, 1.0 / 30.0), &mm).unwrap();
            g = kf.update(&kf.predict(&g, 1.0 / 30.0), &mm).unwrap();
        }
        // THEN the estimates agree and the mode probabilities tend to the stationary ones
        let (xs, ps) = f.moments(&s);
        let (xg, pg) = kf.moments(&g);
        assert!((xs - xg).norm() < 1e-10, "{xs} {xg}");
        assert!((ps - pg).norm() < 1e-10);
        assert!(
            (s.probabilities[0] - 0.75).abs() < 1e-3,
            "{:?}",
            s.probabilities
        );
    }
}
