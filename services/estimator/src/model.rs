//! Motion models of the Carrier: the prediction half of the filter.
//!
//! The estimator ([`crate::Estimator`]) owns fusion, gating, re-initialisation and status; a
//! model only says how the state moves over `dt` and how uncertain that is. Every model's state
//! starts with the Carrier position (ENU, m, indices 0..3) and velocity (ENU, m/s, indices 3..6),
//! so the measurement model H = [C_bc R_fᵀ, 0] and the published estimate are the same for all.
//! A constant-acceleration model (N = 9) or a coordinated turn (N = 7, nonlinear: `predict`
//! returns the Jacobian) is added by implementing [`MotionModel`]; an IMM would run one filter
//! per model behind the same front end.

use nalgebra::{SMatrix, SVector};
use remora_core::Vec3;

/// How the Carrier state of dimension `N` (≥ 6) evolves.
pub trait MotionModel<const N: usize> {
    /// Predicts the state `x` over `dt_s` ≥ 0 seconds. Returns the predicted state and the
    /// transition Jacobian F = ∂x⁺/∂x (the transition matrix itself for a linear model), used
    /// for the covariance P⁺ = F P Fᵀ + Q.
    fn predict(&self, x: &SVector<f64, N>, dt_s: f64) -> (SVector<f64, N>, SMatrix<f64, N, N>);

    /// Process noise covariance Q accumulated over `dt_s` ≥ 0 seconds.
    fn process_noise(&self, x: &SVector<f64, N>, dt_s: f64) -> SMatrix<f64, N, N>;

    /// The state and covariance from one position fix (ENU, m): position `position_var_m2` per
    /// axis, velocity 0 with `velocity_var_m2_s2` per axis, other states the model's prior.
    fn initial(
        &self,
        position_enu_m: &Vec3,
        position_var_m2: f64,
        velocity_var_m2_s2: f64,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>);
}

/// The paper's constant-velocity model (eq. 40): x = [x_t, v_t],
/// F = [[I, I dt], [0, I]], Q = diag(0, q_v I) · dt / nominal_dt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantVelocity {
    /// Velocity process noise variance per nominal step (m²/s²).
    pub q_v: f64,
    /// Nominal step (s) that `q_v` refers to.
    pub nominal_dt_s: f64,
}

impl MotionModel<6> for ConstantVelocity {
    fn predict(&self, x: &SVector<f64, 6>, dt_s: f64) -> (SVector<f64, 6>, SMatrix<f64, 6, 6>) {
        let f = constant_velocity_transition(dt_s);
        (f * x, f)
    }

    fn process_noise(&self, _x: &SVector<f64, 6>, dt_s: f64) -> SMatrix<f64, 6, 6> {
        let q = self.q_v * dt_s / self.nominal_dt_s;
        let mut m = SMatrix::<f64, 6, 6>::zeros();
        for i in 3..6 {
            m[(i, i)] = q;
        }
        m
    }

    fn initial(
        &self,
        position_enu_m: &Vec3,
        position_var_m2: f64,
        velocity_var_m2_s2: f64,
    ) -> (SVector<f64, 6>, SMatrix<f64, 6, 6>) {
        position_fix(position_enu_m, position_var_m2, velocity_var_m2_s2)
    }
}

/// F of constant velocity on the first six states (position, velocity), identity elsewhere.
fn constant_velocity_transition<const N: usize>(dt_s: f64) -> SMatrix<f64, N, N> {
    let mut f = SMatrix::<f64, N, N>::identity();
    for i in 0..3 {
        f[(i, i + 3)] = dt_s;
    }
    f
}

/// The state and covariance of [`MotionModel::initial`] before a model's own prior: position
/// `position_enu_m` with `position_var_m2` per axis, velocity 0 with `velocity_var_m2_s2` per
/// axis, every other state 0 with variance 0.
fn position_fix<const N: usize>(
    position_enu_m: &Vec3,
    position_var_m2: f64,
    velocity_var_m2_s2: f64,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    let mut x = SVector::<f64, N>::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(position_enu_m);
    let mut p = SMatrix::<f64, N, N>::zeros();
    for i in 0..3 {
        p[(i, i)] = position_var_m2;
        p[(i + 3, i + 3)] = velocity_var_m2_s2;
    }
    (x, p)
}

/// [`position_fix`] on the 9-state [p, v, a], the acceleration unknown with variance
/// `accel_var_m2_s4` per axis.
fn position_fix_with_acceleration(
    position_enu_m: &Vec3,
    position_var_m2: f64,
    velocity_var_m2_s2: f64,
    accel_var_m2_s4: f64,
) -> (SVector<f64, 9>, SMatrix<f64, 9, 9>) {
    let (x, mut p) = position_fix(position_enu_m, position_var_m2, velocity_var_m2_s2);
    for i in 6..9 {
        p[(i, i)] = accel_var_m2_s4;
    }
    (x, p)
}

/// [`position_fix`] on the 7-state [x_t, v_t, ω], the turn rate zero with variance
/// `turn_rate_var_rad2_s2` (rad²/s²): the initial state of both 7-state models.
fn position_fix_with_turn_rate(
    position_enu_m: &Vec3,
    position_var_m2: f64,
    velocity_var_m2_s2: f64,
    turn_rate_var_rad2_s2: f64,
) -> (SVector<f64, 7>, SMatrix<f64, 7, 7>) {
    let (x, mut p) = position_fix(position_enu_m, position_var_m2, velocity_var_m2_s2);
    p[(TURN_RATE, TURN_RATE)] = turn_rate_var_rad2_s2;
    (x, p)
}

/// Per-axis blocks of the exactly discretised continuous white-noise models: for a chain of
/// `order` integrators driven by white noise of spectral density `q`, entry (i, j) of Q over
/// `dt` (state order position, velocity[, acceleration]).
fn white_noise_block(order: usize, q: f64, dt: f64, i: usize, j: usize) -> f64 {
    // Q_ij = q dt^(2n−1−i−j) / ((n−1−i)! (n−1−j)! (2n−1−i−j)), n = order.
    let fact = |k: usize| (1..=k).product::<usize>() as f64;
    let (a, b) = (order - 1 - i, order - 1 - j);
    let p = a + b + 1;
    q * dt.powi(p as i32) / (fact(a) * fact(b) * p as f64)
}

/// Constant acceleration: x = [x_t, v_t, a_t] (9), F = [[I, I dt, I dt²/2], [0, I, I dt],
/// [0, 0, I]], driven by white jerk of spectral density `jerk_psd` per axis (exact
/// discretisation, see [`crate::params::ConstantAccelerationParams`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantAcceleration {
    /// White-jerk spectral density (m²/s⁵).
    pub jerk_psd: f64,
    /// Variance (m²/s⁴, per axis) of the acceleration at initialisation.
    pub initial_accel_var: f64,
}

impl MotionModel<9> for ConstantAcceleration {
    fn predict(&self, x: &SVector<f64, 9>, dt_s: f64) -> (SVector<f64, 9>, SMatrix<f64, 9, 9>) {
        let mut f = SMatrix::<f64, 9, 9>::identity();
        for i in 0..3 {
            f[(i, i + 3)] = dt_s;
            f[(i, i + 6)] = 0.5 * dt_s * dt_s;
            f[(i + 3, i + 6)] = dt_s;
        }
        (f * x, f)
    }

    fn process_noise(&self, _x: &SVector<f64, 9>, dt_s: f64) -> SMatrix<f64, 9, 9> {
        let mut m = SMatrix::<f64, 9, 9>::zeros();
        for i in 0..3 {
            for j in 0..3 {
                let q = white_noise_block(3, self.jerk_psd, dt_s, i, j);
                for axis in 0..3 {
                    m[(3 * i + axis, 3 * j + axis)] = q;
                }
            }
        }
        m
    }

    fn initial(
        &self,
        position_enu_m: &Vec3,
        position_var_m2: f64,
        velocity_var_m2_s2: f64,
    ) -> (SVector<f64, 9>, SMatrix<f64, 9, 9>) {
        position_fix_with_acceleration(
            position_enu_m,
            position_var_m2,
            velocity_var_m2_s2,
            self.initial_accel_var,
        )
    }
}

/// Index of the turn rate ω (rad/s, counter-clockwise seen from above) in the 7-state models.
pub const TURN_RATE: usize = 6;

/// Coordinated turn: x = [x_t, v_t, ω] (7). The horizontal velocity turns at ω (its speed
/// held), the vertical is constant velocity, ω is a random walk:
/// p⁺ = p + [[sin ωT/ω, −(1−cos ωT)/ω], [(1−cos ωT)/ω, sin ωT/ω]] v_h, v_h⁺ = Rot(ωT) v_h.
/// Nonlinear in ω: `predict` returns the Jacobian (an extended Kalman filter). Q: white
/// acceleration `accel_psd` on each velocity axis, white turn-rate acceleration
/// `turn_rate_psd`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoordinatedTurn {
    /// White acceleration spectral density per axis (m²/s³).
    pub accel_psd: f64,
    /// White turn-rate acceleration spectral density (rad²/s³).
    pub turn_rate_psd: f64,
    /// Variance (rad²/s²) of the turn rate at initialisation.
    pub initial_turn_rate_var: f64,
}

/// sin(ωT)/ω, (1 − cos ωT)/ω and their derivatives in ω, with series near ω = 0.
fn turn_coefficients(omega: f64, t: f64) -> (f64, f64, f64, f64) {
    let wt = omega * t;
    if wt.abs() < 1e-3 {
        let (t2, t3, t4) = (t * t, t * t * t, t * t * t * t);
        let a = t - omega * omega * t3 / 6.0;
        let b = omega * t2 / 2.0 - omega.powi(3) * t4 / 24.0;
        let da = -omega * t3 / 3.0;
        let db = t2 / 2.0 - omega * omega * t4 / 8.0;
        (a, b, da, db)
    } else {
        let (s, c) = wt.sin_cos();
        let a = s / omega;
        let b = (1.0 - c) / omega;
        let da = (t * c * omega - s) / (omega * omega);
        let db = (t * s * omega - (1.0 - c)) / (omega * omega);
        (a, b, da, db)
    }
}

impl MotionModel<7> for CoordinatedTurn {
    fn predict(&self, x: &SVector<f64, 7>, dt_s: f64) -> (SVector<f64, 7>, SMatrix<f64, 7, 7>) {
        let omega = x[TURN_RATE];
        let (vx, vy) = (x[3], x[4]);
        let (a, b, da, db) = turn_coefficients(omega, dt_s);
        let (s, c) = (omega * dt_s).sin_cos();
        let mut xn = *x;
        xn[0] = x[0] + a * vx - b * vy;
        xn[1] = x[1] + b * vx + a * vy;
        xn[2] = x[2] + dt_s * x[5];
        xn[3] = c * vx - s * vy;
        xn[4] = s * vx + c * vy;
        let mut f = SMatrix::<f64, 7, 7>::identity();
        f[(0, 3)] = a;
        f[(0, 4)] = -b;
        f[(1, 3)] = b;
        f[(1, 4)] = a;
        f[(2, 5)] = dt_s;
        f[(3, 3)] = c;
        f[(3, 4)] = -s;
        f[(4, 3)] = s;
        f[(4, 4)] = c;
        f[(0, TURN_RATE)] = da * vx - db * vy;
        f[(1, TURN_RATE)] = db * vx + da * vy;
        f[(3, TURN_RATE)] = -dt_s * (s * vx + c * vy);
        f[(4, TURN_RATE)] = dt_s * (c * vx - s * vy);
        (xn, f)
    }

    fn process_noise(&self, _x: &SVector<f64, 7>, dt_s: f64) -> SMatrix<f64, 7, 7> {
        let mut m = SMatrix::<f64, 7, 7>::zeros();
        for i in 0..2 {
            for j in 0..2 {
                let q = white_noise_block(2, self.accel_psd, dt_s, i, j);
                for axis in 0..3 {
                    m[(3 * i + axis, 3 * j + axis)] = q;
                }
            }
        }
        m[(TURN_RATE, TURN_RATE)] = self.turn_rate_psd * dt_s;
        m
    }

    fn initial(
        &self,
        position_enu_m: &Vec3,
        position_var_m2: f64,
        velocity_var_m2_s2: f64,
    ) -> (SVector<f64, 7>, SMatrix<f64, 7, 7>) {
        position_fix_with_turn_rate(
            position_enu_m,
            position_var_m2,
            velocity_var_m2_s2,
            self.initial_turn_rate_var,
        )
    }
}

/// The paper's constant velocity on the coordinated turn's state [x_t, v_t, ω] (7), for the
/// IMM: position and velocity as [`ConstantVelocity`], the turn rate carried (it does not move
/// the Carrier in this mode) as a random walk of `turn_rate_psd`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightWithTurnRate {
    /// The constant-velocity part.
    pub cv: ConstantVelocity,
    /// Turn-rate random walk spectral density (rad²/s³).
    pub turn_rate_psd: f64,
    /// Variance (rad²/s²) of the turn rate at initialisation.
    pub initial_turn_rate_var: f64,
}

impl MotionModel<7> for StraightWithTurnRate {
    fn predict(&self, x: &SVector<f64, 7>, dt_s: f64) -> (SVector<f64, 7>, SMatrix<f64, 7, 7>) {
        let f = constant_velocity_transition(dt_s);
        (f * x, f)
    }

    fn process_noise(&self, x: &SVector<f64, 7>, dt_s: f64) -> SMatrix<f64, 7, 7> {
        let mut m = SMatrix::<f64, 7, 7>::zeros();
        m.fixed_view_mut::<6, 6>(0, 0).copy_from(
            &self
                .cv
                .process_noise(&x.fixed_rows::<6>(0).into_owned(), dt_s),
        );
        m[(TURN_RATE, TURN_RATE)] = self.turn_rate_psd * dt_s;
        m
    }

    fn initial(
        &self,
        position_enu_m: &Vec3,
        position_var_m2: f64,
        velocity_var_m2_s2: f64,
    ) -> (SVector<f64, 7>, SMatrix<f64, 7, 7>) {
        position_fix_with_turn_rate(
            position_enu_m,
            position_var_m2,
            velocity_var_m2_s2,
            self.initial_turn_rate_var,
        )
    }
}

/// The paper's constant velocity on the constant-acceleration state [x_t, v_t, a_t] (9), for
/// the CV/CA IMM: position and velocity as [`ConstantVelocity`]; the acceleration does not move
/// the Carrier in this mode and is forgotten at each step (a⁺ = 0, variance
/// `accel_var`), so that a switch to the CA mode starts from an open acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightWithAcceleration {
    /// The constant-velocity part.
    pub cv: ConstantVelocity,
    /// Variance (m²/s⁴, per axis) the acceleration is reset to at each step.
    pub accel_var: f64,
}

impl MotionModel<9> for StraightWithAcceleration {
    fn predict(&self, x: &SVector<f64, 9>, dt_s: f64) -> (SVector<f64, 9>, SMatrix<f64, 9, 9>) {
        let mut f = constant_velocity_transition::<9>(dt_s);
        for i in 6..9 {
            f[(i, i)] = 0.0;
        }
        (f * x, f)
    }

    fn process_noise(&self, x: &SVector<f64, 9>, dt_s: f64) -> SMatrix<f64, 9, 9> {
        let mut m = SMatrix::<f64, 9, 9>::zeros();
        m.fixed_view_mut::<6, 6>(0, 0).copy_from(
            &self
                .cv
                .process_noise(&x.fixed_rows::<6>(0).into_owned(), dt_s),
        );
        for i in 6..9 {
            m[(i, i)] = self.accel_var;
        }
        m
    }

    fn initial(
        &self,
        position_enu_m: &Vec3,
        position_var_m2: f64,
        velocity_var_m2_s2: f64,
    ) -> (SVector<f64, 9>, SMatrix<f64, 9, 9>) {
        position_fix_with_acceleration(
            position_enu_m,
            position_var_m2,
            velocity_var_m2_s2,
            self.accel_var,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cv_with_acceleration_moves_at_constant_velocity_and_forgets_the_acceleration() {
        // GIVEN the IMM's CV mode on the CA state, a state with a non-zero acceleration
        let m = StraightWithAcceleration {
            cv: ConstantVelocity {
                q_v: 1e-4,
                nominal_dt_s: 0.01,
            },
            accel_var: 0.25,
        };
        let x =
            SVector::<f64, 9>::from_column_slice(&[1.0, 2.0, 3.0, 0.5, -0.2, 0.1, 4.0, 4.0, 4.0]);
        // WHEN predicted 0.1 s
        let (xp, f) = m.predict(&x, 0.1);
        // THEN position moved by v·dt only (the acceleration does not act), velocity held,
        // the acceleration forgotten (0 with variance accel_var), F the Jacobian of predict
        let expect = [1.05, 1.98, 3.01, 0.5, -0.2, 0.1, 0.0, 0.0, 0.0];
        for (k, e) in expect.iter().enumerate() {
            assert!((xp[k] - e).abs() < 1e-12, "state {k}: {} vs {e}", xp[k]);
        }
        assert!((f * x - xp).norm() < 1e-12);
        let q = m.process_noise(&x, 0.1);
        for i in 6..9 {
            assert_eq!(q[(i, i)], 0.25);
        }
        let cv_q = m.cv.process_noise(&x.fixed_rows::<6>(0).into_owned(), 0.1);
        assert_eq!(q.fixed_view::<6, 6>(0, 0).into_owned(), cv_q);
    }

    #[test]
    fn cv_prediction_is_the_papers() {
        // GIVEN the CV model at the paper's q_v, 100 Hz nominal
        let m = ConstantVelocity {
            q_v: 1e-4,
            nominal_dt_s: 0.01,
        };
        let x = SVector::<f64, 6>::from_column_slice(&[1.0, 2.0, 3.0, 0.5, -0.25, 0.125]);
        // WHEN predicted 0.2 s
        let (x1, f) = m.predict(&x, 0.2);
        // THEN position moves with velocity, velocity is held, F is [[I, I dt], [0, I]]
        let want = [1.1, 1.95, 3.025, 0.5, -0.25, 0.125];
        for i in 0..6 {
            assert!((x1[i] - want[i]).abs() < 1e-15);
        }
        assert_eq!(f[(0, 3)], 0.2);
        assert_eq!(f[(3, 0)], 0.0);
        // AND Q is q_v per nominal step on velocity only, scaled with dt
        let q = m.process_noise(&x, 0.2);
        assert!((q[(4, 4)] - 2e-3).abs() < 1e-15);
        assert_eq!(q[(0, 0)], 0.0);
        assert_eq!(q.trace(), q[(3, 3)] + q[(4, 4)] + q[(5, 5)]);
    }

    /// Central-difference Jacobian of `m.predict` at `x`.
    fn numeric_jacobian<const N: usize>(
        m: &impl MotionModel<N>,
        x: &SVector<f64, N>,
        dt: f64,
    ) -> SMatrix<f64, N, N> {
        let mut j = SMatrix::<f64, N, N>::zeros();
        for k in 0..N {
            let mut d = SVector::<f64, N>::zeros();
            d[k] = 1e-6;
            let col = (m.predict(&(x + d), dt).0 - m.predict(&(x - d), dt).0) / 2e-6;
            j.set_column(k, &col);
        }
        j
    }

    #[test]
    fn ct_prediction_follows_the_circle_and_its_jacobian_is_exact() {
        // GIVEN a Carrier on a circle of radius 1 m at ω = 0.4 rad/s, climbing at 0.1 m/s
        let m = CoordinatedTurn {
            accel_psd: 0.01,
            turn_rate_psd: 0.01,
            initial_turn_rate_var: 0.25,
        };
        let (r, w) = (1.0, 0.4);
        let at = |t: f64| {
            SVector::<f64, 7>::from_column_slice(&[
                r * (w * t).cos(),
                r * (w * t).sin(),
                1.0 + 0.1 * t,
                -r * w * (w * t).sin(),
                r * w * (w * t).cos(),
                0.1,
                w,
            ])
        };
        // WHEN predicted 0.7 s (and in 70 steps of 10 ms)
        let (x1, _) = m.predict(&at(0.3), 0.7);
        let mut x = at(0.3);
        for _ in 0..70 {
            x = m.predict(&x, 0.01).0;
        }
        // THEN it lands on the circle exactly
        assert!((x1 - at(1.0)).norm() < 1e-12, "{x1} {}", at(1.0));
        assert!((x - at(1.0)).norm() < 1e-12);
        // AND the Jacobian equals finite differences, also near ω = 0 (series branch)
        for omega in [0.4, 1e-5, 0.0, -0.9] {
            let mut s = at(0.3);
            s[TURN_RATE] = omega;
            for dt in [0.01, 0.2] {
                let (_, f) = m.predict(&s, dt);
                let n = numeric_jacobian(&m, &s, dt);
                assert!((f - n).abs().max() < 1e-7, "ω {omega} dt {dt}: {}", f - n);
            }
        }
        // AND with ω = 0 it is the constant-velocity prediction
        let mut s = at(0.3);
        s[TURN_RATE] = 0.0;
        let (x0, _) = m.predict(&s, 0.5);
        for i in 0..3 {
            assert!((x0[i] - (s[i] + 0.5 * s[i + 3])).abs() < 1e-15);
        }
    }

    #[test]
    fn ca_prediction_is_exact_on_constant_acceleration_and_q_is_the_wiener_jerk() {
        // GIVEN the CA model and a state with acceleration
        let m = ConstantAcceleration {
            jerk_psd: 2.0,
            initial_accel_var: 1.0,
        };
        let x =
            SVector::<f64, 9>::from_column_slice(&[1.0, 2.0, 3.0, 0.5, 0.0, -1.0, 0.2, -0.4, 0.0]);
        // WHEN predicted 0.5 s
        let (x1, f) = m.predict(&x, 0.5);
        // THEN x + v t + a t²/2, v + a t, a
        assert!((x1[0] - (1.0 + 0.25 + 0.2 * 0.125)).abs() < 1e-15);
        assert!((x1[4] - (-0.2)).abs() < 1e-15);
        assert_eq!(x1[6], 0.2);
        assert!((numeric_jacobian(&m, &x, 0.5) - f).abs().max() < 1e-9);
        // AND Q per axis is q [[T⁵/20, T⁴/8, T³/6], [T⁴/8, T³/3, T²/2], [T³/6, T²/2, T]]
        let q = m.process_noise(&x, 0.5);
        let t: f64 = 0.5;
        assert!((q[(0, 0)] - 2.0 * t.powi(5) / 20.0).abs() < 1e-15);
        assert!((q[(0, 3)] - 2.0 * t.powi(4) / 8.0).abs() < 1e-15);
        assert!((q[(1, 7)] - 2.0 * t.powi(3) / 6.0).abs() < 1e-15);
        assert!((q[(4, 4)] - 2.0 * t.powi(3) / 3.0).abs() < 1e-15);
        assert!((q[(8, 8)] - 2.0 * t).abs() < 1e-15);
        assert_eq!(q[(0, 1)], 0.0);
        assert_eq!(q, q.transpose());
    }
}
