"""MAVLink conformance of remora's bridge, with pymavlink as the independent peer.

pymavlink plays the autopilot (system 1, component 1) on a UDP port unique to each test; the
bridge under test is `remora-mavlink-bridge-test` (the real `Bridge` + `Link` fed by a scripted
RateThrust command source), sending to that port. Every test has a watchdog (SIGALRM) and kills
the bridge on the way out. Timing assertions are conformance properties (a rate sustained over
seconds, a mode request not before the required stream time), not latency benchmarks.

Run:  .venv/bin/python -m pytest tests/mavlink -q
(uses target/release/remora-mavlink-bridge-test, built by `cargo build --release --workspace`
or `scripts/test`; REMORA_MAVLINK_BRIDGE=path overrides it). test_service.py runs the main
cases against the real `remora-mavlink` process fed over iceoryx2.
"""

import json
import math
import os
import signal
import socket
import subprocess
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


@pytest.fixture(scope="session")
def bridge_bin():
    return release_binary("remora-mavlink-bridge-test", "REMORA_MAVLINK_BRIDGE")


@pytest.fixture(autouse=True)
def watchdog():
    def expired(_sig, _frame):
        raise TimeoutError(f"test exceeded its {WATCHDOG_S} s watchdog")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(WATCHDOG_S)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def port():
    return free_udp_port()


class Bridge:
    """The bridge process; `finish()` waits for it and returns its JSON counters."""

    def __init__(self, binary, port, *args):
        self.proc = subprocess.Popen(
            [binary, "--endpoint", f"udpout:127.0.0.1:{port}", *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def finish(self, timeout=15):
        out, err = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, f"bridge failed ({self.proc.returncode}): {err}"
        return json.loads(out.strip().splitlines()[-1])

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture
def spawn(bridge_bin):
    started = []

    def start(port, *args):
        b = Bridge(bridge_bin, port, *args)
        started.append(b)
        return b

    yield start
    for b in started:
        b.kill()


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


def commands(got, command):
    return [(t, m) for t, m in of_type(got, "COMMAND_LONG") if m.command == command]


# --------------------------------------------------------------------------------------------
# Framing


def test_every_datagram_is_mavlink2_with_valid_crc_and_our_ids(spawn, port):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.1)
    b = spawn(port, "--duration-s", 2)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = False  # a bad CRC or frame raises
    datagrams, msgs = [], []
    t0 = time.monotonic()
    while time.monotonic() - t0 < 2.5:
        try:
            data, _ = sock.recvfrom(4096)
        except socket.timeout:
            continue
        datagrams.append(data)
        msgs.extend(parser.parse_buffer(data) or [])
    sock.close()
    stats = b.finish()
    assert len(datagrams) > 100
    assert all(d[0] == 0xFD for d in datagrams), "MAVLink 2 magic byte"
    assert all(d[2] == 0 for d in datagrams), "unsigned link: no incompatibility flags"
    assert len(msgs) == len(datagrams), "one whole frame per datagram, all CRCs valid"
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (1, 191) for m in msgs)
    assert stats["link"]["send_errors"] == 0


def test_heartbeat_is_an_onboard_controller_at_about_1_hz(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 3.5)
    got = collect(m, 3.8)
    b.finish()
    hbs = of_type(got, "HEARTBEAT")
    assert 3 <= len(hbs) <= 5
    for _, hb in hbs:
        assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_INVALID
        assert hb.get_header().mlen >= 9
        assert hb.get_msgbuf()[0] == 0xFD


# --------------------------------------------------------------------------------------------
# Setpoints


def test_set_attitude_target_is_sustained_above_50_hz_with_bounded_fields(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 4, "--command-hz", 100, "--rate-flu", "0.2,-0.1,0.3")
    got = collect(m, 4.3)
    stats = b.finish()
    sp = of_type(got, "SET_ATTITUDE_TARGET")
    assert len(sp) > 100
    span = sp[-1][0] - sp[0][0]
    assert span > 3.0
    rate = (len(sp) - 1) / span
    assert rate >= 50.0, f"{rate:.1f} Hz"
    for _, s in sp:
        assert s.type_mask == mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE == 128
        fields = [s.body_roll_rate, s.body_pitch_rate, s.body_yaw_rate, s.thrust, *s.q]
        assert all(math.isfinite(f) for f in fields)
        assert max(abs(s.body_roll_rate), abs(s.body_pitch_rate), abs(s.body_yaw_rate)) <= 10.0
        assert 0.0 <= s.thrust <= 1.0
        # thrust_body (extension, 12 bytes after the 39-byte base payload) is all zeros, so
        # MAVLink 2 truncation leaves at most the base payload on the wire (pymavlink 2.4.50's
        # common.xml predates the extension).
        assert s.get_header().mlen <= 39
        assert list(getattr(s, "thrust_body", [0.0, 0.0, 0.0])) == [0.0, 0.0, 0.0]
        assert (s.target_system, s.target_component) == (1, 1)
    assert stats["bridge"]["setpoints_sent"] == stats["commands_generated"]


def test_counter_clockwise_yaw_is_negative_frd_z(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 1, "--rate-flu", "0,0,0.5")
    got = collect(m, 1.2)
    b.finish()
    sp = of_type(got, "SET_ATTITUDE_TARGET")
    assert sp
    for _, s in sp:
        assert (s.body_roll_rate, s.body_pitch_rate, s.body_yaw_rate) == (0.0, 0.0, -0.5)
        assert abs(s.thrust - 0.5) < 1e-6, "g of specific thrust is hover thrust"


def test_west_and_down_command_signs(spawn, port):
    """A Follower facing east (identity ENU/FLU attitude) goes west and down with its nose up
    (FLU pitch rate < 0: rotating about FLU +y moves the nose down) and less than hover thrust.
    In FRD nose-up pitch is positive; thrust is hover_thrust · 0.8 g / g = 0.4 < 0.5."""
    m = autopilot(port)
    b = spawn(port, "--duration-s", 1, "--rate-flu", "0,-0.3,0", "--thrust-specific", 0.8 * G,
              "--hover-thrust", 0.5)
    got = collect(m, 1.2)
    b.finish()
    sp = of_type(got, "SET_ATTITUDE_TARGET")
    assert sp
    for _, s in sp:
        assert s.body_pitch_rate == pytest.approx(0.3, abs=1e-7)
        assert s.body_roll_rate == 0.0 and s.body_yaw_rate == 0.0
        assert s.thrust == pytest.approx(0.4, abs=1e-6)


def test_no_setpoint_without_a_fresh_command(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 3, "--command-stop-s", 1.0)
    got = collect(m, 3.3)
    stats = b.finish()
    sp = of_type(got, "SET_ATTITUDE_TARGET")
    assert sp
    # The bridge's own clock (time_boot_ms) shows nothing after the source stopped, and the
    # bridge kept running (heartbeats after the last setpoint).
    assert max(s.time_boot_ms for _, s in sp) <= 1000
    last_sp = sp[-1][0]
    assert any(t > last_sp + 0.5 for t, _ in of_type(got, "HEARTBEAT"))
    assert stats["bridge"]["setpoints_sent"] == stats["commands_generated"]


def test_stale_commands_are_never_sent(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 1.5, "--stale-by-s", 0.2)
    got = collect(m, 1.8)
    stats = b.finish()
    assert not of_type(got, "SET_ATTITUDE_TARGET")
    assert of_type(got, "HEARTBEAT")
    assert stats["bridge"]["stale_skipped"] == stats["commands_generated"] > 0


def test_non_finite_commands_are_refused_not_sent(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 1.5, "--nan-every", 4)
    got = collect(m, 1.8)
    stats = b.finish()
    sp = of_type(got, "SET_ATTITUDE_TARGET")
    assert all(math.isfinite(s.body_roll_rate) for _, s in sp)
    n = stats["commands_generated"]
    assert stats["bridge"]["refused_nonfinite"] == n // 4
    assert stats["bridge"]["setpoints_sent"] == n - n // 4


# --------------------------------------------------------------------------------------------
# Decoding (pymavlink encodes NED/FRD, the bridge reports ENU/FLU)


def send_state(m, kind):
    """The Follower 2 m north, 1 m east, 3 m up, nose north (NED identity), moving north at
    1 m/s, yawing clockwise seen from above at 0.5 rad/s (FRD +z)."""
    if kind == "odometry":
        m.mav.odometry_send(
            5_000_000, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD,
            2.0, 1.0, -3.0, [1.0, 0.0, 0.0, 0.0], 1.0, 0.0, 0.0, 0.0, 0.0, 0.5,
            [math.nan] * 21, [math.nan] * 21,
        )
    elif kind == "odometry_nan":
        m.mav.odometry_send(
            6_000_000, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD,
            math.nan, 1.0, -3.0, [1.0, 0.0, 0.0, 0.0], 1.0, 0.0, 0.0, 0.0, 0.0, 0.5,
            [math.nan] * 21, [math.nan] * 21,
        )
    else:
        m.mav.local_position_ned_send(5000, 2.0, 1.0, -3.0, 1.0, 0.0, 0.0)
        m.mav.attitude_quaternion_send(5010, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5)


@pytest.mark.parametrize("kind", ["odometry", "local_position_attitude"])
def test_follower_state_is_decoded_into_enu_flu(spawn, port, kind):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 1.5)
    state = {"sent": 0}

    def hb(t):
        if t > 0.3 and state["sent"] < 3:
            state["sent"] += 1
            send_state(m, kind)
            if state["sent"] == 3:
                send_state(m, "odometry_nan")  # rejected: the state stays the good one
        return (ARMED, 0)

    collect(m, 1.8, heartbeat=hb)
    stats = b.finish()
    s = stats["follower_state"]
    assert s is not None, stats
    assert s["position_enu"] == pytest.approx([1.0, 2.0, 3.0], abs=1e-6)
    assert s["velocity_enu"] == pytest.approx([0.0, 1.0, 0.0], abs=1e-6)
    assert s["body_rate_flu"] == pytest.approx([0.0, 0.0, -0.5], abs=1e-6)
    # Nose north is ENU yaw +90°: q = (cos 45°, 0, 0, sin 45°) up to sign.
    c = math.sqrt(0.5)
    w = s["attitude_wxyz"]
    assert w == pytest.approx([c, 0, 0, c], abs=1e-6) or w == pytest.approx([-c, 0, 0, -c], abs=1e-6)
    assert s["time_boot_ms"] == (5000 if kind == "odometry" else 5010)
    assert stats["decode"]["rejected_nonfinite"] == 1


# --------------------------------------------------------------------------------------------
# Modes and disarm


def test_offboard_is_requested_only_after_more_than_one_second_of_stream(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 3, "--wish", "offboard")
    got = collect(m, 3.3, heartbeat=lambda t: (ARMED, 0))
    stats = b.finish()
    sp = of_type(got, "SET_ATTITUDE_TARGET")
    req = [(t, c) for t, c in commands(got, MAV_CMD_DO_SET_MODE)]
    assert req, "OFFBOARD requested"
    t_req, c = req[0]
    assert (c.param1, c.param2, c.param3) == (1.0, 6.0, 0.0)
    assert (c.target_system, c.target_component) == (1, 1)
    assert t_req - sp[0][0] > 1.0, "setpoints streamed > 1 s before the request"
    assert stats["status"]["heartbeat_seen"]


def test_no_offboard_request_when_already_in_offboard(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 2.5, "--wish", "offboard")
    got = collect(m, 2.8, heartbeat=lambda t: (ARMED, PX4_OFFBOARD))
    b.finish()
    assert not commands(got, MAV_CMD_DO_SET_MODE)


def test_disarm_is_sent_on_land_until_the_autopilot_reports_disarmed(spawn, port):
    m = autopilot(port)
    state = {"disarms": 0, "disarmed_at": None}

    def on_msg(t, msg):
        if msg.get_type() == "COMMAND_LONG" and msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
            state["disarms"] += 1
            if state["disarms"] == 2:  # let one retry happen, then report disarmed
                state["disarmed_at"] = t

    def hb(t):
        disarmed = state["disarmed_at"] is not None and t > state["disarmed_at"]
        return (DISARMED if disarmed else ARMED, PX4_OFFBOARD)

    b = spawn(port, "--duration-s", 3, "--wish", "offboard", "--land-at-s", 1.0)
    got = collect(m, 3.3, heartbeat=hb, on_msg=on_msg)
    stats = b.finish()
    dis = commands(got, MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(dis) >= 2
    for _, c in dis:
        assert (c.param1, c.param2) == (0.0, 21196.0)
        assert (c.target_system, c.target_component) == (1, 1)
    confirmations = [c.confirmation for _, c in dis]
    assert confirmations == list(range(len(dis)))
    assert state["disarmed_at"] is not None
    # Retries stop once the heartbeat shows disarmed (allow one in flight).
    assert sum(1 for t, _ in dis if t > state["disarmed_at"] + 0.2) == 0
    assert stats["landing"] is True


def test_no_disarm_when_the_supervisor_does_not_allow_it(spawn, port):
    m = autopilot(port)
    b = spawn(port, "--duration-s", 2, "--land-at-s", 0.5, "--no-disarm-on-land")
    got = collect(m, 2.3, heartbeat=lambda t: (ARMED, PX4_OFFBOARD))
    b.finish()
    assert not commands(got, MAV_CMD_COMPONENT_ARM_DISARM)


# --------------------------------------------------------------------------------------------
# Signing


@pytest.fixture
def key_files(tmp_path):
    def make(name, key, mode=0o600):
        p = tmp_path / name
        p.write_bytes(key)
        p.chmod(mode)
        return p

    return make


KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def test_signed_bridge_accepts_the_right_key(spawn, port, key_files):
    m = autopilot(port, key=KEY)
    key = key_files("remora.key", KEY)
    b = spawn(port, "--duration-s", 2, "--key-file", key, "--require-signing")
    got = collect(m, 2.3, heartbeat=lambda t: (ARMED, 0))
    stats = b.finish()
    sp = of_type(got, "SET_ATTITUDE_TARGET")
    assert sp, "pymavlink with the right key accepts the bridge's signed frames"
    assert all(s.get_msgbuf()[2] & 0x01 for _, s in sp), "incompatibility flag SIGNED"
    assert stats["link"]["received"] > 0 and stats["status"]["heartbeat_seen"]
    assert stats["link"]["rejected_bad_signature"] == stats["link"]["rejected_unsigned"] == 0


def test_signed_bridge_rejects_a_wrong_key_both_ways(spawn, port, key_files):
    m = autopilot(port, key=OTHER_KEY)
    key = key_files("remora.key", KEY)
    b = spawn(port, "--duration-s", 2, "--key-file", key, "--require-signing")
    got = collect(m, 2.3, heartbeat=lambda t: (ARMED, 0))
    stats = b.finish()
    assert not of_type(got, "SET_ATTITUDE_TARGET"), "wrong key: pymavlink rejects the bridge's frames"
    assert stats["link"]["rejected_bad_signature"] > 0
    assert stats["link"]["received"] == 0 and not stats["status"]["heartbeat_seen"]


def test_signed_bridge_rejects_unsigned_frames(spawn, port, key_files):
    m = autopilot(port)  # no signing: pymavlink accepts signed frames without checking them
    key = key_files("remora.key", KEY)
    b = spawn(port, "--duration-s", 2, "--key-file", key, "--require-signing")
    got = collect(m, 2.3, heartbeat=lambda t: (ARMED, 0))
    stats = b.finish()
    assert of_type(got, "HEARTBEAT"), "the bridge was heard (so the peer did send)"
    assert stats["link"]["rejected_unsigned"] > 0
    assert stats["link"]["received"] == 0 and not stats["status"]["heartbeat_seen"]


def test_key_file_readable_by_others_is_refused_with_a_clear_error(bridge_bin, port, key_files):
    key = key_files("open.key", KEY, mode=0o644)
    p = subprocess.run(
        [bridge_bin, "--endpoint", f"udpout:127.0.0.1:{port}", "--duration-s", "1", "--key-file", str(key)],
        capture_output=True, text=True, timeout=10,
    )
    assert p.returncode != 0
    assert "group or others" in p.stderr and "chmod 600" in p.stderr, p.stderr
