"""The bridge on a serial endpoint: a pseudo-terminal stands in for the autopilot's UART, and
pymavlink's parser (not our crate) reads what the bridge writes and writes an autopilot's
heartbeat and state back."""

import json
import os
import pty
import select
import subprocess
import time
import uuid
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BRIDGE = ROOT / "target" / "release" / "remora-mavlink"


def test_the_bridge_speaks_mavlink2_on_a_serial_line(tmp_path):
    assert BRIDGE.exists(), f"{BRIDGE} missing: cargo build --release --workspace --bins"
    master, slave = pty.openpty()
    config = tmp_path / "serial.toml"
    config.write_text(f'[mavlink]\nendpoint = "serial:{os.ttyname(slave)}:921600"\n')
    proc = subprocess.Popen(
        [str(BRIDGE), "--config", str(config), "--namespace", "t" + uuid.uuid4().hex[:10]],
        stderr=subprocess.PIPE, text=True,
    )
    parser = mavutil.mavlink.MAVLink(None)
    parser.robust_parsing = True
    autopilot = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    heartbeats = []
    raw = b""
    deadline = time.monotonic() + 20  # watchdog
    try:
        while time.monotonic() < deadline and len(heartbeats) < 2:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                chunk = os.read(master, 4096)
                raw += chunk
                for msg in parser.parse_buffer(chunk) or []:
                    if msg.get_type() == "HEARTBEAT":
                        heartbeats.append(msg)
            # The autopilot's side: a heartbeat the bridge must decode.
            hb = autopilot.heartbeat_encode(
                mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
            os.write(master, hb.pack(autopilot))
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert len(heartbeats) >= 2, err
    assert raw[:1] == b"\xfd", "MAVLink 2 framing"
    assert heartbeats[0].type == mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert heartbeats[0].get_srcComponent() == 191
    assert proc.returncode == 0, err
    # and it read the autopilot's frames off the line (its counters at exit)
    counters = [json.loads(ln.split("counters ", 1)[1]) for ln in err.splitlines() if " counters {" in ln]
    assert counters and counters[-1]["link"]["received"] > 0, err
