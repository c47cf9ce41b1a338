"""The clipped-step fit of the corner model (``corners._fit_steps``) on synthetic edge pixels
whose true step is known: it recovers the unclipped step's middle, and its normal CDF is exact
to the stated bound. The compiled model (``corners.edges``, ``corners.fit_steps``: the
extension's ``edges.rs``, ``stepfit.rs``) against the Python one on the same pixels and on the
tuning renders: the same parameters, the same corners."""

import math

import cv2
import numpy as np
import pytest

from remora_vision import _bus, corners, evaluate
from remora_vision.detector import Detector
from remora_vision.layout import Layout


def test_phi_and_its_density_match_the_normal_distribution():
    # GIVEN offsets across ±9 σ WHEN Φ and φ are evaluated THEN they match erf and the Gaussian
    z = np.linspace(-9.0, 9.0, 3601)
    phi, dens = corners._phi(z)
    exact = np.array([0.5 * (1.0 + math.erf(x / math.sqrt(2.0))) for x in z])
    assert np.max(np.abs(phi - exact)) < 1.5e-7
    assert np.max(np.abs(dens - np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi))) < 1e-15


def _bands(rng, ink, step, sigma, edges, slopes, noise):
    """Four sides' pixels of v = ink + step Φ((t − e − k u) / σ) + noise, clipped to 255 like
    an 8-bit sensor; t across (−2..3 px), u along (−8..8 px)."""
    bands = []
    for e, k in zip(edges, slopes):
        t, u = (g.ravel() for g in np.meshgrid(np.arange(-2.0, 3.01, 1.0) + rng.uniform(-0.5, 0.5), np.arange(-8.0, 8.01, 1.0)))
        v = ink + step * corners._phi((t - e - k * u) / sigma)[0] + rng.normal(0.0, noise, t.size)
        bands.append((t, u, np.clip(np.round(v), 0, 255)))
    return bands


def test_the_fit_recovers_the_middle_of_a_clipped_step():
    # GIVEN a marker's four edges blurred by σ 1.1 px, ink 30, paper 320 (clipped at 255: a
    # third of the pixels), noise σ 2 grey levels, edges 0.1–0.4 px out of the profiles' centre
    rng = np.random.default_rng(5)
    edges, slopes = [0.1, 0.25, 0.4, 0.2], [0.01, -0.02, 0.0, 0.015]
    bands = _bands(rng, 30.0, 290.0, 1.1, edges, slopes, 2.0)
    v = np.concatenate([b[2] for b in bands])
    assert np.mean(v >= corners.CLIP_LEVEL) > 0.25  # the white clips
    half_way_clipped = 0.5 * (30.0 + 255.0)
    start = np.array([30.0, 2.0 * (half_way_clipped - 30.0)] + [0.8] * 4 + [0.0] * 4 + [0.0] * 4)
    # WHEN the step is fitted from the plain half-way start
    par = corners._fit_steps(bands, start)
    # THEN the crossing level is the true step's middle (175), not the clipped half-way (142.5),
    # and the edges are where they were put
    assert par is not None
    level = par[0] + 0.5 * par[1]
    assert abs(level - 175.0) < 3.0, level
    assert np.max(np.abs(par[6:10] - edges)) < 0.05, par[6:10]
    # AND the compiled fit gives the same parameters
    compiled = corners.fit_steps(bands, start)
    assert compiled is not None
    assert np.max(np.abs(compiled - par)) < 1e-6, compiled - par


def test_the_fit_stops_once_its_steps_vanish():
    # GIVEN an unclipped step (paper 200) the fit converges on WHEN fitted with the default cap
    # and with a 300-step cap THEN both give the same parameters (it stopped on convergence)
    rng = np.random.default_rng(6)
    bands = _bands(rng, 30.0, 170.0, 0.9, [0.1, 0.2, 0.3, 0.0], [0.0] * 4, 2.0)
    start = np.array([30.0, 170.0] + [0.8] * 4 + [0.0] * 8)
    short, long = corners._fit_steps(bands, start), corners._fit_steps(bands, start, 300)
    assert short is not None and long is not None
    assert np.max(np.abs(short - long)) < 1e-3, short - long


def test_a_fit_that_does_not_converge_is_a_failed_fit():
    # GIVEN a sharp edge (blur 0.25 px) against a paper that clips on most of its pixels, where the
    # step height and the blur trade off freely
    rng = np.random.default_rng(11)
    bands = _bands(rng, 30.0, 600.0, 0.25, [0.1, 0.25, 0.4, 0.2], [0.0] * 4, 2.0)
    start = np.array([30.0, 2.0 * (142.5 - 30.0)] + [0.8] * 4 + [0.0] * 8)
    # WHEN it is fitted with a cap of one step (it cannot converge in one)
    # THEN it is a failed fit (None), not the parameters where the cap stopped it
    assert corners._fit_steps(bands, start, 1) is None
    assert corners.fit_steps(bands, start, 1) is None
    # AND with the default cap both fits agree (both converge or both fail, on the same values)
    ref, compiled = corners._fit_steps(bands, start), corners.fit_steps(bands, start)
    assert (ref is None) == (compiled is None)
    if ref is not None:
        assert np.max(np.abs(compiled - ref)) < 1e-6


def _tuning_frames(seed: int, w: int, h: int):
    """Frames of the held-out conditions (``evaluate.held_out_cell``: noise, optics and motion
    blur, exposure gain 0.6–1.35, background) on tuning seed `seed`: heights 0.3–3 m, tilts 0
    and 20°, 5 frames each; (renderer, frames)."""
    r = evaluate.Renderer(evaluate.render_params(w, h, seed, exposure_variation=0.0), Layout.single(0.15))
    rng, p, frames = np.random.default_rng(seed), r.p, []
    for height in (0.3, 0.75, 1.5, 2.0, 2.5, 3.0):
        for tilt in (0.0, 20.0):
            for _ in range(5):
                pose = evaluate.random_pose(r, rng, height, tilt)
                if pose is None:
                    continue
                p.noise_std, p.blur_sigma_px, p.ground_level = rng.uniform(1, 5), rng.uniform(0.3, 1.1), int(rng.uniform(20, 230))
                motion = tuple(rng.uniform(-1.0, 1.0, 2) * rng.uniform(0.0, 2.0) / math.sqrt(2))
                frames.append(r.render(pose, image_motion_px=motion, gain=rng.uniform(0.6, 1.35))[0])
    return r, frames


@pytest.mark.parametrize("seed,w,h", [(3, 320, 240), (21, 320, 240), (22, 640, 480)])
def test_the_compiled_corners_are_the_python_models(seed, w, h):
    # GIVEN tuning renders at 0.3–3 m, a share of them with the quiet zone clipped (the step fit)
    # and the far ones with cells under 4 px (two passes, the interior's ink level)
    renderer, frames = _tuning_frames(seed, w, h)
    layout = Layout.single(0.15)
    reference = Detector(renderer.calibration(), layout, reference_corners=True)
    compiled = Detector(renderer.calibration(), layout)
    detected = clipped = 0
    worst = 0.0
    for img in frames:
        reference.reset()
        compiled.reset()
        # WHEN each detector locates the marker's corners
        a, b = reference.detect(img), compiled.detect(img)
        # THEN both detect it or neither, the same fit outcome, the same corners to 1e-4 px
        assert (a is None) == (b is None)
        if a is None:
            continue
        detected += 1
        clipped += a.clipped
        assert a.clipped == b.clipped
        worst = max(worst, float(np.max(np.abs(a.marker_corners_px - b.marker_corners_px))))
        assert np.max(np.abs(a.position_camera_m - b.position_camera_m)) < 1e-6
    assert worst < 1e-4, worst
    assert detected >= 50 and clipped >= 5, (detected, clipped)


def test_the_compiled_model_refuses_what_it_cannot_read():
    # GIVEN a frame and a marker's corners
    gray = np.full((60, 80), 200, np.uint8)
    c = np.array([[20.0, 20.0], [50.0, 20.0], [50.0, 50.0], [20.0, 50.0]])
    k = np.array([[100.0, 0.0, 40.0], [0.0, 100.0, 30.0], [0.0, 0.0, 1.0]])
    # WHEN the frame is not GRAY8 THEN ValueError, naming what it must be
    with pytest.raises(ValueError, match="uint8"):
        corners.edges(gray.astype(np.float32), c, 6, k, None)
    # WHEN the pixels do not fill the window THEN ValueError naming the window
    with pytest.raises(ValueError, match="window"):
        _bus.edges(b"\0" * 10, (0, 0, 80, 60), (80, 60), [float(x) for x in c.ravel()], 6.0, (100.0, 0.0, 40.0, 100.0, 30.0),
                   [], True, None, corners.EDGE_PARAMS)
    # WHEN a constant is missing THEN ValueError naming it
    params = dict(corners.EDGE_PARAMS)
    del params["clip_level"]
    with pytest.raises(ValueError, match="clip_level"):
        _bus.edges(gray.tobytes(), (0, 0, 80, 60), (80, 60), [float(x) for x in c.ravel()], 6.0, (100.0, 0.0, 40.0, 100.0, 30.0),
                   [], True, None, params)
    # WHEN a profile would be too short to give its plateaus' levels THEN ValueError naming it
    params = dict(corners.EDGE_PARAMS, profile_samples=3)
    with pytest.raises(ValueError, match="profile_samples"):
        _bus.edges(gray.tobytes(), (0, 0, 80, 60), (80, 60), [float(x) for x in c.ravel()], 6.0, (100.0, 0.0, 40.0, 100.0, 30.0),
                   [], True, None, params)
    # WHEN the frame has no edge THEN both models find none
    assert corners.edges(gray, c, 6, k, None) is None
    assert corners._edges(gray, c, 6, k, None) is None


def test_the_compiled_distortion_is_opencvs_projection():
    """GIVEN undistorted pixels and OpenCV distortions (radial, rational, tangential, thin prism)
    WHEN distorted (corners.distort, compiled) THEN they are cv2.projectPoints of the normalised
    points to rounding, the ideal camera returns them untouched, and a bad input is refused."""
    k = np.array([[277.0, 0.0, 159.5], [0.0, 279.0, 119.5], [0.0, 0.0, 1.0]])
    und = np.random.default_rng(3).uniform([0, 0], [320, 240], (40, 2))
    for dist in (np.array([-0.08, 0.02, 0.0, 0.0, 0.0]), np.array([-0.2, 0.05, 1e-3, -2e-3, 0.01, 0.02, -0.01, 0.003]),
                 np.array([0.1, -0.05, 1e-3, 5e-4, 0.002, 0.0, 0.0, 0.0, 1e-3, -1e-4, 2e-3, 5e-5])):
        norm = np.column_stack([(und[:, 0] - k[0, 2]) / k[0, 0], (und[:, 1] - k[1, 2]) / k[1, 1], np.ones(len(und))])
        want, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), k, dist)
        assert np.allclose(corners.distort(und, k, dist), want.reshape(-1, 2), rtol=0, atol=1e-9)
    assert corners.distort(und, k, np.zeros(5)) is und
    with pytest.raises(ValueError, match="dist must be up to 12"):
        corners.distort(und, k, np.ones(13))
