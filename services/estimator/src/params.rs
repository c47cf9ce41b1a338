//! Parameters of the Carrier estimator (the `[estimator]` section of the configuration).
//!
//! Defaults are the paper's values (section IV) and docs/estimator.md; the fields the paper does not
//! give (status timeouts, follower history, re-initialisation) are remora's choices, documented
//! on each field.

use remora_core::Mat3;
use remora_core::check::Checker;
use serde::{Deserialize, Serialize};

/// Which motion model the Carrier estimator runs (`estimator.model`). See
/// `docs/estimator-models.md` for the comparison the default was chosen from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// The paper's constant velocity, state [x, v] (6): noise `q_v`.
    Cv,
    /// Constant acceleration, state [x, v, a] (9): noise `[estimator.ca]`.
    Ca,
    /// Coordinated turn, state [x, v, ω] (7), horizontal turn at rate ω, vertical constant
    /// velocity; an extended Kalman filter: noise `[estimator.ct]`. The best on steady turns
    /// (docs/estimator-models.md), slow to follow a Carrier that starts from rest.
    Ct,
    /// Interacting multiple models: CV (noise `q_v`, ω carried) and CT (noise
    /// `[estimator.ct]`) on the state [x, v, ω], mixed by `[estimator.imm]`. The default: near
    /// CT on circles, CV's response to speed changes (docs/estimator-models.md).
    #[default]
    Imm,
    /// Interacting multiple models: CV (noise `q_v`, the acceleration forgotten) and CA (noise
    /// `[estimator.ca]`) on the state [x, v, a] (9), mixed by `[estimator.imm]`'s
    /// `transition_per_s` and `initial_probabilities` ([CV, CA]): CA's response to manoeuvres
    /// (corners, speed changes, climbs) with CV's quiet on steady motion.
    #[serde(rename = "imm-ca")]
    ImmCa,
}

impl ModelKind {
    /// Every model, in the order of the enum.
    pub const ALL: [ModelKind; 5] = [
        ModelKind::Cv,
        ModelKind::Ca,
        ModelKind::Ct,
        ModelKind::Imm,
        ModelKind::ImmCa,
    ];

    /// The name used in configuration files.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Cv => "cv",
            ModelKind::Ca => "ca",
            ModelKind::Ct => "ct",
            ModelKind::Imm => "imm",
            ModelKind::ImmCa => "imm-ca",
        }
    }
}

/// `[estimator.ca]`: the constant-acceleration model (white-noise jerk, discretised exactly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantAccelerationParams {
    /// Power spectral density of the white jerk driving the acceleration, per axis (m²/s⁵):
    /// Q over dt is q·[[dt⁵/20, dt⁴/8, dt³/6], [dt⁴/8, dt³/3, dt²/2], [dt³/6, dt²/2, dt]] per
    /// axis. Valid: finite, > 0.
    pub jerk_psd_m2_s5: f64,
    /// Standard deviation (m/s², per axis) of the Carrier acceleration at (re-)initialisation
    /// (acceleration set to 0). Valid: finite, > 0.
    pub initial_accel_std_m_s2: f64,
}

impl Default for ConstantAccelerationParams {
    fn default() -> Self {
        Self {
            jerk_psd_m2_s5: 0.05,
            initial_accel_std_m_s2: 0.5,
        }
    }
}

/// `[estimator.ct]`: the coordinated-turn model (horizontal turn at the rate ω in the state,
/// vertical constant velocity), also the turning mode of the IMM.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoordinatedTurnParams {
    /// Power spectral density of the white acceleration on each velocity axis (m²/s³), beside
    /// the turn: Q over dt is q·[[dt³/3, dt²/2], [dt²/2, dt]] per axis. Covers speed changes and
    /// the vertical motion. Valid: finite, > 0.
    pub accel_psd_m2_s3: f64,
    /// Power spectral density of the white turn-rate acceleration (rad²/s³): the turn rate is a
    /// random walk, variance q·dt over dt. Valid: finite, > 0.
    pub turn_rate_psd_rad2_s3: f64,
    /// Standard deviation (rad/s) of the turn rate at (re-)initialisation (turn rate set to 0).
    /// Valid: finite, > 0.
    pub initial_turn_rate_std_rad_s: f64,
}

impl Default for CoordinatedTurnParams {
    fn default() -> Self {
        Self {
            accel_psd_m2_s3: 0.002,
            turn_rate_psd_rad2_s3: 0.01,
            initial_turn_rate_std_rad_s: 0.5,
        }
    }
}

/// `[estimator.imm]`: the interacting-multiple-model filter of the CV and CT modes (in this
/// order in every array); `"imm-ca"` uses `transition_per_s` and `initial_probabilities` for its
/// CV and CA modes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImmParams {
    /// Markov transition matrix of the mode over one second (row-stochastic, dimensionless):
    /// `transition_per_s[i][j]` is the probability of being in mode j one second after being in
    /// mode i. For a step of dt seconds the filter uses Π^dt (exact for this 2-state chain), so
    /// the behaviour does not depend on the camera rate. Valid: entries in (0, 1), rows summing
    /// to 1 (within 1e-9), Π₀₁ + Π₁₀ < 1.
    pub transition_per_s: [[f64; 2]; 2],
    /// White acceleration spectral density per axis (m²/s³) of the IMM's coordinated-turn mode
    /// (its other noise is `[estimator.ct]`'s). Default 0.002, below the CV mode's
    /// (`q_v · rate_hz` = 0.01): the turn mode is the quiet, turning one, the CV mode takes
    /// speed changes. Raising it to 0.02 or 0.05 hands the slow ω = 0.25 circle back to the CV
    /// mode (velocity lag 0.57 / 0.62 s, docs/estimator-models.md). Valid: finite, > 0.
    pub turn_accel_psd_m2_s3: f64,
    /// Mode probabilities [CV, CT] at (re-)initialisation. Valid: entries in (0, 1), summing to
    /// 1 (within 1e-9).
    pub initial_probabilities: [f64; 2],
}

impl Default for ImmParams {
    fn default() -> Self {
        Self {
            transition_per_s: [[0.9, 0.1], [0.1, 0.9]],
            turn_accel_psd_m2_s3: 0.002,
            initial_probabilities: [0.5, 0.5],
        }
    }
}

impl ConstantAccelerationParams {
    fn validate(&self, c: &mut Checker) {
        c.positive("jerk_psd_m2_s5", self.jerk_psd_m2_s5);
        c.positive("initial_accel_std_m_s2", self.initial_accel_std_m_s2);
    }
}

impl CoordinatedTurnParams {
    fn validate(&self, c: &mut Checker) {
        c.positive("accel_psd_m2_s3", self.accel_psd_m2_s3);
        c.positive("turn_rate_psd_rad2_s3", self.turn_rate_psd_rad2_s3);
        c.positive(
            "initial_turn_rate_std_rad_s",
            self.initial_turn_rate_std_rad_s,
        );
    }
}

/// True if every entry is in (0, 1) and they sum to 1 within 1e-9.
fn is_probability_vector(v: &[f64; 2]) -> bool {
    v.iter().all(|p| p.is_finite() && *p > 0.0 && *p < 1.0) && (v[0] + v[1] - 1.0).abs() <= 1e-9
}

impl ImmParams {
    fn validate(&self, c: &mut Checker) {
        let t = &self.transition_per_s;
        if !t.iter().all(is_probability_vector) {
            c.fail(
                "transition_per_s",
                format!("rows must have entries in (0, 1) summing to 1 (got {t:?})"),
            );
        } else if t[0][1] + t[1][0] >= 1.0 {
            c.fail(
                "transition_per_s",
                format!(
                    "the switching probabilities must sum to < 1 over a second (got {} + {})",
                    t[0][1], t[1][0]
                ),
            );
        }
        c.positive("turn_accel_psd_m2_s3", self.turn_accel_psd_m2_s3);
        if !is_probability_vector(&self.initial_probabilities) {
            c.fail(
                "initial_probabilities",
                format!(
                    "entries must be in (0, 1) and sum to 1 (got {:?})",
                    self.initial_probabilities
                ),
            );
        }
    }
}

/// Tuning and mounting of the Carrier estimator. Every field has a unit and a valid range;
/// [`EstimatorParams::validate`] refuses values outside it, naming the key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorParams {
    /// Motion model: `"cv"` (the paper's), `"ca"`, `"ct"`, `"imm"` or `"imm-ca"`. Default `"imm"`, chosen
    /// from the sweep in docs/estimator-models.md.
    pub model: ModelKind,
    /// Constant-acceleration model noise (used when `model = "ca"`).
    pub ca: ConstantAccelerationParams,
    /// Coordinated-turn model noise (used when `model = "ct"` or `"imm"`).
    pub ct: CoordinatedTurnParams,
    /// IMM mode transitions and initial probabilities (used when `model = "imm"`).
    pub imm: ImmParams,
    /// The manoeuvre detector (every model): process noise raised while the innovations say
    /// the Carrier manoeuvres.
    pub manoeuvre: crate::manoeuvre::ManoeuvreParams,
    /// The Carrier's own telemetry (`carrier_telemetry`): noise, gates, bias
    /// (docs/estimator.md "Telemetry"). Unused while no telemetry arrives.
    pub telemetry: crate::telemetry::TelemetryParams,
    /// Velocity process noise variance per nominal step (m²/s² added to each velocity axis every
    /// `1 / rate_hz` seconds), the paper's Q = diag(0, q_v I). For a step of `dt` seconds it is
    /// scaled by `dt · rate_hz`. Paper: 1e-4. Default 1e-3: with the detector's floor
    /// (`r_meas` = 2e-4) the paper's value follows a climbing corner too slowly (envelope
    /// waypoints-corners-climb, 100 runs with unseen_accel_psd 0.3: 1 crashed at 1e-4, 0 at
    /// 1e-3; lemniscate 1.00 / 0.96). Valid: finite, > 0.
    pub q_v: f64,
    /// Floor of the measurement noise variance (m²): the update's R is the measurement's own
    /// covariance (`MarkerMeasurement::covariance_camera_m2`) with every principal variance
    /// raised to at least `r_meas`; a measurement without a covariance gets the paper's
    /// R = r_meas I. Also the position variance of a (re-)initialisation. Paper: 1e-2
    /// (σ = 0.1 m), which the `paper-*` vision scenarios pin. Default 2e-4 (σ 1.4 cm): the
    /// largest per-axis variance of remora's detector at landing heights (σ_z = 1.34 cm,
    /// QVGA 0.2–1.5 m, the lockstep camera's default, services/sim/src/camera.rs). At 1e-2
    /// the filter follows a manoeuvre too slowly (envelope lemniscate 0.06, corners 0.00
    /// landed; 100 runs). A camera worse than its published covariance (the Table I camera's
    /// 4 cm bias: robustness row 0.45 landed, 2 crashed) needs this raised. Valid: finite, > 0.
    pub r_meas: f64,
    /// Innovation gate: a measurement whose normalised innovation squared zᵀ Z⁻¹ z exceeds this
    /// is rejected (dimensionless, χ² with 3 degrees of freedom; 7.815 is the 0.95 quantile).
    /// Valid: finite, > 0.
    pub gate_chi2: f64,
    /// Nominal filter rate (Hz): defines the nominal step `1 / rate_hz` of `q_v` and the rate at
    /// which the service publishes estimates. Paper: 100 Hz. Valid: finite, > 0.
    pub rate_hz: f64,
    /// After this long (s) without an accepted measurement the status is `Coasting` (the
    /// estimate is a pure prediction). Valid: finite, > 0, < `lost_after_s`.
    pub coast_after_s: f64,
    /// After this long (s) without an accepted measurement the status is `Lost`, and the next
    /// measurement re-initialises the filter instead of being fused. Valid: finite, > 0.
    pub lost_after_s: f64,
    /// Standard deviation (m/s, per axis) of the Carrier velocity when the filter is
    /// (re-)initialised from one measurement (velocity set to 0). Valid: finite, > 0.
    pub initial_velocity_std_m_s: f64,
    /// Rotation C_bc from the Follower body frame (FLU) to the camera frame (OpenCV: x right,
    /// y down, z along the optical axis), row-major: `camera = C_bc · body`. Default: a camera
    /// looking straight down, image top towards the body's front
    /// (`remora_core::frames::down_camera_from_body()`). Valid: a rotation (orthonormal within
    /// 1e-6, determinant +1).
    pub camera_rotation_body: [[f64; 3]; 3],
    /// Position b_c of the camera's optical centre in the Follower body frame (m, FLU).
    /// Default [0, 0, 0]. Valid: finite.
    pub camera_offset_body_m: [f64; 3],
    /// After this many consecutive measurements rejected by the gate (count), the next one
    /// re-initialises the filter: the track was wrong (e.g. a jump of the Carrier or a false
    /// initialisation), not the measurements. Default 15 (0.5 s at 30 Hz). Valid: ≥ 1.
    pub max_reject_streak: u32,
    /// How far back (s) before the newest Follower state a measurement's capture time may lie
    /// (the largest camera latency accepted). Older measurements are rejected (no Follower pose).
    /// The history holds 256 samples, so this also needs `follower_history_s × (Follower state
    /// rate)` < 256. Default 1.0 s. Valid: finite, in [0.001, 5].
    pub follower_history_s: f64,
    /// How far (s) a measurement's capture time may lie after the newest Follower state: the
    /// Follower pose is then extrapolated (position with its velocity, attitude held). Beyond
    /// this the measurement is rejected (no Follower pose). Default 0.01 s (two samples at
    /// 200 Hz). Valid: finite, in [0, 0.1].
    pub follower_max_extrapolation_s: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        let c = remora_core::frames::down_camera_from_body();
        Self {
            model: ModelKind::default(),
            ca: ConstantAccelerationParams::default(),
            ct: CoordinatedTurnParams::default(),
            imm: ImmParams::default(),
            manoeuvre: Default::default(),
            telemetry: crate::telemetry::TelemetryParams::default(),
            q_v: 1e-3,
            r_meas: 2e-4,
            gate_chi2: 7.815,
            rate_hz: 100.0,
            coast_after_s: 0.25,
            lost_after_s: 2.0,
            initial_velocity_std_m_s: 1.0,
            camera_rotation_body: mat3_to_rows(&c),
            camera_offset_body_m: [0.0; 3],
            max_reject_streak: 15,
            follower_history_s: 1.0,
            follower_max_extrapolation_s: 0.01,
        }
    }
}

impl EstimatorParams {
    /// The paper's noise (Q = diag(0, 1e-4 I) per 10 ms step, R = 0.01 I; no unseen-manoeuvre
    /// noise on the published σ), the rest as the defaults. The `paper-*` vision scenarios pin
    /// `q_v` and `r_meas` in their `[config.estimator]`.
    pub fn paper() -> Self {
        let mut p = Self {
            q_v: 1e-4,
            r_meas: 1e-2,
            ..Self::default()
        };
        p.manoeuvre.unseen_accel_psd_m2_s3 = 0.0;
        p
    }
}

/// Row-major array → matrix.
pub(crate) fn rows_to_mat3(r: &[[f64; 3]; 3]) -> Mat3 {
    Mat3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    )
}

/// Matrix → row-major array.
pub(crate) fn mat3_to_rows(m: &Mat3) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

impl EstimatorParams {
    /// Nominal filter step (s), `1 / rate_hz`.
    pub fn nominal_dt_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// C_bc as a matrix (body FLU → camera OpenCV).
    pub fn camera_rotation(&self) -> Mat3 {
        rows_to_mat3(&self.camera_rotation_body)
    }

    /// Checks every field; keys are the field names (the caller wraps them in a section).
    pub fn validate(&self, c: &mut Checker) {
        c.positive("q_v", self.q_v);
        c.positive("r_meas", self.r_meas);
        c.positive("gate_chi2", self.gate_chi2);
        c.positive("rate_hz", self.rate_hz);
        c.positive("coast_after_s", self.coast_after_s);
        c.positive("lost_after_s", self.lost_after_s);
        if self.coast_after_s.is_finite() && self.lost_after_s.is_finite() {
            c.less_than(
                "coast_after_s",
                self.coast_after_s,
                "lost_after_s",
                self.lost_after_s,
            );
        }
        c.positive("initial_velocity_std_m_s", self.initial_velocity_std_m_s);

        let flat: Vec<f64> = self
            .camera_rotation_body
            .iter()
            .flatten()
            .copied()
            .collect();
        if flat.iter().any(|v| !v.is_finite()) {
            c.finite("camera_rotation_body", &flat);
        } else {
            let m = self.camera_rotation();
            let orth_err = (m.transpose() * m - Mat3::identity()).abs().max();
            let det = m.determinant();
            if orth_err > 1e-6 || (det - 1.0).abs() > 1e-6 {
                c.fail(
                    "camera_rotation_body",
                    format!(
                        "must be a rotation matrix (orthonormal rows, determinant +1; got \
                         |CᵀC − I|max = {orth_err:.3e}, det = {det})"
                    ),
                );
            }
        }
        c.finite("camera_offset_body_m", &self.camera_offset_body_m);
        if self.max_reject_streak < 1 {
            c.fail(
                "max_reject_streak",
                format!("must be >= 1 (got {})", self.max_reject_streak),
            );
        }
        c.in_range("follower_history_s", self.follower_history_s, 1e-3, 5.0);
        c.in_range(
            "follower_max_extrapolation_s",
            self.follower_max_extrapolation_s,
            0.0,
            0.1,
        );
        c.section("ca", |s| self.ca.validate(s));
        c.section("ct", |s| self.ct.validate(s));
        c.section("imm", |s| self.imm.validate(s));
        c.section("manoeuvre", |s| self.manoeuvre.validate(s));
        c.section("telemetry", |s| self.telemetry.validate(s));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn errors_of(p: &EstimatorParams) -> Vec<String> {
        let mut c = Checker::new();
        c.section("estimator", |s| p.validate(s));
        match c.finish() {
            Ok(()) => vec![],
            Err(e) => e.0.into_iter().map(|v| v.to_string()).collect(),
        }
    }

    #[test]
    fn the_paper_preset_has_the_papers_noise_and_both_are_valid() {
        // GIVEN the paper preset
        let p = EstimatorParams::paper();
        // THEN it has the paper's values and passes validation, as do the defaults
        assert!(errors_of(&EstimatorParams::default()).is_empty());
        assert_eq!(p.q_v, 1e-4);
        assert_eq!(p.r_meas, 1e-2);
        assert_eq!(p.manoeuvre.unseen_accel_psd_m2_s3, 0.0);
        assert_eq!(p.gate_chi2, 7.815);
        assert_eq!(p.rate_hz, 100.0);
        assert_eq!(
            p.camera_rotation(),
            remora_core::frames::down_camera_from_body()
        );
        assert!(errors_of(&p).is_empty(), "{:?}", errors_of(&p));
    }

    #[test]
    fn validate_names_each_bad_key() {
        // GIVEN parameters with every field wrong
        let p = EstimatorParams {
            model: ModelKind::Cv,
            ca: ConstantAccelerationParams {
                jerk_psd_m2_s5: 0.0,
                initial_accel_std_m_s2: f64::NAN,
            },
            ct: CoordinatedTurnParams {
                accel_psd_m2_s3: -1.0,
                turn_rate_psd_rad2_s3: f64::INFINITY,
                initial_turn_rate_std_rad_s: 0.0,
            },
            imm: ImmParams {
                transition_per_s: [[0.9, 0.2], [0.1, 0.9]],
                turn_accel_psd_m2_s3: 0.0,
                initial_probabilities: [1.0, 0.0],
            },
            manoeuvre: Default::default(),
            telemetry: crate::telemetry::TelemetryParams::default(),
            q_v: -1.0,
            r_meas: 0.0,
            gate_chi2: f64::NAN,
            rate_hz: 0.0,
            coast_after_s: 3.0,
            lost_after_s: 2.0,
            initial_velocity_std_m_s: -0.1,
            camera_rotation_body: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
            camera_offset_body_m: [0.0, f64::INFINITY, 0.0],
            max_reject_streak: 0,
            follower_history_s: 0.0,
            follower_max_extrapolation_s: 1.0,
        };
        // WHEN validated
        let errors = errors_of(&p);
        // THEN each key is named once, with its section
        for key in [
            "q_v",
            "r_meas",
            "gate_chi2",
            "rate_hz",
            "coast_after_s",
            "initial_velocity_std_m_s",
            "camera_rotation_body",
            "camera_offset_body_m",
            "max_reject_streak",
            "follower_history_s",
            "follower_max_extrapolation_s",
            "ca.jerk_psd_m2_s5",
            "ca.initial_accel_std_m_s2",
            "ct.accel_psd_m2_s3",
            "ct.turn_rate_psd_rad2_s3",
            "ct.initial_turn_rate_std_rad_s",
            "imm.transition_per_s",
            "imm.turn_accel_psd_m2_s3",
            "imm.initial_probabilities",
        ] {
            let full = format!("estimator.{key}:");
            assert_eq!(
                errors.iter().filter(|e| e.starts_with(&full)).count(),
                1,
                "{key} in {errors:#?}"
            );
        }
        assert_eq!(errors.len(), 19, "{errors:#?}");
    }

    #[test]
    fn non_orthonormal_camera_rotation_is_refused() {
        // GIVEN a scaled rotation (det ≠ 1, not orthonormal)
        let mut p = EstimatorParams::default();
        p.camera_rotation_body[0][1] = -1.1;
        // THEN it is refused under its key
        let errors = errors_of(&p);
        assert_eq!(errors.len(), 1);
        assert!(errors[0].starts_with("estimator.camera_rotation_body:"));
    }
}

#[cfg(test)]
mod model_tests {
    use super::*;

    #[test]
    fn the_model_is_chosen_by_a_lowercase_name() {
        // GIVEN an `[estimator]` table naming each model, with one noise key
        for (name, kind) in [
            ("cv", ModelKind::Cv),
            ("ca", ModelKind::Ca),
            ("ct", ModelKind::Ct),
            ("imm", ModelKind::Imm),
            ("imm-ca", ModelKind::ImmCa),
        ] {
            let text = format!("model = \"{name}\"\n[ct]\naccel_psd_m2_s3 = 0.01\n");
            // WHEN parsed
            let p: EstimatorParams = toml::from_str(&text).unwrap();
            // THEN the model is that one and the other keys keep their defaults
            assert_eq!(p.model, kind);
            assert_eq!(kind.name(), name);
            assert_eq!(p.ct.accel_psd_m2_s3, 0.01);
            assert_eq!(
                p.ct.turn_rate_psd_rad2_s3,
                CoordinatedTurnParams::default().turn_rate_psd_rad2_s3
            );
        }
        // AND an unknown model or key is refused
        assert!(toml::from_str::<EstimatorParams>("model = \"kalman\"").is_err());
        assert!(toml::from_str::<EstimatorParams>("[ct]\nq = 1.0").is_err());
    }

    #[test]
    fn imm_transition_rows_must_be_stochastic() {
        let mut p = EstimatorParams::default();
        p.imm.transition_per_s = [[0.4, 0.6], [0.6, 0.4]];
        let mut c = Checker::new();
        p.validate(&mut c);
        let e = c.finish().unwrap_err();
        assert_eq!(e.0.len(), 1);
        assert_eq!(e.0[0].key, "imm.transition_per_s");
    }
}
