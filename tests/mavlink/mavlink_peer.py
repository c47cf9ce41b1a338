"""pymavlink as the autopilot peer of the bridge under test, and the checks both suites make.

Shared by test_conformance.py (the `remora-mavlink-bridge-test` binary) and test_service.py
(the real `remora-mavlink` process fed over iceoryx2). Fixtures (the per-test watchdog, the UDP
port) are in conftest.py.
"""

import math
import os
import socket
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported

import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
G = 9.81
WATCHDOG_S = 40

# PX4 custom_mode of OFFBOARD (main mode 6 in byte 2).
PX4_OFFBOARD = 6 << 16
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
DISARMED = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def release_binary(name, env_var):
    """A binary from target/release (what `scripts/test` builds with `cargo test --workspace
    --release` before pytest), or the path in `env_var`. Missing: the test fails and says how
    to build it (pytest never runs cargo, which would contend for the shared target dir)."""
    env = os.environ.get(env_var)
    if env:
        return env
    binary = ROOT / "target" / "release" / name
    if not binary.exists():
        pytest.fail(
            f"{binary} is missing: build it with `cargo build --release --workspace` "
            f"(or set {env_var}=PATH)"
        )
    return str(binary)


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def autopilot(port, key=None):
    """pymavlink as the autopilot, listening on the test's port."""
    m = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", dialect="common", source_system=1, source_component=1
    )
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)
    return m


def collect(m, duration_s, heartbeat=None, on_msg=None):
    """Receives for `duration_s`; returns [(t, msg)] (t = receipt time, s since start).

    heartbeat(t) -> (base_mode, custom_mode) or None: the autopilot's HEARTBEAT, sent at 10 Hz
    once the bridge has been heard from (a udpin peer can only answer after that).
    """
    t0 = time.monotonic()
    got, next_hb, heard = [], 0.0, False
    while (t := time.monotonic() - t0) < duration_s:
        msg = m.recv_match(blocking=True, timeout=0.02)
        if msg is not None and msg.get_type() != "BAD_DATA":
            got.append((time.monotonic() - t0, msg))
            if on_msg is not None:
                on_msg(*got[-1])
        # Any datagram (even one pymavlink rejects) tells the udpin peer where to answer.
        heard = heard or bool(getattr(m, "clients", None))
        if heartbeat is not None and heard and t >= next_hb:
            hb = heartbeat(t)
            if hb is not None:
                m.mav.heartbeat_send(
                    mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, hb[0], hb[1],
                    mavlink2.MAV_STATE_ACTIVE,
                )
            next_hb = t + 0.1
    return got


def of_type(got, name):
    return [(t, m) for t, m in got if m.get_type() == name]


def setpoints(got):
    return of_type(got, "SET_ATTITUDE_TARGET")


def commands(got, command):
    return [(t, m) for t, m in of_type(got, "COMMAND_LONG") if m.command == command]


class DisarmingAutopilot:
    """An armed autopilot in OFFBOARD that reports disarmed once it has received the second
    disarm command (one retry is let happen): `collect(m, ..., heartbeat=ap.heartbeat,
    on_msg=ap.on_msg)`."""

    def __init__(self):
        self.disarms = 0
        self.disarmed_at = None

    def on_msg(self, t, msg):
        if msg.get_type() == "COMMAND_LONG" and msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
            self.disarms += 1
            if self.disarms == 2:
                self.disarmed_at = t

    def heartbeat(self, t):
        disarmed = self.disarmed_at is not None and t > self.disarmed_at
        return (DISARMED if disarmed else ARMED, PX4_OFFBOARD)


# --------------------------------------------------------------------------------------------
# Checks


def receive_datagrams(sock, duration_s):
    """Every datagram on `sock` for `duration_s` (then closes it), and the frames a strict
    parser (a bad CRC or frame raises) reads from them."""
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = False
    datagrams, msgs = [], []
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration_s:
        try:
            data, _ = sock.recvfrom(4096)
        except socket.timeout:
            continue
        datagrams.append(data)
        msgs.extend(parser.parse_buffer(data) or [])
    sock.close()
    return datagrams, msgs


def assert_unsigned_mavlink2_frames_from_the_bridge(datagrams, msgs):
    assert len(datagrams) > 100
    assert all(d[0] == 0xFD for d in datagrams), "MAVLink 2 magic byte"
    assert all(d[2] == 0 for d in datagrams), "unsigned link: no incompatibility flags"
    assert len(msgs) == len(datagrams), "one whole frame per datagram, all CRCs valid"
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (1, 191) for m in msgs)


def assert_onboard_controller_heartbeat(hb):
    assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink2.MAV_AUTOPILOT_INVALID
    assert hb.get_msgbuf()[0] == 0xFD


def assert_sustained_above_50_hz(sp, more_than):
    """More than `more_than` setpoints over more than 3 s, at 50 Hz or more."""
    assert len(sp) > more_than
    span = sp[-1][0] - sp[0][0]
    assert span > 3.0
    rate = (len(sp) - 1) / span
    assert rate >= 50.0, f"{rate:.1f} Hz"


def assert_bounded_rate_setpoint(s):
    """A body-rate SET_ATTITUDE_TARGET to the autopilot, every field finite and in range."""
    assert s.type_mask == mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE == 128
    fields = [s.body_roll_rate, s.body_pitch_rate, s.body_yaw_rate, s.thrust, *s.q]
    assert all(math.isfinite(f) for f in fields)
    assert max(abs(s.body_roll_rate), abs(s.body_pitch_rate), abs(s.body_yaw_rate)) <= 10.0
    assert 0.0 <= s.thrust <= 1.0


def assert_counter_clockwise_yaw_at_hover_thrust(sp):
    """FLU yaw rate 0.5 (counter-clockwise) at g of specific thrust."""
    assert sp
    for _, s in sp:
        assert (s.body_roll_rate, s.body_pitch_rate, s.body_yaw_rate) == (0.0, 0.0, -0.5)
        assert abs(s.thrust - 0.5) < 1e-6, "g of specific thrust is hover thrust"


def assert_nose_up_below_hover_thrust(sp):
    """FLU pitch rate -0.3 at 0.8 g with a hover thrust of 0.5: FRD +0.3, thrust 0.4."""
    assert sp
    for _, s in sp:
        assert s.body_pitch_rate == pytest.approx(0.3, abs=1e-7)
        assert s.body_roll_rate == 0.0 and s.body_yaw_rate == 0.0
        assert s.thrust == pytest.approx(0.4, abs=1e-6)


def assert_offboard_requested_after_one_second_of_stream(got):
    """Returns the request (COMMAND_LONG DO_SET_MODE)."""
    sp = setpoints(got)
    req = commands(got, MAV_CMD_DO_SET_MODE)
    assert req, "OFFBOARD requested"
    t_req, c = req[0]
    assert (c.param1, c.param2, c.param3) == (1.0, 6.0, 0.0)
    assert t_req - sp[0][0] > 1.0, "setpoints streamed > 1 s before the request"
    return c


def assert_disarm_retried_until_disarmed(got, ap):
    """Disarm commands (forced, to the autopilot, confirmations 0, 1, …) stop once `ap`
    reports disarmed (one in flight allowed). Returns them."""
    dis = commands(got, MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(dis) >= 2
    for _, c in dis:
        assert (c.param1, c.param2) == (0.0, 21196.0)
        assert (c.target_system, c.target_component) == (1, 1)
    assert [c.confirmation for _, c in dis] == list(range(len(dis)))
    assert ap.disarmed_at is not None
    # Retries stop once the heartbeat shows disarmed (allow one in flight).
    assert sum(1 for t, _ in dis if t > ap.disarmed_at + 0.2) == 0
    return dis
