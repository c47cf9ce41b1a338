//! so(3) maps and small numeric helpers.

use crate::{Mat3, Vec3};

/// The hat map S(ω): S(ω) y = ω × y.
pub fn hat(w: &Vec3) -> Mat3 {
    Mat3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The vee map S⁻¹: the vector of a skew-symmetric matrix. Only the skew part of `m` is read
/// (½(m − mᵀ)), so it is also the vee of a nearly skew matrix.
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// True when every component is finite.
pub fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Scales `v` down so that its norm does not exceed `max_norm` (direction kept).
pub fn clamp_norm(v: Vec3, max_norm: f64) -> Vec3 {
    let n = v.norm();
    if n > max_norm && n > 0.0 {
        v * (max_norm / n)
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vee_inverts_hat() {
        let w = Vec3::new(0.3, -1.2, 2.5);
        assert!((vee(&hat(&w)) - w).norm() < 1e-15);
        let y = Vec3::new(-0.7, 0.1, 4.0);
        assert!((hat(&w) * y - w.cross(&y)).norm() < 1e-12);
    }

    #[test]
    fn clamp_norm_keeps_direction() {
        let v = clamp_norm(Vec3::new(3.0, 4.0, 0.0), 1.0);
        assert!((v.norm() - 1.0).abs() < 1e-12);
        assert!((v.x / v.y - 0.75).abs() < 1e-12);
        assert_eq!(clamp_norm(Vec3::new(0.1, 0.0, 0.0), 1.0).x, 0.1);
    }
}

/// Parses `"x,y,z"` (three finite numbers, spaces allowed) into a vector: the form command-line
/// options take vectors in.
pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("wants x,y,z numbers (got {s:?})"))?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(x, y, z)),
        _ => Err(format!("wants exactly 3 finite numbers x,y,z (got {s:?})")),
    }
}

#[cfg(test)]
mod parse_tests {
    use super::*;

    #[test]
    fn vectors_from_the_command_line() {
        assert_eq!(
            parse_vec3("0, -0.3,1e1").unwrap(),
            Vec3::new(0.0, -0.3, 10.0)
        );
        for bad in ["1,2", "1,2,3,4", "a,b,c", "1,nan,2", ""] {
            assert!(parse_vec3(bad).is_err(), "{bad}");
        }
    }
}
