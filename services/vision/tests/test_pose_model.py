"""The corner model, the covariance and the ambiguity resolution on real OpenCV and rendered
pixels (issue 16). The held-out grid's figures are in the README
(python -m remora_vision.evaluate --held-out); these are small, fast cases of the same claims.
"""

import math

import cv2
import numpy as np
import pytest

from remora_vision import evaluate, geometry
from remora_vision.corners import edge_corners
from remora_vision.detector import FLAG_AT_BORDER, Detector, pose_covariance
from remora_vision.layout import Layout

LAYOUT = Layout.single(0.15)


def _setup(w=320, h=240, seed=21, **over):
    r = evaluate.Renderer(evaluate.render_params(w, h, seed, exposure_variation=0.0, **over), LAYOUT)
    return r, Detector(r.calibration(), LAYOUT), np.random.default_rng(seed)


def _radial(c, truth):
    """Signed offsets of corners `c` from `truth` along the diagonals (> 0: outward), px."""
    centre = truth.mean(axis=0)
    u = (truth - centre) / np.linalg.norm(truth - centre, axis=1, keepdims=True)
    return np.sum((c - truth) * u, axis=1)


def _renders(r, rng, heights_m, per_height):
    """`per_height` random poses (tilt up to 30 deg) at each height, m, with their renders."""
    for hm in heights_m:
        for _ in range(per_height):
            pose = evaluate.random_pose(r, rng, hm, rng.uniform(0, 30))
            img, _ = r.render(pose)
            yield pose, img


def _detections(r, det, rng, per_height):
    """The detection of each render at 1, 1.5 and 2 m (each must be found) and its pose."""
    for pose, img in _renders(r, rng, (1.0, 1.5, 2.0), per_height):
        det.reset()
        d = det.detect(img)
        assert d is not None
        yield pose, d


def test_edge_corners_remove_the_inward_bias_of_subpixel_corners():
    # GIVEN renders at 0.5-2 m, tilts up to 30 deg, QVGA
    r, det, rng = _setup()
    k, dist = r.k, r.dist
    aruco, edges = [], []
    for pose, img in _renders(r, rng, (0.5, 1.0, 1.5, 2.0), 6):
        corners, ids, _ = det._find(img, None)
        assert ids is not None and len(ids) == 1
        c = corners[0].reshape(4, 2).astype(np.float64)
        truth = cv2.undistortPoints(r.marker_corners_px(pose)[0].reshape(-1, 1, 2), k, dist, P=k).reshape(-1, 2)
        # WHEN ArUco's sub-pixel corners and the edge-line corners are compared with the truth
        aruco.extend(_radial(cv2.undistortPoints(c.reshape(-1, 1, 2), k, dist, P=k).reshape(-1, 2), truth))
        found = edge_corners(img, c, 6, k, dist)
        assert found is not None
        edges.extend(_radial(found[0], truth))
    # THEN ArUco's lie inside (the bias the issue measured), the edge corners do not
    assert np.mean(aruco) < -0.12, np.mean(aruco)
    assert abs(np.mean(edges)) < 0.03, np.mean(edges)
    assert np.std(edges) < np.std(aruco)


def test_edge_corners_stay_unbiased_when_the_white_clips():
    # GIVEN renders at 1.75-2 m QVGA with an exposure gain of 1.3: the quiet zone (paper 240)
    # clips at 255, the half-way level between ink and the clipped paper is too low; optics
    # blur σ 0.3-1.1 px (the fit's Gaussian point spread is only approximate: with a fixed
    # 0.5 px blur the corners come out ≈ 0.09 px outward, with 1.1 px within 0.01)
    r, det, rng = _setup(seed=24)
    k, dist = r.k, r.dist
    fitted, half_way, clipped = [], [], []
    for hm in (1.75, 2.0):
        for _ in range(12):
            r.p.blur_sigma_px = rng.uniform(0.3, 1.1)
            pose = evaluate.random_pose(r, rng, hm, rng.uniform(0, 30))
            img, _ = r.render(pose, gain=1.3)
            corners, ids, _ = det._find(img, None)
            if ids is None or len(corners) != 1:
                continue  # ArUco cannot read it (far, blurred): the far-marker path's case
            c = corners[0].reshape(4, 2).astype(np.float64)
            truth = cv2.undistortPoints(r.marker_corners_px(pose)[0].reshape(-1, 1, 2), k, dist, P=k).reshape(-1, 2)
            x0, y0 = np.floor(c.min(axis=0)).astype(int) - 2
            x1, y1 = np.ceil(c.max(axis=0)).astype(int) + 3
            clipped.append(np.mean(img[y0:y1, x0:x1] >= 255))  # the marker and its quiet zone
            # WHEN the edge corners are located with the clipped-step fit and without it
            found = edge_corners(img, c, 6, k, dist)
            assert found is not None
            fitted.extend(_radial(found[0], truth))
            plain = edge_corners(img, c, 6, k, dist, fit_clipped=False)
            half_way.extend(_radial(plain[0], truth))
    assert len(clipped) >= 16 and np.mean(clipped) > 0.3, (len(clipped), np.mean(clipped))  # the paper is saturated
    # THEN the plain half-way corners lie inside (range long, ≈ 0.23 px), the fitted ones within
    # a third of that (measured here: ≈ 0.05 px outward; 0.02 px over gains 1.2-1.35 on the
    # tuning grid)
    assert np.mean(half_way) < -0.15, np.mean(half_way)
    assert abs(np.mean(fitted)) < min(0.08, abs(np.mean(half_way)) / 3), (np.mean(fitted), np.mean(half_way))


def test_range_is_unbiased_within_a_centimetre():
    # GIVEN 1-2 m QVGA renders WHEN detected THEN the mean range error is within 1 cm
    r, det, rng = _setup(seed=22)
    err = [d.position_camera_m - pose.deck_centre_camera_m for pose, d in _detections(r, det, rng, 10)]
    mu = np.mean(err, axis=0)
    assert np.all(np.abs(mu) < 0.01), mu


def test_a_marker_touching_the_border_is_still_detected():
    # GIVEN a fully visible marker with a corner 1-2 px from the image border (OpenCV's default
    # minDistanceToBorder = 3 px dropped these)
    r, det, rng = _setup(seed=23)
    for _ in range(200):
        pose = evaluate.random_pose(r, rng, 0.3, 0.0, centre_fraction=1.0)
        c = r.marker_corners_px(pose)[0]
        margin = min(c[:, 0].min() + 0.5, c[:, 1].min() + 0.5, 319.5 - c[:, 0].max(), 239.5 - c[:, 1].max())
        if 1.0 <= margin < 2.0:
            break
    else:
        pytest.fail("no pose near the border")
    img, _ = r.render(pose)
    # WHEN detected THEN the pose is found and flagged at the border
    d = det.detect(img)
    assert d is not None
    assert d.flags & FLAG_AT_BORDER
    assert np.linalg.norm(d.position_camera_m - pose.deck_centre_camera_m) < 0.01


def _level_pose(r, height_m, tilt_deg=0.0):
    rng = np.random.default_rng(5)
    return evaluate.random_pose(r, rng, height_m, tilt_deg, centre_fraction=0.1)


def test_covariance_grows_with_range_and_is_longest_along_the_view():
    r, det, _ = _setup(seed=24)
    covs = {}
    for hm in (0.75, 2.0):
        pose = _level_pose(r, hm)
        img, _ = r.render(pose)
        det.reset()
        d = det.detect(img)
        assert d is not None
        c = d.covariance_camera_m2
        assert np.allclose(c, c.T) and np.all(np.linalg.eigvalsh(c) > 0)
        covs[hm] = c
    # THEN the range is less certain farther away (≈ z⁴: σ_z ∝ z² / marker size), and at 2 m
    # it is by far the worst axis (the marker is 21 px across: its size, not its place, is hard)
    assert covs[2.0][2, 2] > 4 * covs[0.75][2, 2]
    c = covs[2.0]
    assert c[2, 2] > 10 * max(c[0, 0], c[1, 1])


def test_covariance_is_consistent_with_the_errors():
    # GIVEN 36 clean renders at 1-2 m with sensor noise WHEN detected THEN the mean NEES
    # e^T S^-1 e (3 if exact) shows a covariance neither overconfident (> 7: the gate would
    # refuse good fixes) nor uselessly wide (< 0.1); the floor CORNER_SIGMA_PX makes it
    # conservative on clean frames (≈ 0.3), consistent on harsh ones (README, held-out grid)
    r, det, rng = _setup(seed=25, noise_std=3.0)
    nees = []
    for pose, d in _detections(r, det, rng, 12):
        e = d.position_camera_m - pose.deck_centre_camera_m
        nees.append(e @ np.linalg.solve(d.covariance_camera_m2, e))
    assert 0.1 < np.mean(nees) < 7.0, np.mean(nees)


def test_the_attitude_prior_picks_the_solution_and_refuses_a_contradicted_one():
    # GIVEN a nearly frontal view (where IPPE's two solutions mirror the tilt)
    r, det, _ = _setup(seed=26)
    pose = _level_pose(r, 1.5, 3.0)
    img, _ = r.render(pose)
    normal = pose.rotation_deck_to_camera[:, 2]
    # WHEN the prior is the true normal THEN the pose's normal agrees with it
    d = det.detect(img, normal)
    assert d is not None
    assert math.degrees(math.acos(min(1.0, d.rotation_deck_to_camera[:, 2] @ normal))) < 10.0
    # AND WHEN the prior contradicts every solution (60 deg away) THEN no pose is reported
    det.reset()
    wrong = geometry.axis_angle(np.cross(normal, [1.0, 0.0, 0.0]), math.radians(60.0)) @ normal
    assert det.detect(img, wrong) is None


def test_evaluate_by_gain_refuses_a_malformed_height_list(capsys):
    # GIVEN a height list that is not numbers WHEN evaluate --by-gain parses it THEN it exits 2
    # naming both options, before rendering anything
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--by-gain", "--heights", "1,abc"])
    assert e.value.code == 2
    assert "--heights" in capsys.readouterr().err


def _numpy_covariance(jac, res, edge_sigma, sigma0=0.03):
    """The covariance's formula in numpy: σ² (JᵀJ)⁻¹, translation block (None if singular)."""
    j = jac[:, :6]
    own = edge_sigma**2 if edge_sigma is not None else float(np.sum(np.square(res))) / (j.shape[0] - 6)
    info = j.T @ j
    if np.linalg.cond(info) > 1e14:
        return None
    cov = (sigma0**2 + own) * np.linalg.inv(info)[3:6, 3:6]
    return 0.5 * (cov + cov.T)


def test_the_compiled_pose_covariance_is_the_formula():
    """GIVEN cv2.projectPoints' Jacobian of a marker's corners (one marker, and two as the nested
    layout's joint pose) WHEN the compiled covariance is taken THEN it is numpy's σ² (JᵀJ)⁻¹ to
    rounding, with the edge σ and with the residuals' scatter; a singular one is None and a bad
    shape a ValueError."""
    k = geometry.camera_matrix(320, 240, 60.0)
    a = 0.075
    square = np.array([[-a, a, 0], [a, a, 0], [a, -a, 0], [-a, -a, 0]], float)
    rng = np.random.default_rng(5)
    for obj in (square, np.concatenate([square, square * 0.3 + [0.0, 0.12, 0.0]])):
        for _ in range(5):
            rvec, tvec = rng.normal(0, 0.2, 3), np.array([rng.normal(0, 0.2), rng.normal(0, 0.2), rng.uniform(0.5, 3)])
            _, jac = cv2.projectPoints(obj, rvec, tvec, k, None)
            res = rng.normal(0, 0.1, (len(obj), 2))
            for sigma in (0.05, None):
                got, want = pose_covariance(jac, res, sigma), _numpy_covariance(jac, res, sigma)
                assert np.allclose(got, want, rtol=1e-9, atol=0), (got, want)
                assert np.array_equal(got, got.T)
    flat = jac.copy()
    flat[:, 5] = 0.0  # no depth information
    assert pose_covariance(flat, res, 0.05) is None and _numpy_covariance(flat, res, 0.05) is None
    with pytest.raises(ValueError, match="k >= 6"):
        pose_covariance(jac[:, :5], res, 0.05)
