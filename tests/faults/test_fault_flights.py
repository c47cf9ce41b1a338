"""The fault suite: real SITL flights (`remora sitl`, every process of the graph, the simulated
autopilot in real time) with faults injected from scenario `[[faults]]`, and a pymavlink proxy
on the autopilot link checking what reaches the autopilot (see faultlib).

Every flight, whatever its fault:
- outcome landed or aborted, never crashed (nor timeout);
- nothing non-finite or out of bounds on the wire, no frame pymavlink refuses;
- the longest gap between setpoints while remora is in control, measured on the wire, is at
  most the autopilot's setpoint-loss failsafe time (except where the fault itself silences the
  command chain for longer than that: a 2 s stall of control, a 2 s link loss, where the
  autopilot's own failsafe is the floor and the expected outcome is an abort).

Run: .venv/bin/python -m pytest -q tests/faults   (needs `cargo build --release --workspace
--bins`; ~30 flights of 10-20 s each, one at a time). The measured table is written to
target/fault-suite/table.md.
"""

import re
import time

import pytest

from faultlib import FAILSAFE_S, fly

SAFE_OUTCOMES = ("landed", "aborted")
KILL_PROCESSES = ("estimator", "guidance", "control", "mavlink", "vision")
# The landing starts at t = 0 and touches down at ~7-8 s: kills early, mid and late in the approach.
KILL_TIMES_S = (1.5, 3.5, 5.5)


def flown(tmp_path, record, fault, expected, name, faults=(), **kw):
    t0 = time.monotonic()
    f = fly(tmp_path, name, faults, **kw)
    record(fault, expected, f, time.monotonic() - t0)
    return f


def check_common(f, gap_bound=True):
    d = f.describe()
    assert f.outcome in SAFE_OUTCOMES, d
    assert f.link["n_violations"] == 0, d
    assert f.link["setpoints"] > 100, d
    if gap_bound:
        assert f.link["setpoint_gap_max_s"] <= FAILSAFE_S, d
        assert f.report["setpoint_gap_max_s"] <= FAILSAFE_S, d


def events(f, pattern):
    """[(t_s, line)] of the report's events matching `pattern`."""
    out = []
    for line in f.report["sitl"]["events"]:
        if re.search(pattern, line):
            out.append((float(line.split()[1]), line))
    return out


def sim_counter(f, name):
    m = re.findall(rf"{name}: (\d+)", f.log("sim"))
    return int(m[-1]) if m else None


# --------------------------------------------------------------------------------------------
# Kills during the approach


@pytest.mark.parametrize("at_s", KILL_TIMES_S)
@pytest.mark.parametrize("process", KILL_PROCESSES)
def test_kill_during_the_approach_lands_or_aborts_never_crashes(tmp_path, record, process, at_s):
    f = flown(tmp_path, record, f"kill {process}", "landed (or aborted)",
              f"kill-{process}-{at_s}", [("kill", at_s, process, None)])
    check_common(f)
    assert f.restarts()[process] >= 1, f.describe()
    assert events(f, rf"fault kill {process}"), f.describe()
    # The restarted chain took the landing on: no setpoint-loss failsafe of the autopilot.
    assert sim_counter(f, "setpoint_loss_failsafes") == 0, f.describe()


# --------------------------------------------------------------------------------------------
# Marker loss (docs/supervisor.md: hold after supervisor.marker_hold_s = 0.5 s, abort after
# marker_abort_s = 3 s)


def test_marker_loss_of_0_3_s_lands_without_a_hold_during_it(tmp_path, record):
    f = flown(tmp_path, record, "marker_loss 0.3 s", "landed",
              "marker-0.3", [("marker_loss", 3.0, None, 0.3)])
    check_common(f)
    assert f.outcome == "landed", f.describe()
    assert not [e for t, e in events(f, "-> Holding") if 3.0 <= t <= 3.9], f.describe()


def test_marker_loss_of_1_s_holds_resumes_and_lands(tmp_path, record):
    f = flown(tmp_path, record, "marker_loss 1 s", "hold, resume, landed",
              "marker-1", [("marker_loss", 3.0, None, 1.0)])
    check_common(f)
    assert f.outcome == "landed", f.describe()
    holds = [t for t, _ in events(f, "InControl -> Holding") if 3.0 <= t <= 4.2]
    assert holds, f.describe()
    assert [t for t, _ in events(f, "Holding -> InControl") if t > holds[0]], f.describe()
    assert not events(f, "Aborting"), f.describe()


@pytest.mark.parametrize("duration_s,label", [(10.0, "10 s"), (1000.0, "permanent")])
def test_long_marker_loss_aborts_to_position_hold_without_descending(tmp_path, record,
                                                                      duration_s, label):
    f = flown(tmp_path, record, f"marker_loss {label}", "aborted (position hold)",
              f"marker-{label.replace(' ', '')}", [("marker_loss", 3.0, None, duration_s)])
    check_common(f)
    assert f.outcome == "aborted", f.describe()
    assert f.report["sitl"]["policy_reason"] == "MarkerLost", f.describe()
    # Abort after the hold, by marker_abort_s (3 s) or as soon as the estimator declares the
    # estimate lost (estimator.lost_after_s = 2 s), whichever comes first.
    aborts = events(f, "-> Aborting")
    assert aborts and 3.0 + 0.5 <= aborts[0][0] <= 3.0 + 3.0 + 0.5, f.describe()
    assert events(f, "-> HandedBack"), f.describe()
    # No descent while the marker was lost (measured on the ground truth by the supervisor);
    # the tolerance is the braking of the descent under way when the hold began (~5 cm).
    assert f.report["sitl"]["max_descent_while_held_m"] <= 0.10, f.describe()
    # Handed back to the autopilot's position hold: seen on the wire.
    assert f.link["final_mode"] == "hold", f.describe()


# --------------------------------------------------------------------------------------------
# Stalls (SIGSTOP, SIGCONT after duration_s)


@pytest.mark.parametrize("process", ("estimator", "control", "mavlink"))
def test_a_short_stall_lands(tmp_path, record, process):
    f = flown(tmp_path, record, f"stall {process} 0.5 s", "landed",
              f"stall-{process}", [("stall", 3.0, process, 0.5)])
    check_common(f)
    assert f.outcome == "landed", f.describe()
    assert sim_counter(f, "setpoint_loss_failsafes") == 0, f.describe()


def test_control_stalled_beyond_the_failsafe_time_ends_in_the_autopilot_hold(tmp_path, record):
    """2 s without commands: the autopilot's own failsafe (position hold) is the floor; remora
    sees offboard lost and hands back."""
    f = flown(tmp_path, record, "stall control 2 s", "aborted (autopilot failsafe)",
              "stall-control-2", [("stall", 3.0, "control", 2.0)])
    check_common(f, gap_bound=False)
    assert f.outcome == "aborted", f.describe()
    assert sim_counter(f, "setpoint_loss_failsafes") >= 1, f.describe()
    assert f.link["final_mode"] == "hold", f.describe()


def test_a_stalled_camera_is_reported_and_aborts(tmp_path, record):
    """The camera stops producing for 5 s (frozen, not dead): the supervisor reports the lost
    marker (hold, then abort with reason MarkerLost); nothing crashes."""
    f = flown(tmp_path, record, "stall vision 5 s", "aborted (marker lost)",
              "stall-vision", [("stall", 3.0, "vision", 5.0)])
    check_common(f)
    assert f.outcome == "aborted", f.describe()
    assert f.report["sitl"]["policy_reason"] == "MarkerLost", f.describe()
    assert events(f, "-> Holding") and events(f, "-> Aborting"), f.describe()


# --------------------------------------------------------------------------------------------
# Link loss (remora-sim drops every message both ways)


def test_a_link_loss_shorter_than_the_failsafe_lands(tmp_path, record):
    f = flown(tmp_path, record, "link_loss 0.5 s", "landed",
              "link-0.5", [("link_loss", 3.0, None, 0.5)])
    check_common(f)
    assert f.outcome == "landed", f.describe()
    assert "fault link_loss: MAVLink down" in f.log("sim"), f.describe()
    assert sim_counter(f, "tx_dropped_link_loss") > 0, f.describe()
    assert sim_counter(f, "setpoint_loss_failsafes") == 0, f.describe()


def test_a_link_loss_longer_than_the_failsafe_ends_in_the_autopilot_hold(tmp_path, record):
    f = flown(tmp_path, record, "link_loss 2 s", "aborted (autopilot failsafe)",
              "link-2", [("link_loss", 3.0, None, 2.0)])
    # No autopilot state comes in for 2 s, so control (fresh state only) falls silent: the gap
    # is the loss itself; the autopilot's failsafe is the floor.
    check_common(f, gap_bound=False)
    assert f.outcome == "aborted", f.describe()
    assert sim_counter(f, "setpoint_loss_failsafes") >= 1, f.describe()
    assert f.link["final_mode"] == "hold", f.describe()


# --------------------------------------------------------------------------------------------
# Bad input on the link during a flight


def test_garbage_and_nan_odometry_on_the_link_are_survived_and_counted(tmp_path, record):
    """A stranger sends random datagrams (half starting like MAVLink 2 frames) to both ends at
    50 Hz, and every 20th ODOMETRY of the autopilot carries NaN/inf (valid CRC): the flight
    lands, the bridge counts the garbage and rejects the non-finite states."""
    f = flown(tmp_path, record, "garbage + NaN odometry", "landed", "garbage",
              proxy_kwargs=dict(garbage_hz=50.0, nan_odometry_every=20))
    check_common(f)
    assert f.outcome == "landed", f.describe()
    inj = f.link["injected"]
    assert inj["garbage"] > 100 and inj["nan_odometry"] > 20, inj
    bridge = f.last_counters("mavlink", "remora-mavlink: counters ")
    assert bridge["link"]["garbage_datagrams"] > 0.5 * inj["garbage"], bridge["link"]
    assert bridge["decode"]["rejected_nonfinite"] > 0.5 * inj["nan_odometry"], bridge["decode"]
    assert sim_counter(f, "garbage_datagrams") > 0, f.log("sim")[-2000:]


# --------------------------------------------------------------------------------------------
# Signed link


def test_a_signed_flight_lands_and_rejects_unsigned_and_wrongly_signed_frames(tmp_path, record):
    """mavlink.signing with a 0600 key file, required on both ends. pymavlink with the same key
    verifies every frame of remora and of the autopilot (no bad signature), and re-signs the
    autopilot's frames with its own signer (the bridge accepts pymavlink's signatures: the
    flight lands). A stranger sends unsigned and wrongly signed disarm commands to the autopilot
    and heartbeats to the bridge: all rejected and counted, never obeyed."""
    key = bytes(range(1, 33))
    key_file = tmp_path / "link.key"
    key_file.write_bytes(key)
    key_file.chmod(0o600)
    extra = (f'\n[config.mavlink.signing]\nkey_file = "{key_file}"\nrequire = true\n')
    f = flown(tmp_path, record, "signed link + intruder", "landed", "signed", extra=extra,
              proxy_kwargs=dict(key=key, resign=True, intruder_hz=5.0))
    check_common(f)
    assert f.outcome == "landed", f.describe()
    assert f.link["bad_frames"] == {"remora": 0, "autopilot": 0}, f.describe()
    inj = f.link["injected"]
    assert inj["unsigned"] > 10 and inj["wrong_key"] > 10, inj
    link = f.last_counters("mavlink", "remora-mavlink: counters ")["link"]
    assert link["rejected_unsigned"] > 0 and link["rejected_bad_signature"] > 0, link
    assert sim_counter(f, "rejected_unsigned") > 0, f.log("sim")[-2000:]
    assert sim_counter(f, "rejected_bad_signature") > 0, f.log("sim")[-2000:]
    # Obeyed, a disarm at 5 Hz from the first second would have dropped the Follower mid-air.
    assert f.log("sim").count("disarmed by command") <= 1, f.log("sim")[-3000:]
