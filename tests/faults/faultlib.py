"""Helpers of the fault suite: scenario files, one real SITL flight, and the link proxy.

A flight is `target/release/remora sitl --scenario FILE --json --link-proxy SIM:BRIDGE`: the
simulated autopilot (remora-sim) sends to 127.0.0.1:SIM, the bridge (remora-mavlink) listens on
127.0.0.1:BRIDGE, and `LinkProxy` (pymavlink, not our crate) sits in between: it forwards every
datagram both ways unchanged and parses it with pymavlink, checking what remora sends to the
autopilot (`proxylib.SetpointChecks`, shared with the ArduPilot suite):

- every float field of every message is finite;
- SET_ATTITUDE_TARGET: type_mask 128 (body rates + thrust), |body rate| <= max_body_rate_rad_s,
  thrust in [0, 1], quaternion finite;
- the longest gap between two SET_ATTITUDE_TARGET while remora is in control (the autopilot's
  last HEARTBEAT shows OFFBOARD and armed, and the bridge has asked neither for the hold mode nor
  for a disarm since): it must not exceed the autopilot's setpoint-loss failsafe time.

It can also be an attacker or a faulty autopilot on the link: garbage datagrams from a stranger
socket, NaN fields in the autopilot's ODOMETRY (re-encoded with a valid CRC), unsigned or
wrongly signed commands, and re-signing with pymavlink's own signer (the right key).
"""

import json
import os
import random
import select
import sys
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported

from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import proxylib  # noqa: E402
from proxylib import MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE  # noqa: E402
from proxylib import ROOT as ROOT  # noqa: E402  (the suite's)
from proxylib import release_binary as release_binary  # noqa: E402  (the suite's)

# The autopilot's setpoint-loss failsafe (sitl.setpoint_loss_timeout_s, PX4's COM_OF_LOSS_T).
FAILSAFE_S = 1.0
PX4_MAIN_OFFBOARD = 6
# A flight is ~10-20 s of real time; this only bounds a hung run.
FLIGHT_TIMEOUT_S = 150

# The fault flights' base: the paper's omega = 0.25 rad/s circle with vision, the statistical
# camera model (cheap: the render camera costs CPU) with the nested marker, the vision radii.
BASE_SCENARIO = """\
name = "{name}"
seed = {seed}
duration_s = {duration_s}
state_source = "vision"
velocity_controller = "adaptive"

[carrier]
trajectory = "circle"
center = [0.0, 0.0, 1.0]
radius = 1.0
omega = 0.25
phase = 1.5707963267948966
deck_radius = 0.25

[follower]
position = [0.0, 0.75, 2.5]

[camera]
model = "measurement"
resolution = [320, 240]
rate_hz = 30.0
latency_s = 0.03
dropout_prob = 0.0
inner_marker_size_m = 0.04

[config.guidance]
r_m = 0.05
r_t = 0.08
"""


def fault_toml(kind, at_s, process=None, duration_s=None):
    lines = ["[[faults]]", f'kind = "{kind}"']
    if process is not None:
        lines.append(f'process = "{process}"')
    lines.append(f"at_s = {float(at_s)}")
    if duration_s is not None:
        lines.append(f"duration_s = {float(duration_s)}")
    return "\n".join(lines) + "\n"


def scenario_text(name, faults=(), seed=1, duration_s=40.0, extra=""):
    """The base scenario with `faults` ([(kind, at_s, process, duration_s)]) and extra TOML."""
    text = BASE_SCENARIO.format(name=name, seed=seed, duration_s=duration_s)
    text += extra
    for f in faults:
        text += "\n" + fault_toml(*f)
    return text


def _parser(key=None, system=0, component=0):
    return proxylib.parser(mavlink2, key, system, component)


class LinkProxy(proxylib.CheckingProxy):
    """Forwards sim <-> bridge and checks the traffic with pymavlink (see the module doc).

    key: the link's signing key; then every frame must carry a valid signature (pymavlink
    checks it) and `resign` re-signs the autopilot's frames with pymavlink's own signer.
    nan_odometry_every: every N-th ODOMETRY of the autopilot gets NaN position (re-encoded).
    garbage_hz: random datagrams from a stranger socket to the bridge and the sim.
    intruder_hz: unsigned and wrongly signed COMMAND_LONG (disarm) to the sim and HEARTBEAT /
    ODOMETRY to the bridge, from a stranger socket.
    """

    def __init__(self, sim_port, bridge_port, key=None, resign=False, nan_odometry_every=0,
                 garbage_hz=0.0, intruder_hz=0.0, seed=7):
        self.from_sim = proxylib.udp_socket(sim_port)
        self.to_bridge = proxylib.udp_socket()
        self.stranger = proxylib.udp_socket()
        super().__init__(bad_data_sides=("remora", "autopilot"),
                         sockets=(self.from_sim, self.to_bridge, self.stranger))
        self.bridge_addr = ("127.0.0.1", bridge_port)
        self.sim_addr = None
        self.key = key
        self.resign = resign and key is not None
        self.nan_every = nan_odometry_every
        self.garbage_hz = garbage_hz
        self.intruder_hz = intruder_hz
        self.rng = random.Random(seed)
        self.rx_remora = _parser(key)  # what remora sends
        self.rx_autopilot = _parser(key)  # what the autopilot sends
        self.tx_autopilot = _parser(key, 1, 1)  # re-encoding as the autopilot
        if key is not None:
            self.tx_autopilot.signing.sign_outgoing = True
        self.tx_unsigned = _parser(None, 1, 191)
        self.tx_wrong = _parser(bytes(31) + b"\x01", 1, 191)
        self.tx_wrong.signing.sign_outgoing = True
        self.injected = {"garbage": 0, "nan_odometry": 0, "unsigned": 0, "wrong_key": 0}
        self._offboard = False
        self.final_mode = None
        self._armed = False
        self._handed_back = False
        self._n_odometry = 0

    def summary(self):
        return {
            "counts": self.counts,
            "setpoints": self.setpoints,
            "setpoint_gap_max_s": self.gap_max_s,
            "in_control_s": self.in_control_s,
            "violations": self.violations[:20],
            "n_violations": len(self.violations),
            "bad_frames": self.bad,
            "injected": self.injected,
            "final_mode": self.final_mode,
        }

    # -- checks ---------------------------------------------------------------------------------

    def _controlling(self):
        return self._offboard and self._armed and not self._handed_back

    def _command(self, msg):
        hold = msg.command == MAV_CMD_DO_SET_MODE and int(msg.param2) != PX4_MAIN_OFFBOARD
        disarm = msg.command == MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 0.0
        if hold or disarm:
            self._handed_back = True

    def _check_autopilot(self, msg, t):
        self._count("autopilot", msg)
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
            main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
            self._offboard = main == PX4_MAIN_OFFBOARD
            self.final_mode = {(6, 0): "offboard", (4, 3): "hold", (3, 0): "position"}.get(
                (main, sub), f"main {main} sub {sub}")
            self._armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            self._update_control(t)

    # -- forwarding -----------------------------------------------------------------------------

    def _repack(self, msg):
        mav = self.tx_autopilot
        data = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return data

    def _from_autopilot(self, data, t):
        msgs = self._parse(self.rx_autopilot, data, "autopilot")
        for m in msgs:
            self._check_autopilot(m, t)
        if not (self.resign or self.nan_every):
            self.to_bridge.sendto(data, self.bridge_addr)
            return
        out = b""
        for m in msgs:
            if m.get_type() == "ODOMETRY" and self.nan_every:
                self._n_odometry += 1
                if self._n_odometry % self.nan_every == 0:
                    m.x = float("nan")
                    m.vz = float("inf")
                    self.injected["nan_odometry"] += 1
            out += self._repack(m)
        if out:
            self.to_bridge.sendto(out, self.bridge_addr)

    def _intrude(self):
        disarm = mavlink2.MAVLink_command_long_message(
            1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, 21196.0, 0, 0, 0, 0, 0)
        heartbeat = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)
        for tx, kind in ((self.tx_unsigned, "unsigned"), (self.tx_wrong, "wrong_key")):
            if self.sim_addr is not None:
                self.stranger.sendto(disarm.pack(tx), self.sim_addr)
                self.injected[kind] += 1
            tx.srcComponent = 1  # pretends to be the autopilot towards the bridge
            self.stranger.sendto(heartbeat.pack(tx), self.bridge_addr)
            tx.srcComponent = 191
            tx.seq = (tx.seq + 1) % 256
            self.injected[kind] += 1

    def _garbage(self):
        n = self.rng.randrange(1, 300)
        d = bytearray(self.rng.getrandbits(8) for _ in range(n))
        if self.rng.random() < 0.5:
            d[0] = 0xFD  # looks like the start of a MAVLink 2 frame
        self.stranger.sendto(bytes(d), self.bridge_addr)
        if self.sim_addr is not None:
            self.stranger.sendto(bytes(d), self.sim_addr)
        self.injected["garbage"] += 1

    def _run(self):
        next_garbage = next_intrusion = time.monotonic() + 1.0
        while not self._stop.is_set():
            ready, _, _ = select.select([self.from_sim, self.to_bridge], [], [], 0.01)
            t = time.monotonic()
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.from_sim:
                    self.sim_addr = addr
                    self._from_autopilot(data, t)
                elif self.sim_addr is not None:
                    self.from_sim.sendto(data, self.sim_addr)
                    for m in self._parse(self.rx_remora, data, "remora"):
                        self._check_remora(m, t)
            if self.garbage_hz and t >= next_garbage:
                self._garbage()
                next_garbage = t + 1.0 / self.garbage_hz
            if self.intruder_hz and t >= next_intrusion:
                self._intrude()
                next_intrusion = t + 1.0 / self.intruder_hz
        self._end_control()


class Flight(proxylib.Flight):
    """One finished fault flight (proxylib.Flight) of the scenario file `scenario`."""

    def __init__(self, report, link, stderr, run_dir, returncode, scenario):
        super().__init__(report, link, stderr, run_dir, returncode)
        self.scenario = scenario

    def last_counters(self, process, prefix):
        """The last JSON after `prefix` in a process log (e.g. the bridge's counters line)."""
        lines = [ln for ln in self.log(process).splitlines() if ln.startswith(prefix)]
        return json.loads(lines[-1][len(prefix):]) if lines else None

    def restarts(self):
        return {p["name"]: p["restarts"] for p in self.report["sitl"]["processes"]}

    def describe(self):
        return json.dumps({
            "scenario": self.scenario,
            "outcome": self.report.get("outcome"),
            "events": self.report.get("sitl", {}).get("events"),
            "restarts": self.restarts(),
            "link": self.link,
            "setpoint_gap_max_s": self.report.get("setpoint_gap_max_s"),
        }, indent=1)


def fly(tmp_path, name, faults=(), extra="", proxy_kwargs=None, duration_s=40.0, seed=1):
    """Writes the scenario, flies it with the link proxy in place, returns a Flight."""
    scenario = tmp_path / f"{name}.toml"
    scenario.write_text(scenario_text(name, faults, seed=seed, duration_s=duration_s, extra=extra))
    run_dir = tmp_path / f"run-{name}"
    ports = proxylib.proxy_ports()
    proxy = LinkProxy(*ports, **(proxy_kwargs or {}))
    p, report, _ = proxylib.fly(proxy, ports, ["--scenario", str(scenario)], run_dir, "f-", FLIGHT_TIMEOUT_S)
    return Flight(report, proxy.summary(), p.stderr, run_dir, p.returncode, scenario.name)
