//! The edge-line corner model of the vision, compiled: one pass of
//! `remora_vision.corners._edges` (the Python reference the tests compare it with), the same
//! arithmetic step for step. No PyO3 here (the module's `edges` wraps it).
//!
//! Reads a GRAY8 frame (or the part of it around the marker), the four distorted image corners
//! of one marker and the camera (intrinsics, distortion); writes the four corners in undistorted
//! pixels (the pinhole the pose is solved on), their standard deviation per coordinate (px) and
//! whether the quiet zone clipped (the crossing level then from the clipped-step fit,
//! `crate::stepfit`). Along the middle of each side the grey-level profiles across it are
//! sampled (bilinear, as OpenCV 5's `remap` on 8-bit images: float32 weights, rounded to the
//! grey level), crossed at the half-way level between the marker's black border and the quiet
//! zone, undistorted (OpenCV's `undistortPoints` iteration), a line fitted per side (total least
//! squares) and adjacent lines intersected.

use crate::stepfit::{FitOptions, fit_steps};

/// The model's constants (`remora_vision.corners`' module constants, passed by it: one source).
#[derive(Debug, Clone, Copy)]
pub struct EdgeParams {
    /// Part of each side used (fractions of its length from its first corner).
    pub side_span: (f64, f64),
    /// Profile half-length inside the marker: this fraction of one cell, at most `max_half_px`.
    pub half_cell_fraction: f64,
    /// Longest profile half-length (px).
    pub max_half_px: f64,
    /// Shortest side located (px).
    pub min_side_px: f64,
    /// Cells smaller than this (px) take the marker's darkest level as their ink.
    pub small_cell_px: f64,
    /// Samples along a profile (at least 4: a quarter of them give each plateau's level).
    pub profile_samples: usize,
    /// The quiet zone is clipped when more than this fraction of its samples are at the clip.
    pub clipped_fraction: f64,
    /// The clipped-step fit's limits (and the clip level).
    pub fit: FitOptions,
}

/// The camera: pinhole intrinsics (px) and OpenCV's distortion coefficients (k1, k2, p1, p2,
/// k3, k4, k5, k6, s1, s2, s3, s4; missing ones are 0; all 0 = no distortion).
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// The camera matrix' skew term (k[0][1]), used only to re-project the undistorted points.
    pub skew: f64,
    pub dist: [f64; 12],
}

/// A GRAY8 image, or the window of it at (`x0`, `y0`) of size `width` × `height` (row-major,
/// contiguous), inside a frame of `frame_width` × `frame_height` pixels.
pub struct Gray<'a> {
    pub data: &'a [u8],
    pub x0: usize,
    pub y0: usize,
    pub width: usize,
    pub height: usize,
    pub frame_width: usize,
    pub frame_height: usize,
}

impl Gray<'_> {
    /// The pixel at frame coordinates (x, y); 0 outside the window (OpenCV's constant border).
    fn at(&self, x: i64, y: i64) -> f32 {
        let (wx, wy) = (x - self.x0 as i64, y - self.y0 as i64);
        if wx < 0 || wy < 0 || wx >= self.width as i64 || wy >= self.height as i64 {
            return 0.0;
        }
        f32::from(self.data[wy as usize * self.width + wx as usize])
    }

    /// Bilinear sample at (x, y) as `cv2.remap(INTER_LINEAR)` of a uint8 image with float32
    /// maps (measured: identical on 50 000 random points of OpenCV 5.1).
    fn bilinear(&self, x: f64, y: f64) -> f64 {
        let (xf, yf) = (x as f32, y as f32);
        let (jx, jy) = (xf.floor(), yf.floor());
        let (ax, ay) = (xf - jx, yf - jy);
        let (ix, iy) = (jx as i64, jy as i64);
        let (v00, v01) = (self.at(ix, iy), self.at(ix + 1, iy));
        let (v10, v11) = (self.at(ix, iy + 1), self.at(ix + 1, iy + 1));
        let p0 = v00 + (v01 - v00) * ax;
        let p1 = v10 + (v11 - v10) * ax;
        f64::from((p0 + (p1 - p0) * ay).round_ties_even().clamp(0.0, 255.0))
    }
}

/// `np.linspace(a, b, n)`: a + i (b − a) / (n − 1), the last exactly b.
fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    let step = (b - a) / (n - 1) as f64;
    let mut out: Vec<f64> = (0..n).map(|i| i as f64 * step + a).collect();
    out[n - 1] = b;
    out
}

/// The q-quantile by nearest rank (`corners._quantile`).
fn quantile(mut x: Vec<f64>, q: f64) -> f64 {
    let k = (x.len() - 1).min((q * x.len() as f64) as usize);
    x.sort_by(f64::total_cmp);
    x[k]
}

/// Where a profile `f` (already minus its level) rises through 0, linear between samples `o`;
/// None when it does not exactly once (`corners._crossings`).
fn crossing(f: &[f64], o: &[f64]) -> Option<f64> {
    let mut found = None;
    let mut count = 0;
    for k in 0..f.len() - 1 {
        if f[k] < 0.0 && f[k + 1] >= 0.0 {
            if count == 0 {
                found = Some(k);
            }
            count += 1;
        }
    }
    let idx = found.filter(|_| count == 1)?;
    let (f0, f1) = (f[idx], f[idx + 1]);
    Some(o[0] + (idx as f64 + f0 / (f0 - f1)) * (o[1] - o[0]))
}

/// `cv2.undistortPoints(p, K, dist, P=K)` of one point: OpenCV's fixed-point iteration (5
/// steps), re-projected with the same camera matrix.
fn undistort(cam: &Camera, p: [f64; 2]) -> [f64; 2] {
    let k = &cam.dist;
    let (ifx, ify) = (1.0 / cam.fx, 1.0 / cam.fy);
    let x0 = (p[0] - cam.cx) * ifx;
    let y0 = (p[1] - cam.cy) * ify;
    let (mut x, mut y) = (x0, y0);
    for _ in 0..5 {
        let r2 = x * x + y * y;
        let icdist = (1.0 + ((k[7] * r2 + k[6]) * r2 + k[5]) * r2)
            / (1.0 + ((k[4] * r2 + k[1]) * r2 + k[0]) * r2);
        if icdist < 0.0 {
            x = x0;
            y = y0;
            break;
        }
        let dx = 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x) + k[8] * r2 + k[9] * r2 * r2;
        let dy = k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y + k[10] * r2 + k[11] * r2 * r2;
        x = (x0 - dx) * icdist;
        y = (y0 - dy) * icdist;
    }
    [cam.fx * x + cam.skew * y + cam.cx, cam.fy * y + cam.cy]
}

/// `cv2.projectPoints` of an undistorted pixel `p`'s normalised point ((u − cx) / fx,
/// (v − cy) / fy, 1), R = I, t = 0: OpenCV's distortion model (k1, k2, k3 and k4–k6 rational, p1
/// p2 tangential, s1–s4 thin prism; no tilt), then the camera matrix without its skew (as
/// projectPoints). The inverse of `undistort`, to its iteration's accuracy.
pub fn distort(cam: &Camera, p: [f64; 2]) -> [f64; 2] {
    let k = &cam.dist;
    let x = (p[0] - cam.cx) / cam.fx;
    let y = (p[1] - cam.cy) / cam.fy;
    let r2 = x * x + y * y;
    let r4 = r2 * r2;
    let r6 = r4 * r2;
    let (a1, a2, a3) = (2.0 * x * y, r2 + 2.0 * x * x, r2 + 2.0 * y * y);
    let cdist = 1.0 + k[0] * r2 + k[1] * r4 + k[4] * r6;
    let icdist2 = 1.0 / (1.0 + k[5] * r2 + k[6] * r4 + k[7] * r6);
    let xd = x * cdist * icdist2 + k[2] * a1 + k[3] * a2 + k[8] * r2 + k[9] * r4;
    let yd = y * cdist * icdist2 + k[2] * a3 + k[3] * a1 + k[10] * r2 + k[11] * r4;
    [xd * cam.fx + cam.cx, yd * cam.fy + cam.cy]
}

/// One side of the marker: its first corner `a`, direction `d`, outward normal `n`, the
/// profiles' positions along it `s` and across it `o` (px), the profiles (rows of `o.len()`),
/// its dark and light levels and its cell size (px).
struct Side {
    a: [f64; 2],
    d: [f64; 2],
    n: [f64; 2],
    s: Vec<f64>,
    o: Vec<f64>,
    prof: Vec<f64>,
    dark: f64,
    light: f64,
    cell: f64,
}

impl Side {
    fn rows(&self) -> impl Iterator<Item = &[f64]> {
        self.prof.chunks_exact(self.o.len())
    }
}

/// The located corners: undistorted pixels in the order of the input corners, their σ per
/// coordinate (px), and whether the clipped-step fit set the crossing level.
#[derive(Debug, Clone, PartialEq)]
pub struct Edges {
    pub corners: [[f64; 2]; 4],
    pub sigma_px: f64,
    pub clipped: bool,
}

/// One pass of the edge-line corner model (module doc; `corners._edges`). `c`: the distorted
/// image corners of one marker (ArUco's order); `cells`: its side in cells; `interior_ink`:
/// when a cell is under `small_cell_px`, the marker interior's dark quantile
/// (`corners._interior_ink`), else None. None when an edge cannot be located (a side too
/// short, no contrast, a profile leaving the frame, parallel sides).
pub fn edges(
    gray: &Gray<'_>,
    c: &[[f64; 2]; 4],
    cells: f64,
    cam: &Camera,
    fit_clipped: bool,
    interior_ink: Option<f64>,
    p: &EdgeParams,
) -> Option<Edges> {
    let (w, h) = (gray.frame_width as f64, gray.frame_height as f64);
    let centre = [
        (c[0][0] + c[1][0] + c[2][0] + c[3][0]) / 4.0,
        (c[0][1] + c[1][1] + c[2][1] + c[3][1]) / 4.0,
    ];
    let quarter = p.profile_samples / 4;
    let mut sides = Vec::with_capacity(4);
    for i in 0..4 {
        let (a, b) = (c[i], c[(i + 1) % 4]);
        let side = [b[0] - a[0], b[1] - a[1]];
        let length = side[0].hypot(side[1]);
        if length < p.min_side_px {
            return None;
        }
        let d = [side[0] / length, side[1] / length];
        let mut n = [d[1], -d[0]];
        let mid = [
            (a[0] + b[0]) / 2.0 - centre[0],
            (a[1] + b[1]) / 2.0 - centre[1],
        ];
        if n[0] * mid[0] + n[1] * mid[1] < 0.0 {
            n = [-n[0], -n[1]]; // outward
        }
        let cell = length / cells;
        let inner = p.max_half_px.min(p.half_cell_fraction * cell);
        let outer = p.max_half_px.min(cell.max(2.0));
        let m = 4usize.max((length * (p.side_span.1 - p.side_span.0) / 1.5) as usize);
        let s: Vec<f64> = linspace(p.side_span.0, p.side_span.1, m)
            .into_iter()
            .map(|x| x * length)
            .collect();
        let o = linspace(-inner, outer, p.profile_samples);
        let mut pts = Vec::with_capacity(m * o.len());
        for &sv in &s {
            let base = [a[0] + sv * d[0], a[1] + sv * d[1]];
            for &ov in &o {
                let q = [base[0] + ov * n[0], base[1] + ov * n[1]];
                if q[0] < 0.0 || q[1] < 0.0 || q[0] > w - 1.0 || q[1] > h - 1.0 {
                    return None;
                }
                pts.push(q);
            }
        }
        let prof: Vec<f64> = pts.iter().map(|q| gray.bilinear(q[0], q[1])).collect();
        let ns = o.len();
        let dark_samples = prof
            .chunks_exact(ns)
            .flat_map(|r| r[..quarter].iter().copied())
            .collect();
        let light_samples = prof
            .chunks_exact(ns)
            .flat_map(|r| r[ns - quarter..].iter().copied())
            .collect();
        sides.push(Side {
            a,
            d,
            n,
            s,
            o,
            prof,
            dark: quantile(dark_samples, 0.1),
            light: quantile(light_samples, 0.9),
            cell,
        });
    }
    let mut ink = sides.iter().map(|x| x.dark).fold(f64::INFINITY, f64::min);
    let paper = sides
        .iter()
        .map(|x| x.light)
        .fold(f64::NEG_INFINITY, f64::max);
    let small = sides.iter().map(|x| x.cell).fold(f64::INFINITY, f64::min) < p.small_cell_px;
    let level = if fit_clipped {
        clipped_level(gray, &sides, small.then_some(ink), p)
    } else {
        None
    };
    if small && let Some(inside) = interior_ink {
        ink = ink.min(inside);
    }
    let mut lines = Vec::with_capacity(4);
    for sd in &sides {
        let (mut dark, mut light) = (sd.dark, sd.light);
        if sd.cell < p.small_cell_px {
            (dark, light) = (ink, paper);
        }
        if let Some(l) = level {
            light = 2.0 * l - dark; // half-way = the fitted step's middle
        }
        if light - dark < 20.0 {
            return None;
        }
        let mut e = Vec::new();
        let mut f = vec![0.0; sd.o.len()];
        for (row, sv) in sd.rows().zip(&sd.s) {
            for (fk, v) in f.iter_mut().zip(row) {
                *fk = (v - dark) / (light - dark) - 0.5; // < 0 inside, > 0 outside
            }
            if let Some(off) = crossing(&f, &sd.o) {
                let base = [sd.a[0] + sv * sd.d[0], sd.a[1] + sv * sd.d[1]];
                e.push([base[0] + off * sd.n[0], base[1] + off * sd.n[1]]);
            }
        }
        if e.len() < 3 {
            return None;
        }
        if cam.dist.iter().any(|&k| k != 0.0) {
            for q in &mut e {
                *q = undistort(cam, *q);
            }
        }
        let len = e.len() as f64;
        let mean = [
            e.iter().map(|q| q[0]).sum::<f64>() / len,
            e.iter().map(|q| q[1]).sum::<f64>() / len,
        ];
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for q in &e {
            let (x, y) = (q[0] - mean[0], q[1] - mean[1]);
            sxx += x * x;
            syy += y * y;
            sxy += x * y;
        }
        let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy); // the line's direction (largest spread)
        let normal = [-theta.sin(), theta.cos()];
        let ms = e
            .iter()
            .map(|q| {
                let r = (q[0] - mean[0]) * normal[0] + (q[1] - mean[1]) * normal[1];
                r * r
            })
            .sum::<f64>()
            / len;
        let var_end = 8.3 * ms * len / (len - 2.0).max(1.0) / len;
        lines.push((normal, normal[0] * mean[0] + normal[1] * mean[1], var_end));
    }
    let sigma_px = (lines.iter().map(|l| l.2).sum::<f64>() / 4.0).sqrt();
    let mut corners = [[0.0; 2]; 4];
    for (i, corner) in corners.iter_mut().enumerate() {
        // corner i is where side i-1 (c[i-1] -> c[i]) meets side i (c[i] -> c[i+1])
        let ((n1, d1, _), (n2, d2, _)) = (lines[(i + 3) % 4], lines[i]);
        let det = n1[0] * n2[1] - n1[1] * n2[0];
        if det.abs() < 1e-3 {
            return None;
        }
        *corner = [
            (d1 * n2[1] - n1[1] * d2) / det,
            (n1[0] * d2 - d1 * n2[0]) / det,
        ];
    }
    Some(Edges {
        corners,
        sigma_px,
        clipped: level.is_some(),
    })
}

/// The grey level the profiles cross at the true edge when the quiet zone saturates: the middle
/// of the unclipped step fitted to the sides' pixels (`corners._clipped_levels`); None when it
/// does not saturate or the fit fails.
fn clipped_level(gray: &Gray<'_>, sides: &[Side], ink: Option<f64>, p: &EdgeParams) -> Option<f64> {
    let clip = p.fit.clip_level;
    let quarter = p.profile_samples / 4;
    let (mut n_out, mut n_clip) = (0usize, 0usize);
    for sd in sides {
        for row in sd.rows() {
            for &v in &row[row.len() - quarter..] {
                n_out += 1;
                n_clip += usize::from(v >= clip);
            }
        }
    }
    if n_clip as f64 / n_out as f64 <= p.clipped_fraction {
        return None;
    }
    let (fw, fh) = (gray.frame_width as f64, gray.frame_height as f64);
    let (mut t, mut u, mut v, mut counts) = (vec![], vec![], vec![], vec![]);
    let (mut half, mut e0) = (vec![], vec![]);
    for sd in sides {
        let d0 = ink.unwrap_or(sd.dark);
        let (s0, s1) = (sd.s[0], sd.s[sd.s.len() - 1]);
        let (o0, o1) = (sd.o[0], sd.o[sd.o.len() - 1]);
        let at = |sv: f64, ov: f64, k: usize| sd.a[k] + sv * sd.d[k] + ov * sd.n[k];
        let box_x = [at(s0, o0, 0), at(s1, o0, 0), at(s1, o1, 0), at(s0, o1, 0)];
        let box_y = [at(s0, o0, 1), at(s1, o0, 1), at(s1, o1, 1), at(s0, o1, 1)];
        let min = |b: &[f64; 4]| b.iter().copied().fold(f64::INFINITY, f64::min);
        let max = |b: &[f64; 4]| b.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let x0 = min(&box_x).floor().max(0.0) as i64;
        let y0 = min(&box_y).floor().max(0.0) as i64;
        let x1 = (max(&box_x).ceil() as i64).min(fw as i64 - 1);
        let y1 = (max(&box_y).ceil() as i64).min(fh as i64 - 1);
        let shift = 0.5 * (s0 + s1);
        let before = v.len();
        for y in y0..=y1 {
            for x in x0..=x1 {
                let q = [x as f64 - sd.a[0], y as f64 - sd.a[1]];
                let tt = q[0] * sd.n[0] + q[1] * sd.n[1];
                let uu = q[0] * sd.d[0] + q[1] * sd.d[1];
                if tt >= o0 && tt <= o1 && uu >= s0 && uu <= s1 {
                    t.push(tt);
                    u.push(uu - shift);
                    v.push(f64::from(gray.at(x, y)));
                }
            }
        }
        if v.len() - before < 8 {
            return None;
        }
        counts.push(v.len() - before);
        let hv = 0.5 * (d0 + sd.light);
        half.push(hv);
        let mut f = vec![0.0; sd.o.len()];
        let mut x_half = Vec::new();
        for row in sd.rows() {
            for (fk, r) in f.iter_mut().zip(row) {
                *fk = r - hv;
            }
            x_half.extend(crossing(&f, &sd.o));
        }
        if x_half.is_empty() {
            return None;
        }
        x_half.sort_by(f64::total_cmp);
        let k = x_half.len();
        e0.push(if k % 2 == 1 {
            x_half[k / 2]
        } else {
            0.5 * (x_half[k / 2 - 1] + x_half[k / 2])
        });
    }
    let d0 = ink.unwrap_or_else(|| sides.iter().map(|x| x.dark).fold(f64::INFINITY, f64::min));
    let lowest = half.iter().copied().fold(f64::INFINITY, f64::min);
    let highest = half.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut start = vec![d0, 2.0 * (lowest - d0)];
    start.extend(std::iter::repeat_n(0.8, sides.len()));
    start.extend(&e0);
    start.extend(std::iter::repeat_n(0.0, sides.len()));
    let par = fit_steps(&t, &u, &v, &counts, &start, &p.fit).ok()??;
    let level = par[0] + 0.5 * par[1];
    (highest - 1.0 <= level && level < clip - 2.0).then_some(level)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linspace_ends_exactly_on_its_bounds() {
        // GIVEN numpy's linspace rule WHEN 7 points span 0.18..0.82 THEN both ends are exact
        let x = linspace(0.18, 0.82, 7);
        assert_eq!((x[0], x[6]), (0.18, 0.82));
        assert!((x[3] - 0.5).abs() < 1e-15);
    }

    #[test]
    fn a_crossing_is_found_only_when_single() {
        // GIVEN profiles rising once, twice and never WHEN crossed THEN only the first has one
        let o = [0.0, 1.0, 2.0, 3.0];
        assert_eq!(crossing(&[-1.0, -0.5, 0.5, 1.0], &o), Some(1.5));
        assert_eq!(crossing(&[-1.0, 1.0, -1.0, 1.0], &o), None);
        assert_eq!(crossing(&[1.0, 1.0, 1.0, 1.0], &o), None);
    }

    #[test]
    fn undistortion_inverts_the_distortion_model() {
        // GIVEN a point distorted by k1 −0.08, k2 0.02 (the SITL camera's) WHEN undistorted
        // THEN it comes back to where it was, to the iteration's accuracy
        let mut dist = [0.0; 12];
        dist[0] = -0.08;
        dist[1] = 0.02;
        let cam = Camera {
            fx: 277.0,
            fy: 277.0,
            cx: 160.0,
            cy: 120.0,
            skew: 0.0,
            dist,
        };
        let (x, y) = (0.3, -0.2);
        let r2: f64 = x * x + y * y;
        let g = 1.0 + dist[0] * r2 + dist[1] * r2 * r2;
        let px = [cam.fx * x * g + cam.cx, cam.fy * y * g + cam.cy];
        let back = undistort(&cam, px);
        assert!((back[0] - (cam.fx * x + cam.cx)).abs() < 1e-3, "{back:?}");
        assert!((back[1] - (cam.fy * y + cam.cy)).abs() < 1e-3, "{back:?}");
        // AND distort is the model itself: it gives the distorted point back exactly, and
        // undoes undistort to the iteration's accuracy
        let d = distort(&cam, [cam.fx * x + cam.cx, cam.fy * y + cam.cy]);
        assert!(
            (d[0] - px[0]).abs() < 1e-9 && (d[1] - px[1]).abs() < 1e-9,
            "{d:?} vs {px:?}"
        );
        let round = distort(&cam, back);
        assert!(
            (round[0] - px[0]).abs() < 1e-3 && (round[1] - px[1]).abs() < 1e-3,
            "{round:?}"
        );
    }

    #[test]
    fn a_sharp_square_is_located_to_a_hundredth_of_a_pixel() {
        // GIVEN a black 40 px square (its corners at pixel boundaries: 20.5 .. 60.5) on grey 200,
        // with ArUco-like corners 0.3 px inside
        let (w, h) = (80usize, 80usize);
        let mut data = vec![200u8; w * h];
        for y in 21..=60 {
            for x in 21..=60 {
                data[y * w + x] = 20;
            }
        }
        let gray = Gray {
            data: &data,
            x0: 0,
            y0: 0,
            width: w,
            height: h,
            frame_width: w,
            frame_height: h,
        };
        let c = [[20.8, 20.8], [60.2, 20.8], [60.2, 60.2], [20.8, 60.2]];
        let cam = Camera {
            fx: 100.0,
            fy: 100.0,
            cx: 40.0,
            cy: 40.0,
            skew: 0.0,
            dist: [0.0; 12],
        };
        let params = EdgeParams {
            side_span: (0.18, 0.82),
            half_cell_fraction: 0.45,
            max_half_px: 3.0,
            min_side_px: 5.5,
            small_cell_px: 4.0,
            profile_samples: 25,
            clipped_fraction: 0.25,
            fit: FitOptions {
                max_steps: 12,
                clip_level: 254.0,
                step_tol: 1e-4,
            },
        };
        // WHEN located THEN the corners are the square's true ones (bilinear: a sharp step's
        // half-way level lies on the pixel boundary)
        let got = edges(&gray, &c, 6.0, &cam, true, None, &params).expect("located");
        let truth = [[20.5, 20.5], [60.5, 20.5], [60.5, 60.5], [20.5, 60.5]];
        for (g, t) in got.corners.iter().zip(truth) {
            assert!(
                (g[0] - t[0]).abs() < 0.01 && (g[1] - t[1]).abs() < 0.01,
                "{g:?} vs {t:?}"
            );
        }
        assert!(!got.clipped);
        // a profile leaving the frame: not located
        let off = [[-1.0, 20.8], [60.2, 20.8], [60.2, 60.2], [20.8, 60.2]];
        assert_eq!(edges(&gray, &off, 6.0, &cam, true, None, &params), None);
    }
}
