"""The SITL camera: renders what the Follower's down-looking camera sees, from GroundTruth.

    python -m remora_vision.render --config FILE [--scenario FILE] [--namespace NS]
                                   [--check-config] [--version]

Reads ``remora/<ns>/ground_truth`` (the newest sample, rendered while no older than the age limit
of the graph entry ``CAMERA_RENDER``); writes GRAY8 frames on ``remora/<ns>/camera_frame`` at the
scenario's ``[camera] rate_hz`` with the capture time in the FrameHeader (``stamp_ns`` =
``origin_ns`` = the GroundTruth stamp the frame was rendered from), each frame released
``latency_s`` after its capture (readout and transfer of a real camera).

Image formation (``Renderer``, pure: pose and time in, pixels out):
- geometry: remora-sim's camera (``geometry``): c = x_f + R_f b_c, ENU -> camera = C_bc R_f^T,
  f = (w/2)/tan(hfov/2), principal point at the image centre;
- lens distortion: every output pixel's ray comes from ``cv2.undistortPoints`` with the
  configured (k1, k2, p1, p2, k3), the calibration the detector is given; each ray is intersected
  with the deck plane and the deck texture (markers from OpenCV's dictionary,
  ``layout.deck_texture``) is sampled there, from a mip level matched to the footprint, at
  ``supersample`` x resolution then area-averaged; rays that miss the deck plane (or the camera
  below it) see the ground;
- optics blur (Gaussian), motion blur along the image motion during the exposure (body rate and
  relative velocity; the streak at most ``MAX_MOTION_BLUR_PX``), an auto-exposure swing (gain varies with period ``exposure_period_s``),
  Gaussian sensor noise; saturation by clipping;
- the marker leaves the field of view by the geometry itself; ``[[faults]] kind =
  "marker_loss"`` hides the markers during its interval (sim time);
- before the world clock starts (GroundTruth ``sim_time_s`` = 0: the simulated world is frozen
  until the Follower's autopilot hands over to remora) the markers are hidden too, so frames
  flow (the vision process is live and ready) but the first marker seen is of the running
  world, the Carrier already moving, as in the lockstep simulator.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from . import config as config_mod
from . import geometry
from .layout import Layout, deck_texture

#: Longest motion-blur streak rendered, px (longer ones are drawn this long, same direction).
MAX_MOTION_BLUR_PX = 64.0


@dataclass
class RenderParams:
    width_px: int = 320
    height_px: int = 240
    hfov_deg: float = 60.0
    distortion: tuple = (-0.08, 0.02, 0.0, 0.0, 0.0)
    blur_sigma_px: float = 0.5
    motion_blur: bool = True
    noise_std: float = 2.0
    exposure_s: float = 0.008
    exposure_variation: float = 0.25
    exposure_period_s: float = 9.0
    supersample: int = 2
    texture_px_per_m: float = 2000.0
    deck_radius_m: float = 0.25
    ground_level: int = 110
    seed: int = 1

    @staticmethod
    def from_settings(s: config_mod.Settings) -> RenderParams:
        r = s.render
        return RenderParams(
            width_px=s.resolution[0],
            height_px=s.resolution[1],
            hfov_deg=s.fov_deg,
            distortion=tuple(float(x) for x in r["distortion"]),
            blur_sigma_px=float(r["blur_sigma_px"]),
            motion_blur=bool(r["motion_blur"]),
            noise_std=float(r["noise_std"]),
            exposure_s=float(r["exposure_s"]),
            exposure_variation=float(r["exposure_variation"]),
            exposure_period_s=float(r["exposure_period_s"]),
            supersample=int(r["supersample"]),
            texture_px_per_m=float(r["texture_px_per_m"]),
            deck_radius_m=s.deck_radius_m,
            seed=int(r["seed"]),
        )


class Renderer:
    """Pixels of the deck seen from a relative pose (``geometry.RelativePose``)."""

    def __init__(self, params: RenderParams, layout: Layout):
        self.p = params
        self.layout = layout
        self.k = geometry.camera_matrix(params.width_px, params.height_px, params.hfov_deg)
        self.dist = np.asarray(params.distortion, np.float64)
        self.rng = np.random.default_rng(params.seed)
        tex, self.half_m = deck_texture(layout, params.deck_radius_m, params.texture_px_per_m)
        blank_layout = tex.copy()
        self.levels = [tex]
        while min(self.levels[-1].shape) > 16:
            self.levels.append(cv2.pyrDown(self.levels[-1]))
        # the deck without markers (marker-loss faults): the quiet zones stay, the ink goes
        blank_layout[blank_layout < 128] = 240
        self.blank_levels = [blank_layout]
        while min(self.blank_levels[-1].shape) > 16:
            self.blank_levels.append(cv2.pyrDown(self.blank_levels[-1]))
        # ray of every supersampled pixel, camera frame, z = 1 (distortion undone)
        s = params.supersample
        w, h = params.width_px * s, params.height_px * s
        us, vs = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        u = (us + 0.5) / s - 0.5
        v = (vs + 0.5) / s - 0.5
        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        if np.any(self.dist):
            norm = cv2.undistortPoints(pts, self.k, self.dist).reshape(-1, 2)
        else:
            norm = np.stack([(pts[:, 0, 0] - self.k[0, 2]) / self.k[0, 0], (pts[:, 0, 1] - self.k[1, 2]) / self.k[1, 1]], axis=1)
        self.rays = np.concatenate([norm, np.ones((norm.shape[0], 1))], axis=1).astype(np.float32)
        self.ss_shape = (h, w)

    def calibration(self):
        """The calibration the detector should use for these frames."""
        from .calibration import Calibration

        return Calibration(self.k.copy(), self.dist.copy(), self.p.width_px, self.p.height_px, "render")

    def gain(self, t_s: float) -> float:
        """Auto-exposure gain at time t (1 = nominal)."""
        if self.p.exposure_variation <= 0 or self.p.exposure_period_s <= 0:
            return 1.0
        return 1.0 + self.p.exposure_variation * math.sin(2 * math.pi * t_s / self.p.exposure_period_s)

    def marker_corners_px(self, pose: geometry.RelativePose) -> list[np.ndarray] | None:
        """Distorted image corners of every layout marker (None if the camera is not above the
        deck or a corner is behind it)."""
        o, _ = pose.camera_in_deck()
        if o[2] <= 0:
            return None
        rvec, _ = cv2.Rodrigues(pose.rotation_deck_to_camera)
        out = []
        for m in self.layout.markers:
            pc = (pose.rotation_deck_to_camera @ m.deck_points().T).T + pose.deck_centre_camera_m
            if np.any(pc[:, 2] <= 1e-6):
                return None
            img, _ = cv2.projectPoints(m.deck_points(), rvec, pose.deck_centre_camera_m.reshape(3, 1), self.k, self.dist)
            out.append(img.reshape(4, 2))
        return out

    def visible_markers(self, pose: geometry.RelativePose, margin_px: float = 0.0) -> list[int]:
        """Ids of the layout markers whose four corners are inside the image."""
        corners = self.marker_corners_px(pose)
        if corners is None:
            return []
        w, h = self.p.width_px, self.p.height_px
        ids = []
        for m, c in zip(self.layout.markers, corners):
            if np.all(c[:, 0] >= -0.5 + margin_px) and np.all(c[:, 0] <= w - 0.5 - margin_px) and np.all(c[:, 1] >= -0.5 + margin_px) and np.all(c[:, 1] <= h - 0.5 - margin_px):
                ids.append(m.marker_id)
        return ids

    def render(
        self,
        pose: geometry.RelativePose,
        t_s: float = 0.0,
        image_motion_px: tuple[float, float] = (0.0, 0.0),
        markers_hidden: bool = False,
        gain: float | None = None,
    ) -> tuple[np.ndarray, float]:
        """GRAY8 (h, w) frame and the exposure used, s. `image_motion_px`: image displacement
        during the exposure (for motion blur); `gain`: the exposure gain (default: the
        auto-exposure swing at `t_s`)."""
        p = self.p
        o, r_cd = pose.camera_in_deck()
        sh, sw = self.ss_shape
        levels = self.blank_levels if markers_hidden else self.levels
        if o[2] <= 1e-6:
            img = np.full((sh, sw), p.ground_level, np.float32)
        else:
            d = self.rays @ r_cd.T.astype(np.float32)
            dz = d[:, 2]
            hit = dz < -1e-6
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.where(hit, -np.float32(o[2]) / dz, np.float32(0))
            x = np.float32(o[0]) + s * d[:, 0]
            y = np.float32(o[1]) + s * d[:, 1]
            # mip level: texture pixels per supersampled pixel at the deck centre
            dist = float(np.linalg.norm(pose.deck_centre_camera_m))
            per = p.texture_px_per_m * dist / (self.k[0, 0] * p.supersample)
            level = int(min(len(levels) - 1, max(0, math.floor(math.log2(max(per, 1e-9))))))
            scale = p.texture_px_per_m / (2**level)
            col0 = (x + np.float32(self.half_m)) * np.float32(p.texture_px_per_m) - 0.5
            row0 = (np.float32(self.half_m) - y) * np.float32(p.texture_px_per_m) - 0.5
            f = np.float32(1.0 / (2**level))
            mapx = np.where(hit, col0 * f, -10.0).astype(np.float32).reshape(sh, sw)
            mapy = np.where(hit, row0 * f, -10.0).astype(np.float32).reshape(sh, sw)
            del scale
            img = cv2.remap(levels[level], mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=p.ground_level)
            img = img.astype(np.float32)
        if p.supersample > 1:
            img = cv2.resize(img, (p.width_px, p.height_px), interpolation=cv2.INTER_AREA)
        if p.motion_blur:
            dx, dy = image_motion_px
            n = math.hypot(dx, dy)
            if not math.isfinite(n):
                raise ValueError(f"render: image motion must be finite (got {image_motion_px})")
            if n > MAX_MOTION_BLUR_PX:
                # a streak longer than the image smears it all the same: bound the kernel (its
                # size is the streak's, and a wild body rate would allocate gigabytes)
                dx, dy = dx * MAX_MOTION_BLUR_PX / n, dy * MAX_MOTION_BLUR_PX / n
                n = MAX_MOTION_BLUR_PX
            if n > 0.7:
                k = int(math.ceil(n)) | 1
                kern = np.zeros((k, k), np.float32)
                c = k // 2
                cv2.line(kern, (int(round(c - dx / 2)), int(round(c - dy / 2))), (int(round(c + dx / 2)), int(round(c + dy / 2))), 1.0, 1, cv2.LINE_AA)
                kern /= kern.sum()
                img = cv2.filter2D(img, -1, kern, borderType=cv2.BORDER_REPLICATE)
        if p.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), p.blur_sigma_px)
        g = self.gain(t_s) if gain is None else float(gain)
        img = img * np.float32(g)
        if p.noise_std > 0:
            img = img + self.rng.normal(0.0, p.noise_std, img.shape).astype(np.float32)
        return np.clip(img, 0, 255).astype(np.uint8), p.exposure_s * g

    def image_motion_px(self, pose: geometry.RelativePose, body_rate_camera: np.ndarray, relative_velocity_camera: np.ndarray) -> tuple[float, float]:
        """Image displacement of the deck centre during one exposure, px (rotation + translation)."""
        pc = pose.deck_centre_camera_m
        if pc[2] <= 1e-6:
            return (0.0, 0.0)
        # point velocity in the camera frame: v = -w x p - v_cam (deck at rest)
        v = -np.cross(body_rate_camera, pc) + relative_velocity_camera
        f = self.k[0, 0]
        du = f * (v[0] * pc[2] - pc[0] * v[2]) / pc[2] ** 2
        dv = f * (v[1] * pc[2] - pc[1] * v[2]) / pc[2] ** 2
        return (du * self.p.exposure_s, dv * self.p.exposure_s)


def render_truth(renderer: Renderer, truth: dict, mount: geometry.Mount, markers_hidden: bool = False):
    """Renders a GroundTruth dict: (frame, exposure_s)."""
    pose = geometry.pose_from_truth(truth, mount)
    c_bc = np.asarray(mount.rotation_body_to_camera, float)
    r_f = geometry.quat_to_matrix(truth["follower_attitude_enu_flu"])
    rate_cam = c_bc @ np.asarray(truth["follower_body_rate_flu_rad_s"], float)
    enu_to_cam = c_bc @ r_f.T
    v_rel = enu_to_cam @ (np.asarray(truth["carrier_velocity_enu_m_s"], float) - np.asarray(truth["follower_velocity_enu_m_s"], float))
    motion = renderer.image_motion_px(pose, rate_cam, v_rel)
    return renderer.render(pose, float(truth["sim_time_s"]), motion, markers_hidden)


def layout_from_settings(s: config_mod.Settings) -> Layout:
    v = s.vision
    table = {k: v[k] for k in ("layout", "small_marker_size_m", "dictionary") if v.get(k) is not None}
    if v.get("markers"):
        table["markers"] = v["markers"]
    return Layout.from_table(table, s.marker_size_m)


class _Shutdown(Exception):
    pass


def _on_signal(signum, frame):
    raise _Shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="remora_vision.render", description="SITL camera: GroundTruth -> rendered frames")
    config_mod.add_common_arguments(ap)
    args = ap.parse_args(argv)
    name = "remora_vision.render"
    if args.version:
        from . import __version__

        print(f"{name} {__version__}")
        return 0
    try:
        s = config_mod.load(args.config, args.scenario, args.namespace)
        layout = layout_from_settings(s)
        params = RenderParams.from_settings(s)
    except ValueError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return 2
    if args.check_config:
        print(f"{name}: configuration valid (namespace {s.namespace!r})")
        return 0
    renderer = Renderer(params, layout)
    from . import _bus

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    bus = truth_sub = frames = None
    try:
        bus = _bus.Bus(s.namespace, "camera")
        # the ports of graph::CAMERA_RENDER, as its entry says. The ground truth is drained on
        # the camera's own clock (30 Hz ticks and frame releases): polled, so the 200 Hz ground
        # truth wakes nothing here (the simulator's load stays off the graph)
        ports = _bus.Ports(bus, "remora_vision.render", s.config_json)
        truth_sub = ports.input(_bus.TOPIC_GROUND_TRUTH)
        frames = ports.output(_bus.TOPIC_CAMERA_FRAME, max_frame_bytes=params.width_px * params.height_px)
        ports.finish()
        return _loop(s, renderer, truth_sub, frames, _bus.now_ns, ports.max_age_ns(_bus.TOPIC_GROUND_TRUTH))
    except _Shutdown:
        return 0
    except _bus.BusError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        for port in (frames, truth_sub, bus):
            if port is not None:
                port.close()


def _loop(s, renderer, truth_sub, frames, now_ns, stale_ns: int | None) -> int:
    """Renders the newest ground truth at each tick of the camera's clock, unless it is older
    than `stale_ns` (the graph entry's age limit; None: no limit), and releases each frame
    `latency_s` after its capture."""
    period_ns = int(1e9 / s.rate_hz)
    latency_ns = int(s.latency_s * 1e9)
    next_tick = now_ns()
    truth = None
    pending: deque = deque()  # (release_ns, frame bytes, capture_ns, exposure_s)
    warned = False
    w, h = renderer.p.width_px, renderer.p.height_px
    while True:
        now = now_ns()
        wake = min(next_tick, pending[0][0] if pending else next_tick)
        if wake > now:
            time.sleep(min(0.05, (wake - now) / 1e9))
        # frames due first: draining the ground truth (dicts) would delay their release
        now = now_ns()
        while pending and pending[0][0] <= now:
            _, pixels, capture_ns, exposure = pending.popleft()
            frames.publish(pixels, width=w, height=h, capture_ns=capture_ns, pixel_format=0, exposure_s=exposure)
        while (t := truth_sub.receive()) is not None:
            truth = t
        if now < next_tick:
            continue
        next_tick += period_ns
        if next_tick < now:  # fell behind (stall): skip missed frames, keep the phase
            next_tick = now + period_ns - (now - next_tick) % period_ns
        if truth is None or (stale_ns is not None and now - truth["stamp_ns"] > stale_ns):
            if not warned:
                print("remora_vision.render: waiting for fresh ground_truth", file=sys.stderr)
                warned = True
            continue
        warned = False
        world_s = truth["sim_time_s"]
        hidden = world_s <= 0.0 or any(a <= world_s < a + d for a, d in s.marker_loss)
        img, exposure = render_truth(renderer, truth, s.mount, hidden)
        # bytes now, so that the release itself is one copy into shared memory
        pending.append((truth["stamp_ns"] + latency_ns, img.tobytes(), truth["stamp_ns"], exposure))


if __name__ == "__main__":
    sys.exit(main())
