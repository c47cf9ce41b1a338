"""Settings of both vision processes (`python -m remora_vision`, `python -m remora_vision.render`).

The graph's one configuration loader (Rust, `remora_config`: the configuration file, the
scenario's ``[config]`` overrides, ``--namespace``; every key validated with its name and range)
loads them; the extension module hands the result over as JSON (``_bus.load_settings``). This
module parses no TOML and holds no default of its own: it picks out what the vision processes
use.

From the configuration: ``vehicle.namespace``, ``estimator.camera_rotation_body`` and
``camera_offset_body_m`` (the mount), ``[vision]`` (shared/config/src/vision.rs). From the
scenario: ``[camera]`` (model, resolution, rate_hz, latency_s, fov_deg, marker_size_m: the
simulated camera is the scenario's), ``carrier.deck_radius`` and the ``[[faults]]`` of kind
``marker_loss``. Command-line options are applied over these by the processes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from . import geometry


class SettingsError(ValueError):
    """A configuration value cannot be used (names the file and key)."""


@dataclass
class Settings:
    namespace: str = "follower"
    vision: dict = field(default_factory=lambda: vision_defaults())
    render: dict = field(default_factory=lambda: vision_defaults()["render"])
    camera_model: str = "measurement"
    resolution: tuple[int, int] = (320, 240)
    rate_hz: float = 30.0
    latency_s: float = 0.03
    fov_deg: float = 60.0
    marker_size_m: float = 0.15
    deck_radius_m: float = 0.25
    mount: geometry.Mount = field(default_factory=geometry.Mount)
    marker_loss: list = field(default_factory=list)  # [(at_s, duration_s)]
    follower_state_max_age_s: float = 0.05  # inputs.follower_state_max_age_s
    has_scenario: bool = False
    config_json: str = "{}"  # the effective configuration, for _bus.Ports (the age limits)

    def source(self) -> str:
        s = self.vision["source"]
        if s == "auto":
            return "shm" if self.has_scenario else "v4l2"
        return s


def _loaded(config_path: str | None, scenario_path: str | None, namespace: str | None) -> dict:
    """{"config": ..., "scenario": ... | None} from the Rust loader; SettingsError on a bad file."""
    from . import _bus

    try:
        return json.loads(_bus.load_settings(config_path, scenario_path, namespace))
    except ValueError as e:
        raise SettingsError(str(e)) from None


def vision_defaults() -> dict:
    """`[vision]` with every default (`render` included), as the Rust loader has them."""
    return _loaded(None, None, None)["config"]["vision"]


def load(config_path: str | None, scenario_path: str | None, namespace: str | None = None) -> Settings:
    loaded = _loaded(config_path, scenario_path, namespace)
    cfg, scen = loaded["config"], loaded["scenario"]
    v = cfg["vision"]
    est = cfg["estimator"]
    s = Settings(
        namespace=cfg["vehicle"]["namespace"],
        vision=v,
        render=v["render"],
        resolution=tuple(int(x) for x in v["resolution"]),
        rate_hz=float(v["rate_hz"]),
        fov_deg=float(v["fov_deg"]),
        marker_size_m=float(v["marker_size_m"]),
        mount=geometry.Mount(np.asarray(est["camera_rotation_body"], float),
                             np.asarray(est["camera_offset_body_m"], float)),
        follower_state_max_age_s=float(cfg["inputs"]["follower_state_max_age_s"]),
        config_json=json.dumps(cfg),
    )
    if scen is not None:
        s.has_scenario = True
        cam = scen["camera"]
        s.camera_model = cam["model"]
        if cam.get("resolution") is not None:
            s.resolution = tuple(int(x) for x in cam["resolution"])
        for key in ("rate_hz", "latency_s", "fov_deg", "marker_size_m"):
            if cam.get(key) is not None:
                setattr(s, key, float(cam[key]))
        s.deck_radius_m = float(scen["carrier"].get("deck_radius", s.deck_radius_m))
        s.marker_loss = [(float(f["at_s"]), float(f.get("duration_s") or 0.0))
                         for f in scen.get("faults", []) if f["kind"] == "marker_loss"]
    return s


def add_common_arguments(parser) -> None:
    """The command line every remora service shares (shared/config/src/service.rs)."""
    parser.add_argument("--config", metavar="FILE", help="graph configuration (TOML)")
    parser.add_argument("--scenario", metavar="FILE", help="scenario (TOML) whose [config] overrides apply")
    parser.add_argument("--namespace", metavar="NS", help="overrides vehicle.namespace")
    parser.add_argument("--check-config", action="store_true", help="validate and exit")
    parser.add_argument("--version", action="store_true")


def path_exists(p: str) -> bool:
    return bool(p) and os.path.exists(p)
