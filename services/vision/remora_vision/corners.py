"""Sub-pixel marker corners from the marker's four edges (a corner model without the inward bias
of a corner detector).

Pure: a GRAY8 frame and ArUco's four corners of one marker in, four corners out.

ArUco's CORNER_REFINE_SUBPIX (cv2.cornerSubPix) places the corners of a blurred black square
≈ 0.2–0.3 px inside the true ones (measured on the renders: the marker looks smaller, the range
long, the error growing with the distance). Here every side is located instead: along the middle
of each side, the grey-level profile across it is sampled (bilinear) and the point where it
crosses half-way between the marker's black border and the white quiet zone is the edge point
(for a straight edge and any symmetric blur that is the true edge); the points are undistorted,
a line is fitted to each side (total least squares) and adjacent lines intersect at the corners.
The result is in undistorted pixels (the pinhole the pose is solved on).

A saturated white (the quiet zone clipped at 255) moves the half-way level down and the edge
points inward (tuning renders, 1.75–2 m QVGA: corners 0.26 px inside, range +3.6 cm, at an
exposure gain of 1.2–1.35). When the quiet zone clips, the level crossed is instead the middle of
the unclipped step, fitted to the marker's edge pixels with the clipped ones as lower bounds
(``_clipped_levels``); what that fit leaves (its Gaussian point spread is an approximation) is
the line-of-sight term of the covariance (``detector.scale_covariance``).

The model runs compiled: ``edges`` (one pass) calls the extension module
(``remora_vision._bus.edges``, ``pyext/src/edges.rs`` with the fit in ``stepfit.rs``; ``distort``,
between passes and for the reported corners, is its ``edges::distort``: ``cv2.projectPoints``'s
projection, ``tests/test_corner_fit.py`` compares the two), the same
arithmetic as the Python functions here (``_edges``, ``_clipped_levels``, ``_fit_steps``), which
stay as its reference: ``edge_corners(..., reference=True)`` runs them, and
``tests/test_corner_fit.py`` checks that both give the same corners on the tuning renders
(≈ 1e-13 px apart). The constants below are the model's; the compiled one is given them
(``EDGE_PARAMS``).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from . import _bus

#: Part of each side used (fractions of its length from its first corner): away from the corners,
#: where the profile across the side also sees the other side.
SIDE_SPAN = (0.18, 0.82)
#: Profile half-length across a side: this fraction of one marker cell (the black border is one
#: cell wide), at most MAX_HALF_PX.
HALF_CELL_FRACTION = 0.45
MAX_HALF_PX = 3.0
#: Shortest side located (px): the far, tilted marker's foreshortened side is 6–8 px at 3 m QVGA.
MIN_SIDE_PX = 5.5
#: Cells smaller than this (px) take the marker's darkest side level as their ink level.
SMALL_CELL_PX = 4.0
#: ... and, the marker's interior pixels at this quantile when darker (its black cells' level:
#: chosen on the tuning seeds, corner offset within ±0.09 px at 2–3 m QVGA for blur σ 0.4–1.1 px).
INK_QUANTILE = 0.15
#: Samples along a profile.
PROFILE_SAMPLES = 25
#: A sample at or above this grey level may be clipped (8-bit sensor).
CLIP_LEVEL = 254.0
#: The quiet zone is taken as clipped when more than this fraction of its samples are.
CLIPPED_FRACTION = 0.25



def edge_corners(gray: np.ndarray, corners_px: np.ndarray, cells: int, k: np.ndarray, dist: np.ndarray | None, passes: int = 2,
                 fit_clipped: bool = True, reference: bool = False):
    """(corners (4, 2) in undistorted pixels (camera matrix `k`), same order as `corners_px`;
    their standard deviation per coordinate, px; whether the quiet zone was clipped and the
    crossing level came from ``_clipped_levels``), or None if an edge cannot be located (too
    small, no contrast, a side leaving the image). `gray`: a GRAY8 (uint8) frame;
    `corners_px`: distorted image corners of one marker (ArUco's order); `cells`: marker side in
    cells (data bits + 2 border bits); `fit_clipped`: False crosses the plain half-way level
    even where the quiet zone clips; `reference`: run the Python model (``_edges``) instead of
    the compiled one (``edges``: the same corners, ``tests/test_corner_fit.py``). The
    profiles of the first pass are centred on ArUco's sides (≈ 0.2–0.4 px inside), those of the
    next passes (when a cell is under 4 px) on the sides found before. The standard deviation comes from the scatter of the
    edge points about their lines (rms r over n points, extrapolated from the middle of a side
    to its ends: r √(8.3 / n)), averaged over the sides."""
    c = np.asarray(corners_px, np.float64).reshape(4, 2)
    if min(_side_lengths(c.tolist())) / cells >= 4.0:
        passes = 1  # cells of 4 px and more: ArUco's offset is well within the first profiles
    locate = _edges if reference else edges
    found = locate(gray, c, cells, k, dist, fit_clipped)
    for _ in range(passes - 1):
        if found is None:
            break
        found = locate(gray, distort(found[0], k, dist), cells, k, dist, fit_clipped)
    return found


def edges(gray: np.ndarray, c: np.ndarray, cells: int, k: np.ndarray, dist: np.ndarray | None, fit_clipped: bool = True):
    """One pass of ``_edges`` compiled (``remora_vision._bus.edges``, the extension's
    ``edges.rs``): the same profiles, levels, clipped-step fit, lines and corners, to rounding.
    The extension is given the part of the frame the profiles can reach (the corners' box and
    ``MAX_HALF_PX`` + 2 px around it)."""
    if gray.dtype != np.uint8 or gray.ndim != 2:
        raise ValueError(f"edges: gray must be a 2-D uint8 (GRAY8) frame, got {gray.dtype} {gray.shape}")
    h, w = gray.shape
    p = np.asarray(c, np.float64).reshape(4, 2).tolist()
    flat = [v for q in p for v in q]
    if not all(math.isfinite(v) for v in flat):
        raise ValueError(f"edges: the corners must be finite, got {flat}")
    margin = int(math.ceil(MAX_HALF_PX)) + 2
    xs, ys = flat[0::2], flat[1::2]
    x0, y0 = max(0, math.floor(min(xs)) - margin), max(0, math.floor(min(ys)) - margin)
    x1, y1 = min(w, math.ceil(max(xs)) + margin + 1), min(h, math.ceil(max(ys)) + margin + 1)
    x1, y1 = max(x1, x0), max(y1, y0)
    interior = _interior_ink(gray, c) if min(_side_lengths(p)) / cells < SMALL_CELL_PX else None
    d = [] if dist is None else np.asarray(dist, np.float64).ravel().tolist()
    (fx, skew, cx), (_, fy, cy) = np.asarray(k, np.float64)[:2].tolist()
    found = _bus.edges(gray[y0:y1, x0:x1].tobytes(), (x0, y0, x1 - x0, y1 - y0), (w, h), flat, float(cells),
                       (fx, skew, cx, fy, cy), d, bool(fit_clipped), interior, EDGE_PARAMS)
    if found is None:
        return None
    und, sigma, clipped = found
    return np.asarray(und).reshape(4, 2), sigma, clipped


def _side_lengths(p: list) -> list[float]:
    """The lengths of the four sides of the quad `p` (four [x, y]), px."""
    return [math.hypot(p[(i + 1) % 4][0] - p[i][0], p[(i + 1) % 4][1] - p[i][1]) for i in range(4)]


def _interior_ink(gray: np.ndarray, c: np.ndarray) -> float | None:
    """The marker interior's pixels (inside the polygon of `c`) at ``INK_QUANTILE``: its black
    cells' level; None when the polygon holds no pixel."""
    (x_lo, y_lo), (x_hi, y_hi) = c.min(axis=0).tolist(), c.max(axis=0).tolist()
    x0, y0 = math.floor(x_lo), math.floor(y_lo)
    x1, y1 = math.ceil(x_hi) + 1, math.ceil(y_hi) + 1
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(mask, np.round(c - [x0, y0]).astype(np.int32), 1)
    inside = gray[y0:y1, x0:x1][mask > 0]
    return _quantile(inside, INK_QUANTILE) if inside.size else None


def _quantile(x: np.ndarray, q: float) -> float:
    """The q-quantile of `x` (nearest rank; cheaper than np.percentile on these small arrays)."""
    flat = x.ravel()
    k = min(len(flat) - 1, int(q * len(flat)))
    return float(np.partition(flat, k)[k])


def distort(und: np.ndarray, k: np.ndarray, dist: np.ndarray | None) -> np.ndarray:
    """Undistorted pixels (n, 2) -> distorted pixels: ``cv2.projectPoints`` of their normalised
    points with the distortion `dist` (to rounding), compiled (``remora_vision._bus.distort``,
    the extension's ``edges::distort``)."""
    if dist is None or not np.any(dist):
        return und
    (fx, skew, cx), (_, fy, cy) = np.asarray(k, np.float64)[:2].tolist()
    out = _bus.distort(np.asarray(und, np.float64).ravel().tolist(), (fx, skew, cx, fy, cy),
                       np.asarray(dist, np.float64).ravel().tolist())
    return np.array(out).reshape(-1, 2)


def _crossings(prof: np.ndarray, o: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """(profiles, levels) offsets where each profile rises through each level (linear between
    samples), NaN where it crosses it not exactly once."""
    f = prof[:, None, :] - levels[None, :, None]  # (m, K, samples)
    up = (f[..., :-1] < 0) & (f[..., 1:] >= 0)
    idx = np.argmax(up, axis=2)
    f0 = np.take_along_axis(f, idx[..., None], 2)[..., 0]
    f1 = np.take_along_axis(f, idx[..., None] + 1, 2)[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = o[0] + (idx + f0 / (f0 - f1)) * (o[1] - o[0])
    return np.where(up.sum(axis=2) == 1, x, np.nan)


def _phi(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the standard normal CDF Φ(z) (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7), its density
    φ(z)), sharing one exponential."""
    gauss = np.exp(-0.5 * z * z)
    t = 1.0 / (1.0 + (0.3275911 / math.sqrt(2.0)) * np.abs(z))
    poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))))
    return 0.5 + np.copysign(0.5 - 0.5 * poly * gauss, z), gauss * (1.0 / math.sqrt(2.0 * math.pi))


#: ``_fit_steps`` stops when no parameter moves by more than this in one step (px for the edges
#: and blurs, grey levels for D and A).
FIT_STEP_TOL = 1e-4
#: A fit that has not converged within this many steps is a failed fit (None: the caller keeps the
#: plain half-way level). On sharp clipped edges the step height and the blur trade off freely and
#: the fitted level drifts with the step count; those corners were measured farther from the
#: render's truth (0.42 px) than the half-way level's (0.16 px).
FIT_MAX_STEPS = 12


def _fit_steps(bands, start: np.ndarray, iterations: int = FIT_MAX_STEPS) -> np.ndarray | None:
    """Levenberg–Marquardt fit of the pixels of every side j, v ≈ D + A Φ((t − e_j − k_j u) /
    σ_j): one ink level D and step A for the marker, each side its blur σ_j (motion blur is
    directional) and line e_j + k_j u. `bands`: per side (t, u, v), the pixel centres' offsets
    across and along the side (px) and their grey levels; `start`: (D, A, σ_0.., e_0.., k_0..).
    A clipped pixel (v ≥ ``CLIP_LEVEL``) only says the level there is at least the clip: it adds a
    residual where the model falls below it (its Jacobian row is zero where the model is above).
    Stops when the cost falls by less than 1e-6 of itself or no parameter moves by more than
    ``FIT_STEP_TOL`` in a step (converged), or when no damping lowers the cost (a minimum). None
    if it has not converged within `iterations` steps or the result is not finite.

    Analytic Jacobian; the pixels come grouped by side, so each side's three parameters are
    spread to its pixels with one ``np.repeat`` and its Jacobian columns are masked by side."""
    m = len(bands)
    t, u, v = (np.concatenate([b[i] for b in bands]) for i in range(3))
    counts = np.array([len(b[0]) for b in bands])
    onehot = (np.repeat(np.arange(m), counts)[:, None] == np.arange(m)[None, :]).astype(np.float64)
    clip = v >= CLIP_LEVEL
    any_clip = bool(clip.any())

    def model(p):
        sig, e, k = np.repeat(p[2:].reshape(3, m), counts, axis=1)
        z = (t - e - k * u) / sig
        phi, dens = _phi(z)
        r = v - p[0] - p[1] * phi
        if any_clip:
            np.maximum(r, 0.0, out=r, where=clip)
        return sig, z, phi, dens, r

    par = start.astype(np.float64).copy()
    sig, z, phi, dens, r = model(par)
    cost = float(r @ r)
    lam = 1e-3
    jac = np.empty((len(v), 2 + 3 * m))
    diag = np.diag_indices(2 + 3 * m)
    for _ in range(iterations):
        g = -par[1] * dens / sig  # ∂model/∂e_j
        jac[:, 0] = 1.0
        jac[:, 1] = phi
        np.multiply(onehot, (g * z)[:, None], out=jac[:, 2 : 2 + m])
        np.multiply(onehot, g[:, None], out=jac[:, 2 + m : 2 + 2 * m])
        np.multiply(onehot, (g * u)[:, None], out=jac[:, 2 + 2 * m :])
        if any_clip:
            jac[clip & (r == 0.0)] = 0.0
        jtj, jtr = jac.T @ jac, jac.T @ r
        damp = jtj[diag] + 1e-9
        while True:
            a = jtj.copy()
            a[diag] += lam * damp
            ok, step = cv2.solve(a, jtr[:, None], flags=cv2.DECOMP_CHOLESKY)  # one C call, cheaper than np.linalg.solve
            step = step.ravel()
            if not ok:
                step = np.linalg.solve(a, jtr)
            cand = par + step
            if cand[2 : 2 + m].min() > 0.1:
                trial = model(cand)
                c = float(trial[4] @ trial[4])
                if c < cost:
                    break
            lam *= 10.0
            if lam > 1e6:
                return par if np.all(np.isfinite(par)) else None
        par, (sig, z, phi, dens, r) = cand, trial
        done = cost - c < 1e-6 * cost or float(np.abs(step).max()) < FIT_STEP_TOL
        cost, lam = c, lam * 0.1
        if done:
            return par if np.all(np.isfinite(par)) else None
    return None


def fit_steps(bands, start: np.ndarray, iterations: int = FIT_MAX_STEPS) -> np.ndarray | None:
    """``_fit_steps`` compiled (``remora_vision._bus.fit_steps``, the extension's ``stepfit.rs``,
    which the compiled ``edges`` runs): the same model, steps and stopping rules, the same
    parameters to rounding (``tests/test_corner_fit.py`` compares the two)."""
    t, u, v = (np.concatenate([b[i] for b in bands]).astype(np.float64, copy=False) for i in range(3))
    par = _bus.fit_steps(t.tobytes(), u.tobytes(), v.tobytes(), [len(b[0]) for b in bands],
                         np.asarray(start, np.float64).tolist(), iterations, CLIP_LEVEL, FIT_STEP_TOL)
    return None if par is None else np.asarray(par)


def _clipped_levels(gray: np.ndarray, sides, ink: float | None) -> list[float] | None:
    """Per side, the grey level its profiles cross at the true edge when the quiet zone
    saturates (more than ``CLIPPED_FRACTION`` of the sides' outer samples at ``CLIP_LEVEL`` or
    above); None when it does not (or the fit below fails).

    A clipped paper level moves the half-way level down and the crossings inward (measured on
    the tuning renders: corners 0.26 px inside at 2 m QVGA with a 1.2–1.35 exposure gain, range
    +3.6 cm). The unclipped step is recovered from the pixels: those of the band each side's
    profiles cover (its middle, ``SIDE_SPAN``) are fitted together as blurred straight edges
    (``_fit_steps``; a Gaussian point spread stands for the optics blur and the pixel area, the
    clipped pixels as lower bounds); the true edge crosses D + A / 2. The profiles are then
    crossed at that level as in the unclipped case."""
    outer = np.concatenate([x[5][:, -(PROFILE_SAMPLES // 4) :].ravel() for x in sides])
    if np.mean(outer >= CLIP_LEVEL) <= CLIPPED_FRACTION:
        return None
    h, w = gray.shape[:2]
    bands, sigma0, e0, half = [], [], [], []
    for a, d, n, s, o, prof, dark, light, _ in sides:
        d0 = dark if ink is None else ink
        box = np.array([a + s[0] * d + o[0] * n, a + s[-1] * d + o[0] * n, a + s[-1] * d + o[-1] * n, a + s[0] * d + o[-1] * n])
        x0, y0 = np.maximum(np.floor(box.min(axis=0)).astype(int), 0)
        x1, y1 = np.minimum(np.ceil(box.max(axis=0)).astype(int), [w - 1, h - 1])
        xs, ys = np.meshgrid(np.arange(x0, x1 + 1), np.arange(y0, y1 + 1))
        q = np.column_stack([xs.ravel(), ys.ravel()]).astype(np.float64) - a
        t, u = q @ n, q @ d
        v = gray[ys.ravel(), xs.ravel()].astype(np.float64)
        use = (t >= o[0]) & (t <= o[-1]) & (u >= s[0]) & (u <= s[-1])
        if use.sum() < 8:
            return None
        half.append(0.5 * (d0 + light))
        x_half = _crossings(prof, o, np.array([half[-1]]))[:, 0]
        if not np.any(np.isfinite(x_half)):
            return None
        bands.append((t[use], u[use] - 0.5 * (s[0] + s[-1]), v[use]))
        sigma0.append(0.8)
        e0.append(float(np.nanmedian(x_half)))
    d0 = min(x[6] for x in sides) if ink is None else ink
    start = np.array([d0, 2.0 * (min(half) - d0)] + sigma0 + e0 + [0.0] * len(sides))
    par = _fit_steps(bands, start)
    if par is None:
        return None
    level = par[0] + 0.5 * par[1]
    if not (max(half) - 1.0 <= level < CLIP_LEVEL - 2.0):
        return None
    return [float(level)] * len(sides)


def _edges(gray, c, cells, k, dist, fit_clipped: bool = True):
    """One pass of the model (module doc), in Python: the reference of the compiled ``edges``."""
    h, w = gray.shape[:2]
    centre = c.mean(axis=0)
    sides = []
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        side = b - a
        length = float(np.hypot(*side))
        if length < MIN_SIDE_PX:
            return None
        d = side / length
        n = np.array([d[1], -d[0]])
        if np.dot(n, (a + b) / 2 - centre) < 0:
            n = -n  # outward
        cell = length / cells
        inner = min(MAX_HALF_PX, HALF_CELL_FRACTION * cell)  # inside: the one-cell black border
        outer = min(MAX_HALF_PX, max(2.0, cell))  # outside: the white quiet zone
        m = max(4, int(length * (SIDE_SPAN[1] - SIDE_SPAN[0]) / 1.5))
        s = np.linspace(SIDE_SPAN[0], SIDE_SPAN[1], m) * length
        o = np.linspace(-inner, outer, PROFILE_SAMPLES)
        pts = a[None, None, :] + s[:, None, None] * d + o[None, :, None] * n  # (m, samples, 2)
        if pts[..., 0].min() < 0 or pts[..., 1].min() < 0 or pts[..., 0].max() > w - 1 or pts[..., 1].max() > h - 1:
            return None
        prof = cv2.remap(gray, pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32), cv2.INTER_LINEAR).astype(np.float64)
        # the black and white levels of this side: the profiles' extremes (at far range a
        # profile is barely longer than the blur, its own ends are not yet at the plateaus)
        dark = _quantile(prof[:, : PROFILE_SAMPLES // 4], 0.1)
        light = _quantile(prof[:, -(PROFILE_SAMPLES // 4) :], 0.9)
        sides.append((a, d, n, s, o, prof, dark, light, cell))
    # Small cells (under SMALL_CELL_PX): the blur lightens the one-cell black border beside white
    # bits, so a side's own dark level is too light and its half-way crossing lies outward
    # (measured: +0.2 px at 2 m, +0.4 px at 3 m QVGA with σ 1.1 px blur). The ink is the darkest
    # of the four sides' levels (a side beside black bits reaches it) or of the interior's
    # INK_QUANTILE (its black cells), the paper the lightest side level.
    ink = min(x[6] for x in sides)
    paper = max(x[7] for x in sides)
    small = min(x[8] for x in sides) < SMALL_CELL_PX
    clipped = _clipped_levels(gray, sides, ink if small else None) if fit_clipped else None
    if min(x[8] for x in sides) < SMALL_CELL_PX:
        inside = _interior_ink(gray, c)
        if inside is not None:
            ink = min(ink, inside)
    lines = []
    for j, (a, d, n, s, o, prof, dark, light, cell) in enumerate(sides):
        if cell < SMALL_CELL_PX:
            dark, light = ink, paper
        if clipped is not None:
            light = 2.0 * clipped[j] - dark  # half-way = the fitted step's middle
        if light - dark < 20.0:
            return None
        f = (prof - dark) / (light - dark) - 0.5  # < 0 inside, > 0 outside
        # one half-way crossing per profile (none or several: noise or a bit of the pattern)
        up = (f[:, :-1] < 0) & (f[:, 1:] >= 0)
        single = up.sum(axis=1) == 1
        rows = np.flatnonzero(single)
        idx = np.argmax(up[rows], axis=1)
        f0, f1 = f[rows, idx], f[rows, idx + 1]
        off = o[0] + (idx + f0 / (f0 - f1)) * (o[1] - o[0])
        edge = a + s[rows, None] * d + off[:, None] * n
        if len(edge) < 3:
            return None
        e = edge
        if dist is not None and np.any(dist):
            e = cv2.undistortPoints(e.reshape(-1, 1, 2), k, dist, P=k).reshape(-1, 2)
        mean = e.mean(axis=0)
        q = e - mean
        sxx, syy, sxy = q[:, 0] @ q[:, 0], q[:, 1] @ q[:, 1], q[:, 0] @ q[:, 1]
        theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # direction of the line (largest spread)
        normal = np.array([-np.sin(theta), np.cos(theta)])
        resid = (e - mean) @ normal
        var_end = 8.3 * float(np.mean(resid**2)) * len(e) / max(1, len(e) - 2) / len(e)
        lines.append((normal, float(normal @ mean), var_end))
    out = np.empty((4, 2))
    sigma = float(np.sqrt(np.mean([v for _, _, v in lines])))
    for i in range(4):
        # corner i is where side i-1 (c[i-1] -> c[i]) meets side i (c[i] -> c[i+1])
        (n1, d1, _), (n2, d2, _) = lines[(i - 1) % 4], lines[i]
        a_mat = np.array([n1, n2])
        if abs(np.linalg.det(a_mat)) < 1e-3:
            return None
        out[i] = np.linalg.solve(a_mat, [d1, d2])
    return out, sigma, clipped is not None


#: The model's constants as the compiled ``edges`` takes them (by name; these are the values).
EDGE_PARAMS = {
    "side_span_from": SIDE_SPAN[0], "side_span_to": SIDE_SPAN[1], "half_cell_fraction": HALF_CELL_FRACTION,
    "max_half_px": MAX_HALF_PX, "min_side_px": MIN_SIDE_PX, "small_cell_px": SMALL_CELL_PX,
    "profile_samples": PROFILE_SAMPLES, "clipped_fraction": CLIPPED_FRACTION, "fit_max_steps": FIT_MAX_STEPS,
    "clip_level": CLIP_LEVEL, "fit_step_tol": FIT_STEP_TOL,
}
