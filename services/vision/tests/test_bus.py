"""The extension module against Rust: field-for-field delivery, validation, zero copy, clean exit,
and the two processes (render camera -> vision) end to end over iceoryx2."""

import json
import math
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from remora_vision import _bus
from vision_paths import ROOT, echo_binary


def start_echo(namespace, count):
    p = subprocess.Popen([echo_binary(), "--namespace", namespace, "--count", str(count), "--timeout-s", "20"],
                         stdout=subprocess.PIPE, text=True)
    assert json.loads(p.stdout.readline()) == {"ready": True}
    return p


def test_marker_from_python_arrives_in_rust_field_for_field(namespace):
    echo = start_echo(namespace, 2)
    with _bus.Bus(namespace, "pytest") as bus:
        pub = bus.marker_publisher()
        t = _bus.now_ns()
        assert abs(t - time.monotonic_ns()) < 50_000_000  # the same clock as time.monotonic_ns
        pos = (0.1 + 0.2, -1.0 / 3.0, math.sqrt(2.0))
        sent = [
            dict(stamp_ns=t - 30_000_000, origin_ns=t - 31_000_000, detected=True, position_camera_m=pos,
                 corners_px=[100.25, 80.5, 140.0, 81.0, 139.5, 120.125, 99.0, 119.0], roi_px=[60.0, 40.0, 180.0, 160.0],
                 reprojection_error_px=0.123456789, quality=0.87654321, marker_id=42, flags=_bus.MARKER_FLAG_SUBPIXEL | _bus.MARKER_FLAG_AT_BORDER),
            dict(stamp_ns=t, detected=False),
        ]
        # a non-finite value raises and sends nothing (the echo must see seq 1 then seq 2)
        for bad in (float("nan"), float("inf"), -float("inf")):
            with pytest.raises(ValueError, match="not finite"):
                pub.publish(stamp_ns=t, detected=True, position_camera_m=(0.0, bad, 1.0))
            with pytest.raises(ValueError, match="not finite"):
                pub.publish(stamp_ns=t, detected=True, position_camera_m=(0.0, 0.0, 1.0), quality=0.5, reprojection_error_px=bad)
        with pytest.raises(ValueError, match="in front of the camera"):
            pub.publish(stamp_ns=t, detected=True, position_camera_m=(0.0, 0.0, -1.0))
        with pytest.raises(ValueError):
            pub.publish(stamp_ns=t, detected=False, position_camera_m=(0.0, 0.0, 1.0))
        with pytest.raises(ValueError, match="flags"):
            pub.publish(stamp_ns=t, detected=True, position_camera_m=(0.0, 0.0, 1.0), flags=1 << 7)
        with pytest.raises(ValueError, match="corners_px must be 8 numbers"):
            pub.publish(stamp_ns=t, detected=True, position_camera_m=(0.0, 0.0, 1.0), corners_px=[1.0] * 6)
        with pytest.raises(ValueError, match="corners_px"):
            pub.publish(stamp_ns=t, detected=True, position_camera_m=(0.0, 0.0, 1.0), corners_px=[float("nan")] * 8)
        with pytest.raises(ValueError, match="roi_px"):
            pub.publish(stamp_ns=t, detected=True, position_camera_m=(0.0, 0.0, 1.0), roi_px=[50.0, 0.0, 10.0, 10.0])
        with pytest.raises(ValueError):  # a non-detection carries no corners
            pub.publish(stamp_ns=t, detected=False, corners_px=[1.0] * 8)
        assert pub.last_seq == 0
        before = _bus.now_ns()
        for s in sent:
            pub.publish(**s)
        after = _bus.now_ns()
        out, _ = echo.communicate(timeout=20)
        pub.close()
    assert echo.returncode == 0
    got = [json.loads(line) for line in out.splitlines()]
    assert len(got) == 2
    a, b = got
    assert a["type"] == "remora.MarkerMeasurement.v3"
    assert a["header"]["seq"] == 1 and b["header"]["seq"] == 2
    assert a["header"]["stamp_ns"] == sent[0]["stamp_ns"] and a["header"]["origin_ns"] == sent[0]["origin_ns"]
    assert before <= a["header"]["publish_ns"] <= b["header"]["publish_ns"] <= after
    assert a["header"]["publish_ns"] <= a["received_ns"]
    assert a["position_camera_m"] == list(pos)  # exact f64, not approximately
    assert a["reprojection_error_px"] == 0.123456789 and a["quality"] == 0.87654321
    assert a["corners_px"] == sent[0]["corners_px"] and a["roi_px"] == sent[0]["roi_px"]
    assert b["corners_px"] == [0.0] * 8 and b["roi_px"] == [0.0] * 4
    assert (a["marker_id"], a["flags"], a["detected"], a["reserved"]) == (42, 5, 1, [0] * 7)
    assert b["header"]["stamp_ns"] == b["header"]["origin_ns"] == t
    assert (b["detected"], b["position_camera_m"], b["marker_id"], b["quality"]) == (0, [0.0, 0.0, 0.0], 0, 0.0)


def test_frames_are_numpy_views_on_shared_memory(namespace):
    with _bus.Bus(namespace, "pytest") as bus:
        sub = bus.frame_subscriber()
        pub = bus.frame_publisher(640 * 480 * 3)
        img = np.random.default_rng(0).integers(0, 256, (240, 320), dtype=np.uint8)
        pub.publish(img.tobytes(), width=320, height=240, capture_ns=123, exposure_s=0.004)
        assert sub.wait(2.0)
        f = sub.receive()
        a = np.asarray(f)
        assert a.shape == (240, 320) and a.dtype == np.uint8 and not a.flags.writeable
        assert a.ctypes.data == f.address  # no copy: the array's memory is the sample's
        assert np.array_equal(a, img)
        assert (f.capture_ns, f.origin_ns, f.seq, f.exposure_s) == (123, 123, 1, 0.004)
        rgb = np.dstack([img, img, img])
        pub.publish(rgb.tobytes(), width=320, height=240, capture_ns=124, pixel_format=_bus.PIXEL_FORMAT_BGR8)
        assert sub.wait(2.0)
        g = sub.receive()
        assert np.asarray(g).shape == (240, 320, 3)
        with pytest.raises(ValueError, match="payload length"):
            pub.publish(b"\0" * 100, width=320, height=240, capture_ns=1)
        del a, f, g
        sub.close()
        pub.close()


def test_closed_ports_refuse_and_exit_leaves_no_dead_node(namespace):
    code = (
        "from remora_vision import _bus\n"
        f"b = _bus.Bus('{namespace}', 'short-lived'); p = b.marker_publisher(); s = b.frame_subscriber()\n"
        "p.close(); s.close(); b.close()\n"
        "try:\n    p.publish(stamp_ns=1, detected=False)\nexcept _bus.ClosedError as e:\n    print('closed:', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert "closed: marker publisher is closed" in out.stdout
    with _bus.Bus(namespace, "pytest") as bus:
        report = bus.cleanup_dead_nodes()
    assert report["dead"] == 0, report


def ground_truth(t_s, stamp_ns, x=0.05, y=-0.03, height=1.2):
    return dict(
        stamp_ns=stamp_ns, sim_time_s=t_s,
        follower_position_enu_m=[x, y, 1.0 + height], follower_velocity_enu_m_s=[0.0, 0.0, 0.0],
        follower_attitude_enu_flu=[1.0, 0.0, 0.0, 0.0], follower_body_rate_flu_rad_s=[0.0, 0.0, 0.0],
        carrier_position_enu_m=[0.0, 0.0, 1.0], carrier_velocity_enu_m_s=[0.0, 0.0, 0.0],
        carrier_acceleration_enu_m_s2=[0.0, 0.0, 0.0], carrier_attitude_enu_flu=[1.0, 0.0, 0.0, 0.0],
        deck_radius_m=0.25, armed=1, contact=0,
    )


def test_a_polled_ground_truth_subscriber_receives_all_and_refuses_to_wait(namespace):
    with _bus.Bus(namespace, "pytest") as bus:
        gt = bus.ground_truth_publisher()
        polled = bus.ground_truth_subscriber(16, polled=True)
        try:
            with pytest.raises(_bus.BusError, match="polled"):
                polled.wait(0.01)
            now = _bus.now_ns()
            for k in range(5):
                gt.publish(ground_truth(k * 0.01, now + k))
            got = []
            while (t := polled.receive()) is not None:
                got.append(t)
            assert [t["stamp_ns"] for t in got] == [now + k for k in range(5)]
            assert got[-1]["sim_time_s"] == pytest.approx(0.04)
        finally:
            gt.close()
            polled.close()


def test_follower_states_pass_a_gate_and_bad_ones_are_counted(namespace):
    with _bus.Bus(namespace, "pytest") as bus:
        pub = bus.follower_state_publisher()
        sub = bus.follower_state_subscriber(0.05)
        try:
            with pytest.raises(ValueError, match="max_age_s"):
                bus.follower_state_subscriber(0.0)
            q = [math.cos(0.1), math.sin(0.1), 0.0, 0.0]
            now = _bus.now_ns()
            pub.publish(stamp_ns=now, attitude_enu_flu=q)
            pub.publish(stamp_ns=now, attitude_enu_flu=[float("nan"), 0.0, 0.0, 0.0], validate=False)
            pub.publish(stamp_ns=now, attitude_enu_flu=[2.0, 0.0, 0.0, 0.0], validate=False)  # not unit
            pub.publish(stamp_ns=now - 1_000_000_000, attitude_enu_flu=q)  # 1 s old
            pub.publish(stamp_ns=now + 1, attitude_enu_flu=q, position_enu_m=[1.0, 2.0, 3.0])
            with pytest.raises(ValueError, match="FollowerState not published"):
                pub.publish(stamp_ns=now, attitude_enu_flu=[0.0, 0.0, 0.0, 0.0])
            got = sub.drain()
            assert [g["stamp_ns"] for g in got] == [now, now + 1]
            assert got[0]["attitude_enu_flu"] == q and got[1]["position_enu_m"] == [1.0, 2.0, 3.0]
            c = sub.counters()
            assert (c["accepted"], c["nonfinite"], c["out_of_range"], c["stale"], c["rejected"]) == (2, 1, 1, 1, 3)
            assert sub.drain() == [] and sub.latest() is None
            pub.publish(stamp_ns=_bus.now_ns(), attitude_enu_flu=q)
            pub.publish(stamp_ns=_bus.now_ns(), attitude_enu_flu=[1.0, 0.0, 0.0, 0.0])
            assert sub.latest()["attitude_enu_flu"] == [1.0, 0.0, 0.0, 0.0]
            # the attitude prior's drain: (stamp_ns, (w, x, y, z)) per admitted sample, same gate
            t = _bus.now_ns()
            pub.publish(stamp_ns=t, attitude_enu_flu=q)
            pub.publish(stamp_ns=t, attitude_enu_flu=[float("nan"), 0.0, 0.0, 0.0], validate=False)
            pub.publish(stamp_ns=t + 1, attitude_enu_flu=[1.0, 0.0, 0.0, 0.0])
            assert sub.drain_attitudes() == [(t, tuple(q)), (t + 1, (1.0, 0.0, 0.0, 0.0))]
            assert sub.drain_attitudes() == [] and sub.counters()["nonfinite"] == 2
        finally:
            pub.close()
            sub.close()


def test_the_vision_ports_come_from_the_graph_and_others_are_refused(namespace):
    """GIVEN the vision process's graph entry WHEN its ports are opened through _bus.Ports THEN
    they carry the entry's gate (the age limit from the configuration), a port the entry does
    not list or one opened twice is refused naming the process and topic, and finish() names
    a port left unopened."""
    from remora_vision import config

    s = config.load(None, None, namespace)
    cfg = json.loads(s.config_json)
    cfg["inputs"]["follower_state_max_age_s"] = 0.2  # the gate takes the configuration's value
    with _bus.Bus(namespace, "pytest") as bus:
        ports = _bus.Ports(bus, "remora_vision", json.dumps(cfg))
        assert ports.process == "vision"
        with pytest.raises(ValueError, match="vision: ground_truth is not an input"):
            ports.input(_bus.TOPIC_GROUND_TRUTH)
        with pytest.raises(ValueError, match="vision: camera_frame is not an output"):
            ports.output(_bus.TOPIC_CAMERA_FRAME, max_frame_bytes=100)
        states = ports.input(_bus.TOPIC_FOLLOWER_STATE)
        with pytest.raises(ValueError, match="follower_state opened twice"):
            ports.input(_bus.TOPIC_FOLLOWER_STATE)
        markers = ports.output(_bus.TOPIC_MARKER)
        with pytest.raises(ValueError, match=r'not opened: \["camera_frame"\]'):
            ports.finish()
        frames = ports.input(_bus.TOPIC_CAMERA_FRAME)
        ports.finish()
        pub = bus.follower_state_publisher()
        try:
            q = [1.0, 0.0, 0.0, 0.0]
            now = _bus.now_ns()
            pub.publish(stamp_ns=now - 100_000_000, attitude_enu_flu=q)  # 0.1 s old: within 0.2 s
            pub.publish(stamp_ns=now - 300_000_000, attitude_enu_flu=q)  # 0.3 s old: stale
            assert [g["stamp_ns"] for g in states.drain()] == [now - 100_000_000]
            assert states.counters()["stale"] == 1
        finally:
            for p in (pub, states, markers, frames):
                p.close()
    with _bus.Bus(namespace, "pytest2") as bus, pytest.raises(ValueError, match="no process"):
        _bus.Ports(bus, "remora_nothing", s.config_json)


def test_the_render_camera_ports_come_from_the_graph(namespace):
    from remora_vision import config

    s = config.load(None, None, namespace)
    with _bus.Bus(namespace, "pytest") as bus:
        ports = _bus.Ports(bus, "remora_vision.render", s.config_json)
        assert ports.process == "camera"
        with pytest.raises(ValueError, match="needs max_frame_bytes"):
            ports.output(_bus.TOPIC_CAMERA_FRAME)
        frames = ports.output(_bus.TOPIC_CAMERA_FRAME, max_frame_bytes=64)
        truth = ports.input(_bus.TOPIC_GROUND_TRUTH)
        with pytest.raises(ValueError, match="camera: marker is not an output"):
            ports.output(_bus.TOPIC_MARKER)
        ports.finish()
        assert frames.max_frame_bytes == 64
        frames.close()
        truth.close()


def test_the_render_camera_renders_ground_truth_only_within_its_graph_age_limit(namespace):
    """GIVEN the render camera's ground_truth age limit from its graph entry (through
    _bus.Ports) WHEN its loop ticks with a sample 1 ms younger, then one 1 ms older, than that
    limit THEN the first is rendered and released, the second is not."""
    from remora_vision import config, render

    s = config.load(None, None, namespace)
    with _bus.Bus(namespace, "pytest") as bus:
        limit_ns = _bus.Ports(bus, "remora_vision.render", s.config_json).max_age_ns(_bus.TOPIC_GROUND_TRUTH)
    assert limit_ns is not None and limit_ns > 0
    renderer = render.Renderer(render.RenderParams.from_settings(s), render.layout_from_settings(s))

    class Done(Exception):
        pass

    class Truths:  # the newest sample once, then nothing
        def __init__(self, truth):
            self.queue = [truth]

        def receive(self):
            return self.queue.pop() if self.queue else None

    class Frames:
        def __init__(self):
            self.captures = []

        def publish(self, pixels, *, capture_ns, **_):
            self.captures.append(capture_ns)

    now = 10**12

    class Clock:  # fixed at `now`; read 20 times (a few ticks of the loop), then Done
        def __init__(self):
            self.reads = 0

        def __call__(self):
            self.reads += 1
            if self.reads > 20:
                raise Done
            return now

    for age_ns, rendered in ((limit_ns - 1_000_000, True), (limit_ns + 1_000_000, False)):
        frames = Frames()
        with pytest.raises(Done):
            render._loop(s, renderer, Truths(ground_truth(1.0, now - age_ns)), frames, Clock(), limit_ns)
        assert frames.captures == ([now - age_ns] if rendered else []), (age_ns, limit_ns)


def test_render_camera_to_vision_over_shared_memory(namespace, tmp_path):
    """GroundTruth (this test) -> python -m remora_vision.render -> frames -> python -m
    remora_vision -> MarkerMeasurement (this test): the SITL chain with real pixels."""
    scenario = os.path.join(ROOT, "scenarios", "paper-circle-025-vision.toml")
    env = dict(os.environ)
    procs = []
    with _bus.Bus(namespace, "pytest") as bus:
        gt = bus.ground_truth_publisher()
        states = bus.follower_state_publisher()  # the bridge's FollowerState: the attitude prior
        markers = bus.marker_subscriber(64)
        try:
            for module in ("remora_vision.render", "remora_vision"):
                procs.append(subprocess.Popen([sys.executable, "-m", module, "--scenario", scenario, "--namespace", namespace],
                                              env=env, stderr=subprocess.PIPE, text=True))
            t0 = time.monotonic()
            got = []
            k = 0
            while time.monotonic() - t0 < 20 and len([m for m in got if m["detected"]]) < 20:
                now = _bus.now_ns()
                gt.publish(ground_truth(k * 0.01, now))
                states.publish(stamp_ns=now, attitude_enu_flu=[1.0, 0.0, 0.0, 0.0])
                k += 1
                if markers.wait(0.01):
                    while (m := markers.receive()) is not None:
                        m["truth_ns"] = now
                        got.append(m)
        finally:
            for p in procs:
                p.terminate()
            errs = [p.communicate(timeout=10)[1][-3000:] for p in procs]
        gt.close()
        states.close()
        markers.close()
    assert [p.returncode for p in procs] == [0, 0], errs
    det = [m for m in got if m["detected"]]
    assert len(det) >= 20, (len(got), errs)
    # camera (down, default mount) 1.2 m above the deck; deck centre at ENU offset (-0.05, +0.03)
    # from the camera: camera x = -body y = -ENU y -> -0.03; camera y = -body x -> +0.05
    pos = np.array([m["position_camera_m"] for m in det])
    assert np.all(np.abs(pos - [-0.03, 0.05, 1.2]) < [0.02, 0.02, 0.06]), pos.mean(axis=0)
    # the corners: the 0.15 m marker seen from 1.2 m (f = 160 / tan 30° px), around the centre
    f = 160.0 / math.tan(math.radians(30.0))
    for m in det:
        c = np.array(m["corners_px"]).reshape(4, 2)
        sides = np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)
        assert np.all(np.abs(sides - f * 0.15 / 1.2) < 1.5), sides
        x0, y0, x1, y1 = m["roi_px"]
        assert x0 <= c[:, 0].min() and c[:, 0].max() <= x1 and y0 <= c[:, 1].min() and c[:, 1].max() <= y1
    # the vision process used the Follower's attitude on (nearly) every frame
    used = re.search(r"attitude prior on (\d+) of (\d+) frames", errs[1])
    assert used and int(used.group(1)) >= 15 and int(used.group(1)) >= 0.9 * int(used.group(2)), errs[1]
    for m in det:
        assert m["stamp_ns"] == m["origin_ns"] and m["stamp_ns"] <= m["publish_ns"]
        # capture -> published: the render's latency_s (0.03 s) plus detection, well under 0.5 s
        assert 0.025e9 <= m["publish_ns"] - m["stamp_ns"] < 0.5e9
    # and the shutdown left no dead node
    with _bus.Bus(namespace, "pytest-check") as bus:
        assert bus.cleanup_dead_nodes()["dead"] == 0
