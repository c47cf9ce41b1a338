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
import socket
import subprocess

import pytest

from mavlink_peer import (
    ARMED,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    PX4_OFFBOARD,
    DisarmingAutopilot,
    G,
    assert_bounded_rate_setpoint,
    assert_counter_clockwise_yaw_at_hover_thrust,
    assert_disarm_retried_until_disarmed,
    assert_nose_up_below_hover_thrust,
    assert_offboard_requested_after_one_second_of_stream,
    assert_onboard_controller_heartbeat,
    assert_sustained_above_50_hz,
    assert_unsigned_mavlink2_frames_from_the_bridge,
    autopilot,
    collect,
    commands,
    mavlink2,
    of_type,
    receive_datagrams,
    release_binary,
    setpoints,
)


@pytest.fixture(scope="session")
def bridge_bin():
    return release_binary("remora-mavlink-bridge-test", "REMORA_MAVLINK_BRIDGE")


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


def fly(spawn, port, args, collect_s, heartbeat=None, on_msg=None):
    """The bridge with `args` against pymavlink for `collect_s`: (received, bridge counters)."""
    m = autopilot(port)
    b = spawn(port, *args)
    got = collect(m, collect_s, heartbeat=heartbeat, on_msg=on_msg)
    return got, b.finish()


# --------------------------------------------------------------------------------------------
# Framing


def test_every_datagram_is_mavlink2_with_valid_crc_and_our_ids(spawn, port):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.1)
    b = spawn(port, "--duration-s", 2)
    datagrams, msgs = receive_datagrams(sock, 2.5)
    stats = b.finish()
    assert_unsigned_mavlink2_frames_from_the_bridge(datagrams, msgs)
    assert stats["link"]["send_errors"] == 0


def test_heartbeat_is_an_onboard_controller_at_about_1_hz(spawn, port):
    got, _ = fly(spawn, port, ["--duration-s", 3.5], 3.8)
    hbs = of_type(got, "HEARTBEAT")
    assert 3 <= len(hbs) <= 5
    for _, hb in hbs:
        assert_onboard_controller_heartbeat(hb)
        assert hb.get_header().mlen >= 9


# --------------------------------------------------------------------------------------------
# Setpoints


def test_set_attitude_target_is_sustained_above_50_hz_with_bounded_fields(spawn, port):
    args = ["--duration-s", 4, "--command-hz", 100, "--rate-flu", "0.2,-0.1,0.3"]
    got, stats = fly(spawn, port, args, 4.3)
    sp = setpoints(got)
    assert_sustained_above_50_hz(sp, more_than=100)
    for _, s in sp:
        assert_bounded_rate_setpoint(s)
        # thrust_body (extension, 12 bytes after the 39-byte base payload) is all zeros, so
        # MAVLink 2 truncation leaves at most the base payload on the wire (pymavlink 2.4.50's
        # common.xml predates the extension).
        assert s.get_header().mlen <= 39
        assert list(getattr(s, "thrust_body", [0.0, 0.0, 0.0])) == [0.0, 0.0, 0.0]
        assert (s.target_system, s.target_component) == (1, 1)
    assert stats["bridge"]["setpoints_sent"] == stats["commands_generated"]


def test_counter_clockwise_yaw_is_negative_frd_z(spawn, port):
    got, _ = fly(spawn, port, ["--duration-s", 1, "--rate-flu", "0,0,0.5"], 1.2)
    assert_counter_clockwise_yaw_at_hover_thrust(setpoints(got))


def test_west_and_down_command_signs(spawn, port):
    """A Follower facing east (identity ENU/FLU attitude) goes west and down with its nose up
    (FLU pitch rate < 0: rotating about FLU +y moves the nose down) and less than hover thrust.
    In FRD nose-up pitch is positive; thrust is hover_thrust · 0.8 g / g = 0.4 < 0.5."""
    args = ["--duration-s", 1, "--rate-flu", "0,-0.3,0", "--thrust-specific", 0.8 * G,
            "--hover-thrust", 0.5]
    got, _ = fly(spawn, port, args, 1.2)
    assert_nose_up_below_hover_thrust(setpoints(got))


def test_no_setpoint_without_a_fresh_command(spawn, port):
    got, stats = fly(spawn, port, ["--duration-s", 3, "--command-stop-s", 1.0], 3.3)
    sp = setpoints(got)
    assert sp
    # The bridge's own clock (time_boot_ms) shows nothing after the source stopped, and the
    # bridge kept running (heartbeats after the last setpoint).
    assert max(s.time_boot_ms for _, s in sp) <= 1000
    last_sp = sp[-1][0]
    assert any(t > last_sp + 0.5 for t, _ in of_type(got, "HEARTBEAT"))
    assert stats["bridge"]["setpoints_sent"] == stats["commands_generated"]


def test_stale_commands_are_never_sent(spawn, port):
    got, stats = fly(spawn, port, ["--duration-s", 1.5, "--stale-by-s", 0.2], 1.8)
    assert not setpoints(got)
    assert of_type(got, "HEARTBEAT")
    assert stats["bridge"]["stale_skipped"] == stats["commands_generated"] > 0


def test_non_finite_commands_are_refused_not_sent(spawn, port):
    got, stats = fly(spawn, port, ["--duration-s", 1.5, "--nan-every", 4], 1.8)
    sp = setpoints(got)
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
    args = ["--duration-s", 3, "--wish", "offboard"]
    got, stats = fly(spawn, port, args, 3.3, heartbeat=lambda t: (ARMED, 0))
    c = assert_offboard_requested_after_one_second_of_stream(got)
    assert (c.target_system, c.target_component) == (1, 1)
    assert stats["status"]["heartbeat_seen"]


def test_no_offboard_request_when_already_in_offboard(spawn, port):
    args = ["--duration-s", 2.5, "--wish", "offboard"]
    got, _ = fly(spawn, port, args, 2.8, heartbeat=lambda t: (ARMED, PX4_OFFBOARD))
    assert not commands(got, MAV_CMD_DO_SET_MODE)


def test_disarm_is_sent_on_land_until_the_autopilot_reports_disarmed(spawn, port):
    ap = DisarmingAutopilot()
    args = ["--duration-s", 3, "--wish", "offboard", "--land-at-s", 1.0]
    got, stats = fly(spawn, port, args, 3.3, heartbeat=ap.heartbeat, on_msg=ap.on_msg)
    assert_disarm_retried_until_disarmed(got, ap)
    assert stats["landing"] is True


def test_no_disarm_when_the_supervisor_does_not_allow_it(spawn, port):
    args = ["--duration-s", 2, "--land-at-s", 0.5, "--no-disarm-on-land"]
    got, _ = fly(spawn, port, args, 2.3, heartbeat=lambda t: (ARMED, PX4_OFFBOARD))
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


def fly_signed(spawn, port, key_files, peer_key):
    """The bridge signing with KEY (and requiring signed frames) against pymavlink signing with
    `peer_key` (None: unsigned) for 2 s, the autopilot armed: (received, bridge counters)."""
    m = autopilot(port, key=peer_key)
    key = key_files("remora.key", KEY)
    b = spawn(port, "--duration-s", 2, "--key-file", key, "--require-signing")
    got = collect(m, 2.3, heartbeat=lambda t: (ARMED, 0))
    return got, b.finish()


def test_signed_bridge_accepts_the_right_key(spawn, port, key_files):
    got, stats = fly_signed(spawn, port, key_files, KEY)
    sp = setpoints(got)
    assert sp, "pymavlink with the right key accepts the bridge's signed frames"
    assert all(s.get_msgbuf()[2] & 0x01 for _, s in sp), "incompatibility flag SIGNED"
    assert stats["link"]["received"] > 0 and stats["status"]["heartbeat_seen"]
    assert stats["link"]["rejected_bad_signature"] == stats["link"]["rejected_unsigned"] == 0


def test_signed_bridge_rejects_a_wrong_key_both_ways(spawn, port, key_files):
    got, stats = fly_signed(spawn, port, key_files, OTHER_KEY)
    assert not setpoints(got), "wrong key: pymavlink rejects the bridge's frames"
    assert stats["link"]["rejected_bad_signature"] > 0
    assert stats["link"]["received"] == 0 and not stats["status"]["heartbeat_seen"]


def test_signed_bridge_rejects_unsigned_frames(spawn, port, key_files):
    # no signing: pymavlink accepts signed frames without checking them
    got, stats = fly_signed(spawn, port, key_files, None)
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
