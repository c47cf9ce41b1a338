"""Far markers at QVGA (template decoding of ArUco's rejected candidates), no false marker from
other codes or clutter, the attitude prior of the live service, and the render's blur bound.
The held-out grid's figures are in the README (python -m remora_vision.evaluate --held-out);
these are small cases of the same claims, on tuning seeds."""

import math

import cv2
import numpy as np
import pytest

from remora_vision import evaluate, geometry, smallmarker
from remora_vision.detector import FLAG_AMBIGUOUS, Detector
from remora_vision.layout import Layout
from remora_vision.prior import AttitudePrior, deck_normal_camera
from remora_vision.render import Renderer

LAYOUT = Layout.single(0.15)


def _harsh_frames(seed, heights, per_cell, marker_id=0):
    """(image, pose, renderer) with the held-out grid's kind of conditions (noise, blur, motion,
    exposure, background), every corner in view, QVGA."""
    r = Renderer(evaluate.render_params(320, 240, seed, exposure_variation=0.0), Layout.single(0.15, marker_id))
    rng = np.random.default_rng(seed)
    out = []
    for hm in heights:
        for tilt in (0.0, 10.0, 20.0, 30.0):
            for _ in range(per_cell):
                pose = evaluate.random_pose(r, rng, hm, tilt)
                r.p.noise_std = rng.uniform(1.0, 5.0)
                r.p.blur_sigma_px = rng.uniform(0.3, 1.1)
                r.p.ground_level = int(rng.uniform(20, 230))
                motion = tuple(rng.uniform(-1.0, 1.0, 2) * rng.uniform(0.0, 2.0) / math.sqrt(2))
                img, _ = r.render(pose, image_motion_px=motion, gain=rng.uniform(0.6, 1.35))
                out.append((img, pose))
    return r, out


def test_far_markers_at_qvga_are_detected_where_arucos_reader_fails():
    # GIVEN 2.5–3 m at QVGA (the marker 10–17 px across), harsh renders
    r, frames = _harsh_frames(23, (2.5, 3.0), 4)
    ours = Detector(r.calibration(), LAYOUT)
    aruco_only = Detector(r.calibration(), LAYOUT, decode_small=False)
    found = aruco = 0
    for img, pose in frames:
        ours.reset()
        aruco_only.reset()
        normal = pose.rotation_deck_to_camera[:, 2]
        aruco += aruco_only.detect(img, normal) is not None
        d = ours.detect(img, normal)
        if d is None:
            continue
        found += 1
        # THEN every unflagged pose is right (no false pose)
        if not d.flags & FLAG_AMBIGUOUS:
            e = np.linalg.norm(d.position_camera_m - pose.deck_centre_camera_m)
            assert e < max(0.10, 0.1 * np.linalg.norm(pose.deck_centre_camera_m)), e
    n = len(frames)
    assert found >= 0.95 * n, (found, n)
    assert ours.stats.small_decoded > 0
    # and ArUco's own reader alone (same candidates) finds clearly fewer
    assert aruco <= found - 0.15 * n, (aruco, found, n)


def test_other_codes_are_never_taken_for_the_layout_marker():
    # GIVEN every other id of the dictionary (odd ids here; the evaluation ran all 49), 1–3 m,
    # harsh renders; the layout wants id 0
    false = 0
    for marker_id in range(1, 50, 2):
        r, frames = _harsh_frames(100 + marker_id, (1.0, 3.0), 1, marker_id)
        det = Detector(r.calibration(), LAYOUT)
        for img, _ in frames:
            det.reset()
            false += det.detect(img) is not None
    # THEN none is reported
    assert false == 0


def test_clutter_gives_no_marker():
    # GIVEN frames of random dark and light rectangles (quads of every size), blurred and noisy
    rng = np.random.default_rng(5)
    calib = Renderer(evaluate.render_params(320, 240, 5), LAYOUT).calibration()
    det = Detector(calib, LAYOUT)
    for _ in range(60):
        img = np.full((240, 320), int(rng.integers(60, 200)), np.uint8)
        for _ in range(60):
            x, y = (int(v) for v in rng.integers(0, 320, 2))
            cv2.rectangle(img, (x, y), (x + int(rng.integers(3, 25)), y + int(rng.integers(3, 25))), int(rng.integers(0, 255)), -1)
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.4, 1.2))
        img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
        det.reset()
        assert det.detect(img) is None
    # THEN nothing was reported although candidates were decoded
    assert det.stats.small_candidates > 0


def test_decode_returns_the_corners_in_arucos_order_whatever_the_quads_start():
    r = Renderer(evaluate.render_params(320, 240, 3, exposure_variation=0.0, blur_sigma_px=0.8), LAYOUT)
    pose = evaluate.random_pose(r, np.random.default_rng(3), 2.5, 10.0)
    img, _ = r.render(pose)
    truth = r.marker_corners_px(pose)[0]
    book = smallmarker.Codebook.of(LAYOUT.aruco_dictionary())
    for shift in range(4):
        got = smallmarker.decode(img, np.roll(truth, shift, axis=0), book, {0})
        assert got is not None and got[0] == 0
        assert np.abs(got[1] - truth).max() < 1e-9
    # a layout without id 0 takes nothing from this quad
    assert smallmarker.decode(img, truth, book, {3}) is None


def test_the_deck_normal_prior_follows_the_followers_attitude():
    mount = geometry.Mount()
    # level Follower, down camera: the deck's normal points back along the optical axis
    assert np.allclose(deck_normal_camera([1.0, 0.0, 0.0, 0.0], mount), [0.0, 0.0, -1.0])
    # tilted: the same as the relative pose's deck normal (level deck)
    q = geometry.matrix_to_quat(geometry.axis_angle([1.0, 0.5, 0.0], math.radians(20.0)))
    pose = geometry.relative_pose([0.3, -0.2, 2.0], q, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], mount)
    assert np.allclose(deck_normal_camera(q, mount), pose.rotation_deck_to_camera[:, 2], atol=1e-12)
    # the state nearest the capture within the age limit, else None (counted)
    p = AttitudePrior(mount, max_age_ns=50_000_000)
    level = [1.0, 0.0, 0.0, 0.0]
    p.add(dict(stamp_ns=1_000_000_000, attitude_enu_flu=q))
    p.add(dict(stamp_ns=1_040_000_000, attitude_enu_flu=level))
    assert np.allclose(p.normal_at(1_010_000_000), pose.rotation_deck_to_camera[:, 2])
    assert np.allclose(p.normal_at(1_035_000_000), [0.0, 0.0, -1.0])
    assert p.normal_at(1_200_000_000) is None
    assert (p.used, p.missing) == (2, 1)
    # the live loop's input: (stamp_ns, attitude) pairs (drain_attitudes()), the same normals
    pairs = AttitudePrior(mount, max_age_ns=50_000_000)
    pairs.extend([(1_000_000_000, tuple(q)), (1_040_000_000, tuple(level))])
    for t in (1_010_000_000, 1_035_000_000):
        assert np.array_equal(pairs.normal_at(t), p.normal_at(t))
    assert pairs.normal_at(1_200_000_000) is None


def test_render_bounds_the_motion_blur_and_refuses_a_non_finite_motion():
    r = Renderer(evaluate.render_params(320, 240, 1), LAYOUT)
    pose = evaluate.random_pose(r, np.random.default_rng(1), 1.0, 0.0)
    img, _ = r.render(pose, image_motion_px=(1e7, -3e6))  # a wild body rate: no huge kernel
    assert img.shape == (240, 320)
    with pytest.raises(ValueError, match="finite"):
        r.render(pose, image_motion_px=(float("nan"), 0.0))
