"""Camera calibration: camera matrix and distortion from OpenCV's own YAML/JSON file format.

The file is what ``cv2.FileStorage`` reads and what OpenCV's calibration tools write::

    %YAML:1.0
    image_width: 320
    image_height: 240
    camera_matrix: !!opencv-matrix {rows: 3, cols: 3, dt: d, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_coefficients: !!opencv-matrix {rows: 1, cols: 5, dt: d, data: [k1, k2, p1, p2, k3]}

(JSON: the same keys; ``.json`` files are read by the same reader.) Keys ``K``/``D`` and
``distortion`` are accepted as aliases. A missing file, a missing key or values that do not make a
camera raise ``CalibrationError`` with the file and the key named.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from . import geometry


class CalibrationError(ValueError):
    """The calibration cannot be used (names the file and what is wrong)."""


DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)


@dataclass(frozen=True)
class Calibration:
    camera_matrix: np.ndarray  # 3x3 float64
    distortion: np.ndarray  # (n,) float64, n in DISTORTION_LENGTHS
    width_px: int
    height_px: int
    source: str = "ideal"

    def __post_init__(self):
        k, d = self.camera_matrix, self.distortion
        where = self.source
        if k.shape != (3, 3) or not np.all(np.isfinite(k)):
            raise CalibrationError(f"{where}: camera_matrix must be a finite 3x3 matrix (got shape {k.shape})")
        if not (k[0, 0] > 0 and k[1, 1] > 0):
            raise CalibrationError(f"{where}: camera_matrix: fx and fy must be > 0 (got {k[0, 0]}, {k[1, 1]})")
        if not np.allclose(k[2], [0.0, 0.0, 1.0]) or abs(k[1, 0]) > 0 or abs(k[2, 0]) > 0:
            raise CalibrationError(f"{where}: camera_matrix: last row must be [0, 0, 1] and k[1,0] = 0 (got {k.tolist()})")
        if d.ndim != 1 or d.size not in DISTORTION_LENGTHS or not np.all(np.isfinite(d)):
            raise CalibrationError(
                f"{where}: distortion_coefficients must be {'/'.join(map(str, DISTORTION_LENGTHS[1:]))} finite values (got {d.size})"
            )
        if self.width_px <= 0 or self.height_px <= 0:
            raise CalibrationError(f"{where}: image_width/image_height must be > 0 (got {self.width_px}x{self.height_px})")
        cx, cy = k[0, 2], k[1, 2]
        if not (0 <= cx < self.width_px and 0 <= cy < self.height_px):
            raise CalibrationError(
                f"{where}: principal point ({cx:.1f}, {cy:.1f}) lies outside the {self.width_px}x{self.height_px} image"
            )

    @staticmethod
    def ideal(width_px: int, height_px: int, hfov_deg: float, distortion=None) -> Calibration:
        """remora-sim's camera (geometry.camera_matrix), with `distortion` (default none)."""
        d = np.zeros(5) if distortion is None else np.asarray(distortion, dtype=np.float64).ravel()
        return Calibration(geometry.camera_matrix(width_px, height_px, hfov_deg), d, width_px, height_px, "ideal")

    def check_frame(self, width_px: int, height_px: int) -> None:
        """Raises CalibrationError if a frame of this size does not belong to this calibration."""
        if (width_px, height_px) != (self.width_px, self.height_px):
            raise CalibrationError(
                f"{self.source}: calibrated for {self.width_px}x{self.height_px} but the camera delivers {width_px}x{height_px}"
                " (recalibrate, or set the camera's resolution to the calibrated one)"
            )

    def save(self, path: str) -> None:
        fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", int(self.width_px))
        fs.write("image_height", int(self.height_px))
        fs.write("camera_matrix", self.camera_matrix)
        fs.write("distortion_coefficients", self.distortion.reshape(1, -1))
        fs.release()


def _node(fs, *names):
    for n in names:
        node = fs.getNode(n)
        if not node.empty():
            return n, node
    return None, None


def load(path: str) -> Calibration:
    """Reads an OpenCV YAML/JSON calibration file (see the module doc)."""
    if not os.path.isfile(path):
        raise CalibrationError(f"{path}: calibration file not found")
    try:
        fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_AUTO)
    except cv2.error as e:
        raise CalibrationError(f"{path}: not an OpenCV YAML/JSON file: {e.err if hasattr(e, 'err') else e}") from None
    if not fs.isOpened():
        raise CalibrationError(f"{path}: not an OpenCV YAML/JSON file")
    try:
        key, k_node = _node(fs, "camera_matrix", "K")
        if k_node is None:
            raise CalibrationError(f"{path}: missing key camera_matrix")
        k = k_node.mat()
        if k is None:
            raise CalibrationError(f"{path}: {key}: not an opencv-matrix")
        key, d_node = _node(fs, "distortion_coefficients", "distortion", "D")
        if d_node is None:
            raise CalibrationError(f"{path}: missing key distortion_coefficients")
        d = d_node.mat()
        if d is None:
            raise CalibrationError(f"{path}: {key}: not an opencv-matrix")
        w_node, h_node = fs.getNode("image_width"), fs.getNode("image_height")
        if w_node.empty() or h_node.empty():
            raise CalibrationError(f"{path}: missing key image_width/image_height (the calibrated resolution)")
        return Calibration(
            np.asarray(k, np.float64),
            np.asarray(d, np.float64).ravel(),
            int(w_node.real()),
            int(h_node.real()),
            path,
        )
    finally:
        fs.release()
