//! `remora_vision._bus.fit_steps`: the compiled clipped-step fit (`crate::stepfit`) for
//! `remora_vision.corners`. The pixels come as native-endian float64 bytes (`ndarray.tobytes()`:
//! the module is built for the stable ABI, which has no buffer protocol before Python 3.11).

use crate::stepfit::{FitOptions, fit_steps as fit};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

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
