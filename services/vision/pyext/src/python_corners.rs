//! `remora_vision._bus.edges` and `fit_steps`: the compiled edge-line corner model
//! (`crate::edges`) and its clipped-step fit (`crate::stepfit`) for `remora_vision.corners`.
//! Arrays come as bytes (`ndarray.tobytes()`: the module is built for the stable ABI, which has
//! no buffer protocol before Python 3.11): GRAY8 pixels, native-endian float64 values.

use crate::edges::{Camera, EdgeParams, Gray, distort as distort_point, edges as locate};
use crate::pose::pose_covariance as covariance;
use crate::stepfit::{FitOptions, fit_steps as fit};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

fn floats(name: &str, b: &Bound<'_, PyBytes>) -> PyResult<Vec<f64>> {
    let bytes = b.as_bytes();
    if bytes.len() % 8 != 0 {
        return Err(PyValueError::new_err(format!(
            "{name} must be float64 bytes (a multiple of 8 bytes, got {})",
            bytes.len()
        )));
    }
    Ok(bytes
        .chunks_exact(8)
        .map(|c| {
            let mut a = [0u8; 8];
            a.copy_from_slice(c);
            f64::from_ne_bytes(a)
        })
        .collect())
}

/// fit_steps(t, u, v, counts, start, max_steps, clip_level, step_tol) -> list[float] | None
///
/// The Levenberg–Marquardt fit of `corners._fit_steps` (same model, steps and stopping rules):
/// `t`, `u`, `v` the pixels' offsets across and along their side (px) and grey levels, float64
/// bytes, side after side; `counts` the pixels per side; `start` (D, A, σ_0.., e_0.., k_0..).
/// Returns the fitted parameters, or None for a failed fit (not converged within `max_steps`,
/// or not finite). `ValueError` on inconsistent lengths.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn fit_steps(
    t: &Bound<'_, PyBytes>,
    u: &Bound<'_, PyBytes>,
    v: &Bound<'_, PyBytes>,
    counts: Vec<usize>,
    start: Vec<f64>,
    max_steps: usize,
    clip_level: f64,
    step_tol: f64,
) -> PyResult<Option<Vec<f64>>> {
    let (t, u, v) = (floats("t", t)?, floats("u", u)?, floats("v", v)?);
    let opts = FitOptions {
        max_steps,
        clip_level,
        step_tol,
    };
    fit(&t, &u, &v, &counts, &start, &opts).map_err(|e| PyValueError::new_err(e.0))
}

/// pose_covariance(jac, cols, residuals, edge_sigma_px, sigma0_px) -> list[float] | None
///
/// The covariance (9 numbers, row-major 3 × 3, m²) of a pose's translation, σ² (JᵀJ)⁻¹
/// (`crate::pose`): `jac` the projections' Jacobian as float64 bytes, rows of `cols` numbers
/// whose first six are the rotation vector's and the translation's (`cv2.projectPoints`'s);
/// `residuals` the projection residuals (float64 bytes, one per row), used without
/// `edge_sigma_px`; `sigma0_px` the corner noise floor. None when JᵀJ is singular or not
/// finite. `ValueError` on inconsistent lengths.
#[pyfunction]
pub fn pose_covariance(
    jac: &Bound<'_, PyBytes>,
    cols: usize,
    residuals: &Bound<'_, PyBytes>,
    edge_sigma_px: Option<f64>,
    sigma0_px: f64,
) -> PyResult<Option<Vec<f64>>> {
    let (jac, residuals) = (floats("jac", jac)?, floats("residuals", residuals)?);
    covariance(&jac, cols, &residuals, edge_sigma_px, sigma0_px)
        .map(|c| c.map(|c| c.to_vec()))
        .map_err(PyValueError::new_err)
}

/// The camera of `camera` = (fx, skew, cx, fy, cy), px, and its distortion `dist`, checked:
/// every number finite, fx and fy > 0; `what` names the caller in the error.
fn camera_of(what: &str, camera: (f64, f64, f64, f64, f64), dist: &[f64]) -> PyResult<Camera> {
    let (fx, skew, cx, fy, cy) = camera;
    if !(fx > 0.0 && fy > 0.0 && [fx, skew, cx, fy, cy].iter().all(|v| v.is_finite())) {
        return Err(PyValueError::new_err(format!(
            "{what}: camera (fx, skew, cx, fy, cy) must be finite with fx, fy > 0 (got {camera:?})"
        )));
    }
    Ok(Camera {
        fx,
        fy,
        cx,
        cy,
        skew,
        dist: coefficients(what, dist)?,
    })
}

/// OpenCV's distortion coefficients as the 12 of `Camera` (zeros after the given ones), or
/// `ValueError` naming `what`: up to 12 finite ones, 14 with a zero tilt.
fn coefficients(what: &str, dist: &[f64]) -> PyResult<[f64; 12]> {
    let tilted = dist.len() > 12 && dist[12..].iter().any(|&x| x != 0.0);
    if dist.len() > 14 || tilted || !dist.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what}: dist must be up to 12 finite OpenCV coefficients (14 with a zero tilt), got {dist:?}"
        )));
    }
    let mut coeffs = [0.0; 12];
    for (c, d) in coeffs.iter_mut().zip(dist) {
        *c = *d;
    }
    Ok(coeffs)
}

/// distort(points, camera, dist) -> list[float]
///
/// Undistorted pixels to distorted ones (`corners.distort`: `cv2.projectPoints` of their
/// normalised points, to rounding): `points` x0, y0, x1, y1, … (px); `camera` (fx, skew, cx,
/// fy, cy) of the camera matrix (the skew unused, as projectPoints); `dist` OpenCV's
/// coefficients (up to 12; 14 with a zero tilt). `ValueError` on an odd count or a bad camera.
#[pyfunction]
pub fn distort(
    points: Vec<f64>,
    camera: (f64, f64, f64, f64, f64),
    dist: Vec<f64>,
) -> PyResult<Vec<f64>> {
    if !points.len().is_multiple_of(2) {
        return Err(PyValueError::new_err(format!(
            "distort: points must be x, y pairs (got {} numbers)",
            points.len()
        )));
    }
    let cam = camera_of("distort", camera, &dist)?;
    Ok(points
        .chunks_exact(2)
        .flat_map(|p| distort_point(&cam, [p[0], p[1]]))
        .collect())
}

fn param(params: &Bound<'_, PyDict>, key: &str) -> PyResult<f64> {
    params
        .get_item(key)?
        .ok_or_else(|| PyValueError::new_err(format!("edges: params has no {key:?}")))?
        .extract::<f64>()
        .map_err(|e| PyValueError::new_err(format!("edges: params[{key:?}]: {e}")))
}

fn edge_params(params: &Bound<'_, PyDict>) -> PyResult<EdgeParams> {
    let count = |key: &str, least: f64| -> PyResult<usize> {
        let x = param(params, key)?;
        if !((least..=1e6).contains(&x) && x.fract() == 0.0) {
            return Err(PyValueError::new_err(format!(
                "edges: params[{key:?}] must be a whole number in [{least}, 1e6] (got {x})"
            )));
        }
        Ok(x as usize)
    };
    Ok(EdgeParams {
        side_span: (
            param(params, "side_span_from")?,
            param(params, "side_span_to")?,
        ),
        half_cell_fraction: param(params, "half_cell_fraction")?,
        max_half_px: param(params, "max_half_px")?,
        min_side_px: param(params, "min_side_px")?,
        small_cell_px: param(params, "small_cell_px")?,
        profile_samples: count("profile_samples", 4.0)?,
        clipped_fraction: param(params, "clipped_fraction")?,
        fit: FitOptions {
            max_steps: count("fit_max_steps", 1.0)?,
            clip_level: param(params, "clip_level")?,
            step_tol: param(params, "fit_step_tol")?,
        },
    })
}

/// The located corners: (corners as 8 floats, undistorted px, row-major (4, 2); σ per
/// coordinate, px; clipped).
type Located = (Vec<f64>, f64, bool);

/// edges(gray, window, frame_size, corners, cells, camera, dist, fit_clipped, interior_ink, params)
/// -> (corners, sigma_px, clipped) | None
///
/// One pass of `corners._edges` (the same profiles, levels, clipped-step fit, lines and
/// corners): `gray` the GRAY8 pixels of the `window` (x0, y0, width, height) of a frame of
/// `frame_size` (width, height); `corners` the marker's 4 distorted image corners (8 floats);
/// `cells` its side in cells; `camera` (fx, skew, cx, fy, cy) of the camera matrix; `dist`
/// OpenCV's distortion coefficients (up to 12; 14 with a zero tilt); `interior_ink` the
/// interior's dark quantile when a cell is small, else None; `params` the model's constants by
/// name (`corners.EDGE_PARAMS`). None when an edge cannot be located. `ValueError` on
/// inconsistent inputs.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn edges(
    gray: &Bound<'_, PyBytes>,
    window: (usize, usize, usize, usize),
    frame_size: (usize, usize),
    corners: Vec<f64>,
    cells: f64,
    camera: (f64, f64, f64, f64, f64),
    dist: Vec<f64>,
    fit_clipped: bool,
    interior_ink: Option<f64>,
    params: &Bound<'_, PyDict>,
) -> PyResult<Option<Located>> {
    let data = gray.as_bytes();
    let (x0, y0, width, height) = window;
    if data.len() != width * height {
        return Err(PyValueError::new_err(format!(
            "edges: gray holds {} bytes, the window {width} × {height} needs {}",
            data.len(),
            width * height
        )));
    }
    if x0 + width > frame_size.0 || y0 + height > frame_size.1 {
        return Err(PyValueError::new_err(format!(
            "edges: the window {window:?} is not inside the frame {frame_size:?}"
        )));
    }
    if corners.len() != 8 || !corners.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "edges: corners must be 8 finite floats (got {:?})",
            corners
        )));
    }
    let cam = camera_of("edges", camera, &dist)?;
    if !(cells >= 1.0 && cells.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "edges: cells must be ≥ 1 (got {cells})"
        )));
    }
    let img = Gray {
        data,
        x0,
        y0,
        width,
        height,
        frame_width: frame_size.0,
        frame_height: frame_size.1,
    };
    let c = [
        [corners[0], corners[1]],
        [corners[2], corners[3]],
        [corners[4], corners[5]],
        [corners[6], corners[7]],
    ];
    let p = edge_params(params)?;
    Ok(
        locate(&img, &c, cells, &cam, fit_clipped, interior_ink, &p).map(|e| {
            (
                e.corners.iter().flatten().copied().collect(),
                e.sigma_px,
                e.clipped,
            )
        }),
    )
}
