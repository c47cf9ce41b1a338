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
import os
import select
import subprocess
import sys
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from socketwatch import SocketWatch as SocketWatch  # noqa: E402  (the suite's)

import proxylib  # noqa: E402
from proxylib import MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE  # noqa: E402
from proxylib import ROOT as ROOT  # noqa: E402  (the suite's)
from proxylib import release_binary as release_binary  # noqa: E402  (the suite's)

SCENARIOS = ROOT / "scenarios" / "ardupilot"
GUIDED, LAND, BRAKE = 4, 9, 17
MODE_NAMES = {0: "STABILIZE", 4: "GUIDED", 5: "LOITER", 9: "LAND", 17: "BRAKE"}
# ≈ 40 s EKF wait + ≈ 10 s takeoff + graph start + flight; this only bounds a hung run.
FLIGHT_TIMEOUT_S = 240


def sitl_binary():
    """The ArduCopter SITL binary from scripts/ardupilot-sitl; fails (never skips) without one."""
    p = subprocess.run([str(ROOT / "scripts" / "ardupilot-sitl")], capture_output=True, text=True)
    assert p.returncode == 0, f"no ArduCopter SITL binary:\n{p.stderr}"
    return p.stdout.strip()


def _parser():
    return proxylib.parser(mavlink2)


class ArduPilotProxy(proxylib.CheckingProxy):
    """Forwards ArduPilot <-> bridge and checks the traffic with pymavlink (module doc)."""

    def __init__(self, ap_port, bridge_port):
        self.from_ap = proxylib.udp_socket(ap_port)
        self.to_bridge = proxylib.udp_socket()
        super().__init__(bad_data_sides=("remora",), sockets=(self.from_ap, self.to_bridge))
        self.bridge_addr = ("127.0.0.1", bridge_port)
        self.ap_addr = None
        self.rx_remora = _parser()
        self.rx_ap = _parser()
        self.mode_requests = []
        self.disarms_sent = 0
        self.ap_modes = []  # (armed, mode name) as the heartbeats changed
        self._guided = False
        self._armed = False
        self._asked_other = False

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

    def _controlling(self):
        return self._guided and self._armed and not self._asked_other

    def _command(self, msg):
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

    def _check_ap(self, msg, t):
        self._count("ardupilot", msg)
        if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
            self._guided = msg.custom_mode == GUIDED
            self._armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            state = ("armed" if self._armed else "disarmed",
                     MODE_NAMES.get(msg.custom_mode, str(msg.custom_mode)))
            if not self.ap_modes or self.ap_modes[-1] != list(state):
                self.ap_modes.append(list(state))
            self._update_control(t)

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
        self._end_control()


class Flight(proxylib.Flight):
    """One ArduPilot flight (proxylib.Flight) and its wall time, s."""

    def __init__(self, report, link, stderr, run_dir, returncode, wall_s):
        super().__init__(report, link, stderr, run_dir, returncode)
        self.wall_s = wall_s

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
    ports = proxylib.proxy_ports()
    proxy = ArduPilotProxy(*ports)
    p, report, wall_s = proxylib.fly(proxy, ports, ["--autopilot", "ardupilot", "--scenario", str(scenario), *args],
                                     run_dir, "ap-", FLIGHT_TIMEOUT_S)
    return Flight(report, proxy.summary(), p.stderr, run_dir, p.returncode, wall_s)
