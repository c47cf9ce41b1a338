"""Detection cost per frame and CPU share at 30 Hz, three resolutions, with and without the ROI.

    .venv/bin/python -m remora_vision.bench [--frames N] [--layout single|nested] [--reference] [--pace HZ]

Frames: rendered beforehand (not timed) along a slow descent from 2 m to 0.5 m with the deck
drifting across the image, as in a landing; the marker is in view in every frame. Timed: the
vision loop's per-frame work, ``service.process`` (detector + sample building), wall time per
frame (p50/p99/max) and process CPU time over the run; CPU share at 30 Hz = CPU s per frame x 30.
Beside it, on the same frames in the same run, plain OpenCV (``plain_opencv``): ArucoDetector
with its defaults and CORNER_REFINE_SUBPIX, undistortPoints, solvePnP IPPE_SQUARE — the baseline
the issue compared against. ``--reference``: the corners located by the Python model
(``corners._edges``, the reference of the compiled one) instead of the compiled model.
``--pace HZ``: the frames at that rate, the process idle in between as the live loop is between
camera frames (CPU time excludes the idle; the caches are then cold at each frame's start).
"""

from __future__ import annotations

import argparse
import math
import platform
import time

import numpy as np

from . import evaluate, geometry, service
from .detector import Detector
from .layout import Layout
from .sources import Captured, Status

LAYOUTS = {"single": lambda: Layout.single(0.15), "nested": lambda: Layout.nested(0.15)}


def frames_for(w, h, n, seed=1, layout_name="single"):
    layout = LAYOUTS[layout_name]()
    r = evaluate.Renderer(evaluate.render_params(w, h, seed), layout)
    out = []
    for i in range(n):
        s = i / max(1, n - 1)
        height = 2.0 - 1.5 * s
        x = 0.15 * math.sin(2 * math.pi * s * 2) * height
        y = 0.1 * math.cos(2 * math.pi * s * 3) * height
        tilt = math.radians(8 * math.sin(2 * math.pi * s * 5))
        r_f = geometry.axis_angle([1, 0, 0], tilt)
        pose = geometry.relative_pose([x, y, height], geometry.matrix_to_quat(r_f), [0, 0, 0], [1, 0, 0, 0])
        img, _ = r.render(pose, t_s=i / 30)
        out.append(img)
    return r.calibration(), layout, out


def measure(calib, layout, frames, use_roi, reference=False, pace_hz=0.0):
    det = Detector(calib, layout, use_roi=use_roi, reference_corners=reference)
    stats = service.LoopStats()
    wall = []
    cpu0 = time.process_time()
    next_s = time.monotonic()
    for i, img in enumerate(frames):
        if pace_hz > 0:
            next_s += 1.0 / pace_hz
            time.sleep(max(0.0, next_s - time.monotonic()))
        t0 = time.perf_counter()
        service.process(Captured(Status.OK, img, i + 1), det, calib, stats, lambda: 0)
        wall.append(time.perf_counter() - t0)
    cpu = time.process_time() - cpu0
    wall = np.sort(np.asarray(wall)) * 1e3
    return dict(
        p50=float(np.percentile(wall, 50)), p99=float(np.percentile(wall, 99)), max=float(wall[-1]),
        cpu_pct_30hz=100.0 * cpu / len(frames) * 30.0, rate=stats.detections / len(frames),
    )


def plain_opencv(calib, layout, frames):
    """The same figures for plain OpenCV on the same frames (module doc)."""
    import cv2

    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    aruco = cv2.aruco.ArucoDetector(layout.aruco_dictionary(), params)
    marker = layout.markers[0]
    k, d = calib.camera_matrix, calib.distortion
    wall, found = [], 0
    cpu0 = time.process_time()
    for img in frames:
        t0 = time.perf_counter()
        corners, ids, _ = aruco.detectMarkers(img)
        if ids is not None:
            for c, i in zip(corners, ids.ravel()):
                if int(i) == marker.marker_id:
                    und = cv2.undistortPoints(c.reshape(-1, 1, 2), k, d, P=k)
                    ok, _, _ = cv2.solvePnP(marker.object_points(), und, k, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
                    found += bool(ok)
                    break
        wall.append(time.perf_counter() - t0)
    cpu = time.process_time() - cpu0
    wall = np.sort(np.asarray(wall)) * 1e3
    return dict(
        p50=float(np.percentile(wall, 50)), p99=float(np.percentile(wall, 99)), max=float(wall[-1]),
        cpu_pct_30hz=100.0 * cpu / len(frames) * 30.0, rate=found / len(frames),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m remora_vision.bench")
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--layout", choices=sorted(LAYOUTS), default="single", help="the deck's markers (SITL flies nested)")
    ap.add_argument("--reference", action="store_true", help="locate the edges with the Python model (corners._edges) instead of the compiled one")
    ap.add_argument("--pace", type=float, default=0.0, metavar="HZ", help="process the frames at this rate, idle in between (as the live loop)")
    args = ap.parse_args(argv)
    if not (args.pace >= 0 and math.isfinite(args.pace)):
        ap.error(f"--pace must be a finite rate >= 0 (got {args.pace})")
    import os

    import cv2

    cv2.setNumThreads(1)  # as the service: one thread, no pool wake-ups per call
    print(f"layout {args.layout}; pace {f'{args.pace:g} Hz' if args.pace else 'none (back to back)'}; machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.platform()}; OpenCV {cv2.__version__}, threads {cv2.getNumThreads()}; corners: {'Python reference' if args.reference else 'compiled'}")
    print("| resolution | ROI | detection rate | p50 [ms] | p99 [ms] | max [ms] | CPU at 30 Hz [% of one core] |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for w, h in evaluate.RESOLUTIONS:
        calib, layout, frames = frames_for(w, h, args.frames, layout_name=args.layout)
        for roi in (True, False):
            measure(calib, layout, frames[:30], roi, args.reference)  # warm-up
            m = measure(calib, layout, frames, roi, args.reference, args.pace)
            print(f"| {w}×{h} | {'yes' if roi else 'no'} | {100 * m['rate']:.1f} % | {m['p50']:.3f} | {m['p99']:.3f} | {m['max']:.3f} | {m['cpu_pct_30hz']:.1f} |")
        plain_opencv(calib, layout, frames[:30])  # warm-up
        m = plain_opencv(calib, layout, frames)
        print(f"| {w}×{h} plain OpenCV | no | {100 * m['rate']:.1f} % | {m['p50']:.3f} | {m['p99']:.3f} | {m['max']:.3f} | {m['cpu_pct_30hz']:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
