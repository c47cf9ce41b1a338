//! `[vision]`: the Python vision process's settings (camera source, calibration, marker layout)
//! and `[vision.render]`, the SITL render camera's image formation. The Python side
//! (`services/vision/remora_vision/config.py`) reads the same keys with the same defaults;
//! this struct makes the Rust loaders accept and validate them (one file for the whole graph).

use remora_core::check::Checker;
use serde::{Deserialize, Serialize};

/// One marker of a custom layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerSpec {
    /// ArUco id.
    pub id: u32,
    /// Side, m, > 0.
    pub size_m: f64,
    /// Offset of the marker's centre from the deck centre, m, deck frame.
    pub offset_m: [f64; 2],
}

/// `[vision.render]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Lens distortion k1 k2 p1 p2 k3 (OpenCV); the detector is told.
    pub distortion: [f64; 5],
    /// Optical blur, Gaussian σ, px, ≥ 0.
    pub blur_sigma_px: f64,
    /// Smear by the image motion during the exposure.
    pub motion_blur: bool,
    /// Sensor noise σ, grey levels (0..255), ≥ 0.
    pub noise_std: f64,
    /// Exposure time, s, > 0.
    pub exposure_s: f64,
    /// Relative amplitude of the auto-exposure swing, [0, 1).
    pub exposure_variation: f64,
    /// Period of the exposure swing, s, > 0.
    pub exposure_period_s: f64,
    /// Render at k × resolution then area-average, 1..=4.
    pub supersample: u32,
    /// Marker texture resolution, px/m, > 0.
    pub texture_px_per_m: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            distortion: [-0.08, 0.02, 0.0, 0.0, 0.0],
            blur_sigma_px: 0.5,
            motion_blur: true,
            noise_std: 2.0,
            exposure_s: 0.008,
            exposure_variation: 0.25,
            exposure_period_s: 9.0,
            supersample: 2,
            texture_px_per_m: 2000.0,
            seed: 1,
        }
    }
}

/// `[vision]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisionConfig {
    /// "auto" (shared-memory frames with a scenario, else V4L2) | "shm" | "v4l2" | "video" | "images".
    pub source: String,
    /// V4L2 device path or index.
    pub device: String,
    /// Video file or image folder (replay).
    pub path: String,
    /// OpenCV YAML/JSON calibration file; "" = the ideal camera.
    pub calibration: String,
    /// "single" | "nested".
    pub layout: String,
    /// Nested layout: side of the centre marker, m.
    pub small_marker_size_m: f64,
    /// OpenCV ArUco dictionary name.
    pub dictionary: String,
    /// A custom layout (overrides `layout`).
    pub markers: Option<Vec<MarkerSpec>>,
    /// Search around the last detection first.
    pub roi: bool,
    /// px, [width, height] of the vehicle's camera (a scenario's [camera] overrides).
    pub resolution: [u32; 2],
    /// Hz.
    pub rate_hz: f64,
    /// Horizontal field of view, deg.
    pub fov_deg: f64,
    /// Side of the main marker, m.
    pub marker_size_m: f64,
    /// V4L2 manual exposure, s; 0 = automatic.
    pub exposure_s: f64,
    /// No frame for this long: status "camera dead", s.
    pub frame_timeout_s: f64,
    pub render: RenderConfig,
}

impl Default for VisionConfig {
    fn default() -> Self {
        Self {
            source: "auto".into(),
            device: "/dev/video0".into(),
            path: String::new(),
            calibration: String::new(),
            layout: "single".into(),
            small_marker_size_m: 0.05,
            dictionary: "DICT_4X4_50".into(),
            markers: None,
            roi: true,
            resolution: [320, 240],
            rate_hz: 30.0,
            fov_deg: 60.0,
            marker_size_m: 0.15,
            exposure_s: 0.0,
            frame_timeout_s: 0.5,
            render: RenderConfig::default(),
        }
    }
}

impl VisionConfig {
    pub(crate) fn validate(&self, c: &mut Checker) {
        let one_of = |c: &mut Checker, key: &str, v: &str, allowed: &[&str]| {
            if !allowed.contains(&v) {
                c.fail(key, format!("must be one of {allowed:?} (got {v:?})"));
            }
        };
        one_of(
            c,
            "source",
            &self.source,
            &["auto", "shm", "v4l2", "video", "images"],
        );
        one_of(c, "layout", &self.layout, &["single", "nested"]);
        c.positive("small_marker_size_m", self.small_marker_size_m);
        c.positive("marker_size_m", self.marker_size_m);
        c.in_range("rate_hz", self.rate_hz, 0.1, 1000.0);
        c.in_range("fov_deg", self.fov_deg, 1.0, 179.0);
        c.non_negative("exposure_s", self.exposure_s);
        c.positive("frame_timeout_s", self.frame_timeout_s);
        for (i, m) in self.markers.iter().flatten().enumerate() {
            c.positive(&format!("markers[{i}].size_m"), m.size_m);
            c.finite(&format!("markers[{i}].offset_m"), &m.offset_m);
        }
        c.section("render", |r| {
            let p = &self.render;
            r.finite("distortion", &p.distortion);
            r.non_negative("blur_sigma_px", p.blur_sigma_px);
            r.non_negative("noise_std", p.noise_std);
            r.positive("exposure_s", p.exposure_s);
            r.in_range("exposure_variation", p.exposure_variation, 0.0, 0.99);
            r.positive("exposure_period_s", p.exposure_period_s);
            if !(1..=4).contains(&p.supersample) {
                r.fail(
                    "supersample",
                    format!("must be in [1, 4] (got {})", p.supersample),
                );
            }
            r.positive("texture_px_per_m", p.texture_px_per_m);
        });
    }
}
