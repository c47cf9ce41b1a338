"""Table I-like accuracy on rendered frames, asserted against bounds only a defect breaks.

GIVEN rendered frames over heights 0.2-3 m x tilts 0-30 deg at QQVGA, QVGA and VGA (distortion,
blur, noise, exposure swing), WHEN the detector runs on each, THEN detection rate and position
error stay within the bounds below. The numbers themselves go to the README
(python -m remora_vision.evaluate).
"""

import numpy as np
import pytest

from remora_vision import evaluate
from remora_vision.layout import Layout


@pytest.fixture(scope="module")
def result():
    return evaluate.grid(frames=8, seed=11)


def test_qvga_within_1_5_m(result):
    c = evaluate.summary(result[(320, 240)], 1.5)
    assert c.frames >= 150
    assert c.rate() >= 0.95, c.rate()
    assert np.all(np.abs(c.mean()) <= 0.03), c.mean()
    assert np.all(c.std() <= 0.03), c.std()


def test_vga_whole_range(result):
    c = evaluate.summary(result[(640, 480)])
    assert c.rate() >= 0.9, c.rate()
    assert np.all(np.abs(c.mean()) <= 0.04), c.mean()
    assert np.all(c.std() <= 0.05), c.std()


def test_resolution_orders_the_range_error(result):
    # more pixels, smaller range spread within 1.5 m: a broken projection would scramble this
    s = [evaluate.summary(result[r], 1.5).std()[2] for r in evaluate.RESOLUTIONS]
    assert s[0] > s[1] > s[2], s


def test_qqvga_detects_close_and_fails_far(result):
    near = evaluate.summary({k: v for k, v in result[(160, 120)].items() if 0.5 <= k[0] <= 0.75})
    assert near.rate() >= 0.9
    far = evaluate.summary({k: v for k, v in result[(160, 120)].items() if k[0] >= 2.5})
    # 0.15 m at 3 m is ~7 px: the paper's "poorly beyond 1.5 m" (the template decoder reads
    # about half of them; 0.53 measured)
    assert far.rate() <= near.rate() - 0.3, (far.rate(), near.rate())


def test_lateral_error_is_centimetric_everywhere(result):
    for res, cells in result.items():
        for (h, t), c in cells.items():
            if len(c.errors) >= 3:
                e = np.abs(np.asarray(c.errors)[:, :2])
                assert np.median(e) <= 0.02 + 0.01 * h, (res, h, t, np.median(e))


def test_nested_layout_keeps_detection_below_0_4_m():
    # GIVEN the nested layout (small marker at the deck centre), the final descent: camera
    # 0.12-0.4 m above the deck, tilt up to 10 deg, deck centre near the image centre
    layout = Layout.nested(0.15, 0.05)
    for w, h in ((320, 240), (640, 480)):
        renderer = evaluate.Renderer(evaluate.render_params(w, h, 3), layout)
        det = evaluate.Detector(renderer.calibration(), layout)
        rng = np.random.default_rng(5)
        frames = detected = 0
        errors = []
        for height in (0.12, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4):
            for _ in range(8):
                tilt = rng.uniform(0, 10)
                pose = evaluate.random_pose(renderer, rng, height, tilt, centre_fraction=0.2, require_ids=[1])
                if pose is None:
                    continue
                img, _ = renderer.render(pose)
                det.reset()
                d = det.detect(img)
                frames += 1
                if d is not None:
                    detected += 1
                    errors.append(d.position_camera_m - pose.deck_centre_camera_m)
        assert frames >= 40
        assert detected / frames >= 0.9, (w, detected, frames)
        assert np.max(np.abs(errors)) < 0.03
    # and the single big marker does not fit there at all (Remark 9): what nesting is for
    single = Layout.single(0.15)
    r = evaluate.Renderer(evaluate.render_params(320, 240, 3), single)
    assert evaluate.random_pose(r, np.random.default_rng(1), 0.15, 0.0) is None
