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
        let mut f = SMatrix::<f64, 6, 6>::identity();
        for i in 0..3 {
            f[(i, i + 3)] = dt_s;
        }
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
        let mut x = SVector::<f64, 6>::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(position_enu_m);
        let mut p = SMatrix::<f64, 6, 6>::zeros();
        for i in 0..3 {
            p[(i, i)] = position_var_m2;
            p[(i + 3, i + 3)] = velocity_var_m2_s2;
        }
        (x, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
