"""Settings of both processes, read from the graph's TOML config and the scenario.

Sources, in order of precedence (later wins):
  defaults below < config file [vision] < scenario [config.vision] < scenario [camera]
  (geometry: the simulated camera is the scenario's) < command-line options.

From the shared files this reads: ``vehicle.namespace``, ``estimator.camera_rotation_body``,
``estimator.camera_offset_body_m`` (the mount, also from the scenario's ``[config.estimator]``),
the scenario's ``[camera]`` (model, resolution, rate_hz, latency_s, fov_deg, marker_size_m),
``carrier.deck_radius`` and ``[[faults]]`` of kind ``marker_loss``. Its own table is
``[vision]`` (keys in ``VISION_DEFAULTS``; an unknown key is refused with its name). Until the
Rust ``Config`` knows ``[vision]`` (deny_unknown_fields), keep the defaults or use the CLI.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field

import numpy as np
import tomllib

from . import geometry

#: `[vision]`: every key, with its default. Units in the names.
VISION_DEFAULTS = {
    # "auto" (= "shm" when a scenario is given, else "v4l2"), "shm", "v4l2", "video", "images"
    "source": "auto",
    "device": "/dev/video0",  # v4l2: device path or index
    "path": "",  # video file or image folder
    "calibration": "",  # OpenCV YAML/JSON; "" = the ideal camera (+ render distortion for shm)
    "layout": "single",  # "single" | "nested"; or [[vision.markers]]
    "small_marker_size_m": 0.05,  # nested layout: the centre marker's side
    "dictionary": "DICT_4X4_50",
    "markers": None,  # [[vision.markers]] id, size_m, offset_m = [x, y]
    "roi": True,  # search around the last detection first
    "resolution": [320, 240],  # px (the vehicle's camera; a scenario's [camera] overrides)
    "rate_hz": 30.0,
    "fov_deg": 60.0,
    "marker_size_m": 0.15,
    "exposure_s": 0.0,  # v4l2 manual exposure, s; 0 = the driver's auto exposure
    "frame_timeout_s": 0.5,  # no frame for this long: status "camera dead" (detected = 0 samples)
    "render": None,  # [vision.render], see RENDER_DEFAULTS
}

#: `[vision.render]`: the SITL camera's image formation.
RENDER_DEFAULTS = {
    "distortion": [-0.08, 0.02, 0.0, 0.0, 0.0],  # k1 k2 p1 p2 k3 (OpenCV); the detector is told
    "blur_sigma_px": 0.5,  # optics, Gaussian sigma, px at the output resolution
    "motion_blur": True,  # smear by the image motion during the exposure
    "noise_std": 2.0,  # sensor noise, grey levels (0..255)
    "exposure_s": 0.008,
    "exposure_variation": 0.25,  # relative amplitude of the auto-exposure swing
    "exposure_period_s": 9.0,
    "supersample": 2,  # render at k x resolution, then area-average (anti-aliasing)
    "texture_px_per_m": 2000.0,
    "seed": 1,
}


class SettingsError(ValueError):
    """A configuration value cannot be used (names the file and key)."""


@dataclass
class Settings:
    namespace: str = "follower"
    vision: dict = field(default_factory=lambda: copy.deepcopy(VISION_DEFAULTS))
    render: dict = field(default_factory=lambda: copy.deepcopy(RENDER_DEFAULTS))
    camera_model: str = "measurement"
    resolution: tuple[int, int] = (320, 240)
    rate_hz: float = 30.0
    latency_s: float = 0.03
    fov_deg: float = 60.0
    marker_size_m: float = 0.15
    deck_radius_m: float = 0.25
    mount: geometry.Mount = field(default_factory=geometry.Mount)
    marker_loss: list = field(default_factory=list)  # [(at_s, duration_s)]
    has_scenario: bool = False

    def source(self) -> str:
        s = self.vision["source"]
        if s == "auto":
            return "shm" if self.has_scenario else "v4l2"
        return s


def _read(path: str) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise SettingsError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise SettingsError(f"{path}: invalid TOML: {e}") from None


def _merge_table(dst: dict, src: dict, defaults: dict, where: str) -> None:
    for k, v in src.items():
        if k not in defaults:
            raise SettingsError(f"{where}.{k}: unknown key (known: {', '.join(sorted(defaults))})")
        if k == "render":
            if not isinstance(v, dict):
                raise SettingsError(f"{where}.render: expected a table")
            cur = dst.get("render") or {}
            for rk in v:
                if rk not in RENDER_DEFAULTS:
                    raise SettingsError(f"{where}.render.{rk}: unknown key (known: {', '.join(sorted(RENDER_DEFAULTS))})")
            cur.update(v)
            dst["render"] = cur
        else:
            dst[k] = v


def load(config_path: str | None, scenario_path: str | None, namespace: str | None = None) -> Settings:
    s = Settings()
    tables = []
    if config_path:
        cfg = _read(config_path)
        tables.append((cfg, config_path))
    scen = None
    if scenario_path:
        scen = _read(scenario_path)
        tables.append((scen.get("config", {}), f"{scenario_path}: config"))
        s.has_scenario = True
    for t, where in tables:
        ns = t.get("vehicle", {}).get("namespace")
        if ns is not None:
            s.namespace = str(ns)
        est = t.get("estimator", {})
        if "camera_rotation_body" in est or "camera_offset_body_m" in est:
            rot = np.asarray(est.get("camera_rotation_body", s.mount.rotation_body_to_camera), float)
            off = np.asarray(est.get("camera_offset_body_m", s.mount.offset_body_m), float)
            if rot.shape != (3, 3) or off.shape != (3,):
                raise SettingsError(f"{where}: estimator.camera_rotation_body must be 3x3 and camera_offset_body_m [x, y, z]")
            s.mount = geometry.Mount(rot, off)
        if "vision" in t:
            _merge_table(s.vision, t["vision"], VISION_DEFAULTS, f"{where}: vision")
    v = s.vision
    s.resolution = tuple(int(x) for x in v["resolution"])
    s.rate_hz = float(v["rate_hz"])
    s.fov_deg = float(v["fov_deg"])
    s.marker_size_m = float(v["marker_size_m"])
    if scen is not None:
        cam = scen.get("camera", {})
        s.camera_model = cam.get("model", "measurement")
        if "resolution" in cam:
            s.resolution = tuple(int(x) for x in cam["resolution"])
        s.rate_hz = float(cam.get("rate_hz", s.rate_hz))
        s.latency_s = float(cam.get("latency_s", s.latency_s))
        s.fov_deg = float(cam.get("fov_deg", s.fov_deg))
        s.marker_size_m = float(cam.get("marker_size_m", s.marker_size_m))
        s.deck_radius_m = float(scen.get("carrier", {}).get("deck_radius", s.deck_radius_m))
        for f in scen.get("faults", []):
            if f.get("kind") == "marker_loss":
                s.marker_loss.append((float(f.get("at_s", 0.0)), float(f.get("duration_s", 0.0))))
    if namespace is not None:
        s.namespace = namespace
    r = copy.deepcopy(RENDER_DEFAULTS)
    r.update(v.get("render") or {})
    s.render = r
    _check(s)
    return s


def _check(s: Settings) -> None:
    w, h = s.resolution
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise SettingsError(f"camera resolution: each side must be in [16, 8192] px (got {w}x{h})")
    if not (0.1 <= s.rate_hz <= 1000):
        raise SettingsError(f"camera rate_hz must be in [0.1, 1000] (got {s.rate_hz})")
    if not (1 <= s.fov_deg <= 179):
        raise SettingsError(f"camera fov_deg must be in [1, 179] (got {s.fov_deg})")
    if not s.marker_size_m > 0:
        raise SettingsError(f"marker_size_m must be > 0 (got {s.marker_size_m})")
    if s.vision["source"] not in ("auto", "shm", "v4l2", "video", "images"):
        raise SettingsError(f'vision.source: expected "auto", "shm", "v4l2", "video" or "images" (got {s.vision["source"]!r})')
    if not float(s.vision["frame_timeout_s"]) > 0:
        raise SettingsError("vision.frame_timeout_s must be > 0")
    ns = s.namespace
    if not (0 < len(ns) <= 32 and all(c.islower() or c.isdigit() or c in "_-" for c in ns)):
        raise SettingsError(f"vehicle.namespace: must be 1-32 of [a-z0-9_-] (got {ns!r})")
    d = s.render["distortion"]
    if len(d) not in (4, 5, 8):
        raise SettingsError(f"vision.render.distortion: 4, 5 or 8 coefficients (got {len(d)})")
    if int(s.render["supersample"]) < 1:
        raise SettingsError("vision.render.supersample must be >= 1")


def add_common_arguments(parser) -> None:
    """The command line every remora service shares (shared/config/src/service.rs)."""
    parser.add_argument("--config", metavar="FILE", help="graph configuration (TOML)")
    parser.add_argument("--scenario", metavar="FILE", help="scenario (TOML) whose [config] overrides apply")
    parser.add_argument("--namespace", metavar="NS", help="overrides vehicle.namespace")
    parser.add_argument("--check-config", action="store_true", help="validate and exit")
    parser.add_argument("--version", action="store_true")


def path_exists(p: str) -> bool:
    return bool(p) and os.path.exists(p)
