"""Foxglove: the well-known channels of a SITL flight log and the live view, checked by
independent implementations — the official `mcap` reader, Foxglove's own protobuf schemas
(`foxglove-schemas-protobuf`: every JSON message must parse into its message type, no unknown
field), OpenCV for the images, and the `websocket-client` package speaking
`foxglove.websocket.v1` to `remora-viewer` during the flight.

One real-time SITL flight (rendered camera, real detector) with `--viewer` serves every test of
this module. No wall-clock bound is asserted.
"""

import json
import socket
import struct
import subprocess
import threading
import time
from collections import defaultdict
from datetime import datetime, timezone
from pathlib import Path

import cv2
import numpy as np
import pytest
import websocket
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import json_format
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[2]
REMORA = ROOT / "target" / "release" / "remora"
SCENARIO = ROOT / "scenarios" / "paper-circle-025-vision.toml"
WATCHDOG_S = 180
CLIENT_LISTEN_S = 4.0

PROTOBUF = {
    "/tf": ("foxglove.FrameTransforms", FrameTransforms),
    "/scene": ("foxglove.SceneUpdate", SceneUpdate),
    "/camera/image": ("foxglove.CompressedImage", CompressedImage),
    "/camera/annotations": ("foxglove.ImageAnnotations", ImageAnnotations),
    "/events": ("foxglove.Log", Log),
}
FOXGLOVE_TOPICS = [*PROTOBUF, "/metrics"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def to_protobuf_json(value, key=None):
    """Foxglove's JSON times ({sec, nsec}) in the protobuf JSON mapping (RFC 3339 / "Ns")."""
    if isinstance(value, dict):
        if set(value) == {"sec", "nsec"}:
            if key == "lifetime":
                return f"{value['sec'] + value['nsec'] * 1e-9:.9f}s"
            t = datetime.fromtimestamp(value["sec"], tz=timezone.utc)
            return t.strftime("%Y-%m-%dT%H:%M:%S") + f".{value['nsec']:09d}Z"
        return {k: to_protobuf_json(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [to_protobuf_json(v) for v in value]
    return value


class LiveClient(threading.Thread):
    """Connects to the viewer as soon as it accepts, subscribes to every advertised channel,
    and collects what arrives for CLIENT_LISTEN_S."""

    def __init__(self, port: int):
        super().__init__(daemon=True)
        self.port = port
        self.texts: list[dict] = []
        self.messages: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        self.subprotocol = None
        self.error = None

    def run(self):
        try:
            deadline = time.monotonic() + WATCHDOG_S
            while True:
                try:
                    ws = websocket.create_connection(
                        f"ws://127.0.0.1:{self.port}", subprotocols=["foxglove.websocket.v1"], timeout=5)
                    break
                except (ConnectionRefusedError, OSError):
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.2)
            self.subprotocol = ws.getsubprotocol()
            for _ in range(2):
                self.texts.append(json.loads(ws.recv()))
            channels = {c["id"]: c["topic"] for c in self.texts[1]["channels"]}
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 100 + cid, "channelId": cid} for cid in channels]}))
            end = time.monotonic() + CLIENT_LISTEN_S
            while time.monotonic() < end:
                op, data = ws.recv_data()
                if op != websocket.ABNF.OPCODE_BINARY:
                    continue
                assert data[0] == 1, data[:1]
                sub, stamp = struct.unpack_from("<IQ", data, 1)
                self.messages[channels[sub - 100]].append((stamp, data[13:]))
            ws.close()
        except (OSError, websocket.WebSocketException, AssertionError, KeyError, ValueError) as e:
            self.error = repr(e)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    if not REMORA.exists():
        pytest.fail(f"{REMORA} missing: run `cargo build --release --workspace --bins` (scripts/test does)")
    tmp = tmp_path_factory.mktemp("foxglove")
    port = free_port()
    client = LiveClient(port)
    client.start()
    proc = subprocess.run(
        [str(REMORA), "sitl", "--scenario", str(SCENARIO), "--run-dir", str(tmp / "run"),
         "--viewer", f"127.0.0.1:{port}", "--json"],
        capture_output=True, text=True, timeout=WATCHDOG_S, cwd=tmp, check=False,
    )
    client.join(timeout=30)
    assert proc.stdout.strip(), proc.stderr
    report = json.loads(proc.stdout)
    logs = sorted((tmp / "run").glob("*.mcap"))
    assert len(logs) == 1, logs
    return {"proc": proc, "report": report, "log": logs[0], "client": client, "run": tmp / "run"}


def read_log(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: (c, summary.schemas[c.schema_id]) for c in summary.channels.values()}
        messages = defaultdict(list)
        for _, channel, message in reader.iter_messages(log_time_order=False):
            messages[channel.topic].append(message)
    return channels, messages


def test_every_foxglove_channel_decodes_with_foxglove_s_own_schemas(flight):
    channels, messages = read_log(flight["log"])
    # the remora.* channels `remora report` reads are still there
    assert {"follower_state", "marker", "carrier_estimate", "ground_truth", "setpoint_sent"} <= set(channels)
    for topic in FOXGLOVE_TOPICS:
        channel, schema = channels[topic]
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema", topic
        assert json.loads(schema.data)["title"] == schema.name
        assert messages[topic], f"no message on {topic}"
    for topic, (name, pb) in PROTOBUF.items():
        assert channels[topic][1].name == name
        for m in messages[topic]:
            # strict: an unknown field or a wrongly typed value raises
            json_format.ParseDict(to_protobuf_json(json.loads(m.data)), pb())


def test_log_times_and_message_timestamps_are_monotonic_per_channel(flight):
    _, messages = read_log(flight["log"])
    for topic in FOXGLOVE_TOPICS:
        times = [m.log_time for m in messages[topic]]
        assert times == sorted(times), topic
    for topic in ["/tf", "/scene", "/camera/image", "/metrics"]:
        stamps = [m.publish_time for m in messages[topic]]
        assert stamps == sorted(stamps), topic
    # annotations carry their frame's capture time, in the marker stream's order (the vision
    # process may publish a frame's result after a later frame's)
    captures = [json.loads(m.data)["header"]["stamp_ns"] for m in messages["marker"]]
    assert [m.publish_time for m in messages["/camera/annotations"]] == captures
    # the MCAP publish time is the message's own timestamp
    for topic in ["/camera/image", "/metrics", "/events"]:
        for m in messages[topic]:
            stamp = json.loads(m.data)["timestamp"]
            assert stamp["sec"] * 10**9 + stamp["nsec"] == m.publish_time, topic


def test_the_frames_are_connected_to_the_world(flight):
    _, messages = read_log(flight["log"])
    parent = {}
    for m in messages["/tf"]:
        for t in json.loads(m.data)["transforms"]:
            parent[t["child_frame_id"]] = t["parent_frame_id"]
            q = t["rotation"]
            assert abs(np.linalg.norm([q["x"], q["y"], q["z"], q["w"]]) - 1) < 1e-6
    assert set(parent) == {"follower", "camera", "deck_truth", "follower_truth", "deck_estimate"}
    for child in list(parent):
        frame, seen = child, set()
        while frame != "world":
            assert frame not in seen and frame in parent, frame
            seen.add(frame)
            frame = parent[frame]
    # every frame an entity or an image is drawn in exists
    for m in messages["/scene"]:
        for e in json.loads(m.data)["entities"]:
            assert e["frame_id"] in parent, e["frame_id"]
    assert json.loads(messages["/camera/image"][0].data)["frame_id"] == "camera"


def test_images_are_decimated_jpegs_opencv_decodes(flight):
    _, messages = read_log(flight["log"])
    images = messages["/camera/image"]
    frames = messages["camera_frame"]
    width, height = (json.loads(frames[0].data)[k] for k in ("width_px", "height_px"))
    for m in images:
        body = json.loads(m.data)
        assert body["format"] == "jpeg"
        import base64
        pixels = cv2.imdecode(np.frombuffer(base64.b64decode(body["data"]), np.uint8), cv2.IMREAD_UNCHANGED)
        assert pixels is not None and pixels.shape[:2] == (height, width)
    # 30 Hz frames decimated to recorder.image_rate_hz = 5 Hz (the default)
    span_s = (frames[-1].log_time - frames[0].log_time) * 1e-9
    assert abs(len(images) - 5 * span_s) <= 2, (len(images), span_s)
    # the detected marker is annotated inside the image
    detected = 0
    for m in messages["/camera/annotations"]:
        for c in json.loads(m.data)["circles"]:
            detected += 1
            assert 0 <= c["position"]["x"] <= width and 0 <= c["position"]["y"] <= height
    assert detected > 0.5 * len(messages["/camera/annotations"])


def test_events_tell_the_phases_with_their_reasons(flight):
    _, messages = read_log(flight["log"])
    events = [json.loads(m.data)["message"] for m in messages["/events"]]
    text = "\n".join(events)
    assert "supervisor: start → standby" in text or "supervisor: start → idle" in text, text
    assert "→ offboard" in text, text
    assert "guidance: synchronize → approach" in text, text
    assert "approach → land" in text, text
    assert "r_m" in next(e for e in events if e.startswith("guidance:"))
    metrics = [json.loads(m.data) for m in messages["/metrics"]]
    assert any("inplane_error_true_m" in m and "inplane_error_estimated_m" in m for m in metrics)
    assert any("state_to_wire_ms" in m for m in metrics)
    assert {m["phase"] for m in metrics if "phase" in m} == {0, 1, 2}


def test_the_live_viewer_serves_the_channels_during_the_flight(flight):
    client = flight["client"]
    assert client.error is None, client.error
    assert client.subprotocol == "foxglove.websocket.v1"
    info, advertise = client.texts
    assert info["op"] == "serverInfo" and info["capabilities"] == []
    assert advertise["op"] == "advertise"
    topics = {c["topic"]: c for c in advertise["channels"]}
    assert set(topics) == set(FOXGLOVE_TOPICS)
    for topic, (name, _) in PROTOBUF.items():
        assert topics[topic]["schemaName"] == name and topics[topic]["encoding"] == "json"
        json.loads(topics[topic]["schema"])
    # the 50 Hz channels flowed while the client listened, and decode like the log's
    for topic in ["/tf", "/metrics", "/scene", "/camera/annotations"]:
        assert client.messages[topic], f"nothing received on {topic}"
    for topic, (_, pb) in PROTOBUF.items():
        for _, data in client.messages[topic]:
            json_format.ParseDict(to_protobuf_json(json.loads(data)), pb())
    stamps = [s for s, _ in client.messages["/tf"]]
    assert stamps == sorted(stamps)
    # the viewer was a process of the flight and the flight still landed
    report = flight["report"]
    assert "viewer" in {p["name"] for p in report["sitl"]["processes"]}
    assert report["outcome"] == "landed", flight["proc"].stderr


def test_a_client_without_the_subprotocol_is_refused(tmp_path):
    viewer = ROOT / "target" / "release" / "remora-viewer"
    port = free_port()
    p = subprocess.Popen([str(viewer), "--namespace", f"fox-{port}", "--listen", f"127.0.0.1:{port}"],
                         stderr=subprocess.PIPE, text=True)
    try:
        assert "ready" in p.stderr.readline()
        with pytest.raises(websocket.WebSocketBadStatusException) as e:
            websocket.create_connection(f"ws://127.0.0.1:{port}", timeout=5)
        assert e.value.status_code == 400
        ws = websocket.create_connection(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.websocket.v1"], timeout=5)
        assert json.loads(ws.recv())["op"] == "serverInfo"
        ws.close()
    finally:
        p.terminate()
        assert p.wait(timeout=10) == 0


def test_a_bad_listen_address_is_refused_with_its_key(tmp_path):
    viewer = ROOT / "target" / "release" / "remora-viewer"
    p = subprocess.run([str(viewer), "--listen", "localhost"], capture_output=True, text=True, timeout=30, check=False)
    assert p.returncode == 2 and "listen" in p.stderr and "IP:PORT" in p.stderr
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[viewer]\nlisten = "nowhere:1"\n[recorder]\nimage_rate_hz = 99.0\n')
    p = subprocess.run([str(viewer), "--config", str(cfg)], capture_output=True, text=True, timeout=30, check=False)
    assert p.returncode == 2
    assert "viewer.listen" in p.stderr and "recorder.image_rate_hz" in p.stderr, p.stderr


def test_the_shipped_layout_shows_only_what_the_log_has(flight):
    """docs/foxglove/remora-layout.json: every plotted path is a field of a logged channel."""
    layout = json.loads((ROOT / "docs/foxglove/remora-layout.json").read_text())
    panels = layout["configById"]
    kinds = {k.split("!")[0] for k in panels}
    assert {"3D", "Image", "Plot", "StateTransitions", "RosOut"} <= kinds
    _, messages = read_log(flight["log"])
    image = next(p for k, p in panels.items() if k.startswith("Image!"))["imageMode"]
    assert messages[image["imageTopic"]] and all(messages[t] for t in image["annotations"])

    def leaves(topic):
        keys = set()
        for m in messages[topic]:
            def walk(v, prefix):
                if isinstance(v, dict):
                    for k, x in v.items():
                        walk(x, f"{prefix}.{k}")
                else:
                    keys.add(prefix)
            walk(json.loads(m.data), "")
        return keys

    for key, panel in panels.items():
        for path in panel.get("paths", []):
            topic, _, field = path["value"].partition(".")
            assert messages[topic], (key, path["value"])
            assert f".{field}" in leaves(topic), (key, path["value"])
    # every panel is placed in the layout tree
    def placed(node):
        return {node} if isinstance(node, str) else placed(node["first"]) | placed(node["second"])
    assert placed(layout["layout"]) == set(panels)
