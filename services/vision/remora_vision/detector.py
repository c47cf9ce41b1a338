"""ArUco detection and pose: a frame in, the deck centre in the camera frame out.

Pure: no clock, no port. ``Detector.detect(gray)`` returns a ``Detection`` or None.

- ``cv2.aruco.ArucoDetector`` with ``CORNER_REFINE_SUBPIX`` (without it the range is biased
  2-8 cm long, NOTES-APIS).
- Region of interest: the last detection's bounding box, grown by ``roi_margin`` times its size
  (at least ``roi_min_px``), is searched first; a miss there falls back to the full frame in the
  same call, and a miss in the full frame clears the ROI.
- Corners are undistorted (``cv2.undistortPoints`` with P = K) before the pose, so the pose
  sees an ideal pinhole.
- Pose: ``solvePnPGeneric(..., SOLVEPNP_IPPE_SQUARE)`` per detected marker of the layout (both
  planar solutions, the better kept). With several layout markers visible, a joint
  ``SOLVEPNP_ITERATIVE`` refinement over all their corners starts from the best single-marker
  pose. The deck centre is R (-offset) + t of the marker's pose.
- Reported: the RMS reprojection error of the used corners (px), the id of the marker the pose
  came from (the one with the most pixels), flags (SUBPIXEL; AMBIGUOUS when IPPE's second
  solution reprojects nearly as well: e2 < 1.5 e1 + 0.05 px; AT_BORDER when a corner lies within
  2 px of the image border) and a quality in [0, 1]: exp(-reprojection_error / 1 px).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from .calibration import Calibration
from .layout import Layout

FLAG_SUBPIXEL = 1 << 0
FLAG_AMBIGUOUS = 1 << 1
FLAG_AT_BORDER = 1 << 2


@dataclass
class Detection:
    position_camera_m: np.ndarray  # deck centre, camera frame, m
    rotation_deck_to_camera: np.ndarray  # 3x3
    reprojection_error_px: float
    quality: float
    marker_id: int
    flags: int
    marker_ids: tuple[int, ...]  # every layout marker used
    corners_px: np.ndarray  # (n, 4, 2) distorted image corners of the used markers
    used_roi: bool


@dataclass
class DetectorStats:
    frames: int = 0
    detections: int = 0
    roi_hits: int = 0
    roi_misses: int = 0
    full_frame_searches: int = 0


# Shortest candidate perimeter, as a fraction of the frame's larger side (OpenCV's default: 0.03).
MIN_PERIMETER_RATE = 0.02


@dataclass
class Detector:
    calibration: Calibration
    layout: Layout
    use_roi: bool = True
    roi_margin: float = 0.6
    roi_min_px: int = 32
    stats: DetectorStats = field(default_factory=DetectorStats)

    def __post_init__(self):
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3
        # small markers far away in QQVGA: allow short perimeters (default 0.03 of the image)
        params.minMarkerPerimeterRate = MIN_PERIMETER_RATE
        self._params = params
        self._aruco = cv2.aruco.ArucoDetector(self.layout.aruco_dictionary(), params)
        self._roi = None  # (x0, y0, x1, y1)
        self._k = self.calibration.camera_matrix
        self._d = self.calibration.distortion
        self._ids = {m.marker_id: m for m in self.layout.markers}

    def reset(self) -> None:
        """Forget the ROI (e.g. after a gap in the frames)."""
        self._roi = None

    def _find(self, gray: np.ndarray, roi):
        if roi is None:
            corners, ids, _ = self._aruco.detectMarkers(gray)
            return corners, ids
        x0, y0, x1, y1 = roi
        # ArUco's perimeter limits are fractions of the searched image's larger side: in a small
        # crop the same fraction admits far smaller candidates (noise contours), each then
        # checked, which made ROI searches slower than full-frame ones (QVGA p99 2.6 vs 0.9
        # ms). Keep the smallest candidate as many pixels as in the full frame.
        full = max(gray.shape[:2])
        self._params.minMarkerPerimeterRate = MIN_PERIMETER_RATE * full / max(x1 - x0, y1 - y0)
        self._aruco.setDetectorParameters(self._params)
        corners, ids, _ = self._aruco.detectMarkers(gray[y0:y1, x0:x1])
        self._params.minMarkerPerimeterRate = MIN_PERIMETER_RATE
        self._aruco.setDetectorParameters(self._params)
        if ids is not None:
            off = np.array([x0, y0], np.float32)
            corners = tuple(c + off for c in corners)
        return corners, ids

    def detect(self, gray: np.ndarray) -> Detection | None:
        """Finds the layout's markers in a GRAY8 frame (h, w) and returns the deck pose."""
        self.stats.frames += 1
        h, w = gray.shape[:2]
        used_roi = False
        found = None
        if self.use_roi and self._roi is not None:
            corners, ids = self._find(gray, self._roi)
            found = self._known(corners, ids)
            if found:
                self.stats.roi_hits += 1
                used_roi = True
            else:
                self.stats.roi_misses += 1
        if not found:
            self.stats.full_frame_searches += 1
            corners, ids = self._find(gray, None)
            found = self._known(corners, ids)
        if not found:
            self._roi = None
            return None
        det = self._pose(found, w, h, used_roi)
        if det is None:
            self._roi = None
            return None
        self.stats.detections += 1
        if self.use_roi:
            self._roi = self._grow(det.corners_px, w, h)
        return det

    def _known(self, corners, ids):
        if ids is None:
            return []
        return [(int(i), c.reshape(4, 2).astype(np.float64)) for c, i in zip(corners, ids.ravel()) if int(i) in self._ids]

    def _grow(self, corners_px: np.ndarray, w: int, h: int):
        pts = corners_px.reshape(-1, 2)
        x0, y0 = pts.min(axis=0)
        x1, y1 = pts.max(axis=0)
        size = max(x1 - x0, y1 - y0)
        m = max(self.roi_margin * size, self.roi_min_px / 2.0)
        return (
            max(0, int(math.floor(x0 - m))),
            max(0, int(math.floor(y0 - m))),
            min(w, int(math.ceil(x1 + m)) + 1),
            min(h, int(math.ceil(y1 + m)) + 1),
        )

    def _undistort(self, pts: np.ndarray) -> np.ndarray:
        if not np.any(self._d):
            return pts
        return cv2.undistortPoints(pts.reshape(-1, 1, 2), self._k, self._d, P=self._k).reshape(-1, 2)

    def _pose(self, found, w: int, h: int, used_roi: bool) -> Detection | None:
        best = None
        for marker_id, img in found:
            marker = self._ids[marker_id]
            und = self._undistort(img)
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
                marker.object_points(), und, self._k, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
            )
            if n == 0:
                continue
            errs = np.asarray(errs).ravel()
            order = np.argsort(errs)
            i = int(order[0])
            area = cv2.contourArea(img.astype(np.float32))
            ambiguous = n > 1 and errs[int(order[1])] < 1.5 * errs[i] + 0.05
            cand = (area, marker_id, rvecs[i], tvecs[i], float(errs[i]), ambiguous)
            if best is None or area > best[0]:
                best = cand
        if best is None:
            return None
        area, marker_id, rvec, tvec, err, ambiguous = best
        marker = self._ids[marker_id]
        r, _ = cv2.Rodrigues(rvec)
        t = tvec.reshape(3)
        # marker frame -> deck frame: same axes, marker centre at offset
        off = np.array([marker.offset_m[0], marker.offset_m[1], 0.0])
        t_deck = t - r @ off
        used = [(mid, img) for mid, img in found if mid in self._ids]
        # every detected layout marker once (a marker id seen twice: keep the larger)
        uniq = {}
        for mid, img in used:
            a = cv2.contourArea(img.astype(np.float32))
            if mid not in uniq or a > uniq[mid][0]:
                uniq[mid] = (a, img)
        ids_used = tuple(sorted(uniq))
        obj = np.concatenate([self._ids[mid].deck_points() for mid in ids_used])
        img_pts = np.concatenate([uniq[mid][1] for mid in ids_used])
        und = self._undistort(img_pts)
        rvec_d, _ = cv2.Rodrigues(r)
        tvec_d = t_deck.reshape(3, 1).copy()
        if len(ids_used) > 1:
            ok, rvec_d, tvec_d = cv2.solvePnP(
                obj, und, self._k, None, rvec_d, tvec_d, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE
            )
            if not ok:
                return None
            r, _ = cv2.Rodrigues(rvec_d)
        proj, _ = cv2.projectPoints(obj, rvec_d, tvec_d, self._k, None)
        rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - und) ** 2, axis=1))))
        pos = tvec_d.reshape(3).astype(np.float64)
        if not (np.all(np.isfinite(pos)) and pos[2] > 0 and math.isfinite(rms)):
            return None
        flags = FLAG_SUBPIXEL
        if ambiguous and len(ids_used) == 1:
            flags |= FLAG_AMBIGUOUS
        if np.any(img_pts[:, 0] < 2) or np.any(img_pts[:, 1] < 2) or np.any(img_pts[:, 0] > w - 3) or np.any(img_pts[:, 1] > h - 3):
            flags |= FLAG_AT_BORDER
        return Detection(
            position_camera_m=pos,
            rotation_deck_to_camera=r,
            reprojection_error_px=rms,
            quality=float(math.exp(-rms / 1.0)),
            marker_id=marker_id,
            flags=flags,
            marker_ids=ids_used,
            corners_px=np.stack([uniq[mid][1] for mid in ids_used]),
            used_roi=used_roi,
        )
