"""ArUco detection and pose: a frame in, the deck centre in the camera frame out.

Pure: no clock, no port. ``Detector.detect(gray)`` returns a ``Detection`` or None.

- ``cv2.aruco.ArucoDetector`` with ``CORNER_REFINE_SUBPIX`` and ``minDistanceToBorder = 0``
  (OpenCV's default 3 px drops every marker with a corner within 3 px of the image border,
  though fully in view: the misses at 0.3–0.5 m of the evaluation grid). Corners are then
  re-located from the marker's edges (``corners.edge_corners``): ArUco's sub-pixel corners lie
  ≈ 0.2–0.4 px inside the true ones (range biased long, up to +12 cm at 3 m QVGA); ArUco's
  corners are kept when an edge cannot be located.
- Far (small) markers: ArUco finds their quad but cannot read 2–3 px cells; when it returns no
  layout marker, its rejected candidates of 5.5–40 px (largest first, at most
  ``MAX_SMALL_CANDIDATES``) are edge-refined (``corners.edge_corners``) and template-decoded
  against the whole dictionary (``smallmarker.decode``: accepted only when one layout code
  explains the pixels far better than every other code and rotation). Contours are approximated
  to ``POLYGON_ACCURACY_RATE`` of their perimeter so that a blurred 10–20 px outline is a quad.
- Region of interest: the last detection's bounding box, grown by ``roi_margin`` times its size
  (at least ``roi_min_px``), is searched first; a miss there falls back to the full frame in the
  same call, and a miss in the full frame clears the ROI.
- Corners are undistorted (the edge points, or ``cv2.undistortPoints`` with P = K) before the
  pose, so the pose sees an ideal pinhole.
- Pose: ``solvePnPGeneric(..., SOLVEPNP_IPPE_SQUARE)`` per detected marker of the layout (both
  planar solutions, the better kept). With several layout markers visible, a joint
  ``SOLVEPNP_ITERATIVE`` refinement over all their corners starts from the best single-marker
  pose. The deck centre is R (-offset) + t of the marker's pose.
- Ambiguity (a planar target seen nearly frontally: IPPE's two solutions mirror the tilt).
  Given the deck normal expected in the camera frame (``expected_normal_camera``: from the
  Follower's attitude and the deck's expected orientation, level by default), the solution whose
  deck normal is closer to it is taken; a solution further than ``max_normal_error_deg`` from it
  is refused (a false pose); both within it and reprojecting alike = AMBIGUOUS. Without a prior
  the better-reprojecting solution is taken, AMBIGUOUS when the other reprojects nearly as well
  (e2 < 1.5 e1 + 0.05 px). An AMBIGUOUS pose's covariance is widened by the two solutions'
  spread (d dᵀ, d = the difference of their deck centres): it is never fused as a confident one.
- Covariance of the deck centre: the pose's Gauss–Newton covariance σ² (JᵀJ)⁻¹ (J: the
  Jacobian of the corners' projections in undistorted pixels with respect to rotation and
  translation, ``cv2.projectPoints``), its translation block (compiled: ``pose_covariance``
  calls the extension's ``pose.rs``); σ² = σ₀² + the corners' own
  variance (from the scatter of the edge points about their lines: blur, noise, contrast), σ₀ =
  ``CORNER_SIGMA_PX``: range- and tilt-dependent through J, image-dependent through σ. When the
  quiet zone clipped (``Detection.clipped``), plus ``scale_covariance``: the four corners' common
  shift left by the clipped-step fit scales the position along the line of sight.
- Reported: the marker's image corners (the edge-located ones, distorted back to image pixels)
  and the region it was found in (the ROI, or the whole frame), the RMS reprojection error of the used corners (px), the id of the marker the pose
  came from (the one with the most pixels), flags (SUBPIXEL; AMBIGUOUS; AT_BORDER when a corner
  lies within 2 px of the image border) and a quality in [0, 1]: exp(-reprojection_error / 1 px).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from . import _bus, smallmarker
from .calibration import Calibration
from .corners import distort, edge_corners
from .layout import Layout

FLAG_SUBPIXEL = 1 << 0
FLAG_AMBIGUOUS = 1 << 1
FLAG_AT_BORDER = 1 << 2


@dataclass
class Detection:
    position_camera_m: np.ndarray  # deck centre, camera frame, m
    covariance_camera_m2: np.ndarray  # (3, 3) of position_camera_m, camera frame, m²
    rotation_deck_to_camera: np.ndarray  # 3x3
    reprojection_error_px: float
    quality: float
    marker_id: int
    flags: int
    marker_ids: tuple[int, ...]  # every layout marker used
    corners_px: np.ndarray  # (n, 4, 2) distorted image corners of the used markers (ArUco's)
    used_roi: bool
    #: (4, 2) image corners (distorted px, ArUco's order) of the marker the pose came from:
    #: the edge-located ones when found, else ArUco's
    marker_corners_px: np.ndarray = field(default_factory=lambda: np.zeros((4, 2)))
    #: the region the marker was found in, (x0, y0, x1, y1) px, x1/y1 exclusive
    roi_px: tuple = (0, 0, 0, 0)
    #: the marker's quiet zone was clipped (its edges from the clipped-step fit, the covariance
    #: widened along the line of sight by ``scale_covariance``)
    clipped: bool = False
    #: the bounding box of `corners_px`, (x_lo, y_lo, x_hi, y_hi) px (the next ROI's seed)
    corners_box_px: tuple = (0.0, 0.0, 0.0, 0.0)


@dataclass
class DetectorStats:
    frames: int = 0
    detections: int = 0
    roi_hits: int = 0
    roi_misses: int = 0
    full_frame_searches: int = 0
    small_candidates: int = 0  # rejected candidates template-decoded (smallmarker)
    small_decoded: int = 0  # of which showed a layout marker


# Shortest candidate perimeter, as a fraction of the frame's larger side (OpenCV's default: 0.03).
MIN_PERIMETER_RATE = 0.02
#: Corner noise floor (px, per coordinate) of the covariance, added to the corners' own scatter
#: (the edge fit's): what that scatter does not see — the errors along a side that the fitted
#: line shares (blur, the bit pattern beside the border), 0.01–0.03 px on unclipped renders.
#: Chosen on the tuning seeds' NEES with ``CLIPPED_SCALE_SIGMA_PX`` (3, 21: mean 1.5 QVGA, 1.7 VGA
#: unclipped; 0.6–3.8 per band), not the held-out grid's.
CORNER_SIGMA_PX = 0.03
#: Standard deviation (px, along the diagonals) of the corners' common shift when the quiet zone
#: clips (``corners._clipped_levels``: the fitted step's middle level is uncertain, and all four
#: sides share it; measured 0.04–0.19 px by height on the tuning seeds). Chosen with
#: ``CORNER_SIGMA_PX`` on the tuning seeds' NEES (clipped: mean 2.4 QVGA, 1.8 VGA), not the
#: held-out grid's.
CLIPPED_SCALE_SIGMA_PX = 0.08
#: Contour-to-polygon tolerance, a fraction of the contour's perimeter (OpenCV's default: 0.03).
POLYGON_ACCURACY_RATE = 0.06
#: Rejected candidates template-decoded per search when ArUco found no layout marker.
MAX_SMALL_CANDIDATES = 6
#: Deck normal further than this from the expected one: the solution is refused (deg).
MAX_NORMAL_ERROR_DEG = 25.0


@dataclass
class Detector:
    calibration: Calibration
    layout: Layout
    use_roi: bool = True
    roi_margin: float = 0.6
    roi_min_px: int = 32
    decode_small: bool = True
    #: where the quiet zone clips, cross the fitted step's middle (``corners._clipped_levels``)
    fit_clipped: bool = True
    #: locate the edges with the Python model (``corners._edges``) instead of the compiled one
    #: (the same corners; for the tests and ``bench --reference``)
    reference_corners: bool = False
    stats: DetectorStats = field(default_factory=DetectorStats)

    def __post_init__(self):
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3
        # small markers far away in QQVGA: allow short perimeters (default 0.03 of the image)
        params.minMarkerPerimeterRate = MIN_PERIMETER_RATE
        # fully visible markers with a corner within 3 px of the border were dropped (default 3)
        params.minDistanceToBorder = 0
        # bits read from 8 px per cell with 30 % of each cell's margin ignored (defaults 4 and
        # 0.13): small blurred markers (QVGA beyond 2 m) decode (tuning grid 38 -> 63 of 90)
        params.perspectiveRemovePixelPerCell = 8
        params.perspectiveRemoveIgnoredMarginPerCell = 0.3
        # contours approximated to 6 % of their perimeter (default 3 %): the blurred outline of
        # a marker 10–20 px across needs it to come out as a quad (tuning grid, QVGA 2–3 m: 17 of
        # 480 markers had no candidate at 3 %, none at 6 %)
        params.polygonalApproxAccuracyRate = POLYGON_ACCURACY_RATE
        self._params = params
        self._cells = self.layout.aruco_dictionary().markerSize + 2
        self._aruco = cv2.aruco.ArucoDetector(self.layout.aruco_dictionary(), params)
        # the ROI search's own detector: its perimeter limit is set per ROI (``_find``), the
        # full-frame detector's stays
        self._aruco_roi = cv2.aruco.ArucoDetector(self.layout.aruco_dictionary(), params)
        self._roi = None  # (x0, y0, x1, y1)
        self._k = self.calibration.camera_matrix
        self._d = self.calibration.distortion
        self._ids = {m.marker_id: m for m in self.layout.markers}
        # per frame the same: the markers' corners (own frame for IPPE, deck frame for the joint
        # pose and the covariance)
        self._obj = {m.marker_id: m.object_points() for m in self.layout.markers}
        self._deck = {m.marker_id: m.deck_points() for m in self.layout.markers}
        self._offset = {m.marker_id: np.array([m.offset_m[0], m.offset_m[1], 0.0]) for m in self.layout.markers}
        self._any_dist = bool(np.any(self._d))
        self._book = smallmarker.Codebook.of(self.layout.aruco_dictionary())

    def reset(self) -> None:
        """Forget the ROI (e.g. after a gap in the frames)."""
        self._roi = None

    def _find(self, gray: np.ndarray, roi):
        """(corners, ids, rejected candidates) of ArUco in the frame or the ROI, frame pixels."""
        corners, ids, rejected, off = self._find_in(gray, roi)
        return corners, ids, rejected if off is None else tuple(c + off for c in rejected)

    def _find_in(self, gray: np.ndarray, roi):
        """(corners in frame pixels, ids, rejected candidates in the searched image's pixels,
        the searched image's offset in the frame (float32 [x0, y0]) or None for the frame):
        the rejected are only moved when used."""
        if roi is None:
            return (*self._aruco.detectMarkers(gray), None)
        x0, y0, x1, y1 = roi
        # ArUco's perimeter limits are fractions of the searched image's larger side: in a small
        # crop the same fraction admits far smaller candidates (noise contours), each then
        # checked, which made ROI searches slower than full-frame ones (QVGA p99 2.6 vs 0.9
        # ms). Keep the smallest candidate as many pixels as in the full frame.
        full = max(gray.shape[:2])
        self._params.minMarkerPerimeterRate = MIN_PERIMETER_RATE * full / max(x1 - x0, y1 - y0)
        self._aruco_roi.setDetectorParameters(self._params)
        self._params.minMarkerPerimeterRate = MIN_PERIMETER_RATE
        corners, ids, rejected = self._aruco_roi.detectMarkers(gray[y0:y1, x0:x1])
        off = np.array([x0, y0], np.float32)
        return tuple(c + off for c in corners), ids, rejected, off

    def _search(self, gray: np.ndarray, roi):
        """The layout markers found in the frame or the ROI: ArUco's, else those decoded from
        its rejected candidates (``smallmarker``)."""
        corners, ids, rejected, off = self._find_in(gray, roi)
        found = self._known(corners, ids)
        if found or not self.decode_small:
            return found
        return self._decode_small(gray, rejected if off is None else tuple(c + off for c in rejected))

    def _decode_small(self, gray: np.ndarray, rejected):
        """Rejected candidates of a small marker's size, largest first (at most
        ``MAX_SMALL_CANDIDATES``), edge-refined, then template-decoded: the first that shows a
        layout marker."""
        quads = []
        for q in rejected:
            q = q.reshape(4, 2).astype(np.float64)
            side = min(float(np.hypot(*(q[(i + 1) % 4] - q[i]))) for i in range(4))
            if smallmarker.MIN_SIDE_PX <= side <= smallmarker.MAX_SIDE_PX and cv2.isContourConvex(q.astype(np.float32)):
                quads.append((cv2.contourArea(q.astype(np.float32)), q))
        quads.sort(key=lambda a: -a[0])
        for _, q in quads[:MAX_SMALL_CANDIDATES]:
            self.stats.small_candidates += 1
            refined = edge_corners(gray, q, self._cells, self._k, self._d, fit_clipped=self.fit_clipped, reference=self.reference_corners)
            if refined is not None:
                q = distort(refined[0], self._k, self._d)
            got = smallmarker.decode(gray, q, self._book, self._ids)
            if got is not None:
                self.stats.small_decoded += 1
                return [(got[0], got[1])]
        return []

    def detect(self, gray: np.ndarray, expected_normal_camera=None) -> Detection | None:
        """Finds the layout's markers in a GRAY8 frame (h, w) and returns the deck pose.
        `expected_normal_camera`: the deck's normal (unit, camera frame) expected from the
        Follower's attitude, or None (no prior)."""
        self.stats.frames += 1
        h, w = gray.shape[:2]
        used_roi = False
        found = None
        if self.use_roi and self._roi is not None:
            found = self._search(gray, self._roi)
            if found:
                self.stats.roi_hits += 1
                used_roi = True
            else:
                self.stats.roi_misses += 1
        if not found:
            self.stats.full_frame_searches += 1
            found = self._search(gray, None)
        if not found:
            self._roi = None
            return None
        det = self._pose(gray, found, w, h, used_roi, expected_normal_camera)
        if det is None:
            self._roi = None
            return None
        det.roi_px = self._roi if used_roi else (0, 0, w, h)
        self.stats.detections += 1
        if self.use_roi:
            self._roi = self._grow(det.corners_box_px, w, h)
        return det

    def _known(self, corners, ids):
        if ids is None:
            return []
        return [(int(i), c.reshape(4, 2).astype(np.float64)) for c, i in zip(corners, ids.ravel()) if int(i) in self._ids]

    def _grow(self, box, w: int, h: int):
        """The ROI around the corners' bounding box `box` (x_lo, y_lo, x_hi, y_hi)."""
        x0, y0, x1, y1 = box
        size = max(x1 - x0, y1 - y0)
        m = max(self.roi_margin * size, self.roi_min_px / 2.0)
        return (
            max(0, int(math.floor(x0 - m))),
            max(0, int(math.floor(y0 - m))),
            min(w, int(math.ceil(x1 + m)) + 1),
            min(h, int(math.ceil(y1 + m)) + 1),
        )

    def _undistort(self, pts: np.ndarray) -> np.ndarray:
        if not self._any_dist:
            return pts
        return cv2.undistortPoints(pts.reshape(-1, 1, 2), self._k, self._d, P=self._k).reshape(-1, 2)

    def _corners(self, gray: np.ndarray, img: np.ndarray):
        """(undistorted corners of one marker, their σ per coordinate in px or None, clipped):
        from its edges, else ArUco's undistorted (σ then from the pose's residuals). `clipped`:
        the quiet zone saturated and the edges came from the clipped-step fit."""
        found = edge_corners(gray, img, self._cells, self._k, self._d, fit_clipped=self.fit_clipped,
                             reference=self.reference_corners)
        return found if found is not None else (self._undistort(img), None, False)

    def _pose(self, gray, found, w: int, h: int, used_roi: bool, expected_normal) -> Detection | None:
        best = None
        und_of = {}
        if expected_normal is not None:
            expected_normal = np.asarray(expected_normal, np.float64)
            expected_normal = expected_normal / math.sqrt(float(expected_normal @ expected_normal))
        # largest first (ties in ArUco's order): the pose comes from the largest marker whose
        # IPPE solution agrees with the prior, so the smaller ones' solutions are needed only
        # until one does; every id's largest instance gives its corners to the joint pose
        areas = [cv2.contourArea(img.astype(np.float32)) for _, img in found]
        for k in sorted(range(len(found)), key=lambda k: -areas[k]):
            (marker_id, img), area = found[k], areas[k]
            first_of_id = marker_id not in und_of
            if not first_of_id and best is not None:
                continue
            und, sigma, clipped = self._corners(gray, img)
            if first_of_id:
                und_of[marker_id] = (area, img, und, sigma, clipped)
            if best is not None:
                continue
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
                self._obj[marker_id], und, self._k, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
            )
            if n == 0:
                continue
            errs = np.asarray(errs).ravel().tolist()
            sols = [(errs[j], rvecs[j], tvecs[j]) for j in range(n)]
            choice = _choose(sols, expected_normal)
            if choice is None:
                continue
            i, ambiguous = choice
            other = sols[1 - i][2].reshape(3) if n > 1 else None
            best = (area, marker_id, sols[i][1], sols[i][2], sols[i][0], ambiguous, other)
        if best is None:
            return None
        area, marker_id, rvec, tvec, err, ambiguous, other_t = best
        r, _ = cv2.Rodrigues(rvec)
        t = tvec.reshape(3)
        # marker frame -> deck frame: same axes, marker centre at offset
        t_deck = t - r @ self._offset[marker_id]
        ids_used = tuple(sorted(und_of))
        if len(ids_used) == 1:
            obj, und = self._deck[ids_used[0]], und_of[ids_used[0]][2]
        else:
            obj = np.concatenate([self._deck[mid] for mid in ids_used])
            und = np.concatenate([und_of[mid][2] for mid in ids_used])
        corners_px = np.stack([und_of[mid][1] for mid in ids_used])
        rvec_d, _ = cv2.Rodrigues(r)
        tvec_d = t_deck.reshape(3, 1).copy()
        if len(ids_used) > 1:
            ok, rvec_d, tvec_d = cv2.solvePnP(
                obj, und, self._k, None, rvec_d, tvec_d, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE
            )
            if not ok:
                return None
            r, _ = cv2.Rodrigues(rvec_d)
        proj, jac = cv2.projectPoints(obj, rvec_d, tvec_d, self._k, None)
        res = proj.reshape(-1, 2) - und
        rms = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
        pos = tvec_d.reshape(3).astype(np.float64)
        px, py, pz = pos.tolist()
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz) and pz > 0 and math.isfinite(rms)):
            return None
        sigmas = [und_of[mid][3] for mid in ids_used]
        edge_sigma = None if any(x is None for x in sigmas) else math.sqrt(sum(x * x for x in sigmas) / len(sigmas))
        cov = pose_covariance(jac, res, edge_sigma)
        if cov is None:
            return None
        clipped = bool(und_of[marker_id][4])
        if clipped:
            cov = cov + scale_covariance(pos, und_of[marker_id][2])
        flags = FLAG_SUBPIXEL
        if ambiguous and len(ids_used) == 1:
            flags |= FLAG_AMBIGUOUS
            if other_t is not None:
                d = (other_t - t).reshape(3, 1)
                cov = cov + d @ d.T
        img_pts = corners_px.reshape(-1, 2)
        (x_lo, y_lo), (x_hi, y_hi) = img_pts.min(axis=0).tolist(), img_pts.max(axis=0).tolist()
        if x_lo < 2 or y_lo < 2 or x_hi > w - 3 or y_hi > h - 3:
            flags |= FLAG_AT_BORDER
        return Detection(
            position_camera_m=pos,
            covariance_camera_m2=cov,
            rotation_deck_to_camera=r,
            reprojection_error_px=rms,
            quality=float(math.exp(-rms / 1.0)),
            marker_id=marker_id,
            flags=flags,
            marker_ids=ids_used,
            corners_px=corners_px,
            used_roi=used_roi,
            marker_corners_px=distort(und_of[marker_id][2], self._k, self._d),
            clipped=clipped,
            corners_box_px=(x_lo, y_lo, x_hi, y_hi),
        )


def pose_covariance(jac_pose: np.ndarray, residuals_px: np.ndarray, edge_sigma_px: float | None, sigma0_px: float = CORNER_SIGMA_PX) -> np.ndarray | None:
    """Covariance (3, 3, m²) of the translation of a pose solved on 2N corner coordinates:
    σ² (JᵀJ)⁻¹, translation block. `jac_pose`: (2N, k ≥ 6) derivatives of the projections (px)
    by rotation vector and translation (its first six columns; ``cv2.projectPoints``'s Jacobian
    as it comes). σ² = σ₀² + the corners' own variance: `edge_sigma_px`² from the edge fit, or,
    without it (ArUco's corners), Σ residual² / (2N − 6) when 2N > 6 (`residuals_px`: the 2N
    projection residuals). None if JᵀJ is not finite or singular (condition number > 1e14).
    Compiled (``remora_vision._bus.pose_covariance``, the extension's ``pose.rs``)."""
    j = np.ascontiguousarray(jac_pose, np.float64)
    if j.ndim != 2 or j.shape[1] < 6:
        raise ValueError(f"pose_covariance: jac_pose must be (2N, k >= 6), got shape {j.shape}")
    res = b"" if edge_sigma_px is not None else np.ascontiguousarray(residuals_px, np.float64).tobytes()
    cov = _bus.pose_covariance(j.tobytes(), j.shape[1], res, edge_sigma_px, sigma0_px)
    return None if cov is None else np.array(cov).reshape(3, 3)


def scale_covariance(position_m: np.ndarray, corners_und_px: np.ndarray, sigma_px: float = CLIPPED_SCALE_SIGMA_PX) -> np.ndarray:
    """Covariance (3, 3, m²) of the error a common outward or inward shift of the four corners
    (standard deviation `sigma_px` along the diagonals) leaves in `position_m`: the marker looks
    larger or smaller, the position scales by −√2 δ / L (L: the mean side, px)."""
    c = np.asarray(corners_und_px, np.float64).reshape(4, 2).tolist()
    side = sum(math.sqrt((c[i][0] - c[i - 1][0]) ** 2 + (c[i][1] - c[i - 1][1]) ** 2) for i in range(4)) / 4
    t = np.asarray(position_m, np.float64).reshape(3, 1)
    return (math.sqrt(2.0) * sigma_px / side) ** 2 * (t @ t.T)


def _choose(sols, expected_normal):
    """(index of the solution to use, ambiguous) among IPPE's (error, rvec, tvec), or None when
    no solution agrees with the expected deck normal (unit, camera frame; None: no prior)."""
    order = sorted(range(len(sols)), key=lambda j: sols[j][0])
    alike = len(sols) > 1 and sols[order[1]][0] < 1.5 * sols[order[0]][0] + 0.05
    if expected_normal is None:
        return order[0], alike
    cos_max = math.cos(math.radians(MAX_NORMAL_ERROR_DEG))
    cos = []
    for _, rvec, _ in sols:
        r, _ = cv2.Rodrigues(rvec)
        cos.append(float(r[:, 2] @ expected_normal))  # deck z axis (its normal) in the camera frame
    agree = [j for j in range(len(sols)) if cos[j] >= cos_max]
    if not agree:
        return None
    if len(agree) == 1:
        return agree[0], False
    # both agree with the prior: the better-reprojecting one, ambiguous if they score alike
    i = min(agree, key=lambda j: sols[j][0])
    return i, alike
