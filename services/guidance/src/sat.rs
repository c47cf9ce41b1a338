//! Smooth saturations of the position layer (paper footnote 2, docs/control.md).
//!
//! Every function here is finite for every finite argument (tested up to |x| = 1e300): the
//! exponentials are only ever evaluated at non-positive arguments, norms use `hypot`, and the
//! planar direction `e/‖e‖` is formed before any product that could overflow.

use nalgebra::{Matrix2, Vector2};

/// tanh(x)/x for x ≥ 0, continuous at 0 (value 1).
fn tanhc(x: f64) -> f64 {
    if x < 1e-4 {
        1.0 - x * x / 3.0
    } else {
        x.tanh() / x
    }
}

/// 1 − tanh²(x) = sech²(x), without overflow (→ 0 for large |x|).
fn sech2(x: f64) -> f64 {
    let t = x.tanh();
    (1.0 - t) * (1.0 + t)
}

/// Symmetric smooth saturation σ_v^v(x) = v·tanh(x/v): slope 1 at 0, bounded in (−v, v).
/// `level` = v > 0.
pub fn sym_sat(level: f64, x: f64) -> f64 {
    level * (x / level).tanh()
}

/// d/dx σ_v^v(x) = sech²(x/v), in (0, 1].
pub fn sym_sat_deriv(level: f64, x: f64) -> f64 {
    sech2(x / level)
}

/// Asymmetric smooth saturation σ_a^b(x) = b (e^{cx} − 1)/(e^{cx} + b/a), c = (a+b)/(ab):
/// bounded in (−a, b) (`lower` = a > 0, `upper` = b > 0), slope 1 at 0, increasing.
///
/// Evaluated as b·expm1(cx)/(e^{cx} + b/a) for x ≤ 0 and b·(1 − e^{−cx})/(1 + (b/a) e^{−cx})
/// for x > 0, so no exponential of a positive argument is ever taken.
pub fn asym_sat(lower: f64, upper: f64, x: f64) -> f64 {
    let (a, b) = (lower, upper);
    let c = (a + b) / (a * b);
    let beta = b / a;
    let cx = c * x;
    if x > 0.0 {
        let f = (-cx).exp();
        -b * (-cx).exp_m1() / (1.0 + beta * f)
    } else {
        b * cx.exp_m1() / (cx.exp() + beta)
    }
}

/// d/dx σ_a^b(x) = ((a+b)/a)² e^{cx}/(e^{cx} + b/a)², evaluated like [`asym_sat`]; equals 1 at 0.
pub fn asym_sat_deriv(lower: f64, upper: f64, x: f64) -> f64 {
    let (a, b) = (lower, upper);
    let c = (a + b) / (a * b);
    let beta = b / a;
    let k = ((a + b) / a).powi(2);
    let cx = c * x;
    if x > 0.0 {
        let f = (-cx).exp();
        k * f / ((1.0 + beta * f) * (1.0 + beta * f))
    } else {
        let e = cx.exp();
        k * e / ((e + beta) * (e + beta))
    }
}

/// Planar smooth saturation σ⊥(k e) = v_s·tanh(k‖e‖/v_s)·e/‖e‖ (0 at e = 0): direction of e,
/// norm < v_s, equal to k·e near 0. `gain` = k > 0, `level` = v_s > 0.
pub fn planar_sat(gain: f64, level: f64, e: &Vector2<f64>) -> Vector2<f64> {
    let rho = e.x.hypot(e.y);
    if rho == 0.0 {
        return Vector2::zeros();
    }
    let x = gain * rho / level;
    if x < 1.0 {
        // k·e·tanh(x)/x: smooth through 0, no division by a tiny ‖e‖.
        e * (gain * tanhc(x))
    } else {
        (e / rho) * (level * x.tanh())
    }
}

/// Jacobian of [`planar_sat`] with respect to e (1/s when e is in m and the output in m/s):
/// k·sech²(x)·u uᵀ + k·(tanh(x)/x)·(I − u uᵀ), x = k‖e‖/v_s, u = e/‖e‖; k·I at e = 0.
pub fn planar_sat_jacobian(gain: f64, level: f64, e: &Vector2<f64>) -> Matrix2<f64> {
    let rho = e.x.hypot(e.y);
    if rho == 0.0 {
        return Matrix2::identity() * gain;
    }
    let u = e / rho;
    let uu = u * u.transpose();
    let x = gain * rho / level;
    uu * (gain * sech2(x)) + (Matrix2::identity() - uu) * (gain * tanhc(x))
}

#[cfg(test)]
mod tests {
    use super::*;

    const HUGE: [f64; 6] = [1e300, -1e300, 1e30, -1e30, f64::MAX, -f64::MAX];

    #[test]
    fn sym_sat_is_bounded_with_unit_slope() {
        // GIVEN v = 1.5 WHEN evaluated THEN slope 1 at 0, bounded by ±v, finite at huge x.
        let v = 1.5;
        assert!((sym_sat(v, 1e-6) / 1e-6 - 1.0).abs() < 1e-9);
        assert_eq!(sym_sat_deriv(v, 0.0), 1.0);
        assert!((sym_sat(v, 50.0) - v).abs() < 1e-12);
        for x in HUGE {
            let s = sym_sat(v, x);
            assert!(s.is_finite() && s.abs() <= v, "{x} -> {s}");
            assert!(sym_sat_deriv(v, x).is_finite());
        }
        assert_eq!(sym_sat(v, 1e300), v);
    }

    #[test]
    fn asym_sat_limits_slope_and_large_arguments() {
        // GIVEN a = 1 (lower), b = 0.3 (upper), the approach's vertical saturation.
        let (a, b) = (1.0, 0.3);
        assert_eq!(asym_sat(a, b, 0.0), 0.0);
        assert!((asym_sat_deriv(a, b, 0.0) - 1.0).abs() < 1e-12);
        let h = 1e-7;
        assert!(((asym_sat(a, b, h) - asym_sat(a, b, -h)) / (2.0 * h) - 1.0).abs() < 1e-7);
        // Limits: → b for x → +∞, → −a for x → −∞, strictly inside for moderate x.
        assert!((asym_sat(a, b, 100.0) - b).abs() < 1e-12);
        assert!((asym_sat(a, b, -100.0) + a).abs() < 1e-12);
        for x in [-5.0, -1.0, -0.1, 0.1, 1.0, 5.0] {
            let s = asym_sat(a, b, x);
            assert!(s > -a && s < b, "{x} -> {s}");
        }
        for x in HUGE {
            let s = asym_sat(a, b, x);
            let d = asym_sat_deriv(a, b, x);
            assert!(s.is_finite() && d.is_finite(), "{x} -> {s}, {d}");
            assert!((-a..=b).contains(&s));
        }
        assert_eq!(asym_sat(a, b, 1e300), b);
        assert_eq!(asym_sat(a, b, -1e300), -a);
        // The textbook formula (overflowing form) agrees where it is safe.
        let c = (a + b) / (a * b);
        for x in [-3.0, -0.4, 0.2, 2.0] {
            let naive = b * ((c * x).exp() - 1.0) / ((c * x).exp() + b / a);
            assert!((asym_sat(a, b, x) - naive).abs() < 1e-14);
        }
        // σ_v^v is the symmetric case.
        for x in [-2.0, 0.3, 4.0] {
            assert!((asym_sat(0.7, 0.7, x) - sym_sat(0.7, x)).abs() < 1e-14);
        }
    }

    #[test]
    fn asym_sat_derivative_matches_finite_differences() {
        for (a, b) in [(1.0, 0.3), (0.3, 1.0), (1.0, 1.0)] {
            for x in [-4.0, -1.0, -0.05, 0.0, 0.02, 0.5, 3.0] {
                let h = 1e-6;
                let fd = (asym_sat(a, b, x + h) - asym_sat(a, b, x - h)) / (2.0 * h);
                assert!(
                    (fd - asym_sat_deriv(a, b, x)).abs() < 1e-7,
                    "a {a} b {b} x {x}"
                );
                let fd = (sym_sat(a, x + h) - sym_sat(a, x - h)) / (2.0 * h);
                assert!((fd - sym_sat_deriv(a, x)).abs() < 1e-7);
            }
        }
    }

    #[test]
    fn planar_sat_direction_bound_and_origin() {
        let (k, v) = (1.4, 1.0);
        assert_eq!(planar_sat(k, v, &Vector2::zeros()), Vector2::zeros());
        let e = Vector2::new(3.0, -4.0);
        let s = planar_sat(k, v, &e);
        assert!(s.norm() < v && (s.norm() - v * (k * 5.0 / v).tanh()).abs() < 1e-12);
        assert!((s.normalize() - e.normalize()).norm() < 1e-12);
        // Linear near 0: k e.
        let small = Vector2::new(1e-9, -2e-9);
        assert!((planar_sat(k, v, &small) - small * k).norm() < 1e-20);
        for x in HUGE {
            for e in [
                Vector2::new(x, 0.0),
                Vector2::new(x, x),
                Vector2::new(-x, 0.5 * x),
            ] {
                let s = planar_sat(k, v, &e);
                let j = planar_sat_jacobian(k, v, &e);
                assert!(
                    s.iter().all(|c| c.is_finite()) && s.norm() <= v + 1e-12,
                    "{e:?}"
                );
                assert!(j.iter().all(|c| c.is_finite()), "{e:?}");
            }
        }
    }

    #[test]
    fn planar_jacobian_matches_finite_differences() {
        let (k, v) = (1.4, 1.0);
        assert_eq!(
            planar_sat_jacobian(k, v, &Vector2::zeros()),
            Matrix2::identity() * k
        );
        let points = [
            Vector2::new(1e-12, 3e-12),
            Vector2::new(1e-5, -2e-5),
            Vector2::new(0.01, 0.004),
            Vector2::new(0.3, -0.2),
            Vector2::new(-1.0, 2.0),
            Vector2::new(5.0, 0.1),
        ];
        for e in points {
            let j = planar_sat_jacobian(k, v, &e);
            let h = 1e-6 * e.norm().max(1e-3);
            for col in 0..2 {
                let mut d = Vector2::zeros();
                d[col] = h;
                let fd = (planar_sat(k, v, &(e + d)) - planar_sat(k, v, &(e - d))) / (2.0 * h);
                assert!(
                    (fd - j.column(col)).norm() < 1e-6,
                    "e {e:?} col {col}: {fd:?} vs {j:?}"
                );
            }
        }
        // Continuous at 0: → k I.
        let j = planar_sat_jacobian(k, v, &Vector2::new(1e-10, -1e-10));
        assert!((j - Matrix2::identity() * k).norm() < 1e-12);
    }
}
