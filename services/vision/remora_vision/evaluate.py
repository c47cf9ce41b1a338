"""Accuracy of the detector on rendered frames: the Table I-like grid (heights x tilts x
resolutions), used by the tests and to regenerate the table of services/vision/README.md:

    .venv/bin/python -m remora_vision.evaluate [--frames N] [--markdown]
    .venv/bin/python -m remora_vision.evaluate --held-out [--frames N] [--seed S]
    .venv/bin/python -m remora_vision.evaluate --nested [--frames N] [--seed S]
    .venv/bin/python -m remora_vision.evaluate --by-gain [--seeds 3,21,22,23] [--heights 1.75,2] [--no-clipped-fit]

Each frame: a level deck, the Follower's camera ``height`` above it, tilted by ``tilt`` about a
random horizontal axis, random yaw, the deck centre at a random point of the central half of
the image (redrawn until every marker corner is in the image; a cell where the layout cannot fit
is reported as n/a). Default render: distortion, blur, noise and exposure swing of
``[vision.render]``'s defaults (``config.vision_defaults()``); the detector is given the matching calibration. Error = measured −
true deck centre, camera frame (x right, y down, z along the optical axis), m.

``--held-out``: the grid the detector was never tuned on (``held_out_grid``): seeds from 1000,
and per frame a sensor noise σ in [1, 5] grey levels, optics blur σ in [0.3, 1.1] px, motion
blur up to 2 px, exposure gain in [0.6, 1.35] (dark to saturated), background grey level in
[20, 230]; heights 0.3–3 m, tilts 0–30°; the deck-normal prior is the true one turned by up to
8° (Follower attitude error, deck tilt). Reports detection, false poses (not flagged AMBIGUOUS, and position
error > max(10 cm, 10 % of the range) or orientation error > 10°), μ/σ per axis and height band, and
the NEES eᵀ Σ⁻¹ e of the published covariance (3 if consistent).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field

import numpy as np

from . import geometry
from .config import vision_defaults
from .detector import Detector
from .layout import Layout
from .render import Renderer, RenderParams

HEIGHTS_M = (0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0)
TILTS_DEG = (0.0, 10.0, 20.0, 30.0)
RESOLUTIONS = ((160, 120), (320, 240), (640, 480))


def render_params(width: int, height: int, seed: int = 1, **over) -> RenderParams:
    r = vision_defaults()["render"]
    p = RenderParams(
        width_px=width,
        height_px=height,
        distortion=tuple(r["distortion"]),
        blur_sigma_px=r["blur_sigma_px"],
        noise_std=r["noise_std"],
        exposure_s=r["exposure_s"],
        exposure_variation=r["exposure_variation"],
        exposure_period_s=r["exposure_period_s"],
        supersample=r["supersample"],
        texture_px_per_m=r["texture_px_per_m"],
        seed=seed,
    )
    for k, v in over.items():
        setattr(p, k, v)
    return p


def random_pose(renderer: Renderer, rng, height_m: float, tilt_deg: float, centre_fraction: float = 0.5, tries: int = 30, require_ids=None):
    """A pose with the markers `require_ids` (default: the whole layout) in view, or None."""
    k = renderer.k
    w, h = renderer.p.width_px, renderer.p.height_px
    mount = geometry.Mount()
    for _ in range(tries):
        yaw = rng.uniform(-math.pi, math.pi)
        axis_a = rng.uniform(0, 2 * math.pi)
        r_tilt = geometry.axis_angle([math.cos(axis_a), math.sin(axis_a), 0.0], math.radians(tilt_deg)) if tilt_deg > 0 else np.eye(3)
        r_f = geometry.axis_angle([0, 0, 1], yaw) @ r_tilt
        cam = np.array([0.0, 0.0, height_m])
        u = (w - 1) / 2 + rng.uniform(-0.5, 0.5) * centre_fraction * w
        v = (h - 1) / 2 + rng.uniform(-0.5, 0.5) * centre_fraction * h
        ray_cam = np.array([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], 1.0])
        d = r_f @ mount.rotation_body_to_camera.T @ ray_cam
        if d[2] >= -1e-6:
            continue
        deck = cam + (-height_m / d[2]) * d
        deck_yaw = rng.uniform(-math.pi, math.pi)
        pose = geometry.relative_pose(cam, geometry.matrix_to_quat(r_f), deck, geometry.matrix_to_quat(geometry.axis_angle([0, 0, 1], deck_yaw)), mount)
        need = set(require_ids) if require_ids is not None else {m.marker_id for m in renderer.layout.markers}
        if need <= set(renderer.visible_markers(pose, margin_px=1.0)):
            return pose
    return None


@dataclass
class Cell:
    frames: int = 0
    detected: int = 0
    errors: list = field(default_factory=list)  # (3,) per detection
    nees: list = field(default_factory=list)  # eᵀ Σ⁻¹ e per detection
    variances: list = field(default_factory=list)  # (3,) diagonal of the published Σ, m²
    gains: list = field(default_factory=list)  # exposure gain of each frame in `errors` (held out)
    false_poses: int = 0
    ambiguous: int = 0

    def rate(self) -> float:
        return self.detected / self.frames if self.frames else float("nan")

    def mean(self) -> np.ndarray:
        return np.mean(self.errors, axis=0) if self.errors else np.full(3, np.nan)

    def std(self) -> np.ndarray:
        return np.std(self.errors, axis=0) if len(self.errors) > 1 else np.full(3, np.nan)

    def add(self, other: Cell) -> None:
        self.frames += other.frames
        self.detected += other.detected
        self.errors.extend(other.errors)
        self.nees.extend(other.nees)
        self.variances.extend(other.variances)
        self.gains.extend(other.gains)
        self.false_poses += other.false_poses
        self.ambiguous += other.ambiguous


def run_cell(renderer: Renderer, detector: Detector, rng, height_m: float, tilt_deg: float, frames: int, visible_only=True) -> Cell:
    cell = Cell()
    for _ in range(frames):
        pose = random_pose(renderer, rng, height_m, tilt_deg)
        if pose is None:
            continue
        img, _ = renderer.render(pose, t_s=rng.uniform(0, 10))
        detector.reset()  # independent frames: no ROI carried between random poses
        det = detector.detect(img)
        cell.frames += 1
        if det is not None:
            cell.detected += 1
            cell.errors.append(det.position_camera_m - pose.deck_centre_camera_m)
    return cell


def grid(frames: int = 12, resolutions=RESOLUTIONS, heights=HEIGHTS_M, tilts=TILTS_DEG, layout: Layout | None = None, seed: int = 7):
    """{(w, h): {(height, tilt): Cell}}"""
    layout = layout or Layout.single(0.15)
    out = {}
    for w, h in resolutions:
        renderer = Renderer(render_params(w, h, seed), layout)
        detector = Detector(renderer.calibration(), layout)
        rng = np.random.default_rng(seed)
        out[(w, h)] = {(hm, t): run_cell(renderer, detector, rng, hm, t, frames) for hm in heights for t in tilts}
    return out


def summary(cells: dict, max_height_m: float = math.inf) -> Cell:
    total = Cell()
    for (hm, _t), c in cells.items():
        if hm <= max_height_m:
            total.add(c)
    return total


def markdown(result: dict) -> str:
    names = {160: "QQVGA 160×120", 320: "QVGA 320×240", 640: "VGA 640×480"}
    res = list(result)
    lines = []
    lines.append("| | " + " | ".join(names.get(w, f"{w}×{h}") for w, h in res) + " |")
    lines.append("|---:|" + ":---:|" * len(res))
    ranges = [(1.5, "≤ 1.5 m"), (math.inf, "0.2–3 m")]
    for limit, label in ranges:
        s = [summary(result[r], limit) for r in res]
        lines.append(f"| **{label}** frames | " + " | ".join(str(c.frames) for c in s) + " |")
        lines.append("| detection rate | " + " | ".join(f"{100 * c.rate():.1f} %" for c in s) + " |")
        for i, ax in enumerate("xyz"):
            lines.append(f"| μ_{ax} [m] | " + " | ".join(f"{c.mean()[i]:+.4f}" for c in s) + " |")
            lines.append(f"| σ_{ax} [m] | " + " | ".join(f"{c.std()[i]:.4f}" for c in s) + " |")
    out = "\n".join(lines)
    # per height: detection rate and |error| median, all tilts together
    heights = sorted({hm for r in res for hm, _ in result[r]})
    tilts = sorted({t for r in res for _, t in result[r]})
    rows = ["", "Detection rate and RMS of the position error (‖measured − true‖) per height, tilts "
            + ", ".join(f"{t:g}°" for t in tilts) + " together (n/a: the marker cannot be in full view):", "",
            "| height [m] | " + " | ".join(names.get(w, f"{w}×{h}") for w, h in res) + " |", "|---:|" + ":---:|" * len(res)]
    for hm in heights:
        cols = []
        for r in res:
            c = Cell()
            for t in tilts:
                c.add(result[r][(hm, t)])
            if c.frames == 0:
                cols.append("n/a")
            elif not c.errors:
                cols.append(f"{100 * c.rate():.0f} % / –")
            else:
                rms = float(np.sqrt(np.mean(np.sum(np.square(c.errors), axis=1))))
                cols.append(f"{100 * c.rate():.0f} % / {100 * rms:.1f} cm")
        rows.append(f"| {hm:g} | " + " | ".join(cols) + " |")
    return out + "\n".join(rows) + "\n"


HELD_OUT_HEIGHTS_M = (0.3, 0.4, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0)
HELD_OUT_BANDS_M = ((0.3, 0.5), (0.75, 1.0), (1.25, 1.5), (1.75, 2.0), (2.5, 3.0))
HELD_OUT_SEED = 1000
#: 95 % quantile of χ² with 3 degrees of freedom: a consistent covariance has 95 % of the
#: detections' eᵀ Σ⁻¹ e below it.
CHI2_3_95 = 7.815


def _turned(v: np.ndarray, rng, max_deg: float) -> np.ndarray:
    """`v` turned by a random angle up to `max_deg` about a random axis normal to it."""
    a = rng.normal(size=3)
    a -= (a @ v) * v
    return geometry.axis_angle(a, math.radians(rng.uniform(0, max_deg))) @ v


def held_out_cell(renderer: Renderer, detector: Detector, rng, height_m: float, tilt_deg: float, frames: int, prior: bool = True,
                  require_ids=None, centre_fraction: float = 0.5) -> Cell:
    """One (height, tilt) cell of the held-out grid (conditions in the module doc); `require_ids`:
    the markers that must be in full view (default: all)."""
    from .detector import FLAG_AMBIGUOUS

    cell = Cell()
    p = renderer.p
    for _ in range(frames):
        pose = random_pose(renderer, rng, height_m, tilt_deg, centre_fraction, require_ids=require_ids)
        if pose is None:
            continue
        p.noise_std = rng.uniform(1.0, 5.0)
        p.blur_sigma_px = rng.uniform(0.3, 1.1)
        p.ground_level = int(rng.uniform(20, 230))
        motion = tuple(rng.uniform(-1.0, 1.0, 2) * rng.uniform(0.0, 2.0) / math.sqrt(2))
        gain = rng.uniform(0.6, 1.35)
        img, _ = renderer.render(pose, image_motion_px=motion, gain=gain)
        normal = pose.rotation_deck_to_camera[:, 2]
        detector.reset()
        det = detector.detect(img, _turned(normal, rng, 8.0) if prior else None)
        cell.frames += 1
        if det is None:
            continue
        cell.detected += 1
        e = det.position_camera_m - pose.deck_centre_camera_m
        rng_m = float(np.linalg.norm(pose.deck_centre_camera_m))
        r_err = det.rotation_deck_to_camera @ pose.rotation_deck_to_camera.T
        ang = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(r_err) - 1) / 2))))
        if det.flags & FLAG_AMBIGUOUS:
            cell.ambiguous += 1
            continue  # flagged (and widened): not a confident pose, kept out of the statistics
        if np.linalg.norm(e) > max(0.10, 0.1 * rng_m) or ang > 10.0:
            cell.false_poses += 1  # reported as a confident pose, and wrong
        cell.errors.append(e)
        cell.gains.append(gain)
        cell.nees.append(float(e @ np.linalg.solve(det.covariance_camera_m2, e)))
        cell.variances.append(np.diag(det.covariance_camera_m2).copy())
    return cell


def held_out_grid(frames: int = 10, resolutions=((320, 240), (640, 480)), heights=HELD_OUT_HEIGHTS_M, tilts=TILTS_DEG, layout: Layout | None = None, seed: int = HELD_OUT_SEED, prior: bool = True,
                  require_ids=None, centre_fraction: float = 0.5, fit_clipped: bool = True):
    """{(w, h): {(height, tilt): Cell}} on the held-out conditions; `fit_clipped`: the detector's
    ``Detector.fit_clipped``."""
    layout = layout or Layout.single(0.15)
    out = {}
    for k, (w, h) in enumerate(resolutions):
        renderer = Renderer(render_params(w, h, seed + k, exposure_variation=0.0), layout)
        detector = Detector(renderer.calibration(), layout, fit_clipped=fit_clipped)
        rng = np.random.default_rng(seed + k)
        out[(w, h)] = {(hm, t): held_out_cell(renderer, detector, rng, hm, t, frames, prior, require_ids, centre_fraction)
                       for hm in heights for t in tilts}
    return out


NESTED_HEIGHTS_M = (0.12, 0.15, 0.2, 0.25, 0.3, 0.4)
NESTED_BANDS_M = ((0.12, 0.2), (0.25, 0.4))


def nested_grid(frames: int = 10, seed: int = HELD_OUT_SEED):
    """The held-out conditions on the nested layout's final descent: 0.12–0.4 m, tilts 0–10°,
    the centre marker (id 1) in full view near the image centre (central fifth)."""
    return held_out_grid(frames, heights=NESTED_HEIGHTS_M, tilts=(0.0, 5.0, 10.0), layout=Layout.nested(0.15, 0.05),
                         seed=seed, require_ids=[1], centre_fraction=0.2)


def held_out_markdown(result: dict, bands=HELD_OUT_BANDS_M) -> str:
    """The Table I analog: μ, σ per axis and height band, per resolution, plus detection, false
    poses, ambiguous flags, the NEES, the share of detections within the χ²₃ 95 % bound and the
    published standard deviations (RMS over the detections of √Σ_ii)."""
    names = {320: "QVGA", 640: "VGA"}
    lines = ["| resolution | heights [m] | frames | detected | false poses | ambiguous | μ_x, σ_x [cm] | μ_y, σ_y [cm] | μ_z, σ_z [cm] | NEES (3 = consistent) | NEES ≤ 7.81 (95 % if consistent) | published σ_x, σ_y, σ_z [cm] |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for (w, h), cells in result.items():
        for lo, hi in list(bands) + [(min(hm for hm, _ in cells), max(hm for hm, _ in cells))]:
            c = Cell()
            for (hm, _t), cc in cells.items():
                if lo <= hm <= hi:
                    c.add(cc)
            mu, sd = 100 * c.mean(), 100 * c.std()
            axes = " | ".join(f"{mu[i]:+.2f}, {sd[i]:.2f}" for i in range(3))
            nees = float(np.mean(c.nees)) if c.nees else float("nan")
            inside = 100 * float(np.mean(np.asarray(c.nees) <= CHI2_3_95)) if c.nees else float("nan")
            pub = 100 * np.sqrt(np.mean(c.variances, axis=0)) if c.variances else np.full(3, np.nan)
            lines.append(f"| {names.get(w, f'{w}×{h}')} {w}×{h} | {lo:g}–{hi:g} | {c.frames} | {100 * c.rate():.1f} % | {c.false_poses} | {c.ambiguous} | {axes} | {nees:.2f} | {inside:.0f} % | "
                         + ", ".join(f"{x:.2f}" for x in pub) + " |")
    return "\n".join(lines) + "\n"


GAIN_GROUPS = ((0.6, 0.9), (0.9, 1.05), (1.05, 1.2), (1.2, 1.35))


def by_gain_markdown(seeds, heights, frames: int = 10, resolution=(320, 240), fit_clipped: bool = True) -> str:
    """The held-out conditions on `seeds` (tuning seeds by default: 3, 21-23), `heights`, one
    resolution, every cell pooled; the range error grouped by the frame's exposure gain (the
    paper, grey 240, clips above 255 / 240 = 1.06)."""
    total = Cell()
    for seed in seeds:
        for c in held_out_grid(frames, resolutions=(resolution,), heights=heights, seed=seed, fit_clipped=fit_clipped)[resolution].values():
            total.add(c)
    err, gains = np.asarray(total.errors), np.asarray(total.gains)
    lines = ["| exposure gain | detections | μ_z [cm] | standard error [cm] | σ_z [cm] |", "|---|---:|---:|---:|---:|"]
    for lo, hi in GAIN_GROUPS:
        z = err[(gains >= lo) & (gains < hi), 2] if len(err) else np.zeros(0)
        if len(z) > 1:
            lines.append(f"| {lo:g}–{hi:g} | {len(z)} | {100 * z.mean():+.2f} | {100 * z.std() / math.sqrt(len(z)):.2f} | {100 * z.std():.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m remora_vision.evaluate")
    ap.add_argument("--frames", type=int, default=12, help="frames per (height, tilt) cell")
    ap.add_argument("--seed", type=int, default=None, help="first seed (default 7; held out: 1000)")
    ap.add_argument("--held-out", action="store_true", help="the held-out grid (module doc) instead of the default renders")
    ap.add_argument("--no-prior", action="store_true", help="held out: no deck-normal prior (IPPE ambiguity unresolved)")
    ap.add_argument("--nested", action="store_true", help="held out, nested layout, 0.12–0.4 m (nested_grid)")
    ap.add_argument("--by-gain", action="store_true", help="the range error by exposure gain on --seeds, --heights (QVGA)")
    ap.add_argument("--seeds", default="3,21,22,23", help="--by-gain: comma-separated seeds (default: tuning seeds 3,21,22,23)")
    ap.add_argument("--heights", default="1.75,2", help="--by-gain: comma-separated heights, m (default 1.75,2)")
    ap.add_argument("--no-clipped-fit", action="store_true", help="--by-gain: the plain half-way edge level where the quiet zone clips")
    args = ap.parse_args(argv)
    if args.by_gain:
        try:
            seeds = [int(x) for x in args.seeds.split(",")]
            heights = tuple(float(x) for x in args.heights.split(","))
        except ValueError:
            ap.error(f"--seeds and --heights: comma-separated numbers (got {args.seeds!r}, {args.heights!r})")
        if not heights or not all(0.1 <= h <= 10.0 for h in heights):
            ap.error(f"--heights: each in [0.1, 10] m (got {args.heights!r})")
        print(by_gain_markdown(seeds, heights, args.frames if args.frames != 12 else 10, fit_clipped=not args.no_clipped_fit))
        return 0
    if args.nested:
        seed = HELD_OUT_SEED if args.seed is None else args.seed
        print(held_out_markdown(nested_grid(args.frames, seed=seed), bands=NESTED_BANDS_M))
        return 0
    if args.held_out:
        seed = HELD_OUT_SEED if args.seed is None else args.seed
        print(held_out_markdown(held_out_grid(args.frames, seed=seed, prior=not args.no_prior)))
        return 0
    print(markdown(grid(args.frames, seed=7 if args.seed is None else args.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
