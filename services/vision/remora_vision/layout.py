"""The marker layout on the Carrier's deck: which ArUco markers, how big, where.

Each marker is a square of side ``size_m`` whose sides run along the deck axes (Carrier FLU: x
forward, y left), centred at ``offset_m`` = (x, y) from the deck centre. ArUco's corner order
(top-left, top-right, bottom-right, bottom-left of the marker image) is deck
(-a, +a), (+a, +a), (+a, -a), (-a, -a) about the marker centre, a = size/2: the marker's image
"up" is the deck's +y, exactly remora-sim's ``marker_corners_px`` order, so the marker frame and
the deck frame share their axes.

Close range (paper Remark 9): below some height the big marker no longer fits the image. The
nested layout adds a small marker at the deck centre and moves the big one beside it, so the
measurement continues down to touchdown.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

DICTIONARIES = {
    "DICT_4X4_50": cv2.aruco.DICT_4X4_50,
    "DICT_4X4_100": cv2.aruco.DICT_4X4_100,
    "DICT_5X5_50": cv2.aruco.DICT_5X5_50,
    "DICT_6X6_50": cv2.aruco.DICT_6X6_50,
    "DICT_ARUCO_ORIGINAL": cv2.aruco.DICT_ARUCO_ORIGINAL,
}


@dataclass(frozen=True)
class Marker:
    marker_id: int
    size_m: float
    offset_m: tuple[float, float] = (0.0, 0.0)

    def object_points(self) -> np.ndarray:
        """Corners in the marker's own frame (ArUco order), for solvePnP IPPE_SQUARE."""
        a = self.size_m / 2.0
        return np.array([[-a, a, 0.0], [a, a, 0.0], [a, -a, 0.0], [-a, -a, 0.0]], dtype=np.float64)

    def deck_points(self) -> np.ndarray:
        """Corners in deck coordinates (ArUco order)."""
        p = self.object_points()
        p[:, 0] += self.offset_m[0]
        p[:, 1] += self.offset_m[1]
        return p


@dataclass(frozen=True)
class Layout:
    markers: tuple[Marker, ...]
    dictionary: str = "DICT_4X4_50"

    def __post_init__(self):
        if not self.markers:
            raise ValueError("marker layout: at least one marker is required")
        if self.dictionary not in DICTIONARIES:
            raise ValueError(f"marker layout: unknown dictionary {self.dictionary!r} (known: {', '.join(DICTIONARIES)})")
        ids = [m.marker_id for m in self.markers]
        if len(set(ids)) != len(ids):
            raise ValueError(f"marker layout: duplicate marker ids {ids}")
        for m in self.markers:
            if not (m.size_m > 0 and np.isfinite(m.size_m)):
                raise ValueError(f"marker layout: marker {m.marker_id}: size_m must be > 0 (got {m.size_m})")
            if not all(np.isfinite(m.offset_m)):
                raise ValueError(f"marker layout: marker {m.marker_id}: offset_m must be finite")

    def by_id(self, marker_id: int) -> Marker | None:
        for m in self.markers:
            if m.marker_id == marker_id:
                return m
        return None

    def aruco_dictionary(self):
        return cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary])

    def extent_m(self) -> float:
        """Largest |x| or |y| of any marker corner."""
        return max(float(np.abs(m.deck_points()[:, :2]).max()) for m in self.markers)

    @staticmethod
    def single(size_m: float = 0.15, marker_id: int = 0) -> Layout:
        """The paper's deck: one marker at the centre."""
        return Layout((Marker(marker_id, size_m),))

    @staticmethod
    def nested(size_m: float = 0.15, small_size_m: float = 0.05, gap_m: float = 0.015) -> Layout:
        """Close-range layout: a small marker (id 1) at the deck centre, the big one (id 0)
        beside it towards the deck's -y, `gap_m` apart (quiet zone)."""
        return Layout(
            (
                Marker(0, size_m, (0.0, -(size_m / 2.0 + gap_m + small_size_m / 2.0))),
                Marker(1, small_size_m, (0.0, 0.0)),
            )
        )

    @staticmethod
    def from_table(table: dict, default_size_m: float) -> Layout:
        """`[vision] layout = "single" | "nested"`, or `[[vision.markers]]` with `id`, `size_m`,
        `offset_m` ([x, y], deck FLU, m); `dictionary` (default DICT_4X4_50)."""
        dictionary = table.get("dictionary", "DICT_4X4_50")
        if "markers" in table:
            markers = []
            for i, m in enumerate(table["markers"]):
                unknown = set(m) - {"id", "size_m", "offset_m"}
                if unknown:
                    raise ValueError(f"vision.markers[{i}]: unknown key(s) {sorted(unknown)}")
                off = m.get("offset_m", [0.0, 0.0])
                if len(off) != 2:
                    raise ValueError(f"vision.markers[{i}].offset_m: expected [x, y] (got {off})")
                markers.append(Marker(int(m["id"]), float(m.get("size_m", default_size_m)), (float(off[0]), float(off[1]))))
            return Layout(tuple(markers), dictionary)
        kind = table.get("layout", "single")
        if kind == "single":
            base = Layout.single(default_size_m)
        elif kind == "nested":
            base = Layout.nested(default_size_m, float(table.get("small_marker_size_m", 0.05)))
        else:
            raise ValueError(f'vision.layout: expected "single" or "nested" (got {kind!r})')
        return Layout(base.markers, dictionary)


def deck_texture(layout: Layout, deck_radius_m: float, px_per_m: float = 2000.0) -> tuple[np.ndarray, float]:
    """The deck as a grey image: a light disc of `deck_radius_m` (at least the layout's extent
    plus a quiet zone) on a darker Carrier body, the markers drawn from OpenCV's dictionary.
    Returns (image, half side in m); image row 0 is deck +y, column 0 deck -x."""
    half = max(deck_radius_m, layout.extent_m() + 0.03) * 1.15
    n = int(round(2 * half * px_per_m))
    img = np.full((n, n), 70, np.uint8)  # the Carrier's frame around the deck
    c = (n - 1) / 2.0
    cv2.circle(img, (int(round(c)), int(round(c))), int(round(max(deck_radius_m, layout.extent_m() + 0.02) * px_per_m)), 205, -1, cv2.LINE_AA)
    dictionary = layout.aruco_dictionary()
    for m in layout.markers:
        side = int(round(m.size_m * px_per_m))
        marker = cv2.aruco.generateImageMarker(dictionary, m.marker_id, side, borderBits=1)
        # quiet zone: white around the marker
        q = max(2, int(round(0.15 * side)))
        col0 = int(round((m.offset_m[0] - m.size_m / 2 + half) * px_per_m))
        row0 = int(round((half - (m.offset_m[1] + m.size_m / 2)) * px_per_m))
        img[max(0, row0 - q) : row0 + side + q, max(0, col0 - q) : col0 + side + q] = 240
        # ink is not black and paper not white: a printed marker's contrast
        img[row0 : row0 + side, col0 : col0 + side] = np.where(marker > 0, 240, 25).astype(np.uint8)
    return img, half
