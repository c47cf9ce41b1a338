"""The link proxy's checks of what remora sends to the autopilot, and one `remora sitl` flight
through a proxy: shared by the fault suite (tests/faults: remora's simulator, PX4 modes) and the
ArduPilot suite (tests/ardupilot: ArduCopter SITL).

Each suite's proxy subclasses `CheckingProxy`: it forwards the datagrams (`_run`, on the
proxy's thread), parses them with pymavlink (not our crate) in its dialect (`parser`), says
when remora is in control (`_controlling`) and what a COMMAND_LONG from remora means
(`_command`). The checks of every message remora sends:

- every float field is finite;
- SET_ATTITUDE_TARGET: type_mask 128 (body rates + thrust), |body rate| <= max_body_rate_rad_s,
  thrust in [0, 1];
- the longest gap between two SET_ATTITUDE_TARGET while remora is in control, counted from a
  setpoint sent in control.
"""

import json
import math
import socket
import subprocess
import threading
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_BODY_RATE_RAD_S = 10.0  # mavlink.max_body_rate_rad_s (default)
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400


def release_binary(name):
    path = ROOT / "target" / "release" / name
    assert path.exists(), f"{path} missing: run `cargo build --release --workspace --bins`"
    return str(path)


def udp_socket(port=0):
    """A UDP socket bound to 127.0.0.1:`port` (0: any free port)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    return s


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def floats(msg):
    """(field, value) of every float field of a pymavlink message (arrays element-wise)."""
    out = []
    for name, ftype in zip(msg.fieldnames, msg.fieldtypes):
        if ftype not in ("float", "double"):
            continue
        v = getattr(msg, name)
        if isinstance(v, (list, tuple)):
            out.extend((f"{name}[{i}]", x) for i, x in enumerate(v))
        else:
            out.append((name, v))
    return out


def parser(dialect, key=None, system=0, component=0):
    """A robust pymavlink parser (and encoder as `system`/`component`) of `dialect`; with `key`,
    it checks (and can write) MAVLink 2 signatures."""
    mav = dialect.MAVLink(None, srcSystem=system, srcComponent=component)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.link_id = 0
        mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
    return mav


class CheckingProxy:
    """A link proxy that checks what remora sends (module doc), forwarding on its own thread
    from `start()` to `stop()`; `bad_data_sides`: the sides whose undecodable frames
    (pymavlink's BAD_DATA) are violations (an unparsable datagram always is); `sockets`: the
    proxy's sockets, closed by `stop()`."""

    def __init__(self, bad_data_sides, sockets):
        self.bad_data_sides = bad_data_sides
        self.sockets = sockets
        self.violations = []
        self.counts = {}
        self.bad = {side: 0 for side in bad_data_sides}
        self.setpoints = 0
        self.setpoints_in_control = 0
        self.gap_max_s = 0.0
        self.in_control_s = 0.0
        self._in_control = False
        self._since = 0.0
        self._last_sp = None  # receipt time of the last setpoint sent while in control
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=10)
        for s in self.sockets:
            s.close()

    def _run(self):
        """Forwards until `stop()`, then `_end_control()`."""
        raise NotImplementedError

    def _controlling(self):
        """Whether remora is in control now (the autopilot's last heartbeat and what remora
        asked for since)."""
        raise NotImplementedError

    def _command(self, msg):
        """A COMMAND_LONG remora sent (mode requests, disarms)."""

    def _violation(self, text):
        self.violations.append(text)

    def _count(self, side, msg):
        key = f"{side}.{msg.get_type()}"
        self.counts[key] = self.counts.get(key, 0) + 1

    def _check_remora(self, msg, t):
        name = msg.get_type()
        self._count("remora", msg)
        for field, v in floats(msg):
            if not math.isfinite(v):
                self._violation(f"{name}.{field} = {v}")
        if name == "SET_ATTITUDE_TARGET":
            self.setpoints += 1
            if msg.type_mask != 128:
                self._violation(f"SET_ATTITUDE_TARGET.type_mask = {msg.type_mask}")
            for f in ("body_roll_rate", "body_pitch_rate", "body_yaw_rate"):
                v = getattr(msg, f)
                if not abs(v) <= MAX_BODY_RATE_RAD_S:
                    self._violation(f"SET_ATTITUDE_TARGET.{f} = {v}")
            if not 0.0 <= msg.thrust <= 1.0:
                self._violation(f"SET_ATTITUDE_TARGET.thrust = {msg.thrust}")
            if self._in_control:
                self.setpoints_in_control += 1
                if self._last_sp is not None:
                    self.gap_max_s = max(self.gap_max_s, t - self._last_sp)
            self._last_sp = t
        elif name == "COMMAND_LONG":
            self._command(msg)
        self._update_control(t)

    def _update_control(self, t):
        now = self._controlling()
        if now and not self._in_control:
            self._since = t
            self._last_sp = None  # a gap counts from a setpoint sent in control
        if self._in_control and not now:
            self.in_control_s += t - self._since
        self._in_control = now

    def _end_control(self):
        """At the end of forwarding: the time in control up to now."""
        if self._in_control:
            self.in_control_s += time.monotonic() - self._since

    def _parse(self, mav, data, side):
        """The messages of one datagram from `side`; bad frames are counted and flagged."""
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception as e:  # a pymavlink parse error is a bad frame
            self.bad[side] = self.bad.get(side, 0) + 1
            self._violation(f"{side}: unparsable datagram ({e})")
            return []
        good = []
        for m in msgs:
            if m.get_type() != "BAD_DATA":
                good.append(m)
            elif side in self.bad_data_sides:
                self.bad[side] += 1
                self._violation(f"{side}: bad frame ({getattr(m, 'reason', '')})")
        return good


class Flight:
    """One finished SITL flight: the report, the proxy's findings, the logs."""

    def __init__(self, report, link, stderr, run_dir, returncode):
        self.report = report
        self.link = link
        self.stderr = stderr
        self.run_dir = Path(run_dir)
        self.returncode = returncode

    @property
    def outcome(self):
        return self.report["outcome"]

    def log(self, process):
        return (self.run_dir / f"{process}.log").read_text(errors="replace")


def proxy_ports():
    """Two distinct free UDP ports: the autopilot's side of the proxy, the bridge's."""
    autopilot_port, bridge_port = free_udp_port(), free_udp_port()
    while bridge_port == autopilot_port:
        bridge_port = free_udp_port()
    return autopilot_port, bridge_port


def fly(proxy, ports, args, run_dir, namespace_prefix, timeout_s):
    """Runs `remora sitl ARGS --json` on a fresh namespace with the link through `proxy`
    (forwarding `ports`: the autopilot's, the bridge's), started here and stopped after; a run
    that ends without a report (exit 0: landed, 1: not) fails. Returns the finished process,
    the report and the wall time, s."""
    proxy.start()
    autopilot_port, bridge_port = ports
    namespace = namespace_prefix + uuid.uuid4().hex[:12]
    t0 = time.monotonic()
    try:
        p = subprocess.run(
            [release_binary("remora"), "sitl", *args, "--json", "--namespace", namespace,
             "--run-dir", str(run_dir), "--link-proxy", f"{autopilot_port}:{bridge_port}"],
            capture_output=True, text=True, timeout=timeout_s, cwd=ROOT,
        )
    finally:
        proxy.stop()
    wall_s = time.monotonic() - t0
    assert p.returncode in (0, 1), f"remora sitl failed ({p.returncode}):\n{p.stderr[-4000:]}"
    return p, json.loads(p.stdout.strip().splitlines()[-1]), wall_s
