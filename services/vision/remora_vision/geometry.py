"""Camera geometry shared by the renderer, the detector's default calibration and the tests.

Conventions (docs/frames.md): ENU inertial, FLU body, camera frame OpenCV (x right, y down,
z along the optical axis); quaternions [w, x, y, z] rotating body vectors into ENU.

The pinhole agrees with remora-sim's ``CameraModel``: square pixels, f = (w/2)/tan(hfov/2), and
the principal point at the image centre. remora-sim measures pixels with the image spanning
[0, w] x [0, h] (centre w/2); OpenCV puts pixel *centres* at integers (image spans
[-0.5, w-0.5]), so the same camera has cx = (w-1)/2, cy = (h-1)/2 here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: remora_core::frames::down_camera_from_body(): camera looking straight down, image top
#: towards the body's front (rows of C_bc, body FLU -> camera).
DOWN_CAMERA_FROM_BODY = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def focal_length_px(width_px: int, hfov_deg: float) -> float:
    """remora-sim's focal length: (w/2)/tan(hfov/2), px."""
    return 0.5 * width_px / math.tan(math.radians(hfov_deg) / 2.0)


def camera_matrix(width_px: int, height_px: int, hfov_deg: float) -> np.ndarray:
    """The ideal (calibrated, distortion-free) camera matrix K in OpenCV's pixel convention."""
    f = focal_length_px(width_px, hfov_deg)
    return np.array([[f, 0.0, (width_px - 1) / 2.0], [0.0, f, (height_px - 1) / 2.0], [0.0, 0.0, 1.0]])


def quat_to_matrix(q) -> np.ndarray:
    """[w, x, y, z] (normalised here) -> rotation matrix."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r: np.ndarray) -> list[float]:
    """Rotation matrix -> [w, x, y, z] (w >= 0)."""
    m = np.asarray(r, dtype=float)
    t = np.trace(m)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    if q[0] < 0:
        q = [-v for v in q]
    return q


def axis_angle(axis, angle_rad: float) -> np.ndarray:
    """Rotation matrix about `axis` by `angle_rad` (Rodrigues)."""
    import cv2

    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    r, _ = cv2.Rodrigues(a * angle_rad)
    return r


@dataclass(frozen=True)
class Mount:
    """How the camera sits on the Follower (config `estimator.camera_rotation_body`, rows of
    C_bc body FLU -> camera, and `estimator.camera_offset_body_m`, FLU, m)."""

    rotation_body_to_camera: np.ndarray = field(default_factory=lambda: DOWN_CAMERA_FROM_BODY.copy())
    offset_body_m: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class RelativePose:
    """The deck seen from the camera: deck (Carrier FLU) axes and centre in the camera frame."""

    rotation_deck_to_camera: np.ndarray  # 3x3
    deck_centre_camera_m: np.ndarray  # (3,)

    def camera_in_deck(self) -> tuple[np.ndarray, np.ndarray]:
        """(camera centre in deck coordinates, rotation camera -> deck)."""
        r_dc = self.rotation_deck_to_camera.T
        return -r_dc @ self.deck_centre_camera_m, r_dc


def relative_pose(
    follower_position_enu_m,
    follower_attitude_enu_flu,
    carrier_position_enu_m,
    carrier_attitude_enu_flu,
    mount: Mount = Mount(),
) -> RelativePose:
    """remora-sim's camera pose: c = x_f + R_f b_c, ENU -> camera = C_bc R_f^T; the deck centre
    x_t and the deck axes R_t (Carrier FLU -> ENU) expressed in the camera frame."""
    r_f = quat_to_matrix(follower_attitude_enu_flu)
    r_t = quat_to_matrix(carrier_attitude_enu_flu)
    c = np.asarray(follower_position_enu_m, float) + r_f @ np.asarray(mount.offset_body_m, float)
    enu_to_cam = np.asarray(mount.rotation_body_to_camera, float) @ r_f.T
    return RelativePose(
        rotation_deck_to_camera=enu_to_cam @ r_t,
        deck_centre_camera_m=enu_to_cam @ (np.asarray(carrier_position_enu_m, float) - c),
    )


def pose_from_truth(truth: dict, mount: Mount = Mount()) -> RelativePose:
    """`relative_pose` from a GroundTruth dict (field names of remora-msgs)."""
    return relative_pose(
        truth["follower_position_enu_m"],
        truth["follower_attitude_enu_flu"],
        truth["carrier_position_enu_m"],
        truth["carrier_attitude_enu_flu"],
        mount,
    )
