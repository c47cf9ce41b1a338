//! Parameters of the Carrier estimator (the `[estimator]` section of the configuration).
//!
//! Defaults are the paper's values (section IV) and DESIGN.md §5; the fields the paper does not
//! give (status timeouts, follower history, re-initialisation) are remora's choices, documented
//! on each field.

use remora_core::Mat3;
use remora_core::check::Checker;
use serde::{Deserialize, Serialize};

/// Tuning and mounting of the Carrier estimator. Every field has a unit and a valid range;
/// [`EstimatorParams::validate`] refuses values outside it, naming the key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorParams {
    /// Velocity process noise variance per nominal step (m²/s² added to each velocity axis every
    /// `1 / rate_hz` seconds), the paper's Q = diag(0, q_v I). For a step of `dt` seconds it is
    /// scaled by `dt · rate_hz`. Paper: 1e-4. Valid: finite, > 0.
    pub q_v: f64,
    /// Measurement noise variance per camera axis (m²), the paper's R = r_meas I. Paper: 1e-2
    /// (σ = 0.1 m). Valid: finite, > 0.
    pub r_meas: f64,
    /// Innovation gate: a measurement whose normalised innovation squared zᵀ Z⁻¹ z exceeds this
    /// is rejected (dimensionless, χ² with 3 degrees of freedom; 7.815 is the 0.95 quantile).
    /// Valid: finite, > 0.
    pub gate_chi2: f64,
    /// Nominal filter rate (Hz): defines the nominal step `1 / rate_hz` of `q_v` and the rate at
    /// which the service publishes estimates. Paper/DESIGN: 100 Hz. Valid: finite, > 0.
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
            q_v: 1e-4,
            r_meas: 1e-2,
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
    fn defaults_are_the_papers_and_valid() {
        // GIVEN the defaults
        let p = EstimatorParams::default();
        // THEN they are the paper's values and pass validation
        assert_eq!(p.q_v, 1e-4);
        assert_eq!(p.r_meas, 1e-2);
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
        ] {
            let full = format!("estimator.{key}:");
            assert_eq!(
                errors.iter().filter(|e| e.starts_with(&full)).count(),
                1,
                "{key} in {errors:#?}"
            );
        }
        assert_eq!(errors.len(), 11, "{errors:#?}");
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
