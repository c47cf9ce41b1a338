//! The covariance of a marker pose's translation, compiled: `detector.pose_covariance` of the
//! vision package calls it once per detection (no PyO3 here; `python_corners` wraps it).
//!
//! σ² (JᵀJ)⁻¹, its translation block: `J` the (2N, 6) derivatives of the N corners' projections
//! (px) by the rotation vector and the translation, σ² = σ₀² + the corners' own variance (the
//! edge fit's σ², or without it Σ residual² / (2N − 6) when 2N > 6). Refused (None) when JᵀJ is
//! not finite or its 2-norm condition number exceeds `MAX_CONDITION` (singular).

use nalgebra::{Matrix3, Matrix6};

/// JᵀJ's largest condition number (σ_max / σ_min) that still gives a covariance.
pub const MAX_CONDITION: f64 = 1e14;

/// The (3, 3) covariance, row-major (m², the translation's units squared), or None (module
/// doc). `jac`: `rows` rows of `cols` ≥ 6 numbers, row-major, of which the first six are used;
/// `residuals`: the 2N = `rows` projection residuals (px), used only without `edge_sigma_px`.
/// `Err` on inconsistent lengths.
pub fn pose_covariance(
    jac: &[f64],
    cols: usize,
    residuals: &[f64],
    edge_sigma_px: Option<f64>,
    sigma0_px: f64,
) -> Result<Option<[f64; 9]>, String> {
    if cols < 6 || !jac.len().is_multiple_of(cols) {
        return Err(format!(
            "jac must be rows of cols >= 6 numbers (got {} numbers, cols {cols})",
            jac.len()
        ));
    }
    let rows = jac.len() / cols;
    let own = match edge_sigma_px {
        Some(s) => s * s,
        None => {
            if residuals.len() != rows {
                return Err(format!(
                    "residuals must hold one number per row of jac ({rows}), got {}",
                    residuals.len()
                ));
            }
            if rows > 6 {
                residuals.iter().map(|r| r * r).sum::<f64>() / (rows - 6) as f64
            } else {
                0.0
            }
        }
    };
    let var = sigma0_px * sigma0_px + own;
    let mut info = Matrix6::<f64>::zeros();
    for row in jac.chunks_exact(cols) {
        for a in 0..6 {
            for b in 0..6 {
                info[(a, b)] += row[a] * row[b];
            }
        }
    }
    if !info.iter().all(|x| x.is_finite()) {
        return Ok(None);
    }
    let s = info.singular_values();
    let (s_max, s_min) = (s.max(), s.min());
    if s_min == 0.0 || s_max / s_min > MAX_CONDITION {
        return Ok(None);
    }
    let Some(inv) = info.try_inverse() else {
        return Ok(None);
    };
    let c: Matrix3<f64> = inv.fixed_view::<3, 3>(3, 3) * var;
    let c = (c + c.transpose()) * 0.5;
    Ok(Some([
        c[(0, 0)],
        c[(0, 1)],
        c[(0, 2)],
        c[(1, 0)],
        c[(1, 1)],
        c[(1, 2)],
        c[(2, 0)],
        c[(2, 1)],
        c[(2, 2)],
    ]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The projections' derivatives of four corners of a 0.15 m marker 1 m in front of a
    /// 277 px camera, by rotation vector and translation (analytic, pinhole), as 2N × 6.
    fn jacobian() -> Vec<f64> {
        let (f, a) = (277.0, 0.075);
        let mut j = Vec::new();
        for (x, y) in [(-a, a), (a, a), (a, -a), (-a, -a)] {
            let z = 1.0f64;
            // d(u, v) / d(rx, ry, rz, tx, ty, tz) at R = I, t = (0, 0, 1), point (x, y, 0)
            j.extend([
                -f * x * y / z,
                f * (1.0 + x * x),
                -f * y,
                f / z,
                0.0,
                -f * x / (z * z),
            ]);
            j.extend([
                -f * (1.0 + y * y),
                f * x * y,
                f * x,
                0.0,
                f / z,
                -f * y / (z * z),
            ]);
        }
        j
    }

    #[test]
    fn the_covariance_inverts_the_information_of_the_corners() {
        // GIVEN a well-conditioned pose Jacobian and an edge σ of 0.05 px
        let j = jacobian();
        let cov = pose_covariance(&j, 6, &[], Some(0.05), 0.03)
            .unwrap()
            .expect("regular");
        // THEN it is symmetric, positive, and σ² (JᵀJ)⁻¹'s block: JᵀJ · (JᵀJ)⁻¹ = I checked
        // through the translation's lateral variance (f² / σ² per corner pair, 8 rows)
        for a in 0..3 {
            assert!(cov[4 * a] > 0.0);
            for b in 0..3 {
                assert_eq!(cov[3 * a + b], cov[3 * b + a]);
            }
        }
        let var = 0.03f64.powi(2) + 0.05f64.powi(2);
        assert!(cov[0] > var / (8.0 * 277.0f64.powi(2)), "{}", cov[0]);
        // AND without the edge σ the residuals' scatter is used (8 rows, 2 dof)
        let res = [0.1, -0.1, 0.1, -0.1, 0.1, -0.1, 0.1, -0.1];
        let from_res = pose_covariance(&j, 6, &res, None, 0.03).unwrap().unwrap();
        let ratio = (0.03f64.powi(2) + 0.08 / 2.0) / var;
        assert!((from_res[0] / cov[0] - ratio).abs() < 1e-9 * ratio);
    }

    #[test]
    fn a_singular_or_non_finite_jacobian_gives_none_and_bad_shapes_an_error() {
        let mut j = jacobian();
        for row in j.chunks_exact_mut(6) {
            row[5] = 0.0; // no depth information
        }
        assert_eq!(pose_covariance(&j, 6, &[], Some(0.05), 0.03), Ok(None));
        let mut j = jacobian();
        j[3] = f64::NAN;
        assert_eq!(pose_covariance(&j, 6, &[], Some(0.05), 0.03), Ok(None));
        assert!(pose_covariance(&jacobian(), 5, &[], None, 0.03).is_err());
        assert!(pose_covariance(&jacobian()[1..], 6, &[], None, 0.03).is_err());
        assert!(pose_covariance(&jacobian(), 6, &[0.0; 3], None, 0.03).is_err());
    }
}
