"""The attitude prior of the live vision process: the deck normal expected in the camera frame at
a frame's capture, from the Follower's attitude (FollowerState) and the deck's expected
orientation (level).

Pure: FollowerStates in (``add``: a dict; ``extend``: (stamp_ns, attitude) pairs), a unit vector
or None out (``normal_at``); no port, no clock. The vision loop feeds it every admitted FollowerState and asks it once per frame; the
detector uses the normal to pick IPPE's solution (``detector._choose``), as ``evaluate`` does
offline with the true normal turned by up to 8°.

n_camera = C_bc R_fᵀ e_z: e_z the deck's normal in ENU (a level deck; the Carrier's own roll and
pitch are within the detector's ``MAX_NORMAL_ERROR_DEG``), R_f the Follower's attitude (FLU →
ENU) of the state stamped nearest the capture, C_bc the mount (body FLU → camera). No state
within ``max_age_ns`` of the capture: None (the detector then falls back to the reprojection
rule and flags near-ties AMBIGUOUS).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from . import geometry

#: States kept (at 200 Hz: 0.3 s, several frame periods).
HISTORY = 64


def deck_normal_camera(attitude_enu_flu, mount: geometry.Mount) -> np.ndarray:
    """The level deck's normal in the camera frame for a Follower attitude ([w, x, y, z], FLU →
    ENU): C_bc R_fᵀ e_z, R_fᵀ e_z being R_f's last row (``geometry.quat_to_matrix``'s)."""
    w, x, y, z = (float(v) for v in attitude_enu_flu)
    q = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / q, x / q, y / q, z / q
    row = np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    n = np.asarray(mount.rotation_body_to_camera, float) @ row
    return n / math.sqrt(float(n @ n))


class AttitudePrior:
    """The FollowerStates of the last moments, by stamp; the deck normal at a capture time."""

    def __init__(self, mount: geometry.Mount, max_age_ns: int):
        self.mount = mount
        self.max_age_ns = int(max_age_ns)
        self._states: deque = deque(maxlen=HISTORY)  # (stamp_ns, attitude [w, x, y, z])
        self.used = 0  # frames given a prior
        self.missing = 0  # frames without one (no state near the capture)

    def add(self, state: dict) -> None:
        """One admitted FollowerState (dict of the extension: ``stamp_ns``, ``attitude_enu_flu``)."""
        self._states.append((int(state["stamp_ns"]), list(state["attitude_enu_flu"])))

    def extend(self, attitudes) -> None:
        """Admitted FollowerStates as ``(stamp_ns, (w, x, y, z))`` pairs, oldest first (what the
        extension's ``drain_attitudes()`` returns)."""
        self._states.extend(attitudes)

    def normal_at(self, capture_ns: int) -> np.ndarray | None:
        """The expected deck normal (camera frame, unit) at `capture_ns`, from the state stamped
        nearest to it, or None if none lies within ``max_age_ns``."""
        if not self._states:
            self.missing += 1
            return None
        stamp, q = min(self._states, key=lambda s: abs(s[0] - capture_ns))  # the first nearest
        if abs(stamp - capture_ns) > self.max_age_ns:
            self.missing += 1
            return None
        self.used += 1
        return deck_normal_camera(q, self.mount)
