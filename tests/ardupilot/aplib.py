"""Helpers of the ArduPilot suite: the SITL binary, one real flight, and a link proxy.

A flight is `target/release/remora sitl --autopilot ardupilot --scenario FILE --json
--link-proxy AP:BRIDGE`: ArduCopter SITL's SERIAL0 sends to 127.0.0.1:AP, the bridge
(remora-mavlink) listens on 127.0.0.1:BRIDGE, and `ArduPilotProxy` (pymavlink, not our crate)
forwards every datagram both ways unchanged and checks what remora sends:

- every float field of every message is finite;
- SET_ATTITUDE_TARGET: type_mask 128 (body rates + thrust), |body rate| <= max_body_rate_rad_s,
  thrust in [0, 1];
- the longest gap between two SET_ATTITUDE_TARGET while remora is in control (ArduPilot's last
  HEARTBEAT shows GUIDED and armed, and the bridge has asked for no other mode since): ArduCopter
  levels and holds altitude after GUID_TIMEOUT (3 s) without one;
- which modes remora asked for and whether it ever sent a disarm (it must not: ArduCopter's own
  land detector disarms), and ArduPilot's mode and arming sequence as its heartbeats show it.
"""

import json
import math
import os
import select
import socket
import subprocess
import threading
import time
import uuid
from pathlib import Path

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios" / "ardupilot"
MAX_BODY_RATE_RAD_S = 10.0  # mavlink.max_body_rate_rad_s (default)
GUIDED, LAND, BRAKE = 4, 9, 17
MODE_NAMES = {0: "STABILIZE", 4: "GUIDED", 5: "LOITER", 9: "LAND", 17: "BRAKE"}
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
# ≈ 40 s EKF wait + ≈ 10 s takeoff + graph start + flight; this only bounds a hung run.
FLIGHT_TIMEOUT_S = 240


def release_binary(name):
    path = ROOT / "target" / "release" / name
    assert path.exists(), f"{path} missing: run `cargo build --release --workspace --bins`"
    return str(path)


def sitl_binary():
    """The ArduCopter SITL binary from scripts/ardupilot-sitl; fails (never skips) without one."""
    p = subprocess.run([str(ROOT / "scripts" / "ardupilot-sitl")], capture_output=True, text=True)
    assert p.returncode == 0, f"no ArduCopter SITL binary:\n{p.stderr}"
    return p.stdout.strip()


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _floats(msg):
    for name in msg.get_fieldnames():
        v = getattr(msg, name)
        if isinstance(v, float):
            yield name, v
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                if isinstance(x, float):
                    yield f"{name}[{i}]", x


def _parser():
    mav = mavlink2.MAVLink(None, srcSystem=0, srcComponent=0)
    mav.robust_parsing = True
    return mav


class ArduPilotProxy:
    """Forwards ArduPilot <-> bridge and checks the traffic with pymavlink (module doc)."""

    def __init__(self, ap_port, bridge_port):
        self.bridge_addr = ("127.0.0.1", bridge_port)
        self.ap_addr = None
        self.from_ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.from_ap.bind(("127.0.0.1", ap_port))
        self.to_bridge = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.to_bridge.bind(("127.0.0.1", 0))
        self.rx_remora = _parser()
        self.rx_ap = _parser()
        self.violations = []
        self.counts = {}
        self.setpoints = 0
        self.setpoints_in_control = 0
        self.gap_max_s = 0.0
        self.in_control_s = 0.0
        self.mode_requests = []
        self.disarms_sent = 0
        self.ap_modes = []  # (armed, mode name) as the heartbeats changed
        self._in_control = False
        self._since = 0.0
        self._last_sp = None
        self._guided = False
        self._armed = False
        self._asked_other = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=10)
        self.from_ap.close()
        self.to_bridge.close()

    def summary(self):
        return {
            "counts": self.counts,
            "setpoints": self.setpoints,
            "setpoints_in_control": self.setpoints_in_control,
            "setpoint_gap_max_s": self.gap_max_s,
            "in_control_s": self.in_control_s,
            "mode_requests": self.mode_requests,
            "disarms_sent": self.disarms_sent,
            "ardupilot_modes": self.ap_modes,
            "violations": self.violations[:20],
            "n_violations": len(self.violations),
        }

    def _check_remora(self, msg, t):
        name = msg.get_type()
        self.counts["remora." + name] = self.counts.get("remora." + name, 0) + 1
        for field, v in _floats(msg):
            if not math.isfinite(v):
                self.violations.append(f"{name}.{field} = {v}")
        if name == "SET_ATTITUDE_TARGET":
            self.setpoints += 1
            if msg.type_mask != 128:
                self.violations.append(f"SET_ATTITUDE_TARGET.type_mask = {msg.type_mask}")
            for f in ("body_roll_rate", "body_pitch_rate", "body_yaw_rate"):
                if not abs(getattr(msg, f)) <= MAX_BODY_RATE_RAD_S:
                    self.violations.append(f"SET_ATTITUDE_TARGET.{f} = {getattr(msg, f)}")
            if not 0.0 <= msg.thrust <= 1.0:
                self.violations.append(f"SET_ATTITUDE_TARGET.thrust = {msg.thrust}")
            if self._in_control:
                self.setpoints_in_control += 1
                if self._last_sp is not None:
                    self.gap_max_s = max(self.gap_max_s, t - self._last_sp)
            self._last_sp = t
        elif name == "COMMAND_LONG":
            if msg.command == MAV_CMD_DO_SET_MODE:
                mode = int(msg.param2)
                label = MODE_NAMES.get(mode, str(mode))
                if not self.mode_requests or self.mode_requests[-1] != label:
                    self.mode_requests.append(label)
                if mode != GUIDED:
                    self._asked_other = True
            if msg.command == MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 0.0:
                self.disarms_sent += 1
                self._asked_other = True
        self._update_control(t)

    def _check_ap(self, msg, t):
        name = msg.get_type()
        self.counts["ardupilot." + name] = self.counts.get("ardupilot." + name, 0) + 1
        if name == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
            self._guided = msg.custom_mode == GUIDED
            self._armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            state = ("armed" if self._armed else "disarmed",
                     MODE_NAMES.get(msg.custom_mode, str(msg.custom_mode)))
            if not self.ap_modes or self.ap_modes[-1] != list(state):
                self.ap_modes.append(list(state))
            self._update_control(t)

    def _update_control(self, t):
        now = self._guided and self._armed and not self._asked_other
        if now and not self._in_control:
            self._since = t
            self._last_sp = None
        if self._in_control and not now:
            self.in_control_s += t - self._since
        self._in_control = now

    def _parse(self, mav, data, side):
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception as e:  # a pymavlink parse error is a bad frame
            self.violations.append(f"{side}: unparsable datagram ({e})")
            return []
        good = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                if side == "remora":
                    self.violations.append(f"remora: bad frame ({getattr(m, 'reason', '')})")
            else:
                good.append(m)
        return good

    def _run(self):
        socks = [self.from_ap, self.to_bridge]
        while not self._stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.1)
            for s in ready:
                data, addr = s.recvfrom(65536)
                t = time.monotonic()
                if s is self.from_ap:
                    self.ap_addr = addr
                    for m in self._parse(self.rx_ap, data, "ardupilot"):
                        self._check_ap(m, t)
                    self.to_bridge.sendto(data, self.bridge_addr)
                else:
                    for m in self._parse(self.rx_remora, data, "remora"):
                        self._check_remora(m, t)
                    if self.ap_addr is not None:
                        self.from_ap.sendto(data, self.ap_addr)
        if self._in_control:
            self.in_control_s += time.monotonic() - self._since


class Flight:
    """One flight's report, proxy summary and logs."""

    def __init__(self, report, link, stderr, run_dir, returncode, wall_s):
        self.report = report
        self.link = link
        self.stderr = stderr
        self.run_dir = Path(run_dir)
        self.returncode = returncode
        self.wall_s = wall_s

    @property
    def outcome(self):
        return self.report["outcome"]

    def log(self, process):
        path = self.run_dir / f"{process}.log"
        return path.read_text() if path.exists() else ""

    def describe(self):
        ap = self.report.get("ardupilot", {})
        return json.dumps({
            "outcome": self.outcome,
            "touchdown_offset_m": self.report.get("touchdown_offset_m"),
            "ttl_s": self.report.get("ttl_s"),
            "wall_s": round(self.wall_s, 1),
            "arm_wait_s": ap.get("arm_wait_s"),
            "hover_thrust": ap.get("hover_thrust"),
            "events": self.report.get("sitl", {}).get("events"),
            "ardupilot_events": ap.get("events"),
            "link": {k: v for k, v in self.link.items() if k != "counts"},
        }, indent=1)


def scenario_with(tmp_path, base, extra=""):
    """A copy of scenarios/ardupilot/BASE.toml with `extra` TOML appended (faults)."""
    text = (SCENARIOS / f"{base}.toml").read_text()
    path = tmp_path / f"{base}.toml"
    path.write_text(text + "\n" + extra)
    return path


def fly(tmp_path, scenario, *args):
    """Flies `scenario` with ArduCopter SITL and the proxy in place; returns a Flight."""
    sitl_binary()
    run_dir = tmp_path / "run"
    ap_port, bridge_port = free_udp_port(), free_udp_port()
    while bridge_port == ap_port:
        bridge_port = free_udp_port()
    proxy = ArduPilotProxy(ap_port, bridge_port).start()
    namespace = "ap-" + uuid.uuid4().hex[:12]
    t0 = time.monotonic()
    try:
        p = subprocess.run(
            [release_binary("remora"), "sitl", "--autopilot", "ardupilot", "--scenario",
             str(scenario), "--json", "--namespace", namespace, "--run-dir", str(run_dir),
             "--link-proxy", f"{ap_port}:{bridge_port}", *args],
            capture_output=True, text=True, timeout=FLIGHT_TIMEOUT_S, cwd=ROOT,
        )
    finally:
        proxy.stop()
    wall_s = time.monotonic() - t0
    assert p.returncode in (0, 1), f"remora sitl failed ({p.returncode}):\n{p.stderr[-4000:]}"
    report = json.loads(p.stdout.strip().splitlines()[-1])
    return Flight(report, proxy.summary(), p.stderr, run_dir, p.returncode, wall_s)
