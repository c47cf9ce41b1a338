//! The camera as a measurement model: what the vision process would deliver (the marker centre
//! in camera coordinates, docs/estimator.md's y), without rendering pixels.
//!
//! Timing: frames are captured on the schedule t_k = k / `rate_hz` — at the first call of
//! [`CameraModel::sample`] whose truth time is ≥ t_k (so, called every physics step, a capture
//! is late by less than one step and the mean rate is exact). A measurement is returned by the
//! first call whose time is ≥ its `deliver_t_s` = `capture_t_s` + `latency_s`: the model holds
//! the in-flight frames itself (a fixed-capacity queue allocated in `new`), the caller just
//! forwards what `sample` returns. At most one measurement per call (the oldest due).
//!
//! At each capture, in this order: one uniform draw decides a dropout (probability
//! `dropout_prob`), three normal draws give the noise — always drawn, so the sequence of random
//! numbers does not depend on the geometry; then the frame is kept only if the whole marker is in
//! view ([`CameraModel::marker_in_fov`], evaluated on the true geometry at capture).
//!
//! Error model: with c = x_f + R_f b_c the camera position (b_c = `mount.offset_body_m`) and x_t
//! the marker (deck) centre, the measured relative position is
//! `x_t − c + bias + σ ∘ n` **in ENU axes**, then expressed in the camera frame:
//! `marker_camera_m = C_bc R_fᵀ (x_t − c + bias + σ ∘ n)`. The defaults are remora's own
//! detector ([`DETECTOR_BIAS_ENU_M`], [`DETECTOR_NOISE_STD_ENU_M`]: measured on rendered QVGA
//! frames, 0.2–1.5 m, the heights of a landing). [`CameraModelParams::table_one`] is the paper's
//! Table I, QVGA column (μ = [0.042, 0.014, 0.045] m, σ = [0.042, 0.035, 0.077] m), the preset
//! the `paper-*` vision scenarios pin in `[camera]`: the paper measured it as the error of the
//! estimated Carrier position in the arena's ENU axes with the Follower level and slow above
//! it (its board's calibration and mounting errors included); applying it in ENU keeps that
//! meaning whatever the Follower's yaw (a body- or camera-frame bias would rotate with the
//! yaw). Its sign is chosen so that the vision underestimates the Follower's height above the
//! deck (Remark 8): the measured marker is 0.045 m less far below, so land mode fires at a true
//! ≈0.20 m instead of 0.15 m, as docs/simulation.md notes. Noise is white (independent per
//! frame). Each measurement carries
//! the covariance of the noise drawn, C diag(σ²) Cᵀ (C = C_bc R_fᵀ), the bias excluded: the
//! estimator is told the noise, not the bias (a real detector does not know its bias either).
//!
//! Field of view: pinhole, square pixels, principal point at the image centre,
//! f = (w/2)/tan(hfov/2), vertical fov from the aspect ratio. The marker (a square of side
//! `marker_size_m` on the deck, centred, sides along the deck axes, tilted with the deck) is in
//! view when all four corners project inside [0, w] × [0, h], each in front of the camera, and
//! the camera is above the deck plane. Hence below some height the marker no longer fits
//! (Remark 9): [`CameraModel::min_visible_height_m`] (0.173 m with the defaults — above the
//! paper's h_a = 0.15 m, so the last part of the descent is flown on prediction).

use crate::delivery::{InFlight, RateClock, deliver_due};
use crate::world::GroundTruth;
use crate::{stream, stream_rng, v3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use remora_core::check::Checker;
use remora_core::frames::down_camera_from_body;
use remora_core::{Mat3, Vec3};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// How the camera sits on the Follower.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraMount {
    /// Rotation body FLU → camera (OpenCV) C_bc, rows; must be a rotation matrix.
    /// Default `frames::down_camera_from_body()` = [[0,−1,0],[−1,0,0],[0,0,−1]] (looking straight
    /// down, image top towards the body's front).
    pub rotation_body_to_camera: [[f64; 3]; 3],
    /// Camera centre in the body frame b_c, m, FLU. Default [0, 0, 0].
    pub offset_body_m: [f64; 3],
}

impl Default for CameraMount {
    fn default() -> Self {
        let m = down_camera_from_body();
        let row = |i: usize| [m[(i, 0)], m[(i, 1)], m[(i, 2)]];
        Self {
            rotation_body_to_camera: [row(0), row(1), row(2)],
            offset_body_m: [0.0; 3],
        }
    }
}

impl CameraMount {
    fn rotation(&self) -> Mat3 {
        let r = &self.rotation_body_to_camera;
        Mat3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        )
    }
}

/// Bias of remora's detector (services/vision), m, ENU axes, Follower level: the μ of
/// `python -m remora_vision.evaluate` on its tuning renders (seed 7, 12 frames per cell),
/// QVGA, heights 0.2–1.5 m, tilts 0–30°, 277 frames: camera-frame μ = [+0.0001, +0.0000,
/// +0.0093] m. Horizontal ≈ 0 (rounded to 0); the range reads 9 mm long, so the deck looks
/// 9 mm lower (ENU z −0.009).
pub const DETECTOR_BIAS_ENU_M: [f64; 3] = [0.0, 0.0, -0.009];
/// Noise of remora's detector, m, ENU axes (same measurement): camera-frame σ = [0.0030,
/// 0.0023, 0.0134] m; the camera's x (image right) is the Follower's −y and its y (image down)
/// the Follower's −x (`down_camera_from_body`), so at yaw 0 ENU σ = [0.0023, 0.0030, 0.0134].
/// The detector alone on a known camera: a real camera adds its calibration and mounting
/// errors (the paper's Table I, [`TABLE_ONE_BIAS_ENU_M`], includes its board's).
pub const DETECTOR_NOISE_STD_ENU_M: [f64; 3] = [0.0023, 0.0030, 0.0134];
/// The paper's Table I, QVGA column: μ of the estimated Carrier position, m, ENU.
pub const TABLE_ONE_BIAS_ENU_M: [f64; 3] = [0.042, 0.014, 0.045];
/// The paper's Table I, QVGA column: σ, m, ENU.
pub const TABLE_ONE_NOISE_STD_ENU_M: [f64; 3] = [0.042, 0.035, 0.077];

/// Parameters of the camera measurement model. Defaults: a QVGA camera with remora's detector
/// ([`DETECTOR_BIAS_ENU_M`]); [`CameraModelParams::table_one`]: the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraModelParams {
    /// Image size [width, height], px, each ≥ 1. Default [320, 240] (QVGA).
    pub resolution_px: [u32; 2],
    /// Horizontal field of view, deg, in (0, 170]. Default 60. The vertical one follows from
    /// the aspect ratio (46.8° with the defaults).
    pub horizontal_fov_deg: f64,
    /// Frame (and detection) rate, Hz, > 0. Default 30 (the image rate of Table I's QVGA column;
    /// the paper's ArUco detection ran at 4 Hz — set 4 to reproduce that).
    pub rate_hz: f64,
    /// Capture-to-delivery latency, s, in [0, 10]. Default 0.03.
    pub latency_s: f64,
    /// Probability that a frame yields no detection, in [0, 1]. Default 0.
    pub dropout_prob: f64,
    /// Bias of the measured relative position, m, ENU axes. Default [`DETECTOR_BIAS_ENU_M`]
    /// [0, 0, −0.009]; the paper's Table I QVGA μ [0.042, 0.014, 0.045] in
    /// [`CameraModelParams::table_one`].
    pub bias_enu_m: [f64; 3],
    /// Standard deviation of the white noise on the measured relative position, m, ENU axes,
    /// each ≥ 0. Default [`DETECTOR_NOISE_STD_ENU_M`] [0.0023, 0.0030, 0.0134]; Table I QVGA σ
    /// [0.042, 0.035, 0.077] in [`CameraModelParams::table_one`].
    pub noise_std_enu_m: [f64; 3],
    /// Side of the square marker, m, > 0. Default 0.15.
    pub marker_size_m: f64,
    /// Side of a second, smaller marker nested at the centre of the first (the close-range
    /// layout of Remark 9), m, in [0, marker_size_m); 0 = none. The measurement exists while
    /// either marker fits in the image. Default 0.
    pub inner_marker_size_m: f64,
    /// Camera mounting on the Follower.
    pub mount: CameraMount,
}

impl Default for CameraModelParams {
    fn default() -> Self {
        Self {
            resolution_px: [320, 240],
            horizontal_fov_deg: 60.0,
            rate_hz: 30.0,
            latency_s: 0.03,
            dropout_prob: 0.0,
            bias_enu_m: DETECTOR_BIAS_ENU_M,
            noise_std_enu_m: DETECTOR_NOISE_STD_ENU_M,
            marker_size_m: 0.15,
            inner_marker_size_m: 0.0,
            mount: CameraMount::default(),
        }
    }
}

impl CameraModelParams {
    /// The paper's camera (Table I, QVGA column: μ [`TABLE_ONE_BIAS_ENU_M`], σ
    /// [`TABLE_ONE_NOISE_STD_ENU_M`]), the rest as the defaults: the preset the `paper-*` vision
    /// scenarios pin in `[camera]` (`bias`, `noise_std`).
    pub fn table_one() -> Self {
        Self {
            bias_enu_m: TABLE_ONE_BIAS_ENU_M,
            noise_std_enu_m: TABLE_ONE_NOISE_STD_ENU_M,
            ..Self::default()
        }
    }

    /// The same camera without bias and noise (a perfect detector with the same timing and FOV).
    pub fn noiseless(self) -> Self {
        Self {
            bias_enu_m: [0.0; 3],
            noise_std_enu_m: [0.0; 3],
            ..self
        }
    }

    pub fn validate(&self, c: &mut Checker) {
        if self.resolution_px.contains(&0) {
            c.fail(
                "resolution_px",
                format!(
                    "both components must be >= 1 (got {:?})",
                    self.resolution_px
                ),
            );
        }
        c.in_range("horizontal_fov_deg", self.horizontal_fov_deg, 1e-3, 170.0);
        c.positive("rate_hz", self.rate_hz);
        c.in_range("latency_s", self.latency_s, 0.0, 10.0);
        c.in_range("dropout_prob", self.dropout_prob, 0.0, 1.0);
        c.finite("bias_enu_m", &self.bias_enu_m);
        if let Some(bad) = self
            .noise_std_enu_m
            .iter()
            .find(|v| !(v.is_finite() && **v >= 0.0))
        {
            c.fail(
                "noise_std_enu_m",
                format!("every component must be a finite number >= 0 (got {bad})"),
            );
        }
        c.positive("marker_size_m", self.marker_size_m);
        if !(self.inner_marker_size_m >= 0.0 && self.inner_marker_size_m < self.marker_size_m) {
            c.fail(
                "inner_marker_size_m",
                format!(
                    "must be in [0, marker_size_m = {}) (got {})",
                    self.marker_size_m, self.inner_marker_size_m
                ),
            );
        }
        c.section("mount", |c| {
            let r = self.mount.rotation();
            let flat: Vec<f64> = r.iter().copied().collect();
            if !flat.iter().all(|x| x.is_finite())
                || (r.transpose() * r - Mat3::identity()).abs().max() > 1e-6
                || (r.determinant() - 1.0).abs() > 1e-6
            {
                c.fail(
                    "rotation_body_to_camera",
                    "must be a rotation matrix (orthonormal rows, determinant +1)",
                );
            }
            c.finite("offset_body_m", &self.mount.offset_body_m);
        });
    }
}

/// One detection of the marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraMeasurement {
    /// Time of the frame (time of validity), s.
    pub capture_t_s: f64,
    /// When the detection is available to the estimator, s (= capture + latency).
    pub deliver_t_s: f64,
    /// Measured marker centre in the camera frame (OpenCV), m: bias and noise included.
    pub marker_camera_m: Vec3,
    /// Covariance of the noise drawn on `marker_camera_m` (the bias excluded), camera frame,
    /// m²: C diag(σ²) Cᵀ with C = C_bc R_fᵀ the capture's ENU → camera rotation.
    pub covariance_camera_m2: Mat3,
    /// The true marker centre in the camera frame at capture, m (for error statistics).
    pub truth_marker_camera_m: Vec3,
}

impl InFlight for CameraMeasurement {
    fn deliver_t_s(&self) -> f64 {
        self.deliver_t_s
    }
}

/// The camera model, with its own random generator and the frames in flight.
#[derive(Debug, Clone)]
pub struct CameraModel {
    params: CameraModelParams,
    camera_from_body: Mat3,
    offset_body: Vec3,
    bias: Vec3,
    std: Vec3,
    focal_px: f64,
    capture_clock: RateClock,
    rng: ChaCha8Rng,
    in_flight: VecDeque<CameraMeasurement>,
}

impl CameraModel {
    /// A camera drawing from (`seed`, [`stream::CAMERA`]). `params` should have been validated.
    pub fn new(params: &CameraModelParams, seed: u64) -> Self {
        Self::with_rng(params, stream_rng(seed, stream::CAMERA))
    }

    /// A camera drawing from `rng` (for several cameras in one run, give each its own stream).
    pub fn with_rng(params: &CameraModelParams, rng: ChaCha8Rng) -> Self {
        let w = f64::from(params.resolution_px[0]);
        let capacity = (params.latency_s * params.rate_hz).ceil() as usize + 2;
        Self {
            params: *params,
            camera_from_body: params.mount.rotation(),
            offset_body: v3(params.mount.offset_body_m),
            bias: v3(params.bias_enu_m),
            std: v3(params.noise_std_enu_m),
            focal_px: 0.5 * w / (0.5 * params.horizontal_fov_deg.to_radians()).tan(),
            capture_clock: RateClock::default(),
            rng,
            in_flight: VecDeque::with_capacity(capacity),
        }
    }

    pub fn params(&self) -> &CameraModelParams {
        &self.params
    }

    /// Focal length, px (both axes).
    pub fn focal_length_px(&self) -> f64 {
        self.focal_px
    }

    /// Vertical field of view, deg.
    pub fn vertical_fov_deg(&self) -> f64 {
        2.0 * (0.5 * f64::from(self.params.resolution_px[1]) / self.focal_px)
            .atan()
            .to_degrees()
    }

    /// Lowest height of the camera above the marker at which the whole marker is in view, m,
    /// for a level Follower straight above a level marker whose sides are along the image axes
    /// (the default mount and zero yaw): (s/2) / tan(min(hfov, vfov)/2). 0.173 m by default.
    pub fn min_visible_height_m(&self) -> f64 {
        let half_w = 0.5 * f64::from(self.params.resolution_px[0]);
        let half_h = 0.5 * f64::from(self.params.resolution_px[1]);
        let inner = self.params.inner_marker_size_m;
        let size = if inner > 0.0 {
            inner
        } else {
            self.params.marker_size_m
        };
        0.5 * size * self.focal_px / half_w.min(half_h)
    }

    /// Camera centre, m, ENU, and the rotation ENU → camera, at `truth`.
    fn pose(&self, truth: &GroundTruth) -> (Vec3, Mat3) {
        let r_f = truth.follower_attitude.to_rotation_matrix().into_inner();
        (
            truth.follower_position_m + r_f * self.offset_body,
            self.camera_from_body * r_f.transpose(),
        )
    }

    /// Pixel coordinates (u right, v down) of the marker's corners — deck coordinates
    /// (−a, +a), (+a, +a), (+a, −a), (−a, −a), a = half the side — or None if the camera is not
    /// above the deck plane or a corner is not in front of the camera. The corners may lie
    /// outside the image.
    pub fn marker_corners_px(&self, truth: &GroundTruth) -> Option<[[f64; 2]; 4]> {
        self.square_corners_px(truth, self.params.marker_size_m)
    }

    /// The image corners of a square of side `size_m` centred on the deck.
    fn square_corners_px(&self, truth: &GroundTruth, size_m: f64) -> Option<[[f64; 2]; 4]> {
        let (cam, enu_to_cam) = self.pose(truth);
        let normal = truth.deck_attitude * Vec3::z();
        if normal.dot(&(cam - truth.carrier_position_m)) <= 0.0 {
            return None;
        }
        let a = 0.5 * size_m;
        let cx = 0.5 * f64::from(self.params.resolution_px[0]);
        let cy = 0.5 * f64::from(self.params.resolution_px[1]);
        let mut out = [[0.0; 2]; 4];
        for (o, (x, y)) in out.iter_mut().zip([(-a, a), (a, a), (a, -a), (-a, -a)]) {
            let corner = truth.carrier_position_m + truth.deck_attitude * Vec3::new(x, y, 0.0);
            let p = enu_to_cam * (corner - cam);
            if p.z <= 1e-9 {
                return None;
            }
            *o = [
                cx + self.focal_px * p.x / p.z,
                cy + self.focal_px * p.y / p.z,
            ];
        }
        Some(out)
    }

    /// Whether the whole marker is in the image at `truth` (true geometry, no noise).
    pub fn marker_in_fov(&self, truth: &GroundTruth) -> bool {
        let inner = self.params.inner_marker_size_m;
        self.square_in_image(truth, self.params.marker_size_m)
            || (inner > 0.0 && self.square_in_image(truth, inner))
    }

    fn square_in_image(&self, truth: &GroundTruth, size_m: f64) -> bool {
        let w = f64::from(self.params.resolution_px[0]);
        let h = f64::from(self.params.resolution_px[1]);
        self.square_corners_px(truth, size_m).is_some_and(|c| {
            c.iter()
                .all(|[u, v]| (0.0..=w).contains(u) && (0.0..=h).contains(v))
        })
    }

    /// Call once per physics step with the current truth; returns the detection due now, if any
    /// (see the module doc).
    pub fn sample(&mut self, truth: &GroundTruth) -> Option<CameraMeasurement> {
        let t = truth.time_s;
        if self.capture_clock.due(t, self.params.rate_hz) {
            self.capture(truth);
        }
        deliver_due(&mut self.in_flight, t)
    }

    fn capture(&mut self, truth: &GroundTruth) {
        let u: f64 = self.rng.random();
        let n = Vec3::new(
            self.rng.sample(StandardNormal),
            self.rng.sample(StandardNormal),
            self.rng.sample(StandardNormal),
        );
        if u < self.params.dropout_prob || !self.marker_in_fov(truth) {
            return;
        }
        let (cam, enu_to_cam) = self.pose(truth);
        let rel = truth.carrier_position_m - cam;
        let measured = rel + self.bias + self.std.component_mul(&n);
        if self.in_flight.len() == self.in_flight.capacity() {
            self.in_flight.pop_front(); // cannot happen with the computed capacity
        }
        self.in_flight.push_back(CameraMeasurement {
            capture_t_s: truth.time_s,
            deliver_t_s: truth.time_s + self.params.latency_s,
            marker_camera_m: enu_to_cam * measured,
            covariance_camera_m2: enu_to_cam
                * Mat3::from_diagonal(&self.std.component_mul(&self.std))
                * enu_to_cam.transpose(),
            truth_marker_camera_m: enu_to_cam * rel,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::ContactState;
    use remora_core::Quat;

    fn truth(t: f64, follower: Vec3, attitude: Quat, carrier: Vec3) -> GroundTruth {
        GroundTruth {
            time_s: t,
            follower_position_m: follower,
            follower_velocity_m_s: Vec3::zeros(),
            follower_attitude: attitude,
            follower_body_rate_flu_rad_s: Vec3::zeros(),
            follower_thrust_n: 0.0,
            follower_armed: true,
            carrier_position_m: carrier,
            carrier_velocity_m_s: Vec3::zeros(),
            carrier_acceleration_m_s2: Vec3::zeros(),
            deck_attitude: Quat::identity(),
            deck_radius_m: 0.25,
            wind_m_s2: Vec3::zeros(),
            contact: ContactState::Airborne,
        }
    }

    fn level_above(t: f64, height: f64) -> GroundTruth {
        truth(
            t,
            Vec3::new(0.0, 0.0, 1.0 + height),
            Quat::identity(),
            Vec3::new(0.0, 0.0, 1.0),
        )
    }

    fn zero_latency(p: CameraModelParams) -> CameraModelParams {
        CameraModelParams {
            latency_s: 0.0,
            ..p
        }
    }

    #[test]
    fn known_geometry_without_noise() {
        // GIVEN a perfect camera 1 m straight above the marker, level
        let mut cam = CameraModel::new(&zero_latency(CameraModelParams::default().noiseless()), 1);
        // THEN the marker is on the optical axis at 1 m
        let m = cam.sample(&level_above(0.0, 1.0)).unwrap();
        assert!(
            (m.marker_camera_m - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-12,
            "{m:?}"
        );
        assert_eq!(m.marker_camera_m, m.truth_marker_camera_m);
        // AND a marker 0.2 m east of (= ahead of, at yaw 0) the Follower is towards the image top
        let t = truth(
            1.0,
            Vec3::new(0.0, 0.0, 2.0),
            Quat::identity(),
            Vec3::new(0.2, 0.0, 1.0),
        );
        let m = cam.sample(&t).unwrap();
        assert!(
            (m.marker_camera_m - Vec3::new(0.0, -0.2, 1.0)).norm() < 1e-12,
            "{m:?}"
        );
        // AND with the Follower yawed 90° (facing north) the same marker is to the image right
        let yawed = Quat::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let m = cam
            .sample(&truth(
                2.0,
                Vec3::new(0.0, 0.0, 2.0),
                yawed,
                Vec3::new(0.2, 0.0, 1.0),
            ))
            .unwrap();
        assert!(
            (m.marker_camera_m - Vec3::new(0.2, 0.0, 1.0)).norm() < 1e-12,
            "{m:?}"
        );
    }

    #[test]
    fn camera_offset_is_applied_in_the_body_frame() {
        // camera 0.1 m ahead of the centre of mass (FLU +x)
        let mut p = zero_latency(CameraModelParams::default().noiseless());
        p.mount.offset_body_m = [0.1, 0.0, 0.0];
        let mut cam = CameraModel::new(&p, 1);
        let m = cam.sample(&level_above(0.0, 1.0)).unwrap();
        // the marker, straight below the centre of mass, is 0.1 m behind the camera: image bottom
        assert!(
            (m.marker_camera_m - Vec3::new(0.0, 0.1, 1.0)).norm() < 1e-12,
            "{m:?}"
        );
    }

    #[test]
    fn rate_and_latency() {
        // GIVEN the default camera called every 2 ms for 10 s
        let mut cam = CameraModel::new(&CameraModelParams::default(), 1);
        let dt = 0.002;
        let mut got = Vec::new();
        for k in 0..=5000 {
            let t = k as f64 * dt;
            if let Some(m) = cam.sample(&level_above(t, 1.0)) {
                // delivered at the first step at or after capture + latency
                assert!((m.deliver_t_s - m.capture_t_s - 0.03).abs() < 1e-12);
                assert!(
                    t + 1e-9 >= m.deliver_t_s && t - m.deliver_t_s < dt,
                    "{t} {m:?}"
                );
                got.push(m);
            }
        }
        // THEN 30 Hz: captures at t_k = k/30 rounded up to the step (the last one, 9.967 s,
        // is delivered at 9.998 s)
        assert_eq!(got.len(), 300);
        for (k, m) in got.iter().enumerate() {
            let tk = k as f64 / 30.0;
            assert!(
                m.capture_t_s + 1e-9 >= tk && m.capture_t_s - tk < dt,
                "{k}: {}",
                m.capture_t_s
            );
        }
    }

    #[test]
    fn bias_and_noise_statistics_match_table_one() {
        // GIVEN the default camera 1.5 m above the marker, Follower yawed (the error is in ENU)
        let q = Quat::from_euler_angles(0.05, -0.03, 0.8);
        let mut cam = CameraModel::new(&zero_latency(CameraModelParams::table_one()), 11);
        let n = 20_000;
        let mut errs = Vec::with_capacity(n);
        let mut k = 0;
        while errs.len() < n {
            let gt = truth(
                k as f64 / 30.0,
                Vec3::new(0.1, -0.1, 2.5),
                q,
                Vec3::new(0.0, 0.0, 1.0),
            );
            if let Some(m) = cam.sample(&gt) {
                // back to ENU: R_f C_bcᵀ
                let to_enu =
                    q.to_rotation_matrix().into_inner() * down_camera_from_body().transpose();
                errs.push(to_enu * (m.marker_camera_m - m.truth_marker_camera_m));
            }
            k += 1;
        }
        let mean = errs.iter().sum::<Vec3>() / n as f64;
        let var = errs
            .iter()
            .map(|e| (e - mean).component_mul(&(e - mean)))
            .sum::<Vec3>()
            / (n - 1) as f64;
        let std = var.map(f64::sqrt);
        // AND every measurement's covariance is that noise, turned into the camera frame
        // (checked on the sample covariance of the camera-frame errors, off-diagonals included)
        let enu_to_cam = down_camera_from_body() * q.to_rotation_matrix().into_inner().transpose();
        let cam_errs: Vec<Vec3> = errs.iter().map(|e| enu_to_cam * (e - mean)).collect();
        let sample_cov = cam_errs.iter().map(|e| e * e.transpose()).sum::<Mat3>() / (n - 1) as f64;
        let published = CameraModel::new(&zero_latency(CameraModelParams::table_one()), 11)
            .sample(&truth(
                0.0,
                Vec3::new(0.1, -0.1, 2.5),
                q,
                Vec3::new(0.0, 0.0, 1.0),
            ))
            .unwrap()
            .covariance_camera_m2;
        // within 4 standard errors of each entry (≈ σ_i σ_j √(2/n) ≤ 0.077² · 0.01)
        assert!(
            (sample_cov - published).abs().max() < 4.0 * 0.077 * 0.077 * 0.01,
            "{sample_cov} vs {published}"
        );
        assert!((published - published.transpose()).abs().max() < 1e-15);
        // THEN μ within 4 standard errors (σ/√n ≤ 0.00055 m), σ within 3 %
        let mu = Vec3::new(0.042, 0.014, 0.045);
        let sigma = Vec3::new(0.042, 0.035, 0.077);
        for i in 0..3 {
            assert!(
                (mean[i] - mu[i]).abs() < 4.0 * sigma[i] / (n as f64).sqrt(),
                "axis {i}: {mean:?}"
            );
            assert!((std[i] / sigma[i] - 1.0).abs() < 0.03, "axis {i}: {std:?}");
        }
        // AND the vertical bias makes the marker look closer (height underestimated, Remark 8)
        let m = CameraModel::new(
            &zero_latency(CameraModelParams {
                noise_std_enu_m: [0.0; 3],
                ..CameraModelParams::table_one()
            }),
            1,
        )
        .sample(&level_above(0.0, 1.0))
        .unwrap();
        assert!((m.marker_camera_m.z - (1.0 - 0.045)).abs() < 1e-12);
        // AND the default (remora's detector) reads the range 9 mm long
        let m = CameraModel::new(
            &zero_latency(CameraModelParams {
                noise_std_enu_m: [0.0; 3],
                ..Default::default()
            }),
            1,
        )
        .sample(&level_above(0.0, 1.0))
        .unwrap();
        assert!((m.marker_camera_m.z - (1.0 + 0.009)).abs() < 1e-12);
    }

    #[test]
    fn dropout_fraction() {
        let p = zero_latency(CameraModelParams {
            dropout_prob: 0.3,
            ..Default::default()
        });
        let mut cam = CameraModel::new(&p, 5);
        let n = 20_000;
        let got = (0..n)
            .filter(|k| cam.sample(&level_above(*k as f64 / 30.0, 1.0)).is_some())
            .count();
        let frac = 1.0 - got as f64 / n as f64;
        assert!((frac - 0.3).abs() < 0.015, "{frac}");
        let mut never = CameraModel::new(
            &CameraModelParams {
                dropout_prob: 1.0,
                ..p
            },
            5,
        );
        assert!((0..100).all(|k| never.sample(&level_above(k as f64 / 30.0, 1.0)).is_none()));
    }

    #[test]
    fn marker_leaves_the_image_below_the_minimum_height() {
        // Remark 9: with QVGA, 60° hfov (46.8° vertical) and a 0.15 m marker the marker fits
        // down to 0.075 / tan(23.4°) = 0.1732 m
        let cam = CameraModel::new(&CameraModelParams::default(), 1);
        let z_min = cam.min_visible_height_m();
        assert!((z_min - 0.075 / (120.0 / cam.focal_length_px())).abs() < 1e-12);
        assert!((z_min - 0.1732).abs() < 1e-4, "{z_min}");
        assert!(
            (cam.vertical_fov_deg() - 46.83).abs() < 0.01,
            "{}",
            cam.vertical_fov_deg()
        );
        assert!(cam.marker_in_fov(&level_above(0.0, z_min + 1e-4)));
        assert!(!cam.marker_in_fov(&level_above(0.0, z_min - 1e-4)));
        // and sample() follows the same rule
        let mut s = CameraModel::new(&zero_latency(CameraModelParams::default()), 1);
        assert!(s.sample(&level_above(0.0, z_min - 1e-4)).is_none());
        assert!(s.sample(&level_above(1.0, z_min + 1e-4)).is_some());
    }

    #[test]
    fn marker_leaves_the_image_sideways_and_behind() {
        let cam = CameraModel::new(&CameraModelParams::default(), 1);
        // at 1 m the image spans ±tan(30°) = ±0.577 m across (ENU y at yaw 0) and ±0.433 m along
        let at = |x: f64, y: f64| {
            truth(
                0.0,
                Vec3::new(x, y, 2.0),
                Quat::identity(),
                Vec3::new(0.0, 0.0, 1.0),
            )
        };
        let half_across = 30.0_f64.to_radians().tan() - 0.075;
        let half_along = 120.0 / cam.focal_length_px() - 0.075;
        assert!(
            cam.marker_in_fov(&at(0.0, half_across - 1e-3))
                && !cam.marker_in_fov(&at(0.0, half_across + 1e-3))
        );
        assert!(
            cam.marker_in_fov(&at(half_along - 1e-3, 0.0))
                && !cam.marker_in_fov(&at(half_along + 1e-3, 0.0))
        );
        // a strong roll turns the camera away
        let rolled = truth(
            0.0,
            Vec3::new(0.0, 0.0, 2.0),
            Quat::from_euler_angles(0.6, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
        );
        assert!(!cam.marker_in_fov(&rolled));
        // under the deck: no detection, no projection
        let below = truth(
            0.0,
            Vec3::new(0.0, 0.0, 0.5),
            Quat::identity(),
            Vec3::new(0.0, 0.0, 1.0),
        );
        assert!(cam.marker_corners_px(&below).is_none() && !cam.marker_in_fov(&below));
        // upside down above the marker: behind the camera
        let flipped = truth(
            0.0,
            Vec3::new(0.0, 0.0, 2.0),
            Quat::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
        );
        assert!(cam.marker_corners_px(&flipped).is_none());
    }

    #[test]
    fn corners_follow_the_deck_tilt() {
        let cam = CameraModel::new(&CameraModelParams::default(), 1);
        let mut t = level_above(0.0, 1.0);
        let level = cam.marker_corners_px(&t).unwrap();
        // level: a square centred on the principal point, side f · 0.15 / 1 px
        let side = cam.focal_length_px() * 0.15;
        assert!(
            ((level[1][0] - level[0][0]).abs() - side).abs() < 1e-9
                || ((level[1][1] - level[0][1]).abs() - side).abs() < 1e-9
        );
        let centre = level
            .iter()
            .fold([0.0, 0.0], |a, c| [a[0] + c[0] / 4.0, a[1] + c[1] / 4.0]);
        assert!((centre[0] - 160.0).abs() < 1e-9 && (centre[1] - 120.0).abs() < 1e-9);
        // tilted deck: the near edge looks longer than the far edge
        t.deck_attitude = Quat::from_euler_angles(0.3, 0.0, 0.0);
        let tilted = cam.marker_corners_px(&t).unwrap();
        assert_ne!(tilted, level);
    }

    #[test]
    fn same_seed_same_measurements() {
        let run = |seed| {
            let mut cam = CameraModel::new(
                &CameraModelParams {
                    dropout_prob: 0.2,
                    ..Default::default()
                },
                seed,
            );
            (0..3000)
                .filter_map(|k| cam.sample(&level_above(k as f64 * 0.002, 1.2)))
                .collect::<Vec<_>>()
        };
        let a = run(9);
        assert!(!a.is_empty());
        assert_eq!(a, run(9));
        assert_ne!(a, run(10));
    }

    #[test]
    fn validation_names_the_keys() {
        let mut p = CameraModelParams {
            rate_hz: 0.0,
            dropout_prob: 1.5,
            resolution_px: [0, 240],
            ..Default::default()
        };
        p.mount.rotation_body_to_camera[0][0] = 2.0;
        let mut c = Checker::new();
        c.section("camera", |c| p.validate(c));
        let text = c.finish().unwrap_err().to_string();
        for key in [
            "camera.rate_hz",
            "camera.dropout_prob",
            "camera.resolution_px",
            "camera.mount.rotation_body_to_camera",
        ] {
            assert!(text.contains(key), "{key}: {text}");
        }
        let mut ok = Checker::new();
        CameraModelParams::default().validate(&mut ok);
        assert!(ok.finish().is_ok());
    }

    #[test]
    fn params_parse_from_toml() {
        let p: CameraModelParams =
            toml::from_str("rate_hz = 4.0\n[mount]\noffset_body_m = [0.05, 0.0, -0.02]\n").unwrap();
        assert_eq!(p.rate_hz, 4.0);
        assert_eq!(
            p.mount.rotation_body_to_camera,
            CameraMount::default().rotation_body_to_camera
        );
        assert!(toml::from_str::<CameraModelParams>("fov_deg = 60.0\n").is_err());
    }
}

#[cfg(test)]
mod nested_marker_tests {
    use super::*;
    use crate::{FollowerState, World, WorldParams};

    #[test]
    fn a_nested_marker_is_seen_below_the_large_one() {
        // GIVEN the default camera with a 4 cm marker nested in the 15 cm one
        let params = CameraModelParams {
            inner_marker_size_m: 0.04,
            ..CameraModelParams::default()
        };
        let nested = CameraModel::new(&params, 1);
        let single = CameraModel::new(&CameraModelParams::default(), 1);
        // THEN it stays visible well below where the large marker leaves the image
        assert!(nested.min_visible_height_m() < 0.05);
        assert!(single.min_visible_height_m() > 0.17);
        // (the default Carrier hovers at [0, 0, 1] m)
        let params = WorldParams::default();
        let start = FollowerState::hovering(Vec3::new(0.03, 0.0, 1.12), &params.follower);
        let truth = World::new(&params, start, 1).unwrap().truth();
        assert!(nested.marker_in_fov(&truth));
        assert!(!single.marker_in_fov(&truth));
    }
}
