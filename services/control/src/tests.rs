//! Closed-loop tests of the velocity layer and of the whole controller.

use super::*;
use crate::velocity::{AccelLimits, proj};
use remora_core::nalgebra::Rotation3;
use remora_guidance::{Guidance, GuidanceParams, Mode, gamma};

const G: f64 = GRAVITY_M_S2;

fn e3() -> Vec3 {
    Vec3::new(0.0, 0.0, 1.0)
}

/// The synchronize reference at height h_s above a deck at x_t moving at v_t.
fn sync_reference(gp: &GuidanceParams, e_p: &Vec3, v_t: &Vec3, h_s: f64) -> VelocityReference {
    let (g, j) = gamma(gp, Mode::Synchronize, h_s, e_p);
    VelocityReference {
        velocity_cmd_enu: v_t - g,
        gamma_enu: g,
        gamma_jacobian: j,
        carrier_velocity_enu: *v_t,
        mode: Mode::Synchronize,
    }
}

struct Run {
    /// e_p − (0, 0, h_s) at the end, m.
    final_offset: Vec3,
    final_e_v: Vec3,
    final_a_d: Vec3,
    /// max ‖e_v‖ over the last 5 s.
    tail_max_e_v: f64,
    /// max |â_d component| over the run.
    max_a_d: f64,
}

/// Point mass v̇ = u_a − g e3 + d (perfect attitude), Carrier on a line at constant velocity,
/// the velocity law fed by the synchronize reference at h_s = 1.5 m.
fn point_mass_run(law: &mut AdaptiveVelocity, d: Vec3, secs: f64) -> Run {
    let gp = GuidanceParams::default();
    let dt = 0.005;
    let v_t = Vec3::new(0.3, -0.2, 0.0);
    let mut x_t = Vec3::new(0.0, 0.0, 1.0);
    let mut x = Vec3::new(0.8, -0.5, 3.2);
    let mut v = Vec3::new(0.0, 0.5, 0.0);
    let n = (secs / dt) as usize;
    let mut tail_max_e_v: f64 = 0.0;
    let mut max_a_d: f64 = 0.0;
    let mut last = None;
    for k in 0..n {
        let e_p = x - x_t;
        let r = sync_reference(&gp, &e_p, &v_t, 1.5);
        let out = law.step(&v, &r, dt).expect("finite");
        if (n - k) as f64 * dt <= 5.0 {
            tail_max_e_v = tail_max_e_v.max(out.velocity_error_enu.norm());
        }
        max_a_d = max_a_d.max(law.disturbance_estimate().amax());
        v += (out.accel_cmd_enu - e3() * G + d) * dt;
        x += v * dt;
        x_t += v_t * dt;
        last = Some((e_p, out));
    }
    let (e_p, out) = last.unwrap();
    Run {
        final_offset: e_p - Vec3::new(0.0, 0.0, 1.5),
        final_e_v: out.velocity_error_enu,
        final_a_d: law.disturbance_estimate(),
        tail_max_e_v,
        max_a_d,
    }
}

#[test]
fn constant_wind_is_rejected_exactly_by_the_adaptive_law() {
    // GIVEN a constant disturbance acceleration (wind) within a_M (Remark 4).
    let d = Vec3::new(1.2, -0.8, 0.6);
    let mut law = AdaptiveVelocity::new(&ControlParams::default());
    let run = point_mass_run(&mut law, d, 40.0);
    // THEN â_d → d, e_v → 0 and the Follower sits exactly h_s above the moving deck.
    assert!((run.final_a_d - d).norm() < 1e-4, "{:?}", run.final_a_d);
    assert!(run.final_e_v.norm() < 1e-5, "{:?}", run.final_e_v);
    assert!(run.final_offset.norm() < 1e-4, "{:?}", run.final_offset);
}

#[test]
fn without_adaptation_a_steady_error_remains() {
    // GIVEN the same wind and Γ_d = 0 (no adaptation).
    let d = Vec3::new(1.2, -0.8, 0.6);
    let p = ControlParams {
        gamma_d: 0.0,
        ..ControlParams::default()
    };
    let mut law = AdaptiveVelocity::new(&p);
    let run = point_mass_run(&mut law, d, 40.0);
    // THEN γ_v(e_v) = d in steady state: e_v ≈ d/K_v, and the position is offset.
    assert!(run.final_a_d.norm() == 0.0);
    assert!((run.final_e_v.x - 0.4).abs() < 0.05, "{:?}", run.final_e_v);
    assert!(run.final_e_v.norm() > 0.4, "{:?}", run.final_e_v);
    assert!(run.final_offset.norm() > 0.2, "{:?}", run.final_offset);
}

#[test]
fn the_sign_corrected_law_converges_where_the_printed_one_does_not() {
    let d = Vec3::new(0.5, 0.3, -0.2);
    let mut corrected = AdaptiveVelocity::new(&ControlParams::default());
    let run = point_mass_run(&mut corrected, d, 40.0);
    assert!(run.tail_max_e_v < 1e-4 && run.final_offset.norm() < 1e-4);
    // The paper's printed eq. 23: + γ_v(e_v).
    let mut printed = AdaptiveVelocity::new(&ControlParams::default());
    printed.gamma_v_sign = 1.0;
    let run = point_mass_run(&mut printed, d, 40.0);
    assert!(run.tail_max_e_v > 1.0, "{}", run.tail_max_e_v);
    assert!(run.final_offset.norm() > 10.0, "{:?}", run.final_offset);
}

#[test]
fn projection_keeps_the_estimate_bounded_under_persistent_push() {
    let p = ControlParams::default();
    let bound = p.a_max + p.proj_eps;
    // The operator alone: θ̇ = proj(θ, y) with a steady outward push, no clamp.
    for y in [15.0, -15.0, 40.0] {
        let mut th = 0.0;
        for _ in 0..20_000 {
            th += 0.005 * proj(th, y, p.a_max, p.proj_eps);
            assert!(th.abs() <= bound + 1e-9, "{th}");
        }
        assert!(th.abs() > p.a_max, "the push reaches the band: {th}");
    }
    // Inside the bound or pushing inwards: unchanged.
    assert_eq!(proj(1.0, 5.0, p.a_max, p.proj_eps), 5.0);
    assert_eq!(proj(2.7, -5.0, p.a_max, p.proj_eps), -5.0);
    assert_eq!(proj(-2.7, 5.0, p.a_max, p.proj_eps), 5.0);
    assert!(proj(bound, 5.0, p.a_max, p.proj_eps).abs() < 1e-12);
    // The whole law under a disturbance far beyond a_M, for a minute.
    let mut law = AdaptiveVelocity::new(&p);
    let run = point_mass_run(&mut law, Vec3::new(8.0, -8.0, 6.0), 60.0);
    assert!(run.max_a_d <= bound + 1e-12, "{}", run.max_a_d);
    assert!(run.max_a_d > p.a_max);
}

#[test]
fn analytic_du_a_matches_a_finite_difference_on_a_smooth_closed_loop() {
    // GIVEN a point mass under the adaptive law, a Carrier on a circle (its acceleration is part
    // of the disturbance a_d), a slowly varying wind, guidance evaluated at every step, with the
    // paper's guidance gains (k3 = 1) for which the transient bound below was set: the default
    // k3 = 2 steepens the first second's descent command, and with it the unknown-wind error.
    let gp = GuidanceParams::paper();
    let mut law = AdaptiveVelocity::new(&ControlParams::default());
    let dt = 1e-3;
    let w = 0.4;
    let carrier = |t: f64| {
        (
            Vec3::new((w * t).cos(), (w * t).sin(), 1.0),
            Vec3::new(-w * (w * t).sin(), w * (w * t).cos(), 0.0),
        )
    };
    let wind = |t: f64| Vec3::new(0.8 + 0.3 * (0.5 * t).sin(), -0.4, 0.2 * (0.3 * t).cos());
    let mut x = Vec3::new(0.0, 0.75, 2.5);
    let mut v = Vec3::zeros();
    let mut u_hist = Vec::new();
    let mut du_hist = Vec::new();
    for k in 0..(12.0 / dt) as usize {
        let t = k as f64 * dt;
        let (x_t, v_t) = carrier(t);
        let r = sync_reference(&gp, &(x - x_t), &v_t, 1.5);
        let out = law.step(&v, &r, dt).unwrap();
        assert!(!out.limited);
        u_hist.push(out.accel_cmd_enu);
        du_hist.push(out.accel_cmd_rate_enu);
        v += (out.accel_cmd_enu - e3() * G + wind(t)) * dt;
        x += v * dt;
    }
    // THEN du_a agrees with the central difference of u_a along the run: closely once the
    // observer has converged (t ≥ 3 s; what is left is J̇, neglected, and the drift of a_d),
    // loosely during the first transient, where the unknown wind (ã_d = −0.8 m/s² at t = 0) is
    // an error of ė_v that no estimate from the model can know.
    let split = (3.0 / dt) as usize;
    let (mut fd_late, mut err_late, mut fd_all, mut err_all) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 1..u_hist.len() - 1 {
        let fd = (u_hist[k + 1] - u_hist[k - 1]) / (2.0 * dt);
        let err = (fd - du_hist[k]).norm();
        fd_all = fd_all.max(fd.norm());
        err_all = err_all.max(err);
        if k >= split {
            fd_late = fd_late.max(fd.norm());
            err_late = err_late.max(err);
        }
    }
    assert!(
        fd_all > 5.0 && fd_late > 0.1,
        "the run must exercise du_a: {fd_all} {fd_late}"
    );
    assert!(
        err_late < 0.05 * fd_late,
        "converged: error {err_late} vs scale {fd_late}"
    );
    assert!(
        err_all < 0.3 * fd_all,
        "transient: error {err_all} vs scale {fd_all}"
    );
}

#[test]
fn analytic_du_a_is_exact_when_the_model_is() {
    // GIVEN no disturbance, â_d frozen at its true value 0 (Γ_d = 0), ê_v = e_v initially: the
    // observer then equals the loop, and du_a differs from the difference of u_a only by J̇.
    // A steady Carrier velocity and a planar error in the linear region of σ⊥ make J constant.
    let gp = GuidanceParams::default();
    let p = ControlParams {
        gamma_d: 0.0,
        ..ControlParams::default()
    };
    let mut law = AdaptiveVelocity::new(&p);
    let dt = 1e-3;
    let v_t = Vec3::new(0.4, 0.0, 0.0);
    let (mut x, mut v) = (Vec3::new(0.01, -0.02, 1.5), Vec3::new(0.3, 0.6, -0.2));
    let mut u_hist = Vec::new();
    let mut du_hist = Vec::new();
    for k in 0..2000 {
        let x_t = v_t * (k as f64 * dt);
        let e_p = x - x_t;
        let (g, _) = gamma(&gp, Mode::Synchronize, 1.5, &e_p);
        // J of the linearised law (constant), γ consistent with it.
        let j = Mat3::from_diagonal(&Vec3::new(1.4, 1.4, 1.0));
        let lin = j * (e_p - Vec3::new(0.0, 0.0, 1.5));
        assert!((lin - g).norm() < 0.05);
        let r = VelocityReference {
            velocity_cmd_enu: v_t - lin,
            gamma_enu: lin,
            gamma_jacobian: j,
            carrier_velocity_enu: v_t,
            mode: Mode::Synchronize,
        };
        let out = law.step(&v, &r, dt).unwrap();
        u_hist.push(out.accel_cmd_enu);
        du_hist.push(out.accel_cmd_rate_enu);
        v += (out.accel_cmd_enu - e3() * G) * dt;
        x += v * dt;
    }
    let mut fd_max = 0.0f64;
    for k in 1..u_hist.len() - 1 {
        let fd = (u_hist[k + 1] - u_hist[k - 1]) / (2.0 * dt);
        fd_max = fd_max.max(fd.norm());
        assert!(
            (fd - du_hist[k]).norm() < 2e-2 * fd.norm().max(0.1),
            "k {k}: {fd:?} vs {:?}",
            du_hist[k]
        );
    }
    assert!(fd_max > 2.0, "{fd_max}");
}

#[test]
fn observer_is_shifted_by_the_reference_jump_at_a_mode_switch() {
    let v = Vec3::new(0.1, 0.0, -0.1);
    let mut r = VelocityReference::hover();
    let dt = 0.005;
    let mut with = AdaptiveVelocity::new(&ControlParams::default());
    let mut without = AdaptiveVelocity::new(&ControlParams {
        shift_observer_on_mode_switch: false,
        ..ControlParams::default()
    });
    for law in [&mut with, &mut without] {
        law.step(&v, &r, dt).unwrap();
    }
    // The approach command steps u_v3 from 0 to −0.3 m/s.
    r.mode = Mode::Approach;
    r.velocity_cmd_enu = Vec3::new(0.0, 0.0, -0.3);
    let (a, b) = (with.observer_state(), without.observer_state());
    assert_eq!(a, b);
    with.step(&v, &r, dt).unwrap();
    without.step(&v, &r, dt).unwrap();
    let l = ControlParams::default().l_obs;
    let expected = -r.velocity_cmd_enu * (1.0 - l * dt);
    assert!((with.observer_state() - without.observer_state() - expected).norm() < 1e-12);
    // No mode change, same jump: no shift.
    r.velocity_cmd_enu = Vec3::zeros();
    let mut c = with.clone();
    let mut d = with.clone();
    d.shift_on_switch = false;
    c.step(&v, &r, dt).unwrap();
    d.step(&v, &r, dt).unwrap();
    assert_eq!(c.observer_state(), d.observer_state());
}

#[test]
fn reset_is_the_safe_state() {
    let mut law = AdaptiveVelocity::new(&ControlParams::default());
    point_mass_run(&mut law, Vec3::new(1.0, 0.0, 0.0), 5.0);
    assert!(law.disturbance_estimate().norm() > 0.5);
    law.reset();
    assert_eq!(law.disturbance_estimate(), Vec3::zeros());
    let v = Vec3::new(0.2, -0.1, 0.3);
    let r = VelocityReference {
        velocity_cmd_enu: Vec3::new(0.0, 0.1, 0.0),
        ..VelocityReference::hover()
    };
    law.step(&v, &r, 0.0).unwrap();
    assert_eq!(law.observer_state(), v - r.velocity_cmd_enu);
    // Warm start is clamped to a_M.
    law.set_disturbance_estimate(Vec3::new(9.0, -1.0, f64::NAN));
    assert_eq!(law.disturbance_estimate(), Vec3::new(2.5, -1.0, 0.0));
}

#[test]
fn pid_baseline_tracks_and_its_integral_is_bounded() {
    // GIVEN the PID on the point mass with a constant wind (a PI rejects it, more slowly).
    let p = ControlParams {
        velocity_controller: VelocityController::Pid,
        ..ControlParams::default()
    };
    let mut pid = PidVelocity::new(&p);
    let gp = GuidanceParams::default();
    let d = Vec3::new(1.0, -0.5, 0.4);
    let (mut x, mut v) = (Vec3::new(0.5, 0.5, 2.5), Vec3::zeros());
    let dt = 0.005;
    let mut last = Vec3::zeros();
    for _ in 0..(60.0 / dt) as usize {
        let r = sync_reference(&gp, &x, &Vec3::zeros(), 1.5);
        let out = pid.step(&v, &r, dt).unwrap();
        assert!(pid.integral_term().amax() <= p.pid_integral_limit_m_s2);
        v += (out.accel_cmd_enu - e3() * G + d) * dt;
        x += v * dt;
        last = out.velocity_error_enu;
    }
    assert!(last.norm() < 1e-3, "{last:?}");
    assert!((x - Vec3::new(0.0, 0.0, 1.5)).norm() < 1e-2, "{x:?}");
    assert!(
        (pid.integral_term() + d).norm() < 1e-2,
        "{:?}",
        pid.integral_term()
    );
    // A wind beyond the integral limit saturates the integral at the limit, never beyond.
    let mut pid = PidVelocity::new(&p);
    let r = VelocityReference::hover();
    for _ in 0..10_000 {
        pid.step(&Vec3::new(0.5, 0.0, 0.0), &r, dt).unwrap();
    }
    assert!((pid.integral_term().x + p.pid_integral_limit_m_s2).abs() < 1e-12);
    // While the tilt bound is active in the direction of the error, it does not integrate.
    let mut pid = PidVelocity::new(&p);
    for _ in 0..1000 {
        let out = pid.step(&Vec3::new(3.0, 0.0, 0.0), &r, dt).unwrap();
        assert!(out.limited);
    }
    assert_eq!(pid.integral_term().x, 0.0);
}

#[test]
fn accel_bounds_tilt_and_thrust() {
    let p = ControlParams::default();
    let lim = AccelLimits::from_params(&p);
    for u in [
        Vec3::new(30.0, -20.0, 9.81),
        Vec3::new(0.0, 0.0, -50.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 100.0),
        Vec3::new(1e300, -1e300, 1e300),
        Vec3::new(-1e300, 0.0, -1e300),
    ] {
        let (b, limited) = lim.apply(&u);
        assert!(limited);
        let n = b.norm();
        assert!(
            n >= p.thrust_min_m_s2 - 1e-12 && n <= p.thrust_max_m_s2 + 1e-12,
            "{u:?} {b:?}"
        );
        let tilt = (b.z / n).acos();
        assert!(tilt <= p.max_tilt_rad + 1e-12, "{u:?} tilt {tilt}");
    }
    let u = Vec3::new(1.0, -0.5, 9.0);
    assert_eq!(lim.apply(&u), (u, false));
    // The rate of the bound map along a path agrees with a difference along that path.
    let path = |t: f64| Vec3::new(12.0 + 3.0 * t, -4.0 * t, 9.0 + t);
    let dpath = Vec3::new(3.0, -4.0, 1.0);
    let h = 1e-6;
    let fd = (lim.apply(&path(0.3 + h)).0 - lim.apply(&path(0.3 - h)).0) / (2.0 * h);
    assert!((lim.apply_rate(&path(0.3), &dpath) - fd).norm() < 1e-5);
}

fn inputs(v: Vec3, q: Quat, r: VelocityReference) -> ControllerInputs {
    ControllerInputs {
        follower_velocity_enu: v,
        follower_attitude: q,
        reference: r,
        heading_enu_rad: 0.3,
    }
}

fn assert_safe(out: &RateThrust, p: &ControlParams) {
    assert!(out.body_rate_flu_rad_s.iter().all(|c| c.is_finite()));
    assert!(out.body_rate_flu_rad_s.norm() <= p.max_body_rate_rad_s + 1e-12);
    assert!(out.thrust_specific_m_s2.is_finite() && out.thrust_n.is_finite());
    assert!(out.thrust_specific_m_s2 >= p.thrust_min_m_s2 - 1e-12);
    assert!(out.thrust_specific_m_s2 <= p.thrust_max_m_s2 + 1e-12);
}

#[test]
fn non_finite_inputs_never_give_non_finite_outputs_and_keep_the_state() {
    for kind in [VelocityController::Adaptive, VelocityController::Pid] {
        let p = ControlParams {
            velocity_controller: kind,
            ..ControlParams::default()
        };
        let mut c = Controller::new(p.clone());
        let good = inputs(
            Vec3::new(0.3, -0.2, 0.1),
            Quat::from_euler_angles(0.1, -0.05, 0.4),
            VelocityReference::hover(),
        );
        c.step(&good, 0.005);
        let nan = f64::NAN;
        let mut bad = Vec::new();
        let mut i = good;
        i.follower_velocity_enu.y = nan;
        bad.push((i, 0.005));
        let mut i = good;
        i.follower_attitude =
            Quat::new_unchecked(remora_core::nalgebra::Quaternion::new(nan, 0.0, 0.0, 1.0));
        bad.push((i, 0.005));
        let mut i = good;
        i.reference.gamma_jacobian[(1, 2)] = f64::INFINITY;
        bad.push((i, 0.005));
        let mut i = good;
        i.reference.carrier_velocity_enu.z = nan;
        bad.push((i, 0.005));
        let mut i = good;
        i.heading_enu_rad = nan;
        bad.push((i, 0.005));
        bad.push((good, nan));
        bad.push((good, -0.01));
        bad.push((good, f64::INFINITY));
        let mut i = good;
        i.follower_velocity_enu.x = 1e308;
        i.reference.carrier_velocity_enu.x = -1e308; // v_f − v_t overflows
        bad.push((i, 0.005));
        let reference_next = {
            let mut r = c.clone();
            r.step(&good, 0.005)
        };
        for (i, dt) in bad {
            let out = c.step(&i, dt);
            assert_eq!(out.status, CommandStatus::Neutral, "{kind:?} {i:?} {dt}");
            assert_safe(&out, &p);
        }
        // State untouched: the next good step is what it would have been.
        assert_eq!(c.step(&good, 0.005), reference_next);
        // Huge but finite inputs: bounded, finite, not neutral.
        let mut i = good;
        i.follower_velocity_enu = Vec3::new(1e300, -1e300, 1e300);
        i.reference.gamma_jacobian = Mat3::from_diagonal(&Vec3::new(1.4, 1.4, 1.0));
        for _ in 0..10 {
            let out = c.step(&i, 0.005);
            assert_safe(&out, &p);
            assert_eq!(out.status, CommandStatus::Limited);
        }
        // Overflowing intermediate results (J (v_f − v_t) = ∞): neutral, still finite.
        i.reference.gamma_jacobian = Mat3::identity() * 1e300;
        assert_safe(&c.step(&i, 0.005), &p);
    }
}

/// Point mass with attitude: v̇ = ‖u_a‖ R_f e3 − g e3 + d, Ṙ_f = R_f S(ω) (ideal rate loop).
fn full_landing(kind: VelocityController, r_m: f64, r_t: f64, wind: Vec3) -> (Mode, f64, u32, f64) {
    let gp = GuidanceParams {
        r_m,
        r_t,
        ..GuidanceParams::default()
    };
    let cp = ControlParams {
        velocity_controller: kind,
        ..ControlParams::default()
    };
    let mut guidance = Guidance::new(gp.clone());
    let mut control = Controller::new(cp.clone());
    let dt = 0.004; // control at 250 Hz, guidance at 50 Hz
    let (mut x, mut v) = (Vec3::new(0.0, 0.75, 2.5), Vec3::zeros());
    let mut r_f = Mat3::identity();
    let carrier = |t: f64| (Vec3::new(0.4 * t, 1.0, 1.0), Vec3::new(0.4, 0.0, 0.0));
    let mut g_out = None;
    let mut max_rate: f64 = 0.0;
    for k in 0..(30.0 / dt) as usize {
        let t = k as f64 * dt;
        let (x_t, v_t) = carrier(t);
        if k % 5 == 0 {
            g_out = Some(guidance.update(x, x_t, v_t));
        }
        let g = g_out.unwrap();
        if g.mode == Mode::Land {
            return (g.mode, t, g.mode_switches, max_rate);
        }
        let q = Quat::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r_f));
        let i = ControllerInputs {
            follower_velocity_enu: v,
            follower_attitude: q,
            reference: VelocityReference::from(&g),
            heading_enu_rad: g.heading_enu_rad,
        };
        let out = control.step(&i, dt);
        assert_ne!(out.status, CommandStatus::Neutral);
        assert_safe(&out, &cp);
        max_rate = max_rate.max(out.body_rate_flu_rad_s.norm());
        let a = r_f * e3() * out.thrust_specific_m_s2 - e3() * G + wind;
        v += a * dt;
        x += v * dt;
        r_f *= Rotation3::from_scaled_axis(out.body_rate_flu_rad_s * dt).matrix();
    }
    (guidance.mode(), 30.0, guidance.mode_switches(), max_rate)
}

#[test]
fn the_whole_cascade_lands_on_a_moving_deck_in_wind() {
    // GIVEN the paper's start (Carrier 0.25 m beside the Follower's vertical, 1.5 m below),
    // a deck moving at 0.4 m/s, a steady wind.
    let wind = Vec3::new(0.8, -0.5, 0.0);
    let (mode, t, switches, max_rate) =
        full_landing(VelocityController::Adaptive, 0.01, 0.015, wind);
    assert_eq!(mode, Mode::Land, "t {t} switches {switches}");
    assert!(t < 15.0 && max_rate < 6.0, "t {t} max rate {max_rate}");
    let (mode, t, switches, _) = full_landing(VelocityController::Pid, 0.05, 0.08, wind);
    assert_eq!(mode, Mode::Land, "pid: t {t} switches {switches}");
}
