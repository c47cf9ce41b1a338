//! Attitude layer: the planner (paper eq. 10) and the geometric controller (eq. 29).
//!
//! - p3 = u_a/‖u_a‖, p2 = (p3 × h_d)/‖p3 × h_d‖, p1 = p2 × p3, R_p = [p1 p2 p3] (body FLU → ENU),
//! - ω_p = vee(R_pᵀ Ṙ_p) from du_a: dp3 = (I − p3 p3ᵀ) du_a/‖u_a‖, dp2 = (I − p2 p2ᵀ)(dp3 × h_d)
//!   /‖p3 × h_d‖, dp1 = dp2 × p3 + p2 × dp3 (h_d constant),
//! - R_e = R_pᵀ R_f, γ_R = ½ vee(K_R R_e − R_eᵀ K_R), ω_c = −γ_R + R_eᵀ ω_p (body FLU),
//! - shaped feedback (not in the paper): per body axis, γ_R,i is read as a small-angle error
//!   e_i = γ_R,i / κ_i (κ = ½(k_y + k_z), ½(k_x + k_z), ½(k_x + k_y)) and replaced by the rate
//!   that stops within e_i at the autopilot's deceleration α_i ([`shaped_rate`]); linear (= γ_R)
//!   while |e_i| ≤ α_i/κ_i².

use remora_core::math::vee;
use remora_core::{Mat3, Vec3};

/// The horizontal unit heading vector h_d of an ENU yaw (rad, 0 = east, counter-clockwise).
pub fn heading_vector(yaw_enu_rad: f64) -> Vec3 {
    Vec3::new(yaw_enu_rad.cos(), yaw_enu_rad.sin(), 0.0)
}

/// Planned attitude and its angular velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// R_p: planned attitude, body (FLU) → ENU.
    pub rotation: Mat3,
    /// ω_p = vee(R_pᵀ Ṙ_p): planned angular velocity in the planned body frame, rad/s.
    pub rate: Vec3,
}

/// Plans R_p and ω_p from u_a (m/s², ENU), du_a (m/s³) and the heading h_d (unit, horizontal).
/// `None` when u_a is (nearly) zero or p3 is (nearly) parallel to h_d, or on non-finite input.
pub fn plan(u_a: &Vec3, du_a: &Vec3, heading: &Vec3) -> Option<Plan> {
    let n = u_a.norm();
    if !(n.is_finite() && n > 1e-6 && du_a.iter().chain(heading.iter()).all(|c| c.is_finite())) {
        return None;
    }
    let p3 = u_a / n;
    let dp3 = (du_a - p3 * p3.dot(du_a)) / n;
    let q = p3.cross(heading);
    let qn = q.norm();
    if qn < 1e-6 {
        return None;
    }
    let p2 = q / qn;
    let dq = dp3.cross(heading);
    let dp2 = (dq - p2 * p2.dot(&dq)) / qn;
    let p1 = p2.cross(&p3);
    let dp1 = dp2.cross(&p3) + p2.cross(&dp3);
    let r = Mat3::from_columns(&[p1, p2, p3]);
    let r_dot = Mat3::from_columns(&[dp1, dp2, dp3]);
    let rate = vee(&(r.transpose() * r_dot));
    if !rate.iter().all(|c| c.is_finite()) {
        return None;
    }
    Some(Plan { rotation: r, rate })
}

/// γ_R(R_e) = ½ vee(K_R R_e − R_eᵀ K_R), K_R = diag(`k_r`).
pub fn gamma_r(k_r: &Vec3, r_e: &Mat3) -> Vec3 {
    let k = Mat3::from_diagonal(k_r);
    vee(&(k * r_e - r_e.transpose() * k)) * 0.5
}

/// The rate (rad/s) that closes an error `e` (rad) with gain `k` (1/s) and never asks for more
/// than it can stop within the remaining error at deceleration `a` (rad/s²): `k·e` while
/// |e| ≤ a/k², then sign(e)·√(2a(|e| − a/(2k²))) (continuous, with continuous slope). An
/// autopilot that bounds the rate's change at a (rate input shaping) then follows the command
/// without overshooting the attitude.
pub fn shaped_rate(e: f64, k: f64, a: f64) -> f64 {
    let linear = a / (k * k);
    if e.abs() <= linear {
        k * e
    } else {
        e.signum() * (2.0 * a * (e.abs() - 0.5 * linear)).sqrt()
    }
}

/// The geometric law ω_c = −γ̃_R(R_e) + R_eᵀ ω_p with R_e = R_pᵀ R_f and γ̃_R the shaped
/// feedback (module doc; `max_accel` = α per body axis, rad/s²): commanded body rate (FLU),
/// rad/s, before any bound.
pub fn body_rate_command(k_r: &Vec3, max_accel: &Vec3, plan: &Plan, r_f: &Mat3) -> Vec3 {
    let r_e = plan.rotation.transpose() * r_f;
    let g = gamma_r(k_r, &r_e);
    let kappa = Vec3::new(
        0.5 * (k_r.y + k_r.z),
        0.5 * (k_r.x + k_r.z),
        0.5 * (k_r.x + k_r.y),
    );
    let shaped = Vec3::from_fn(|i, _| shaped_rate(g[i] / kappa[i], kappa[i], max_accel[i]));
    -shaped + r_e.transpose() * plan.rate
}

/// Rotation angle of R, rad, in [0, π].
pub fn rotation_angle(r: &Mat3) -> f64 {
    ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::nalgebra::Rotation3;

    fn u_of_t(t: f64) -> (Vec3, Vec3) {
        let u = Vec3::new(
            2.0 * (0.7 * t).sin(),
            -1.5 * (1.3 * t).cos(),
            9.81 + 1.2 * (2.1 * t).sin(),
        );
        let du = Vec3::new(
            1.4 * (0.7 * t).cos(),
            1.95 * (1.3 * t).sin(),
            2.52 * (2.1 * t).cos(),
        );
        (u, du)
    }

    #[test]
    fn planner_is_a_rotation_with_p3_along_u_a_and_heading() {
        let h = heading_vector(0.7);
        for t in [0.0, 0.4, 1.7, 3.3] {
            let (u, du) = u_of_t(t);
            let p = plan(&u, &du, &h).unwrap();
            let r = p.rotation;
            assert!((r.transpose() * r - Mat3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            assert!((r.column(2) - u.normalize()).norm() < 1e-12);
            // Body x lies in the vertical plane of h_d, pointing along it.
            assert!(r.column(1).dot(&h).abs() < 1e-12);
            assert!(r.column(0).dot(&h) > 0.0);
        }
        // Hover, heading east: identity.
        let p = plan(
            &Vec3::new(0.0, 0.0, 9.81),
            &Vec3::zeros(),
            &heading_vector(0.0),
        )
        .unwrap();
        assert!((p.rotation - Mat3::identity()).norm() < 1e-15);
        assert!(plan(&Vec3::zeros(), &Vec3::zeros(), &heading_vector(0.0)).is_none());
    }

    #[test]
    fn planned_rate_matches_finite_differences_of_r_p() {
        // GIVEN a smooth u_a(t) WHEN ω_p is computed from du_a THEN it equals
        // vee(R_pᵀ (R_p(t+h) − R_p(t−h))/2h).
        let hd = heading_vector(-1.1);
        for k in 0..50 {
            let t = 0.13 * k as f64;
            let (u, du) = u_of_t(t);
            let p = plan(&u, &du, &hd).unwrap();
            let h = 1e-5;
            let rp = plan(&u_of_t(t + h).0, &Vec3::zeros(), &hd)
                .unwrap()
                .rotation;
            let rm = plan(&u_of_t(t - h).0, &Vec3::zeros(), &hd)
                .unwrap()
                .rotation;
            let fd = vee(&(p.rotation.transpose() * (rp - rm) / (2.0 * h)));
            assert!((fd - p.rate).norm() < 1e-7, "t {t}: {fd:?} vs {:?}", p.rate);
            assert!(p.rate.norm() > 1e-3 || k == 0);
        }
    }

    /// The default α (ControlParams::default().max_angular_accel_rad_s2) and "no shaping".
    const ALPHA: Vec3 = Vec3::new(10.0, 10.0, 4.0);
    const UNSHAPED: Vec3 = Vec3::new(1e12, 1e12, 1e12);

    fn converges(k_r: &Vec3, alpha: &Vec3, r0: Mat3, max_rate: Option<f64>) -> f64 {
        let target = Plan {
            rotation: *Rotation3::from_euler_angles(0.1, -0.2, 0.8).matrix(),
            rate: Vec3::zeros(),
        };
        let mut r_f = target.rotation * r0;
        let dt = 0.005;
        for _ in 0..(12.0 / dt) as usize {
            let mut w = body_rate_command(k_r, alpha, &target, &r_f);
            if let Some(m) = max_rate {
                w = remora_core::math::clamp_norm(w, m);
            }
            // Ṙ = R S(ω), exact over the step.
            r_f *= Rotation3::from_scaled_axis(w * dt).matrix();
        }
        rotation_angle(&(target.rotation.transpose() * r_f))
    }

    #[test]
    fn attitude_controller_converges_from_a_grid_short_of_180_degrees() {
        // GIVEN the paper's K_R and initial attitude errors about 26 axes, up to 170°.
        let k_r = Vec3::new(2.8, 2.8, 17.2);
        let mut n = 0;
        for ix in -1..=1 {
            for iy in -1..=1 {
                for iz in -1..=1 {
                    if (ix, iy, iz) == (0, 0, 0) {
                        continue;
                    }
                    let axis = Vec3::new(ix as f64, iy as f64, iz as f64).normalize();
                    for angle in [0.3, 1.2, 2.2, 2.97] {
                        let r0 = *Rotation3::from_scaled_axis(axis * angle).matrix();
                        for alpha in [UNSHAPED, ALPHA] {
                            let err = converges(&k_r, &alpha, r0, None);
                            assert!(err < 1e-4, "axis {axis:?} angle {angle} α {alpha:?}: {err}");
                            let err = converges(&k_r, &alpha, r0, Some(6.0));
                            assert!(err < 1e-4, "bounded, axis {axis:?} angle {angle}: {err}");
                        }
                        n += 1;
                    }
                }
            }
        }
        assert_eq!(n, 104);
    }

    #[test]
    fn tracks_a_rotating_plan_with_the_feed_forward() {
        // GIVEN R_p(t) = exp(S(ω t)) R0 with constant body rate ω_p, and R_f = R_p initially
        // THEN ω_c = ω_p keeps R_e = I (the feed-forward term R_eᵀ ω_p).
        let k_r = Vec3::new(2.8, 2.8, 17.2);
        let w_p = Vec3::new(0.3, -0.2, 0.5);
        let r0 = *Rotation3::from_euler_angles(0.2, 0.1, -0.4).matrix();
        let mut r_f = r0;
        let dt = 0.001;
        for k in 0..5000 {
            let r_p = r0 * Rotation3::from_scaled_axis(w_p * (k as f64 * dt)).matrix();
            let p = Plan {
                rotation: r_p,
                rate: w_p,
            };
            let w = body_rate_command(&k_r, &ALPHA, &p, &r_f);
            r_f *= Rotation3::from_scaled_axis(w * dt).matrix();
        }
        let r_p = r0 * Rotation3::from_scaled_axis(w_p * 5.0).matrix();
        assert!(rotation_angle(&(r_p.transpose() * r_f)) < 1e-6);
    }

    #[test]
    fn shaped_rate_is_linear_then_a_square_root_with_continuous_slope() {
        let (k, a) = (10.0, 10.0);
        assert_eq!(shaped_rate(0.05, k, a), 0.5);
        assert_eq!(shaped_rate(-0.1, k, a), -1.0);
        // Beyond a/k² = 0.1 rad: the rate that stops in the remaining error at deceleration a.
        let e = 0.6;
        let w = shaped_rate(e, k, a);
        assert!((w - (2.0 * a * (e - 0.05_f64)).sqrt()).abs() < 1e-12 && w < k * e);
        assert_eq!(shaped_rate(-e, k, a), -w);
        let h = 1e-7;
        let slope = (shaped_rate(0.1 + h, k, a) - shaped_rate(0.1 - h, k, a)) / (2.0 * h);
        assert!((slope - k).abs() < 1e-4, "{slope}");
    }

    /// Roll error left after a 0.6 rad step, flown through an autopilot that bounds the rate's
    /// change at 19.2 rad/s² (ArduCopter's ATC_ACCEL_R_MAX) and answers 25 ms late: the largest
    /// overshoot past the plan, rad.
    fn overshoot_through_rate_shaping(alpha: &Vec3) -> f64 {
        let k_r = Vec3::new(2.8, 2.8, 17.2);
        let target = Plan {
            rotation: Mat3::identity(),
            rate: Vec3::zeros(),
        };
        let dt = 0.0025;
        let delay = 10; // steps: 25 ms
        let mut sent = std::collections::VecDeque::from(vec![Vec3::zeros(); delay]);
        let (mut roll, mut rate, mut overshoot) = (-0.6_f64, 0.0_f64, 0.0_f64);
        for _ in 0..(4.0 / dt) as usize {
            let r_f = *Rotation3::from_euler_angles(roll, 0.0, 0.0).matrix();
            sent.push_back(body_rate_command(&k_r, alpha, &target, &r_f));
            let cmd = sent.pop_front().unwrap().x;
            rate += (cmd - rate).clamp(-19.2 * dt, 19.2 * dt);
            roll += rate * dt;
            overshoot = overshoot.max(roll);
        }
        overshoot
    }

    #[test]
    fn shaped_feedback_does_not_overshoot_an_autopilot_that_bounds_angular_acceleration() {
        // GIVEN the paper's K_R (small-angle roll gain 10 rad/s/rad) WHEN the autopilot bounds
        // the rate's change at 19.2 rad/s² THEN the unshaped law overshoots a 0.6 rad step by
        // more than 0.03 rad (measured 0.048) and the shaped one (α = 10 rad/s²) by less than
        // 0.003 rad (measured 0).
        let unshaped = overshoot_through_rate_shaping(&UNSHAPED);
        let shaped = overshoot_through_rate_shaping(&ALPHA);
        assert!(unshaped > 0.03, "unshaped overshoot {unshaped}");
        assert!(shaped < 0.003, "shaped overshoot {shaped}");
    }
}
