//! The clipped-step fit of the vision's edge-line corner model, compiled: the same
//! Levenberg–Marquardt as the Python reference `remora_vision.corners._fit_steps` (which the
//! tests compare it with), step for step. No PyO3 here (the module's `fit_steps` wraps it).
//!
//! Reads the pixels of a marker's sides — per pixel its offset across the side `t` and along it
//! `u` (px, from the side's profile centre line) and its grey level `v` — grouped by side, and a
//! start; writes the fitted parameters `(D, A, σ_0.., e_0.., k_0..)` of
//! `v ≈ D + A Φ((t − e_j − k_j u) / σ_j)`: one ink level `D` and step `A` (grey levels) for the
//! marker, each side `j` its blur `σ_j` (px) and line `e_j + k_j u` (px). A pixel at or above
//! the clip level only says the level there is at least the clip (a residual only where the
//! model falls below it). `None` is a failed fit: not converged within the step cap, or not
//! finite.

/// The fit's limits (the Python module passes its own constants: one source for each).
#[derive(Debug, Clone, Copy)]
pub struct FitOptions {
    /// Steps before the fit counts as failed (`corners.FIT_MAX_STEPS`).
    pub max_steps: usize,
    /// A grey level at or above this may be clipped (`corners.CLIP_LEVEL`).
    pub clip_level: f64,
    /// Converged when no parameter moves by more than this in one step (`corners.FIT_STEP_TOL`;
    /// px for the edges and blurs, grey levels for D and A).
    pub step_tol: f64,
}

/// The standard normal CDF Φ(z) (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7) and its density
/// φ(z), sharing one exponential: the formula of `corners._phi`.
pub fn phi(z: f64) -> (f64, f64) {
    let gauss = (-0.5 * z * z).exp();
    let t = 1.0 / (1.0 + (0.3275911 / std::f64::consts::SQRT_2) * z.abs());
    let poly = t
        * (0.254829592
            + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
    let cdf = 0.5 + (0.5 - 0.5 * poly * gauss).copysign(z);
    (cdf, gauss * (1.0 / (2.0 * std::f64::consts::PI).sqrt()))
}

/// The model at one parameter vector: per pixel z, Φ(z), φ(z) and the residual v − model
/// (clipped pixels: not below 0), and the cost Σ r².
struct Eval {
    z: Vec<f64>,
    cdf: Vec<f64>,
    dens: Vec<f64>,
    r: Vec<f64>,
    cost: f64,
}

struct Problem<'a> {
    t: &'a [f64],
    u: &'a [f64],
    v: &'a [f64],
    /// The pixels of each side: `sides[j]..sides[j + 1]`.
    sides: Vec<usize>,
    clip: Vec<bool>,
    m: usize,
}

impl Problem<'_> {
    fn eval(&self, p: &[f64], out: &mut Eval) {
        let m = self.m;
        let mut cost = 0.0;
        for j in 0..m {
            let (sig, e, k) = (p[2 + j], p[2 + m + j], p[2 + 2 * m + j]);
            for i in self.sides[j]..self.sides[j + 1] {
                let z = (self.t[i] - e - k * self.u[i]) / sig;
                let (cdf, dens) = phi(z);
                let mut r = self.v[i] - p[0] - p[1] * cdf;
                if self.clip[i] && r < 0.0 {
                    r = 0.0; // NaN stays NaN (as np.maximum)
                }
                out.z[i] = z;
                out.cdf[i] = cdf;
                out.dens[i] = dens;
                out.r[i] = r;
                cost += r * r;
            }
        }
        out.cost = cost;
    }
}

/// Why the inputs cannot be fitted (the module turns it into `ValueError`).
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeError(pub String);

impl std::fmt::Display for ShapeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Fits the sides' pixels (module doc). `t`, `u`, `v`: one value per pixel, the pixels of side 0
/// first, then side 1, …; `counts`: pixels per side; `start`: `2 + 3 × counts.len()` parameters.
/// Stops when the cost falls by less than 1e-6 of itself or no parameter moves by more than
/// `step_tol` (converged: the parameters), when no damping lowers the cost (a minimum: the
/// parameters), or after `max_steps` steps (`None`).
pub fn fit_steps(
    t: &[f64],
    u: &[f64],
    v: &[f64],
    counts: &[usize],
    start: &[f64],
    opts: &FitOptions,
) -> Result<Option<Vec<f64>>, ShapeError> {
    let m = counts.len();
    let n = v.len();
    if t.len() != n || u.len() != n {
        return Err(ShapeError(format!(
            "t, u and v must have one value per pixel (got {}, {}, {})",
            t.len(),
            u.len(),
            n
        )));
    }
    if counts.iter().sum::<usize>() != n {
        return Err(ShapeError(format!(
            "counts must add up to the pixels (got {} for {n})",
            counts.iter().sum::<usize>()
        )));
    }
    let np = 2 + 3 * m;
    if m == 0 || start.len() != np {
        return Err(ShapeError(format!(
            "start must hold 2 + 3 × sides = {np} parameters for {m} sides (got {}); sides ≥ 1",
            start.len()
        )));
    }
    let sides: Vec<usize> = std::iter::once(0)
        .chain(counts.iter().scan(0, |end, &c| {
            *end += c;
            Some(*end)
        }))
        .collect();
    let clip: Vec<bool> = v.iter().map(|&x| x >= opts.clip_level).collect();
    let problem = Problem {
        t,
        u,
        v,
        sides,
        clip,
        m,
    };
    let new_eval = || Eval {
        z: vec![0.0; n],
        cdf: vec![0.0; n],
        dens: vec![0.0; n],
        r: vec![0.0; n],
        cost: 0.0,
    };
    let finite = |p: &[f64]| p.iter().all(|x| x.is_finite());

    let mut par = start.to_vec();
    let mut cur = new_eval();
    let mut trial = new_eval();
    problem.eval(&par, &mut cur);
    let mut lam = 1e-3;
    let mut jtj = nalgebra::DMatrix::<f64>::zeros(np, np);
    let mut jtr = nalgebra::DVector::<f64>::zeros(np);
    let mut cand = vec![0.0; np];
    for _ in 0..opts.max_steps {
        // JᵀJ and Jᵀr of ∂model/∂p: each pixel's row has five non-zeros, D, A and its side's
        // σ, e, k (a clipped pixel the model is above has a zero row). Every entry is summed
        // over its pixels in pixel order: D and A's 2 × 2 block over all of them, the rest over
        // one side's (entries between two sides stay zero).
        jtj.fill(0.0);
        jtr.fill(0.0);
        let (mut da, mut da_r) = ([[0.0f64; 2]; 2], [0.0f64; 2]);
        for j in 0..m {
            let cols = [0, 1, 2 + j, 2 + m + j, 2 + 2 * m + j];
            let (mut block, mut block_r) = ([[0.0f64; 5]; 5], [0.0f64; 5]);
            for i in problem.sides[j]..problem.sides[j + 1] {
                let r = cur.r[i];
                if problem.clip[i] && r == 0.0 {
                    continue;
                }
                let g = -par[1] * cur.dens[i] / par[2 + j];
                let row = [1.0, cur.cdf[i], g * cur.z[i], g, g * problem.u[i]];
                for a in 0..5 {
                    let (acc, acc_r) = if a < 2 {
                        (&mut da[a][..], &mut da_r[a])
                    } else {
                        (&mut block[a][..2], &mut block_r[a])
                    };
                    *acc_r += row[a] * r;
                    for (b, x) in acc.iter_mut().enumerate() {
                        *x += row[a] * row[b];
                    }
                    for b in 2..5 {
                        block[a][b] += row[a] * row[b];
                    }
                }
            }
            for a in 0..5 {
                for b in 0..5 {
                    if a >= 2 || b >= 2 {
                        jtj[(cols[a], cols[b])] = block[a][b];
                    }
                }
                if a >= 2 {
                    jtr[cols[a]] = block_r[a];
                }
            }
        }
        for a in 0..2 {
            jtr[a] = da_r[a];
            for b in 0..2 {
                jtj[(a, b)] = da[a][b];
            }
        }
        let damp: Vec<f64> = (0..np).map(|k| jtj[(k, k)] + 1e-9).collect();
        let step = loop {
            let mut a = jtj.clone();
            for (k, d) in damp.iter().enumerate() {
                a[(k, k)] += lam * d;
            }
            let step = match a.clone().cholesky() {
                Some(ch) => ch.solve(&jtr),
                None => a
                    .lu()
                    .solve(&jtr)
                    .unwrap_or_else(|| nalgebra::DVector::from_element(np, f64::NAN)),
            };
            for k in 0..np {
                cand[k] = par[k] + step[k];
            }
            if cand[2..2 + m].iter().all(|&s| s > 0.1) {
                problem.eval(&cand, &mut trial);
                if trial.cost < cur.cost {
                    break step;
                }
            }
            lam *= 10.0;
            if lam > 1e6 {
                return Ok(finite(&par).then_some(par));
            }
        };
        let done = cur.cost - trial.cost < 1e-6 * cur.cost
            || step.iter().fold(0.0f64, |acc, s| acc.max(s.abs())) < opts.step_tol;
        par.copy_from_slice(&cand);
        std::mem::swap(&mut cur, &mut trial);
        lam *= 0.1;
        if done {
            return Ok(finite(&par).then_some(par));
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPTS: FitOptions = FitOptions {
        max_steps: 12,
        clip_level: 254.0,
        step_tol: 1e-4,
    };

    /// Four sides of v = ink + step Φ((t − e − k u) / σ) on a 6 × 17 pixel grid each, clipped
    /// at 255 and rounded like an 8-bit sensor, with a deterministic ±`noise` ripple.
    fn bands(
        ink: f64,
        step: f64,
        sigma: f64,
        edges: &[f64],
        noise: f64,
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<usize>) {
        let (mut t, mut u, mut v, mut counts) = (vec![], vec![], vec![], vec![]);
        for (j, &e) in edges.iter().enumerate() {
            let mut c = 0;
            for a in 0..17 {
                for b in 0..6 {
                    let (tt, uu) = (b as f64 - 2.0 + 0.1 * j as f64, a as f64 - 8.0);
                    let ripple = noise * ((7 * a + 3 * b + j) as f64).sin();
                    let x = ink + step * phi((tt - e) / sigma).0 + ripple;
                    t.push(tt);
                    u.push(uu);
                    v.push(x.round().clamp(0.0, 255.0));
                    c += 1;
                }
            }
            counts.push(c);
        }
        (t, u, v, counts)
    }

    #[test]
    fn phi_is_the_normal_cdf_to_its_bound() {
        // GIVEN tabulated values of the normal CDF (0.5 (1 + erf(z / √2)), to 16 digits)
        let table = [
            (-3.0, 0.0013498980316301035),
            (-1.96, 0.024997895148220428),
            (-0.5, 0.3085375387259869),
            (0.0, 0.5),
            (0.3, 0.6179114221889526),
            (1.0, 0.8413447460685429),
            (2.5, 0.9937903346742238),
        ];
        // WHEN Φ and φ are evaluated THEN Φ is within the formula's bound and φ is the Gaussian
        for (z, cdf) in table {
            let (c, d) = phi(z);
            assert!((c - cdf).abs() < 1.5e-7, "Φ({z}) = {c}, not {cdf}");
            let gauss = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
            assert!((d - gauss).abs() < 1e-15, "φ({z}) = {d}, not {gauss}");
        }
    }

    #[test]
    fn the_fit_recovers_the_middle_of_a_clipped_step() {
        // GIVEN four sides blurred by σ 1.1 px, ink 30, paper 320 (clipped at 255)
        let edges = [0.1, 0.25, 0.4, 0.2];
        let (t, u, v, counts) = bands(30.0, 290.0, 1.1, &edges, 2.0);
        let clipped = v.iter().filter(|&&x| x >= 254.0).count() as f64 / v.len() as f64;
        assert!(clipped > 0.25, "{clipped}");
        let mut start = vec![30.0, 2.0 * (142.5 - 30.0)];
        start.extend([0.8; 4]);
        start.extend([0.0; 8]);
        // WHEN fitted THEN the step's middle is the true one (175), not the clipped half-way
        let p = fit_steps(&t, &u, &v, &counts, &start, &OPTS)
            .unwrap()
            .expect("converges");
        let level = p[0] + 0.5 * p[1];
        assert!((level - 175.0).abs() < 3.0, "{level}");
        for (j, e) in edges.iter().enumerate() {
            assert!((p[6 + j] - e).abs() < 0.05, "side {j}: {} vs {e}", p[6 + j]);
        }
    }

    #[test]
    fn a_fit_that_does_not_converge_is_a_failed_fit() {
        // GIVEN a sharp edge against a paper that clips on most pixels WHEN capped at one step
        // THEN it is a failed fit, not where the cap stopped it
        let (t, u, v, counts) = bands(30.0, 600.0, 0.25, &[0.1, 0.25, 0.4, 0.2], 2.0);
        let mut start = vec![30.0, 225.0];
        start.extend([0.8; 4]);
        start.extend([0.0; 8]);
        let one = FitOptions {
            max_steps: 1,
            ..OPTS
        };
        assert_eq!(fit_steps(&t, &u, &v, &counts, &start, &one), Ok(None));
    }

    #[test]
    fn mismatched_inputs_are_refused() {
        // GIVEN pixels and a start WHEN a length does not match THEN an error naming what
        let (t, u, v, counts) = bands(30.0, 170.0, 0.9, &[0.0; 4], 1.0);
        let start = vec![0.0; 14];
        let err = fit_steps(&t[1..], &u, &v, &counts, &start, &OPTS).unwrap_err();
        assert!(err.0.contains("one value per pixel"), "{err}");
        let err = fit_steps(&t, &u, &v, &counts[..3], &start, &OPTS).unwrap_err();
        assert!(err.0.contains("counts"), "{err}");
        let err = fit_steps(&t, &u, &v, &counts, &start[..13], &OPTS).unwrap_err();
        assert!(err.0.contains("14 parameters"), "{err}");
    }
}
