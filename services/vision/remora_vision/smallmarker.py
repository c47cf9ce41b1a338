"""Decoding markers too small for ArUco's bit reader: a template match of every dictionary code
against a candidate quad.

Pure: a GRAY8 frame, one candidate quad (image pixels) and the dictionary in; the (id, corners
in ArUco's order) of the layout marker it shows, or None.

Far away (QVGA beyond ≈ 2 m) a 4×4 marker is 10–20 px across, a cell 2–3 px, and the optics blur
(σ ≈ 1 px) mixes every bit with its neighbours: ArUco still finds the dark quad (it is among the
rejected candidates) but its per-cell threshold cannot read the bits. Here the quad's appearance
is predicted instead, for every code of the dictionary in its four rotations: the pixels around
the quad are mapped into the marker's cell grid (a homography from its four corners, 4×4 samples
per pixel: the pixel's area), each pixel's share of each inner cell, of the black border and of
the white quiet zone is integrated, blurred by a Gaussian of σ in ``BLUR_SIGMAS_PX``, and the
pixels are fitted as gain × template + offset (least squares). The code with the smallest
residual wins if

- it is a layout marker's id, the fitted contrast (gain) is at least ``MIN_CONTRAST`` grey
  levels and positive (white lighter than ink), and
- every other code (any other id, or the same id in another rotation) leaves a residual at least
  ``MIN_RESIDUAL_RATIO`` times larger: the image is explained by that one code and no other,
  which is what keeps a wrong id or rotation (a false pose) out.

The marker is modelled up to ``QUIET_ZONE_CELLS`` outside its border as white (the printed quiet
zone); only pixels whose centre lies within ``FIT_MARGIN_CELLS`` of the border are fitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: Optics blur candidates (Gaussian σ, image px) of the predicted templates.
BLUR_SIGMAS_PX = (0.45, 0.8, 1.2)
#: The residual of every other code over the best one's: at least this.
MIN_RESIDUAL_RATIO = 1.6
#: Fitted ink-to-paper contrast, grey levels: at least this.
MIN_CONTRAST = 25.0
#: Sub-samples per pixel and axis (pixel area integration).
SUBSAMPLES = 4
#: White quiet zone modelled around the marker (cells), and the fitted band outside the border.
QUIET_ZONE_CELLS = 1.0
FIT_MARGIN_CELLS = 0.5
#: Candidates larger than this (px, shortest side) are left to ArUco's own reader.
MAX_SIDE_PX = 40.0
#: Candidates smaller than this (px, shortest side) are not decoded.
MIN_SIDE_PX = 5.5


@dataclass(frozen=True)
class Codebook:
    """Every code of a dictionary in its four rotations: bits (n_codes, n_bits) of the inner
    cells (1 = white), their ids and rotations."""

    bits: np.ndarray
    ids: np.ndarray
    rotations: np.ndarray
    cells: int  # marker side in cells, border included

    @staticmethod
    def of(dictionary) -> Codebook:
        n = dictionary.bytesList.shape[0]
        size = dictionary.markerSize
        cells = size + 2
        bits, ids, rots = [], [], []
        for i in range(n):
            img = cv2.aruco.generateImageMarker(dictionary, i, cells, borderBits=1)
            inner = (img[1:-1, 1:-1] > 127).astype(np.float32)
            for r in range(4):
                # rotation r: the quad's first corner is the marker's corner r (ArUco order)
                bits.append(np.rot90(inner, r).ravel())
                ids.append(i)
                rots.append(r)
        return Codebook(np.array(bits, np.float32), np.array(ids), np.array(rots), cells)


def _responses(shape, quad: np.ndarray, cells: int, sigma: float):
    """(pixel rows, cols, white share (m,), inner-cell shares (m, n_bits)) of the pixels fitted,
    blurred by `sigma`, or None (quad leaves the image)."""
    h_img, w_img = shape
    inner = cells - 2
    grid = np.array([[0, 0], [cells, 0], [cells, cells], [0, cells]], np.float32)
    # quad corner j = the marker grid's corner j; corners are at pixel-centre coordinates
    hom = cv2.getPerspectiveTransform(quad.astype(np.float32), grid)
    side = float(min(np.hypot(*(quad[(i + 1) % 4] - quad[i])) for i in range(4)))
    pad = int(np.ceil(QUIET_ZONE_CELLS * side / cells + 3 * sigma + 1))
    x0, y0 = np.floor(quad.min(axis=0)).astype(int) - pad
    x1, y1 = np.ceil(quad.max(axis=0)).astype(int) + pad
    if x0 < 0 or y0 < 0 or x1 >= w_img or y1 >= h_img:
        return None
    xs = np.arange(x0, x1 + 1)
    ys = np.arange(y0, y1 + 1)
    sub = (np.arange(SUBSAMPLES) + 0.5) / SUBSAMPLES - 0.5
    px, py = np.broadcast_arrays(
        xs[None, :, None, None] + sub[None, None, None, :], ys[:, None, None, None] + sub[None, None, :, None]
    )  # (ny, nx, S, S) each
    pts = np.stack([px.ravel(), py.ravel()], axis=1).reshape(-1, 1, 2).astype(np.float32)
    uv = cv2.perspectiveTransform(pts, hom).reshape(len(ys), len(xs), SUBSAMPLES * SUBSAMPLES, 2)
    u, v = uv[..., 0], uv[..., 1]
    q = QUIET_ZONE_CELLS
    inside = (u >= 0) & (u < cells) & (v >= 0) & (v < cells)
    white = (~inside) & (u >= -q) & (u < cells + q) & (v >= -q) & (v < cells + q)
    iu = np.floor(u).astype(int) - 1
    iv = np.floor(v).astype(int) - 1
    bit = inside & (iu >= 0) & (iu < inner) & (iv >= 0) & (iv < inner)
    idx = np.where(bit, iv * inner + iu, inner * inner)  # inner*inner: not a bit
    n_sub = SUBSAMPLES * SUBSAMPLES
    shares = np.zeros((len(ys), len(xs), inner * inner + 2), np.float32)
    rows = np.arange(len(ys))[:, None, None]
    cols = np.arange(len(xs))[None, :, None]
    np.add.at(shares, (np.broadcast_to(rows, idx.shape), np.broadcast_to(cols, idx.shape), idx), 1.0 / n_sub)
    shares[..., -1] = white.mean(axis=2)
    # outside the modelled zone: unknown background, treated as white (paper) before the blur
    outside = ~(inside | white)
    shares[..., -1] += outside.mean(axis=2)
    shares = cv2.GaussianBlur(shares, (0, 0), sigma)
    # centre of each pixel in cells: fitted if within FIT_MARGIN_CELLS of the marker
    centre = cv2.perspectiveTransform(
        np.stack(np.meshgrid(xs, ys), axis=2).reshape(-1, 1, 2).astype(np.float32), hom
    ).reshape(len(ys), len(xs), 2)
    m = FIT_MARGIN_CELLS
    fit = (centre[..., 0] >= -m) & (centre[..., 0] < cells + m) & (centre[..., 1] >= -m) & (centre[..., 1] < cells + m)
    r, c = np.nonzero(fit)
    return r + y0, c + x0, shares[r, c, -1], shares[r, c, : inner * inner]


def decode(gray: np.ndarray, quad: np.ndarray, book: Codebook, layout_ids) -> tuple[int, np.ndarray] | None:
    """(id, the quad's corners reordered to ArUco's order for that id) if the quad shows one
    layout marker and nothing else (module doc), else None. `quad`: (4, 2) image corners, in
    the order of ArUco's candidates."""
    quad = np.asarray(quad, np.float64).reshape(4, 2)
    side = float(min(np.hypot(*(quad[(i + 1) % 4] - quad[i])) for i in range(4)))
    if not (MIN_SIDE_PX <= side <= MAX_SIDE_PX):
        return None
    best_rss = np.full(len(book.bits), np.inf)
    best_gain = np.zeros(len(book.bits))
    for sigma in BLUR_SIGMAS_PX:
        found = _responses(gray.shape[:2], quad, book.cells, sigma)
        if found is None:
            return None
        rows, cols, white, share = found
        y = gray[rows, cols].astype(np.float64)
        t = white[:, None] + share.astype(np.float64) @ book.bits.T.astype(np.float64)  # (m, codes)
        yc = y - y.mean()
        tc = t - t.mean(axis=0)
        var_t = np.sum(tc * tc, axis=0)
        cov = yc @ tc
        gain = cov / np.maximum(var_t, 1e-12)
        rss = float(yc @ yc) - cov * gain
        better = rss < best_rss
        best_rss = np.where(better, rss, best_rss)
        best_gain = np.where(better, gain, best_gain)
    order = np.argsort(best_rss)
    i, j = order[0], order[1]
    marker_id = int(book.ids[i])
    if marker_id not in layout_ids or best_gain[i] < MIN_CONTRAST:
        return None
    if best_rss[j] < MIN_RESIDUAL_RATIO * max(best_rss[i], 1e-9):
        return None
    # ArUco's order: the marker's top-left corner first
    rot = int(book.rotations[i])
    return marker_id, np.roll(quad, rot, axis=0)
