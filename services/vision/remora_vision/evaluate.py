"""Accuracy of the detector on rendered frames: the Table I-like grid (heights x tilts x
resolutions), used by the tests and to regenerate the table of services/vision/README.md:

    .venv/bin/python -m remora_vision.evaluate [--frames N] [--markdown]

Each frame: a level deck, the Follower's camera ``height`` above it, tilted by ``tilt`` about a
random horizontal axis, random yaw, the deck centre at a random point of the central half of
the image (redrawn until every marker corner is in the image; a cell where the layout cannot fit
is reported as n/a). Default render: distortion, blur, noise and exposure swing of
``[vision.render]``'s defaults (``config.vision_defaults()``); the detector is given the matching calibration. Error = measured −
true deck centre, camera frame (x right, y down, z along the optical axis), m.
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m remora_vision.evaluate")
    ap.add_argument("--frames", type=int, default=12, help="frames per (height, tilt) cell")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    print(markdown(grid(args.frames, seed=args.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
