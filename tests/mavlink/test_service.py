"""MAVLink conformance of the real `remora-mavlink` process, fed over iceoryx2.

Each test starts `remora-mavlink --config FILE` (a unique namespace and a unique UDP port;
`mavlink.endpoint = udpout:127.0.0.1:PORT`), waits for its ready line, and starts
`remora-mavlink-feed` on the same namespace: it publishes RateThrustCommand (scripted, 200 Hz
by default) and SupervisorCommand (20 Hz), and with `--watch` prints the FollowerState and
AutopilotStatus samples the bridge publishes as JSON lines. pymavlink (not our crate) plays
the autopilot on the UDP port. The bridge is stopped with SIGINT and must exit 0; its last
`counters` line on stderr is parsed. Watchdog per test (conftest.py), no asserted
wall-clock bound.

Binaries: target/release/remora-mavlink and remora-mavlink-feed (REMORA_MAVLINK_SERVICE /
REMORA_MAVLINK_FEED override them).
"""

import json
import math
import random
import signal
import socket
import subprocess
import threading
import time
import uuid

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

READY_TIMEOUT_S = 15


@pytest.fixture(scope="session")
def service_bin():
    return release_binary("remora-mavlink", "REMORA_MAVLINK_SERVICE")


@pytest.fixture(scope="session")
def feed_bin():
    return release_binary("remora-mavlink-feed", "REMORA_MAVLINK_FEED")


@pytest.fixture
def namespace():
    return "t-" + uuid.uuid4().hex[:16]


class Service:
    """The bridge process; stderr is collected by a thread."""

    def __init__(self, binary, config_path):
        self.proc = subprocess.Popen(
            [binary, "--config", str(config_path)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines = []
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))
            if "ready" in line:
                self.ready.set()
        self.ready.set()  # exited: wake the waiter

    def wait_ready(self):
        self.ready.wait(READY_TIMEOUT_S)
        assert self.proc.poll() is None and any("ready" in ln for ln in self.lines), (
            "bridge not ready:\n" + "\n".join(self.lines)
        )

    def stop(self, timeout=10):
        """SIGINT; asserts exit 0; returns the last counters line as a dict."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        self.proc.wait(timeout=timeout)
        self.thread.join(timeout=5)
        text = "\n".join(self.lines)
        assert self.proc.returncode == 0, f"bridge exited {self.proc.returncode}:\n{text}"
        counters = [ln for ln in self.lines if ln.startswith("remora-mavlink: counters ")]
        assert counters, text
        return json.loads(counters[-1].split("counters ", 1)[1])

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


class Feed:
    def __init__(self, binary, namespace, *args):
        self.proc = subprocess.Popen(
            [binary, "--namespace", namespace, *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def finish(self, timeout=20):
        out, err = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, f"feed failed ({self.proc.returncode}): {err}"
        lines = [json.loads(ln) for ln in out.splitlines() if ln.strip()]
        assert lines and lines[-1].get("done"), out
        return lines

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture
def graph(service_bin, feed_bin, tmp_path, namespace, port):
    """start(mavlink_toml="", *feed_args) -> (service, feed); both are killed on the way out."""
    started = []

    def start_service(mavlink_toml=""):
        cfg = tmp_path / f"remora-{len(started)}.toml"
        cfg.write_text(
            f'[vehicle]\nnamespace = "{namespace}"\n'
            f'[mavlink]\nendpoint = "udpout:127.0.0.1:{port}"\n{mavlink_toml}\n'
        )
        s = Service(service_bin, cfg)
        started.append(s)
        s.wait_ready()
        return s

    def start_feed(*args):
        f = Feed(feed_bin, namespace, *args)
        started.append(f)
        return f

    yield start_service, start_feed
    for p in started:
        p.kill()


def fly(graph, m, feed_args, collect_s, mavlink_toml="", heartbeat=None, on_msg=None):
    """The bridge (with `mavlink_toml`) and the feed (with `feed_args`) against the autopilot
    `m` for `collect_s`: (received, the feed's JSON lines, the bridge's counters)."""
    start_service, start_feed = graph
    svc = start_service(mavlink_toml)
    feed = start_feed(*feed_args)
    got = collect(m, collect_s, heartbeat=heartbeat, on_msg=on_msg)
    lines = feed.finish()
    return got, lines, svc.stop()


# --------------------------------------------------------------------------------------------
# Framing


def test_every_datagram_is_mavlink2_with_valid_crc_and_our_ids(graph, port):
    start_service, start_feed = graph
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.1)
    svc = start_service()
    feed = start_feed("--duration-s", 2, "--supervisor", "standby")
    datagrams, msgs = receive_datagrams(sock, 2.3)
    feed.finish()
    stats = svc.stop()
    assert_unsigned_mavlink2_frames_from_the_bridge(datagrams, msgs)
    assert {m.get_type() for m in msgs} <= {"HEARTBEAT", "SET_ATTITUDE_TARGET"}
    assert stats["link"]["send_errors"] == 0


def test_heartbeat_is_an_onboard_controller(graph, port):
    start_service, _ = graph
    m = autopilot(port)
    svc = start_service()
    got = collect(m, 2.5)
    svc.stop()
    hbs = of_type(got, "HEARTBEAT")
    assert 2 <= len(hbs) <= 4, "about 1 Hz"
    for _, hb in hbs:
        assert_onboard_controller_heartbeat(hb)
    assert not setpoints(got), "nothing commanded, nothing sent"


# --------------------------------------------------------------------------------------------
# Setpoints


def test_set_attitude_target_is_sustained_above_50_hz_when_fed_at_200_hz(graph, port):
    m = autopilot(port)
    args = ["--duration-s", 4, "--rate-hz", 200, "--rate-flu", "0.2,-0.1,0.3",
            "--supervisor", "standby"]
    got, lines, stats = fly(graph, m, args, 4.3)
    published = lines[-1]["commands_published"]
    sp = setpoints(got)
    assert_sustained_above_50_hz(sp, more_than=200)
    for _, s in sp:
        assert_bounded_rate_setpoint(s)
        assert (s.target_system, s.target_component) == (1, 1)
        # FLU (0.2, -0.1, 0.3) is FRD (0.2, 0.1, -0.3)
        assert (s.body_roll_rate, s.body_pitch_rate, s.body_yaw_rate) == pytest.approx(
            (0.2, 0.1, -0.3), abs=1e-6)
    # Every admitted command went out once, nothing more (loss between processes is
    # counted by the gate, never replaced by an invented setpoint).
    gate = stats["gates"]["rate_thrust"]
    assert stats["bridge"]["setpoints_sent"] == gate["accepted"] <= published
    assert gate["accepted"] >= 0.9 * published


def test_commands_whose_notification_is_lost_are_still_sent(graph, port):
    """The feed publishes every command without waking the bridge (`--quiet`: a notification
    lost between processes, every time). The bridge reads its commands on every wake, its tick
    included, so each admitted command still goes out once; none waits for a wake-up that never
    comes while the autopilot flies the last body rates."""
    m = autopilot(port)
    args = ["--duration-s", 3, "--rate-hz", 200, "--rate-flu", "0.2,-0.1,0.3",
            "--supervisor", "standby", "--quiet"]
    got, lines, stats = fly(graph, m, args, 3.3)
    published = lines[-1]["commands_published"]
    sp = setpoints(got)
    gate = stats["gates"]["rate_thrust"]
    assert published > 300
    assert stats["bridge"]["setpoints_sent"] == gate["accepted"] <= published
    assert gate["accepted"] >= 0.9 * published
    assert len(sp) >= 0.8 * published, (len(sp), published)
    for _, s in sp:
        assert_bounded_rate_setpoint(s)


def test_counter_clockwise_yaw_is_negative_frd_z_at_hover_thrust(graph, port):
    m = autopilot(port)
    got, _, _ = fly(graph, m, ["--duration-s", 1, "--rate-flu", "0,0,0.5"], 1.2)
    assert_counter_clockwise_yaw_at_hover_thrust(setpoints(got))


def test_west_and_down_command_signs(graph, port):
    """A Follower east of and above the Carrier, facing east, is commanded west and down:
    nose up (FLU pitch rate < 0, FRD > 0) and less than hover thrust (0.5 · 0.8 g / g)."""
    m = autopilot(port)
    args = ["--duration-s", 1, "--rate-flu", "0,-0.3,0", "--thrust-specific", 0.8 * G]
    got, _, _ = fly(graph, m, args, 1.2, mavlink_toml="hover_thrust = 0.5")
    assert_nose_up_below_hover_thrust(setpoints(got))


def test_no_setpoint_without_a_fresh_command(graph, port):
    m = autopilot(port)
    got, _, stats = fly(graph, m, ["--duration-s", 3, "--command-stop-s", 1.0], 3.3)
    sp = setpoints(got)
    assert sp
    last_sp = sp[-1][0]
    assert any(t > last_sp + 1.0 for t, _ in of_type(got, "HEARTBEAT")), "bridge kept running"
    assert stats["bridge"]["setpoints_sent"] == stats["gates"]["rate_thrust"]["accepted"]


def test_stale_and_non_finite_commands_are_never_sent(graph, port):
    m = autopilot(port)
    got, _, stats = fly(graph, m, ["--duration-s", 1.5, "--stale-by-s", 0.2], 1.7)
    assert not setpoints(got)
    assert stats["gates"]["rate_thrust"]["stale"] > 100
    assert stats["bridge"]["setpoints_sent"] == 0

    # NaN every 4th command: refused by the gate, the others go out.
    got, _, stats = fly(graph, m, ["--duration-s", 1.5, "--nan-every", 4], 1.7)
    sp = setpoints(got)
    assert sp and all(math.isfinite(s.body_roll_rate) for _, s in sp)
    gate = stats["gates"]["rate_thrust"]
    assert gate["nonfinite"] > 0
    assert gate["accepted"] == pytest.approx(3 * gate["nonfinite"], abs=3)
    assert stats["bridge"]["setpoints_sent"] == gate["accepted"]


# --------------------------------------------------------------------------------------------
# Modes and disarm


def test_offboard_is_requested_after_more_than_one_second_of_stream(graph, port):
    m = autopilot(port)
    args = ["--duration-s", 3, "--supervisor", "offboard"]
    got, _, _ = fly(graph, m, args, 3.2, heartbeat=lambda t: (ARMED, 0))
    assert_offboard_requested_after_one_second_of_stream(got)


def test_a_stale_supervisor_hands_back_to_hold_while_offboard(graph, port):
    """The supervisor stops at 1 s while the autopilot is in OFFBOARD: the bridge requests the
    hold mode (PX4 AUTO.LOITER: main 4, sub 3) and keeps the setpoints flowing meanwhile."""
    m = autopilot(port)
    args = ["--duration-s", 2.5, "--supervisor", "offboard", "--supervisor-stop-s", 1.0]
    got, _, _ = fly(graph, m, args, 2.7, heartbeat=lambda t: (ARMED, PX4_OFFBOARD))
    req = commands(got, MAV_CMD_DO_SET_MODE)
    assert req, "hold requested"
    assert all((c.param2, c.param3) == (4.0, 3.0) for _, c in req), "only hold, never offboard"
    t_req = req[0][0]
    assert any(t > t_req for t, _ in setpoints(got)), "setpoints not stopped by the hand back"


def test_disarm_is_sent_on_land_until_the_autopilot_reports_disarmed(graph, port):
    m = autopilot(port)
    ap = DisarmingAutopilot()
    args = ["--duration-s", 3, "--supervisor", "offboard", "--land-at-s", 1.0]
    got, _, stats = fly(graph, m, args, 3.2, heartbeat=ap.heartbeat, on_msg=ap.on_msg)
    dis = assert_disarm_retried_until_disarmed(got, ap)
    assert stats["bridge"]["disarms_sent"] == len(dis)


@pytest.mark.parametrize("supervisor", ["standby", "hold", "none"])
def test_no_disarm_on_land_unless_the_supervisor_is_flying_the_landing(graph, port, supervisor):
    m = autopilot(port)
    args = ["--duration-s", 2, "--supervisor", supervisor, "--land-at-s", 0.3]
    got, _, _ = fly(graph, m, args, 2.2, heartbeat=lambda t: (ARMED, PX4_OFFBOARD))
    assert setpoints(got), "land commands are still forwarded"
    assert not commands(got, MAV_CMD_COMPONENT_ARM_DISARM)


# --------------------------------------------------------------------------------------------
# Decoding: FollowerState and AutopilotStatus over iceoryx2


def test_follower_state_and_status_are_published_in_enu_flu(graph, port):
    """pymavlink: 2 m north, 1 m east, 3 m up, nose north, moving north at 1 m/s, yawing
    clockwise (FRD +z) at 0.5 rad/s, armed in OFFBOARD. The bridge publishes ENU/FLU."""
    start_service, start_feed = graph
    m = autopilot(port)
    svc = start_service()
    feed = start_feed("--duration-s", 2.0, "--watch", "--supervisor", "standby")
    sent = {"n": 0}

    def hb(t):
        if t > 0.3:
            sent["n"] += 1
            m.mav.local_position_ned_send(5000 + sent["n"], 2.0, 1.0, -3.0, 1.0, 0.0, 0.0)
            m.mav.attitude_quaternion_send(5000 + sent["n"], 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5)
        return (ARMED, PX4_OFFBOARD)

    collect(m, 1.8, heartbeat=hb)
    lines = feed.finish()
    stats = svc.stop()
    states = [ln["sample"] for ln in lines if ln.get("topic") == "follower_state"]
    assert states, lines[-5:]
    c = math.sqrt(0.5)
    t_sent = []
    for s in states:
        assert s["position_enu_m"] == pytest.approx([1.0, 2.0, 3.0], abs=1e-6)
        assert s["velocity_enu_m_s"] == pytest.approx([0.0, 1.0, 0.0], abs=1e-6)
        assert s["body_rate_flu_rad_s"] == pytest.approx([0.0, 0.0, -0.5], abs=1e-6)
        q = s["attitude_enu_flu"]
        assert q == pytest.approx([c, 0, 0, c], abs=1e-6) or q == pytest.approx(
            [-c, 0, 0, -c], abs=1e-6)
        h = s["header"]
        assert h["origin_ns"] == 0 and h["seq"] > 0
        assert 0 < h["stamp_ns"] <= h["publish_ns"]
        t_sent.append(h["seq"])
    assert t_sent == sorted(t_sent)
    assert stats["follower_states_published"] >= len(states)

    status = [ln["sample"] for ln in lines if ln.get("topic") == "autopilot_status"]
    assert status
    last = status[-1]
    assert (last["armed"], last["offboard_active"], last["link_alive"]) == (1, 1, 1)
    assert last["custom_mode"] == PX4_OFFBOARD and last["last_heartbeat_ns"] > 0
    # At least 10 Hz: over the ~1.9 s watched, well over 10 samples.
    assert len(status) >= 10


def test_status_reports_the_link_lost_when_heartbeats_stop(graph, port):
    start_service, start_feed = graph
    m = autopilot(port)
    svc = start_service("heartbeat_timeout_s = 1.5")
    feed = start_feed("--duration-s", 3.5, "--watch")
    collect(m, 0.8, heartbeat=lambda t: (ARMED, 0))
    collect(m, 2.8)  # silence
    lines = feed.finish()
    svc.stop()
    alive = [ln["sample"]["link_alive"] for ln in lines if ln.get("topic") == "autopilot_status"]
    assert 1 in alive and alive[-1] == 0


# --------------------------------------------------------------------------------------------
# Bad input on the link


def test_random_garbage_datagrams_do_not_crash_the_bridge_and_are_counted(graph, port):
    """Random datagrams (some starting with the MAVLink 2 magic byte, some with a plausible
    header) sent to the bridge's socket, interleaved with real heartbeats: the bridge keeps
    streaming, keeps decoding the real heartbeats, counts the garbage and exits 0."""
    start_service, start_feed = graph
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap.bind(("127.0.0.1", port))
    ap.settimeout(2.0)
    svc = start_service()
    _, bridge_addr = ap.recvfrom(4096)  # its first heartbeat tells where it listens
    feed = start_feed("--duration-s", 3, "--supervisor", "standby")
    hb = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(4)
    n_garbage = 0
    t0 = time.monotonic()
    ap.settimeout(0.0)
    received_after = 0
    while time.monotonic() - t0 < 2.5:
        for _ in range(20):
            n = rng.randint(1, 300)
            data = bytearray(rng.getrandbits(8) for _ in range(n))
            kind = rng.random()
            if kind < 0.3:
                data[0] = 0xFD
            elif kind < 0.5 and n > 10:
                data[0], data[1], data[2] = 0xFD, rng.randint(0, 255), 0
            stranger.sendto(bytes(data), bridge_addr)
            n_garbage += 1
        msg = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, ARMED, 0,
            mavlink2.MAV_STATE_ACTIVE, 3)
        ap.sendto(msg.pack(hb), bridge_addr)
        time.sleep(0.05)
        try:
            while True:
                ap.recvfrom(4096)
                if time.monotonic() - t0 > 1.0:
                    received_after += 1
        except BlockingIOError:
            pass
    feed.finish()
    assert svc.proc.poll() is None, "bridge still running"
    stats = svc.stop()
    link = stats["link"]
    assert received_after > 50, "setpoints kept flowing during the garbage"
    assert link["received"] >= 20, "real heartbeats still decoded"
    assert link["garbage_datagrams"] > 0.5 * n_garbage, link
    assert stats["bridge"]["setpoints_sent"] > 0


# --------------------------------------------------------------------------------------------
# The Carrier's telemetry (GLOBAL_POSITION_INT from mavlink.carrier_system_id)

CARRIER_SYSID = 2
# PX4 SITL's default home (Zurich): the Follower autopilot's GPS_GLOBAL_ORIGIN
ORIGIN = (473_977_420, 85_455_940, 488_000)
M_PER_E7 = 0.011131884502145034  # ArduPilot's LOCATION_SCALING_FACTOR
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def carrier_fix(enc, ms, dlat_e7, dlon_e7, up_mm, v_ned_cm_s):
    """Packed GLOBAL_POSITION_INT from the MAVLink encoder `enc` (its srcSystem, its signing)."""
    lat, lon, alt = ORIGIN
    return enc.global_position_int_encode(
        ms, lat + dlat_e7, lon + dlon_e7, alt + up_mm, up_mm, *v_ned_cm_s, 65535
    ).pack(enc)


def carrier_encoder(key=None):
    enc = mavlink2.MAVLink(None, srcSystem=CARRIER_SYSID, srcComponent=1)
    if key is not None:
        enc.signing.secret_key = key
        enc.signing.sign_outgoing = True
        enc.signing.link_id = 0
        enc.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return enc


def telemetry(lines):
    return [ln["sample"] for ln in lines if ln.get("topic") == "carrier_telemetry"]


def test_carrier_global_position_is_published_in_the_followers_enu_frame(graph, port):
    """pymavlink plays both autopilots on one link: the Follower's (system 1: HEARTBEAT,
    GPS_GLOBAL_ORIGIN from 0.8 s) and the Carrier's (system 2: GLOBAL_POSITION_INT at 20 Hz,
    4e-5° north and 6e-5° west of the origin, 1.5 m above it, moving NED (1.2, -0.4, 0.1) m/s).
    Before the origin nothing is published; then every fix is ENU metres about it."""
    start_service, start_feed = graph
    m = autopilot(port)
    svc = start_service(f"carrier_system_id = {CARRIER_SYSID}")
    feed = start_feed("--duration-s", 2.2, "--watch", "--supervisor", "standby")
    enc = carrier_encoder()
    sent = {"fixes": 0, "before_origin": 0}

    def hb(t):
        if t > 0.3:
            sent["fixes"] += 1
            m.write(carrier_fix(enc, 1000 + 50 * sent["fixes"], 400, -600, 1500, (120, -40, 10)))
            if t < 0.8:
                sent["before_origin"] += 1
            else:
                lat, lon, alt = ORIGIN
                m.mav.gps_global_origin_send(lat, lon, alt, 0)
        return (ARMED, PX4_OFFBOARD)

    received = collect(m, 2.0, heartbeat=hb)
    lines = feed.finish()
    stats = svc.stop()
    got = telemetry(lines)
    assert sent["before_origin"] > 0 and got, (sent, stats["decode"])
    # while it had no origin, the bridge asked for one (MAV_CMD_REQUEST_MESSAGE 512, id 49)
    asked = [t for t, c in commands(received, 512) if c.param1 == 49]
    assert asked and min(asked) < 0.8 + 0.1, asked
    assert stats["bridge"]["origin_requests"] >= len(asked) >= 1
    assert stats["decode"]["carrier_no_origin"] >= sent["before_origin"]
    assert stats["decode"]["origins"] > 0
    north = 400 * M_PER_E7
    east = -600 * M_PER_E7 * math.cos(math.radians(47.397742))
    for s in got:
        assert s["position_enu_m"] == pytest.approx([east, north, 1.5], abs=1e-3)
        assert s["velocity_enu_m_s"] == pytest.approx([-0.4, 1.2, -0.1], abs=1e-9)
        assert s["source_system_id"] == CARRIER_SYSID
        assert 0 < s["header"]["stamp_ns"] <= s["header"]["publish_ns"]
    stamps = [s["header"]["stamp_ns"] for s in got]
    assert stamps == sorted(stamps)
    assert stats["carrier_telemetry_published"] == stats["decode"]["carrier_decoded"] >= len(got)
    # the Carrier's fixes never become the Follower's state
    states = [ln["sample"] for ln in lines if ln.get("topic") == "follower_state"]
    assert not states


def test_spoofed_carrier_messages_on_a_signed_link_are_dropped(graph, port, tmp_path):
    """The bridge requires signing. A spoofer sends GLOBAL_POSITION_INT as system
    carrier_system_id unsigned, then signed with a wrong key: nothing is published. Then the
    Carrier's correctly signed fixes are (so the drop is the signature's doing)."""
    start_service, start_feed = graph
    key_file = tmp_path / "remora.key"
    key_file.write_bytes(KEY)
    key_file.chmod(0o600)
    m = autopilot(port, key=KEY)
    svc = start_service(
        f"carrier_system_id = {CARRIER_SYSID}\n"
        f'[mavlink.signing]\nkey_file = "{key_file}"\nrequire = true\n'
    )
    feed = start_feed("--duration-s", 2.7, "--watch", "--supervisor", "standby")
    unsigned, wrong, right = carrier_encoder(), carrier_encoder(OTHER_KEY), carrier_encoder(KEY)
    phase = {"spoofed": 0, "signed": 0}
    lat, lon, alt = ORIGIN

    def hb(t):
        if t > 0.3:
            m.mav.gps_global_origin_send(lat, lon, alt, 0)
            ms = int(t * 1000)
            if t < 1.6:
                phase["spoofed"] += 2
                m.write(carrier_fix(unsigned, ms, 90_000, 0, 0, (0, 0, 0)))
                m.write(carrier_fix(wrong, ms, 90_000, 0, 0, (0, 0, 0)))
            else:
                phase["signed"] += 1
                m.write(carrier_fix(right, ms, 100, 100, 0, (0, 0, 0)))
        return (ARMED, PX4_OFFBOARD)

    collect(m, 2.5, heartbeat=hb)
    lines = feed.finish()
    stats = svc.stop()
    got = telemetry(lines)
    assert phase["spoofed"] > 0 and phase["signed"] > 0
    # the spoofer's fixes (1 km north) never appear; the Carrier's (1.1 m north) do
    assert got, (stats["link"], stats["decode"])
    assert all(s["position_enu_m"][1] == pytest.approx(100 * M_PER_E7, abs=1e-3) for s in got)
    assert stats["link"]["rejected_unsigned"] >= phase["spoofed"] // 2, stats["link"]
    assert stats["link"]["rejected_bad_signature"] >= phase["spoofed"] // 2, stats["link"]
    assert stats["decode"]["carrier_decoded"] <= phase["signed"]
