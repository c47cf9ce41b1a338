"""The attitude prior of the live vision process: the deck normal expected in the camera frame at
a frame's capture, from the Follower's attitude (FollowerState) and the deck's expected
orientation (level).

Pure: FollowerState dicts in (``add``), a unit vector or None out (``normal_at``); no port, no
clock. The vision loop feeds it every admitted FollowerState and asks it once per frame; the
detector uses the normal to pick IPPE's solution (``detector._choose``), as ``evaluate`` does
offline with the true normal turned by up to 8°.

n_camera = C_bc R_fᵀ e_z: e_z the deck's normal in ENU (a level deck; the Carrier's own roll and
pitch are within the detector's ``MAX_NORMAL_ERROR_DEG``), R_f the Follower's attitude (FLU →
ENU) of the state stamped nearest the capture, C_bc the mount (body FLU → camera). No state
within ``max_age_ns`` of the capture: None (the detector then falls back to the reprojection
rule and flags near-ties AMBIGUOUS).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from . import geometry

#: States kept (at 200 Hz: 0.3 s, several frame periods).
HISTORY = 64
#: The deck's expected normal, ENU (a level deck).
DECK_NORMAL_ENU = np.array([0.0, 0.0, 1.0])


def deck_normal_camera(attitude_enu_flu, mount: geometry.Mount) -> np.ndarray:
    """The level deck's normal in the camera frame for a Follower attitude ([w, x, y, z], FLU →
    ENU)."""
    r_f = geometry.quat_to_matrix(attitude_enu_flu)
    n = np.asarray(mount.rotation_body_to_camera, float) @ r_f.T @ DECK_NORMAL_ENU
    return n / np.linalg.norm(n)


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

    def normal_at(self, capture_ns: int) -> np.ndarray | None:
        """The expected deck normal (camera frame, unit) at `capture_ns`, from the state stamped
        nearest to it, or None if none lies within ``max_age_ns``."""
        best = None
        for stamp, q in self._states:
            d = abs(stamp - capture_ns)
            if d <= self.max_age_ns and (best is None or d < best[0]):
                best = (d, q)
        if best is None:
            self.missing += 1
            return None
        self.used += 1
        return deck_normal_camera(best[1], self.mount)
