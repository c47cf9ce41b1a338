"""The clipped-step fit of the corner model (``corners._fit_steps``) on synthetic edge pixels
whose true step is known: it recovers the unclipped step's middle, and its normal CDF is exact
to the stated bound."""

import math

import numpy as np

from remora_vision import corners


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
