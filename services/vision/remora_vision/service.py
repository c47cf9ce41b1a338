"""The vision process: frames -> ArUco -> MarkerMeasurement.

    python -m remora_vision --config FILE [--scenario FILE] [--namespace NS] [--check-config]
        [--version] [--source shm|v4l2|video|images] [--device DEV] [--path FILE_OR_DIR]
        [--calibration FILE] [--layout single|nested] [--no-roi] [--max-frames N] [--realtime]

| reads | writes |
|---|---|
| camera: V4L2 / video file / image folder / ``remora/<ns>/camera_frame`` (SITL) | ``remora/<ns>/marker`` MarkerMeasurement, one per processed frame, detected or not (with the marker's corners and the region it was found in) |
| ``remora/<ns>/follower_state`` FollowerState (polled once per frame; gated: valid, in sequence, ``inputs.follower_state_max_age_s``) | — (the attitude prior: the deck normal expected at each capture, ``prior.py``) |

``stamp_ns`` = ``origin_ns`` = the frame's capture time. A frame without the marker, a corrupt
frame, and every ``frame_timeout_s`` without any frame (dead camera, dead SITL camera) each give a
``detected = 0`` sample, so consumers see that vision is alive; the reason is written to stderr
once per change of status or reason (``remora_vision: status <status>: <detail>``), with a summary line
every 10 s. A missing or inconsistent calibration stops the start with a message (exit 2).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from . import calibration as calib_mod
from . import config as config_mod
from .calibration import Calibration, CalibrationError
from .detector import Detector
from .prior import AttitudePrior
from .sources import Captured, Status

NAME = "remora_vision"


@dataclass
class LoopStats:
    frames: int = 0
    detections: int = 0
    published: int = 0
    no_frame: int = 0
    corrupt: int = 0
    detect_s: list = field(default_factory=list)
    status: str = ""


def process(captured: Captured, detector: Detector, calib: Calibration, stats: LoopStats, now_ns, prior=None):
    """One step of the loop, pure apart from `now_ns`: returns (keyword arguments of
    MarkerPublisher.publish, status, detail). `prior`: an ``AttitudePrior`` (the deck normal
    expected at the capture, for IPPE's ambiguity) or None."""
    if captured.status is Status.OK:
        img = captured.image
        h, w = img.shape[:2]
        if (w, h) != (calib.width_px, calib.height_px):
            stats.corrupt += 1
            return (
                dict(stamp_ns=captured.capture_ns or now_ns(), detected=False),
                "corrupt",
                f"frame {w}x{h} does not match the calibration's {calib.width_px}x{calib.height_px}",
            )
        if img.dtype != np.uint8:
            stats.corrupt += 1
            return dict(stamp_ns=captured.capture_ns or now_ns(), detected=False), "corrupt", f"frame dtype {img.dtype}"
        stats.frames += 1
        normal = prior.normal_at(captured.capture_ns) if prior is not None else None
        t0 = time.perf_counter()
        det = detector.detect(img, normal)
        stats.detect_s.append(time.perf_counter() - t0)
        if det is None:
            return dict(stamp_ns=captured.capture_ns, detected=False), "no marker", ""
        stats.detections += 1
        x, y, z = np.asarray(det.position_camera_m, np.float64).tolist()
        return (
            dict(
                stamp_ns=captured.capture_ns,
                detected=True,
                position_camera_m=(x, y, z),
                covariance_camera_m2=np.asarray(det.covariance_camera_m2, np.float64).ravel().tolist(),
                corners_px=np.asarray(det.marker_corners_px, np.float64).ravel().tolist(),
                roi_px=[float(v) for v in det.roi_px],
                reprojection_error_px=det.reprojection_error_px,
                quality=det.quality,
                marker_id=det.marker_id,
                flags=det.flags,
            ),
            "tracking",
            "",
        )
    if captured.status is Status.CORRUPT:
        stats.corrupt += 1
        return dict(stamp_ns=captured.capture_ns or now_ns(), detected=False), "corrupt", captured.detail
    if captured.status in (Status.TIMEOUT, Status.DEAD):
        stats.no_frame += 1
        return dict(stamp_ns=now_ns(), detected=False), "camera dead", captured.detail
    return None, "end", captured.detail


def run(source, detector, calib, publish, now_ns, stop=lambda: False, max_frames=None, timeout_s=0.5, log=None,
        alive=lambda: None, prior=None, states=lambda: ()):
    """The loop: read, detect, publish, until the source ends, `stop()` or `max_frames`.
    `alive()` is called on every turn (at least every `timeout_s`): the systemd watchdog.
    `states()`: the FollowerStates admitted since the last call as (stamp_ns, (w, x, y, z))
    pairs (``drain_attitudes()`` of the follower_state input), fed to `prior` every turn."""
    stats = LoopStats()
    last_summary = time.monotonic()
    last_detail = None
    while not stop():
        alive()
        captured = source.read(timeout_s)
        if prior is not None:
            prior.extend(states())
        sample, status, detail = process(captured, detector, calib, stats, now_ns, prior)
        del captured  # release the shared-memory sample before waiting for the next
        if (status, detail) != (stats.status, last_detail) and log is not None and status != "end":
            log(f"status {status}" + (f": {detail}" if detail else ""))
        stats.status, last_detail = status, detail
        if sample is None:
            break
        publish(**sample)
        stats.published += 1
        if max_frames is not None and stats.frames >= max_frames:
            break
        if log is not None and time.monotonic() - last_summary >= 10.0:
            last_summary = time.monotonic()
            d = sorted(stats.detect_s[-300:])
            p50 = d[len(d) // 2] * 1e3 if d else 0.0
            att = f" attitude prior {prior.used}/{prior.used + prior.missing}" if prior is not None else ""
            log(f"frames {stats.frames} detections {stats.detections} corrupt {stats.corrupt} no-frame {stats.no_frame} detect p50 {p50:.2f} ms{att}")
    return stats


def make_calibration(s: config_mod.Settings, path: str) -> Calibration:
    if path:
        return calib_mod.load(path)
    distortion = s.render["distortion"] if s.source() == "shm" else None
    return Calibration.ideal(s.resolution[0], s.resolution[1], s.fov_deg, distortion)


class _Shutdown(Exception):
    pass


def _on_signal(signum, frame):
    raise _Shutdown()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m remora_vision", description="vision: camera -> ArUco -> MarkerMeasurement")
    config_mod.add_common_arguments(ap)
    ap.add_argument("--source", choices=["shm", "v4l2", "video", "images"], help="overrides vision.source")
    ap.add_argument("--device", help="V4L2 device (path or index), overrides vision.device")
    ap.add_argument("--path", help="video file or image folder, overrides vision.path")
    ap.add_argument("--calibration", help="OpenCV YAML/JSON calibration file, overrides vision.calibration")
    ap.add_argument("--layout", choices=["single", "nested"], help="overrides vision.layout")
    ap.add_argument("--no-roi", action="store_true", help="always search the full frame")
    ap.add_argument("--max-frames", type=int, help="stop after N processed frames")
    ap.add_argument("--realtime", action="store_true", help="video/images: pace at the file's (or camera) rate")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.version:
        from . import __version__

        print(f"{NAME} {__version__}")
        return 0

    def log(msg):
        print(f"{NAME}: {msg}", file=sys.stderr, flush=True)

    from .render import layout_from_settings

    try:
        s = config_mod.load(args.config, args.scenario, args.namespace)
        for key in ("source", "device", "path", "calibration", "layout"):
            if getattr(args, key):
                s.vision[key] = getattr(args, key)
        if args.no_roi:
            s.vision["roi"] = False
        layout = layout_from_settings(s)
        calib = make_calibration(s, s.vision["calibration"])
        source_kind = s.source()
        if source_kind in ("video", "images") and not s.vision["path"]:
            raise config_mod.SettingsError(f"vision.source = {source_kind!r} needs vision.path (or --path)")
    except (ValueError, CalibrationError) as e:
        log(f"error: {e}")
        return 2
    if args.check_config:
        print(f"{NAME}: configuration valid (namespace {s.namespace!r}, source {source_kind})")
        return 0

    import cv2

    from . import _bus, sd_notify, sources

    cv2.setNumThreads(1)  # small frames: a thread pool costs more than it saves (bench)

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    bus = publisher = source = follower = prior = None
    try:
        bus = _bus.Bus(s.namespace, "vision")
        # the ports of graph::VISION, as its entry says (a port it does not list is refused)
        ports = _bus.Ports(bus, "remora_vision", s.config_json)
        publisher = ports.output(_bus.TOPIC_MARKER)
        # the attitude prior: the Follower's attitude at each capture (IPPE's ambiguity)
        follower = ports.input(_bus.TOPIC_FOLLOWER_STATE)
        prior = AttitudePrior(s.mount, int(s.follower_state_max_age_s * 1e9))
        if source_kind == "shm":
            source = sources.ShmSource(ports.input(_bus.TOPIC_CAMERA_FRAME))
            ports.finish()  # every port of the entry open (a local camera leaves camera_frame)
        elif source_kind == "v4l2":
            source = sources.V4L2Source(s.vision["device"], s.resolution[0], s.resolution[1], s.rate_hz, float(s.vision["exposure_s"]))
        elif source_kind == "video":
            source = sources.VideoFileSource(s.vision["path"], args.realtime)
        else:
            source = sources.ImageFolderSource(s.vision["path"], s.rate_hz if args.realtime else 0.0)
        detector = Detector(calib, layout, use_roi=bool(s.vision["roi"]))
        log(f"namespace {s.namespace!r}, source {source_kind}, {calib.width_px}x{calib.height_px}, layout {[m.marker_id for m in layout.markers]}, roi {detector.use_roi}")
        # systemd (Type=notify): ready once the ports are open; WatchdogSec=: pinged from the loop
        sd_notify.notify("READY=1")
        watchdog = sd_notify.Watchdog()
        stats = run(source, detector, calib, publisher.publish, _bus.now_ns, max_frames=args.max_frames,
                    timeout_s=float(s.vision["frame_timeout_s"]), log=log, alive=watchdog.kick,
                    prior=prior, states=follower.drain_attitudes)
        log(f"done: frames {stats.frames}, detections {stats.detections}, published {stats.published}, "
            f"attitude prior on {prior.used} of {prior.used + prior.missing} frames, follower_state {follower.counters()}")
        return 0
    except _Shutdown:
        if prior is not None:
            log(f"stopped: attitude prior on {prior.used} of {prior.used + prior.missing} frames, "
                f"follower_state {follower.counters()}")
        return 0
    except (FileNotFoundError, ValueError) as e:
        log(f"error: {e}")
        return 2
    except _bus.BusError as e:
        log(f"error: {e}")
        return 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        for port in (source, follower, publisher, bus):
            if port is not None:
                port.close()
