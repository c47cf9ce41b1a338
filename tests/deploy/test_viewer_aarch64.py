"""The optional live view in the aarch64 bundle under qemu-aarch64: remora-viewer prints its
version, validates the shipped config, starts, and answers a Foxglove WebSocket client (the
`websocket-client` package) with serverInfo and advertise; SIGTERM ends it with 0. Functional
only: the timeouts are watchdogs against a hang."""

import json
import socket
import subprocess
import uuid

import websocket

from deploylib import VERSION

QEMU = ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"]
WATCHDOG_S = 300


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_viewer_is_in_the_bundle_and_serves_under_qemu(bundle, graph):
    assert [p["binary"] for p in graph["vehicle_optional"]] == ["remora-viewer"]
    viewer = bundle / "bin" / "remora-viewer"
    config = bundle / "remora.toml"
    v = subprocess.run([*QEMU, viewer, "--version"], capture_output=True, text=True, timeout=WATCHDOG_S, check=False)
    assert v.returncode == 0 and v.stdout.split() == ["remora-viewer", VERSION], v.stderr
    c = subprocess.run([*QEMU, viewer, "--config", config, "--check-config"], capture_output=True, text=True,
                       timeout=WATCHDOG_S, check=False)
    assert c.returncode == 0 and "configuration valid" in c.stdout, c.stderr
    port = free_port()
    p = subprocess.Popen([*QEMU, viewer, "--config", config, "--namespace", f"q{uuid.uuid4().hex[:8]}",
                          "--listen", f"127.0.0.1:{port}"], stderr=subprocess.PIPE, text=True)
    try:
        line = p.stderr.readline()
        assert "ready" in line and f"ws://127.0.0.1:{port}" in line, line
        ws = websocket.create_connection(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.websocket.v1"],
                                         timeout=WATCHDOG_S)
        assert ws.getsubprotocol() == "foxglove.websocket.v1"
        assert json.loads(ws.recv())["op"] == "serverInfo"
        advertise = json.loads(ws.recv())
        assert {c["topic"] for c in advertise["channels"]} >= {"/tf", "/scene", "/camera/image", "/events"}
        ws.close()
    finally:
        p.terminate()
        assert p.wait(timeout=WATCHDOG_S) == 0
