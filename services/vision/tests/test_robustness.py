"""No marker, corrupt frames, dead cameras, bad calibrations: clear status, no crash."""


import cv2
import numpy as np
import pytest

from remora_vision import calibration, evaluate, service, sources
from remora_vision.calibration import Calibration, CalibrationError
from remora_vision.detector import Detector
from remora_vision.layout import Layout
from remora_vision.sources import Captured, Status


def detector(w=320, h=240):
    return Detector(Calibration.ideal(w, h, 60.0), Layout.single())


def test_no_marker_no_measurement():
    d = detector()
    rng = np.random.default_rng(0)
    for img in (np.zeros((240, 320), np.uint8), np.full((240, 320), 255, np.uint8), rng.integers(0, 256, (240, 320), dtype=np.uint8)):
        assert d.detect(img) is None
    # a deck with the markers hidden (marker-loss fault) gives nothing either
    r = evaluate.Renderer(evaluate.render_params(320, 240), Layout.single())
    pose = evaluate.random_pose(r, rng, 1.0, 10.0)
    img, _ = r.render(pose, markers_hidden=True)
    assert d.detect(img) is None
    img, _ = r.render(pose)
    assert Detector(r.calibration(), Layout.single()).detect(img) is not None


def test_marker_leaving_the_view_is_not_measured():
    r = evaluate.Renderer(evaluate.render_params(320, 240), Layout.single())
    d = Detector(r.calibration(), Layout.single())
    rng = np.random.default_rng(2)
    pose = evaluate.random_pose(r, rng, 1.0, 0.0)
    # move the deck 1 m sideways: out of the 60 deg field of view at 1 m
    moved = type(pose)(pose.rotation_deck_to_camera, pose.deck_centre_camera_m + np.array([1.2, 0, 0]))
    assert r.visible_markers(moved) == []
    img, _ = r.render(moved)
    assert d.detect(img) is None


def test_unknown_marker_id_is_ignored():
    layout = Layout.single(0.15, marker_id=0)
    r = evaluate.Renderer(evaluate.render_params(320, 240), Layout.single(0.15, marker_id=5))
    pose = evaluate.random_pose(r, np.random.default_rng(3), 1.0, 0.0)
    img, _ = r.render(pose)
    assert Detector(r.calibration(), layout).detect(img) is None


def test_roi_then_full_frame():
    r = evaluate.Renderer(evaluate.render_params(320, 240), Layout.single())
    d = Detector(r.calibration(), Layout.single())
    rng = np.random.default_rng(4)
    pose = evaluate.random_pose(r, rng, 1.0, 5.0)
    img, _ = r.render(pose)
    assert d.detect(img) is not None and not d.stats.roi_hits
    assert d.detect(img).used_roi
    # the marker jumps elsewhere: the ROI misses, the full frame finds it
    pose2 = evaluate.random_pose(r, rng, 1.0, 5.0)
    img2, _ = r.render(pose2)
    det = d.detect(img2)
    assert det is not None
    assert np.linalg.norm(det.position_camera_m - pose2.deck_centre_camera_m) < 0.05


def published_by(captures, calib=None):
    calib = calib or Calibration.ideal(320, 240, 60.0)
    it = iter(captures)

    class Src:
        def read(self, timeout_s):
            return next(it, Captured(Status.END))

    out, logs = [], []
    stats = service.run(Src(), detector(), calib, lambda **kw: out.append(kw), lambda: 42, log=logs.append)
    return out, logs, stats


def test_corrupt_and_missing_frames_give_a_status_and_liveness_samples():
    out, logs, stats = published_by(
        [
            Captured(Status.OK, np.zeros((240, 320), np.uint8), 100),
            Captured(Status.CORRUPT, capture_ns=200, detail="corrupt frame header: stride_bytes"),
            Captured(Status.OK, np.zeros((120, 160), np.uint8), 300),  # wrong size
            Captured(Status.OK, np.zeros((240, 320), np.float32), 400),  # wrong type
            Captured(Status.DEAD, detail="cannot open V4L2 device '/dev/video9'"),
            Captured(Status.TIMEOUT, detail="no camera frame for 0.50 s"),
        ]
    )
    assert [o["detected"] for o in out] == [False] * 6
    assert [o["stamp_ns"] for o in out] == [100, 200, 300, 400, 42, 42]
    text = "\n".join(logs)
    assert "status corrupt: corrupt frame header" in text
    assert "does not match the calibration" in text
    assert "status camera dead: cannot open V4L2 device" in text
    assert stats.corrupt == 3 and stats.no_frame == 2


def test_dead_v4l2_camera_reports_dead_and_does_not_raise():
    src = sources.V4L2Source("/dev/video-does-not-exist", 320, 240, 30.0)
    c = src.read(0.01)
    assert c.status is Status.DEAD and "cannot open" in c.detail
    src.close()


def test_image_folder_with_a_broken_file(tmp_path):
    r = evaluate.Renderer(evaluate.render_params(320, 240), Layout.single())
    pose = evaluate.random_pose(r, np.random.default_rng(6), 1.0, 0.0)
    img, _ = r.render(pose)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    (tmp_path / "b.png").write_bytes(b"not a png")
    cv2.imwrite(str(tmp_path / "c.png"), img)
    src = sources.ImageFolderSource(str(tmp_path))
    caps = [src.read(0.1) for _ in range(4)]
    assert [c.status for c in caps] == [Status.OK, Status.CORRUPT, Status.OK, Status.END]
    out, logs, _ = published_by(caps, r.calibration())
    assert len(out) == 3 and out[1]["detected"] is False
    d = Detector(r.calibration(), Layout.single())
    assert d.detect(caps[0].image) is not None


def test_calibration_file_round_trip_and_clear_errors(tmp_path):
    c = Calibration.ideal(320, 240, 60.0, [-0.08, 0.02, 0, 0, 0])
    for ext in ("yaml", "json"):
        p = str(tmp_path / f"cam.{ext}")
        c.save(p)
        back = calibration.load(p)
        assert np.allclose(back.camera_matrix, c.camera_matrix) and np.allclose(back.distortion, c.distortion)
        assert (back.width_px, back.height_px) == (320, 240)
    with pytest.raises(CalibrationError, match="not found"):
        calibration.load(str(tmp_path / "missing.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("%YAML:1.0\nimage_width: 320\nimage_height: 240\n")
    with pytest.raises(CalibrationError, match="missing key camera_matrix"):
        calibration.load(str(bad))
    bad.write_text(
        "%YAML:1.0\nimage_width: 320\nimage_height: 240\ncamera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n"
        "  data: [-100., 0., 160., 0., 100., 120., 0., 0., 1.]\ndistortion_coefficients: !!opencv-matrix\n  rows: 1\n  cols: 5\n  dt: d\n  data: [0., 0., 0., 0., 0.]\n"
    )
    with pytest.raises(CalibrationError, match="fx and fy must be > 0"):
        calibration.load(str(bad))
    with pytest.raises(CalibrationError, match="calibrated for 320x240"):
        c.check_frame(640, 480)


def test_service_refuses_a_missing_calibration(tmp_path, capsys):
    code = service.main(["--calibration", str(tmp_path / "nope.yaml"), "--check-config"])
    assert code == 2
    assert "calibration file not found" in capsys.readouterr().err


def test_unknown_vision_key_is_refused(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[vision]\nsorce = 'shm'\n")
    assert service.main(["--config", str(cfg), "--check-config"]) == 2
    # the one configuration loader's (Rust) wording: the key, then the keys allowed there
    err = capsys.readouterr().err
    assert "vision.sorce: unknown field `sorce`, expected one of `source`" in err, err


def test_the_loop_feeds_the_attitude_prior_the_drained_states():
    """GIVEN frames and, before each, the (stamp_ns, attitude) pairs a FollowerState drain gives
    WHEN the loop runs with the prior THEN every frame with a state within the age limit had the
    prior and one without (states too old) fell back; the marker is measured in both."""
    from remora_vision import geometry
    from remora_vision.prior import AttitudePrior

    r = evaluate.Renderer(evaluate.render_params(320, 240), Layout.single())
    pose = evaluate.random_pose(r, np.random.default_rng(8), 1.0, 5.0)
    img, _ = r.render(pose)
    level = (1.0, 0.0, 0.0, 0.0)
    captures = iter([Captured(Status.OK, img, 1_000_000_000), Captured(Status.OK, img, 2_000_000_000)])
    drains = iter([[(990_000_000, level), (1_005_000_000, level)], []])  # none near the 2nd frame

    class Src:
        def read(self, timeout_s):
            return next(captures, Captured(Status.END))

    prior = AttitudePrior(geometry.Mount(), max_age_ns=50_000_000)
    out = []
    calib = r.calibration()
    service.run(Src(), Detector(calib, Layout.single()), calib, lambda **kw: out.append(kw), lambda: 42, prior=prior,
                states=lambda: next(drains, []))
    assert [o["detected"] for o in out] == [True, True]
    assert (prior.used, prior.missing) == (1, 1)
