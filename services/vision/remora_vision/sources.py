"""Frame sources: where the vision process's frames come from.

Every source's ``read(timeout_s)`` returns a ``Captured`` with a status; none raises on a bad
frame or a dead camera:

- OK       ``image`` is a GRAY8 (h, w) array; ``capture_ns`` the capture time (CLOCK_MONOTONIC ns)
- TIMEOUT  no frame within the timeout (the camera or the SITL camera is late or gone)
- CORRUPT  a frame arrived but cannot be used (header inconsistent with its payload, unreadable
           file, wrong size, empty); ``detail`` says why
- DEAD     the device cannot be opened or stopped delivering; the source retries on later reads
- END      a file source is exhausted
"""

from __future__ import annotations

import enum
import glob
import os
import time
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np


class Status(enum.Enum):
    OK = "ok"
    TIMEOUT = "timeout"
    CORRUPT = "corrupt"
    DEAD = "dead"
    END = "end"


@dataclass
class Captured:
    status: Status
    image: np.ndarray | None = None
    capture_ns: int = 0
    exposure_s: float = 0.0
    detail: str = ""
    keepalive: Any = None  # the shared-memory sample behind `image` (drop with the Captured)


def _now_ns() -> int:
    return time.monotonic_ns()


def to_gray(img: np.ndarray) -> np.ndarray | None:
    if img is None or img.size == 0:
        return None
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim == 3 and img.shape[2] == 1:
        return img[:, :, 0]
    return None


class ShmSource:
    """Frames from the SITL camera (or any FramePublisher) over iceoryx2: the image is a numpy
    view straight onto the shared-memory sample (zero copy for GRAY8)."""

    def __init__(self, subscriber):
        """`subscriber`: the camera-frame input (`_bus.Ports.input("camera_frame")`)."""
        from . import _bus

        self._bus_mod = _bus
        self.sub = subscriber

    def read(self, timeout_s: float) -> Captured:
        frame = self.sub.latest()
        if frame is None:
            self.sub.wait(timeout_s)
            frame = self.sub.latest()
        if frame is None:
            return Captured(Status.TIMEOUT, detail=f"no camera frame for {timeout_s:.2f} s")
        if frame.error is not None:
            return Captured(Status.CORRUPT, capture_ns=frame.capture_ns, detail=frame.error)
        view = np.asarray(frame)
        if frame.pixel_format == self._bus_mod.PIXEL_FORMAT_GRAY8:
            gray = view
        elif frame.pixel_format == self._bus_mod.PIXEL_FORMAT_RGB8:
            gray = cv2.cvtColor(view, cv2.COLOR_RGB2GRAY)
        else:
            gray = cv2.cvtColor(view, cv2.COLOR_BGR2GRAY)
        return Captured(Status.OK, gray, frame.capture_ns, frame.exposure_s, keepalive=frame)

    def close(self) -> None:
        self.sub.close()


class V4L2Source:
    """A V4L2 camera through ``cv2.VideoCapture(device, cv2.CAP_V4L2)``. Capture time: the
    driver's buffer timestamp (``CAP_PROP_POS_MSEC``, CLOCK_MONOTONIC on Linux) when it is
    plausible (within 1 s before now), else the time ``read`` returned. Reopens a dead device at
    most once per second."""

    def __init__(self, device, width: int, height: int, rate_hz: float, exposure_s: float = 0.0):
        self.device = int(device) if str(device).isdigit() else str(device)
        self.width, self.height, self.rate_hz, self.exposure_s = width, height, rate_hz, exposure_s
        self.cap = None
        self._next_open = 0.0
        self.failures = 0
        self.last_error = ""

    def _open(self) -> bool:
        now = time.monotonic()
        if now < self._next_open:
            return False
        self._next_open = now + 1.0
        cap = cv2.VideoCapture(self.device, cv2.CAP_V4L2)
        if not cap.isOpened():
            self.last_error = f"cannot open V4L2 device {self.device!r}"
            cap.release()
            return False
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        cap.set(cv2.CAP_PROP_FPS, self.rate_hz)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        if self.exposure_s > 0:
            cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1)  # V4L2 manual mode
            cap.set(cv2.CAP_PROP_EXPOSURE, self.exposure_s * 1e4)  # V4L2 units of 100 us
        self.cap = cap
        self.failures = 0
        return True

    def read(self, timeout_s: float) -> Captured:
        if self.cap is None and not self._open():
            time.sleep(min(timeout_s, 0.1))
            return Captured(Status.DEAD, detail=self.last_error or "camera not open")
        ok, img = self.cap.read()
        returned_ns = _now_ns()
        if not ok or img is None:
            self.failures += 1
            if self.failures >= 3:
                self.cap.release()
                self.cap = None
                self.last_error = f"V4L2 device {self.device!r} stopped delivering frames"
                return Captured(Status.DEAD, detail=self.last_error)
            return Captured(Status.TIMEOUT, detail="camera read failed")
        self.failures = 0
        gray = to_gray(img)
        if gray is None:
            return Captured(Status.CORRUPT, capture_ns=returned_ns, detail=f"unusable frame shape {getattr(img, 'shape', None)}")
        stamp_ms = self.cap.get(cv2.CAP_PROP_POS_MSEC)
        capture_ns = returned_ns
        if stamp_ms and stamp_ms > 0:
            t = int(stamp_ms * 1e6)
            if returned_ns - 1_000_000_000 < t <= returned_ns:
                capture_ns = t
        return Captured(Status.OK, gray, capture_ns, self.exposure_s)

    def close(self) -> None:
        if self.cap is not None:
            self.cap.release()
            self.cap = None


class VideoFileSource:
    """A recorded video (replay). Capture time: when the frame was read (host clock); with
    `realtime`, frames are paced at the file's rate."""

    def __init__(self, path: str, realtime: bool = False):
        if not os.path.isfile(path):
            raise FileNotFoundError(f"video file not found: {path}")
        self.cap = cv2.VideoCapture(path)
        if not self.cap.isOpened():
            raise ValueError(f"cannot decode video file: {path}")
        fps = self.cap.get(cv2.CAP_PROP_FPS) or 30.0
        self.period_s = 1.0 / fps if realtime else 0.0
        self._next = time.monotonic()

    def read(self, timeout_s: float) -> Captured:
        if self.period_s:
            delay = self._next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self._next = max(self._next + self.period_s, time.monotonic() - self.period_s)
        ok, img = self.cap.read()
        if not ok:
            return Captured(Status.END, detail="end of video")
        gray = to_gray(img)
        if gray is None:
            return Captured(Status.CORRUPT, capture_ns=_now_ns(), detail="undecodable frame")
        return Captured(Status.OK, gray, _now_ns())

    def close(self) -> None:
        self.cap.release()


IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm", ".tif", ".tiff")


class ImageFolderSource:
    """Every image of a folder in name order (replay). Unreadable files are CORRUPT frames."""

    def __init__(self, path: str, realtime_hz: float = 0.0):
        if not os.path.isdir(path):
            raise FileNotFoundError(f"image folder not found: {path}")
        self.files = sorted(f for f in glob.glob(os.path.join(path, "*")) if f.lower().endswith(IMAGE_EXTENSIONS))
        if not self.files:
            raise ValueError(f"no images ({', '.join(IMAGE_EXTENSIONS)}) in {path}")
        self.i = 0
        self.period_s = 1.0 / realtime_hz if realtime_hz > 0 else 0.0
        self._next = time.monotonic()

    def read(self, timeout_s: float) -> Captured:
        if self.i >= len(self.files):
            return Captured(Status.END, detail="no more images")
        if self.period_s:
            delay = self._next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self._next += self.period_s
        f = self.files[self.i]
        self.i += 1
        img = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
        if img is None:
            return Captured(Status.CORRUPT, capture_ns=_now_ns(), detail=f"unreadable image {f}")
        return Captured(Status.OK, img, _now_ns())

    def close(self) -> None:
        pass
