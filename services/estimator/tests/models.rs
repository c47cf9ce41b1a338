//! Every motion model of [`CarrierFilter`] on every design motion: exact on its own, converging
//! from a wrong start, rejecting outliers, and how it does on the others' motions; the IMM's
//! mode probabilities.
//!
//! The Follower hovers, tilted and yawed, 2 m above the Carrier's path and moves with it (a
//! constant offset plus a slow drift), sampled at 200 Hz; the camera measures at 30 Hz with
//! 50 ms latency.

use remora_core::{Quat, Vec3};
use remora_estimator::{
    CarrierEstimate, CarrierFilter, EstimatorParams, EstimatorStatus, FollowerSample,
    MarkerObservation, ModelKind, Rejection,
};

use remora_testkit::Rng;

/// The design motions: position and velocity of the Carrier at t (ENU).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    /// Constant velocity (the CV model's).
    Line,
    /// Constant acceleration from rest (the CA model's).
    Accelerating,
    /// Circle r = 1 m at 0.5 rad/s, climbing at 0.05 m/s (the CT model's).
    Circle,
    /// A straight line with a surging speed 0.5 + 0.3 sin 2t m/s: speed changes without a turn,
    /// the IMM's CV mode (the larger acceleration noise).
    Surging,
}

impl Motion {
    fn at(self, t: f64) -> (Vec3, Vec3) {
        match self {
            Motion::Line => {
                let v = Vec3::new(0.8, -0.3, 0.02);
                (Vec3::new(0.0, 0.0, 1.0) + v * t, v)
            }
            Motion::Accelerating => {
                let (v0, a) = (Vec3::new(0.2, 0.0, 0.0), Vec3::new(0.15, 0.08, 0.0));
                (
                    Vec3::new(0.0, 0.0, 1.0) + v0 * t + a * (0.5 * t * t),
                    v0 + a * t,
                )
            }
            Motion::Circle => {
                let (r, w) = (1.0, 0.5);
                (
                    Vec3::new(r * (w * t).cos(), r * (w * t).sin(), 1.0 + 0.05 * t),
                    Vec3::new(-r * w * (w * t).sin(), r * w * (w * t).cos(), 0.05),
                )
            }
            Motion::Surging => {
                let d = Vec3::new(0.8, 0.6, 0.0);
                let s = 0.5 * t + 0.15 * (1.0 - (2.0 * t).cos());
                let v = 0.5 + 0.3 * (2.0 * t).sin();
                (Vec3::new(0.0, 0.0, 1.0) + d * s, d * v)
            }
        }
    }
}

/// The Follower: 2 m above the Carrier, 0.2 m aside, moving with it linearly between 5 ms
/// samples (so the history interpolates it exactly enough), tilted and yawed.
fn follower_at(motion: Motion, t: f64) -> FollowerSample {
    let (p, v) = motion.at(t);
    FollowerSample {
        t_s: t,
        position_enu_m: p + Vec3::new(0.2, -0.1, 2.0),
        velocity_enu_m_s: v,
        attitude: Quat::from_euler_angles(0.06, -0.04, 0.3 + 0.1 * t),
    }
}

fn params(model: ModelKind) -> EstimatorParams {
    EstimatorParams {
        model,
        ..EstimatorParams::paper()
    }
}

/// What a run gives.
struct Run {
    /// RMS position and velocity error over the second half (m, m/s).
    rms_p: f64,
    rms_v: f64,
    /// The last estimate and the filter.
    last: CarrierEstimate,
    filter: CarrierFilter,
    /// Rejections of corrupted measurements that were not gated out.
    outliers_fused: usize,
}

/// `duration_s` of 200 Hz Follower states and 30 Hz measurements (50 ms latency) of `motion`,
/// noise σ `noise_m` per camera axis; measurement k is displaced by `outlier(k)` (m, camera).
fn run(
    model: ModelKind,
    motion: Motion,
    duration_s: f64,
    noise_m: f64,
    seed: u64,
    outlier: impl Fn(usize) -> Option<Vec3>,
) -> Run {
    let mut f = CarrierFilter::new(params(model)).unwrap();
    let mut rng = Rng(seed);
    let capture = |k: usize| 0.0123 + k as f64 / 30.0;
    let (mut k, mut i) = (0, 0);
    let (mut n, mut sp, mut sv) = (0.0, 0.0, 0.0);
    let mut outliers_fused = 0;
    let mut last = f.estimate_at(0.0);
    loop {
        let now = i as f64 * 0.005;
        if now > duration_s {
            break;
        }
        f.push_follower(follower_at(motion, now)).unwrap();
        while capture(k) + 0.05 <= now {
            let t = capture(k);
            let mut y = f.camera().measure(&follower_at(motion, t), &motion.at(t).0)
                + rng.normal3::<Vec3>(noise_m);
            if let Some(d) = outlier(k) {
                y += d;
            }
            let r = f.fuse(&MarkerObservation {
                capture_s: t,
                position_camera_m: y,
                covariance_camera_m2: remora_core::Mat3::zeros(),
            });
            if outlier(k).is_some() && !matches!(r, Err(Rejection::Gated { .. })) {
                outliers_fused += 1;
            }
            k += 1;
        }
        last = f.estimate_at(now);
        if now > duration_s / 2.0 {
            let (p, v) = motion.at(now);
            n += 1.0;
            sp += (last.position_enu_m - p).norm_squared();
            sv += (last.velocity_enu_m_s - v).norm_squared();
        }
        i += 1;
    }
    Run {
        rms_p: (sp / n).sqrt(),
        rms_v: (sv / n).sqrt(),
        last,
        filter: f,
        outliers_fused,
    }
}

const MODELS: [ModelKind; 5] = ModelKind::ALL;

/// The motion each model is exact on.
fn design_motions(model: ModelKind) -> &'static [Motion] {
    match model {
        ModelKind::Cv => &[Motion::Line],
        ModelKind::Ca => &[Motion::Line, Motion::Accelerating],
        ModelKind::Ct => &[Motion::Line, Motion::Circle],
        ModelKind::Imm => &[Motion::Line, Motion::Circle],
        // a mixture: under acceleration its CV mode keeps a weight (see
        // models_on_each_others_motions for how much better than CV it does there)
        ModelKind::ImmCa => &[Motion::Line],
    }
}

#[test]
fn each_model_is_exact_on_its_own_motion() {
    // GIVEN noise-free measurements of a motion the model represents exactly
    for model in MODELS {
        for &motion in design_motions(model) {
            // WHEN run for 40 s (velocity starts at 0, the turn rate at 0: a wrong start)
            let r = run(model, motion, 40.0, 0.0, 1, |_| None);
            // THEN the estimate converged onto the truth (the IMM to within its mixture: the
            // straight mode keeps a small weight)
            let tol = if matches!(model, ModelKind::Imm | ModelKind::ImmCa) {
                1e-2
            } else {
                2e-3
            };
            let (p, v) = motion.at(r.last.t_s);
            let (ep, ev) = (
                (r.last.position_enu_m - p).norm(),
                (r.last.velocity_enu_m_s - v).norm(),
            );
            assert!(
                ep < tol && ev < tol,
                "{model:?} on {motion:?}: {ep} m, {ev} m/s"
            );
            assert_eq!(r.last.status, EstimatorStatus::Tracking);
            assert_eq!(r.last.initialisations, 1);
        }
    }
}

#[test]
fn the_turn_rate_is_estimated_on_the_circle() {
    // GIVEN noisy measurements of the 0.5 rad/s circle
    for model in [ModelKind::Ct, ModelKind::Imm] {
        let r = run(model, Motion::Circle, 30.0, 0.05, 3, |_| None);
        // THEN the turn rate is found
        let w = r.filter.turn_rate_rad_s().unwrap();
        assert!((w - 0.5).abs() < 0.05, "{model:?}: ω = {w}");
    }
    // AND the other models have none
    let r = run(ModelKind::Ca, Motion::Circle, 2.0, 0.05, 3, |_| None);
    assert_eq!(r.filter.turn_rate_rad_s(), None);
}

#[test]
fn each_model_converges_from_a_wrong_start() {
    // GIVEN a track initialised on a wrong lock (the first 30 measurements are 2 m off), then
    // the right measurements: a wrong position, velocity and model state
    for model in MODELS {
        for &motion in design_motions(model) {
            let wrong = Vec3::new(1.2, -0.9, 0.3);
            let r = run(model, motion, 30.0, 0.05, 5, |k| (k < 30).then_some(wrong));
            // THEN the filter re-initialised once after the reject streak and converged
            assert_eq!(r.last.initialisations, 2, "{model:?} {motion:?}");
            assert!(r.rms_p < 0.06, "{model:?} on {motion:?}: {} m", r.rms_p);
            assert!(r.rms_v < 0.1, "{model:?} on {motion:?}: {} m/s", r.rms_v);
        }
    }
}

#[test]
fn each_model_gates_out_outliers() {
    // GIVEN every 7th measurement displaced by 1.5 m
    for model in MODELS {
        for &motion in design_motions(model) {
            // (1.5 m in a direction that changes with k)
            let outlier = |k: usize| {
                let kf = k as f64;
                (k > 15 && k.is_multiple_of(7))
                    .then(|| Vec3::new(kf.sin(), (1.3 * kf).cos(), 0.4).normalize() * 1.5)
            };
            let r = run(model, motion, 20.0, 0.05, 9, outlier);
            // THEN every outlier is gated out and the estimate stays close
            assert_eq!(r.outliers_fused, 0, "{model:?} on {motion:?}");
            assert!(r.last.rejected_by.gated >= 80, "{:?}", r.last.rejected_by);
            assert_eq!(r.last.initialisations, 1);
            assert!(r.rms_p < 0.06, "{model:?} on {motion:?}: {} m", r.rms_p);
            assert!(r.rms_v < 0.1, "{model:?} on {motion:?}: {} m/s", r.rms_v);
        }
    }
}

#[test]
fn models_on_each_others_motions() {
    // GIVEN every model on every motion, with the paper's noise level halved
    let rms = |model, motion| run(model, motion, 40.0, 0.05, 17, |_| None).rms_v;
    let mut table = String::new();
    for model in MODELS {
        for motion in [Motion::Line, Motion::Accelerating, Motion::Circle] {
            table += &format!("{model:?} {motion:?} {:.4}\n", rms(model, motion));
        }
    }
    // THEN on the line CT and IMM are as good as CV (its design case), CA (three more states
    // to estimate) within 2.5×
    let cv_line = rms(ModelKind::Cv, Motion::Line);
    for model in [ModelKind::Ct, ModelKind::Imm] {
        assert!(rms(model, Motion::Line) < 1.1 * cv_line, "{table}");
    }
    assert!(rms(ModelKind::Ca, Motion::Line) < 2.5 * cv_line, "{table}");
    // AND on the circle the turning models beat CV, and CV lags (≥ 2× their error)
    let cv_circle = rms(ModelKind::Cv, Motion::Circle);
    for model in [ModelKind::Ct, ModelKind::Imm, ModelKind::Ca] {
        assert!(rms(model, Motion::Circle) < cv_circle, "{table}");
    }
    assert!(
        rms(ModelKind::Ct, Motion::Circle) * 2.0 < cv_circle,
        "{table}"
    );
    assert!(
        rms(ModelKind::Imm, Motion::Circle) * 2.0 < cv_circle,
        "{table}"
    );
    // AND under constant acceleration CA beats CV, the CV/CA IMM only slightly (its CV mode
    // keeps most of the weight: ≈ 0.11 vs 0.12 m/s); on the line it stays near CV and below
    // CA, on the circle below CV
    let cv_acc = rms(ModelKind::Cv, Motion::Accelerating);
    assert!(rms(ModelKind::Ca, Motion::Accelerating) < cv_acc, "{table}");
    assert!(
        rms(ModelKind::ImmCa, Motion::Accelerating) < cv_acc,
        "{table}"
    );
    assert!(
        rms(ModelKind::ImmCa, Motion::Line) < 1.2 * cv_line,
        "{table}"
    );
    assert!(
        rms(ModelKind::ImmCa, Motion::Line) < rms(ModelKind::Ca, Motion::Line),
        "{table}"
    );
    assert!(rms(ModelKind::ImmCa, Motion::Circle) < cv_circle, "{table}");
}

#[test]
fn imm_mode_probabilities_move_to_the_right_model() {
    // GIVEN the IMM on the circle
    let r = run(ModelKind::Imm, Motion::Circle, 20.0, 0.05, 21, |_| None);
    let mu = r.filter.mode_probabilities().unwrap();
    // THEN the coordinated-turn mode dominates
    assert!(mu[1] > 0.9, "circle {mu:?}");
    assert!((mu[0] + mu[1] - 1.0).abs() < 1e-12);
    // AND on a straight line with a surging speed the CV mode dominates on average: the IMM's
    // own mode likelihoods, so without the manoeuvre detector's bias statistic, which fires on
    // the surges and adds the same manoeuvre noise to both modes (with it μ_CV is 0.65)
    let mut surging = params(ModelKind::Imm);
    surging.manoeuvre.bias_threshold = 0.0;
    let mut f = CarrierFilter::new(surging).unwrap();
    let mut mean_cv = (0.0, 0.0);
    for k in 0..900 {
        let t = 0.01 + k as f64 / 30.0;
        f.push_follower(follower_at(Motion::Surging, t)).unwrap();
        let y = f
            .camera()
            .measure(&follower_at(Motion::Surging, t), &Motion::Surging.at(t).0);
        f.fuse(&MarkerObservation {
            capture_s: t,
            position_camera_m: y,
            covariance_camera_m2: remora_core::Mat3::zeros(),
        })
        .unwrap();
        if t > 10.0 {
            mean_cv.0 += f.mode_probabilities().unwrap()[0];
            mean_cv.1 += 1.0;
        }
    }
    let mean_cv = mean_cv.0 / mean_cv.1;
    assert!(mean_cv > 0.7, "surging: mean μ_CV {mean_cv}");
    // AND on the plain line (a special case of both modes) the quieter turn mode is preferred
    let r = run(ModelKind::Imm, Motion::Line, 20.0, 0.05, 21, |_| None);
    let mu_line = r.filter.mode_probabilities().unwrap();
    assert!(mu_line[1] > 0.5, "line {mu_line:?}");
    // AND the other models have no mode probabilities
    let r = run(ModelKind::Ct, Motion::Line, 1.0, 0.05, 21, |_| None);
    assert_eq!(r.filter.mode_probabilities(), None);
}
