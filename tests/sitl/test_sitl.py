"""End-to-end SITL flights: the whole process graph (every service its own OS process, talking
over iceoryx2) against the simulated autopilot, in real time, supervised by `remora sitl`.

Each flight takes 10-20 s of real time. Unique namespace per flight (remora sitl picks
`sitl-<pid>` and a free UDP port), a watchdog per flight; no wall-clock bound is asserted.
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
from socketwatch import SocketWatch  # noqa: E402

REMORA = ROOT / "target" / "release" / "remora"
SCENARIOS = ROOT / "scenarios"
WATCHDOG_S = 180


def require_binaries():
    if not REMORA.exists():
        pytest.fail(f"{REMORA} missing: run `cargo build --release --workspace --bins` (scripts/test does)")


def scenario_variant(name: str, tmp: Path, extra: str = "", measurement: bool = False) -> Path:
    """A copy of a shipped scenario with `extra` TOML appended (faults, overrides)."""
    text = (SCENARIOS / f"{name}.toml").read_text()
    if measurement:
        text = text.replace('model = "render"', 'model = "measurement"')
    path = tmp / f"{name}-variant.toml"
    path.write_text(text + "\n" + extra)
    return path


def sitl(scenario: Path, tmp: Path, *args: str) -> tuple[subprocess.CompletedProcess, dict | None]:
    require_binaries()
    run_dir = tmp / "run"
    proc = subprocess.run(
        [str(REMORA), "sitl", "--scenario", str(scenario), "--run-dir", str(run_dir), "--json", *args],
        capture_output=True,
        text=True,
        timeout=WATCHDOG_S,
        cwd=tmp,
    )
    report = json.loads(proc.stdout) if proc.stdout.strip() else None
    return proc, report


def lockstep_median_ttl(scenario: Path) -> float:
    out = subprocess.run(
        [str(REMORA), "sim", "--scenario", str(scenario), "--runs", "20", "--json"],
        capture_output=True, text=True, timeout=WATCHDOG_S, check=True,
    )
    return json.loads(out.stdout)["ttl_s"]["median"]


@pytest.mark.parametrize("name", ["paper-circle-025-vision", "paper-line-040-vision"])
def test_the_paper_landings_fly_in_sitl_with_the_real_detector(name, tmp_path):
    # GIVEN the shipped scenario: rendered camera, real ArUco detector, every service a process
    with SocketWatch() as watch:
        proc, report = sitl(SCENARIOS / f"{name}.toml", tmp_path)
    assert report is not None, proc.stderr
    # THEN it lands, with the same report keys as the lockstep simulator
    assert proc.returncode == 0, proc.stderr
    assert report["outcome"] == "landed" and report["success_rate"] == 1.0, proc.stderr
    for key in ["ttl_s", "final_inplane_error_m", "inplane_error_mean_m", "touchdown_offset_m"]:
        assert set(report[key]) == {"median", "p95", "max"}
    # within 25 % of the lockstep simulator's TTL on the same scenario
    ttl, reference = report["ttl_s"]["median"], lockstep_median_ttl(SCENARIOS / f"{name}.toml")
    assert abs(ttl - reference) <= 0.25 * reference, (ttl, reference)
    # every service was its own OS process
    procs = report["sitl"]["processes"]
    names = {p["name"] for p in procs}
    assert {"sim", "mavlink", "camera", "vision", "estimator", "guidance", "control", "recorder"} <= names
    pids = [p["pid"] for p in procs]
    assert len(set(pids)) == len(pids)
    assert report["sitl"]["samples_seen"]["marker"] > 100
    assert report["setpoint_gap_max_s"] < 0.5
    # every socket the flight binds is on loopback (the bridge's link and the simulator's)
    assert any(s[2] == "remora-sim" for s in watch.of(pids)), (watch.sockets, pids)
    assert watch.public(pids) == [], watch.public(pids)


def test_a_bad_config_is_refused_before_anything_starts(tmp_path):
    config = tmp_path / "bad.toml"
    config.write_text("[guidance]\nr_m = 0.5\nr_t = 0.1\n")
    proc, report = sitl(SCENARIOS / "paper-circle-025-vision.toml", tmp_path, "--config", str(config))
    assert proc.returncode != 0 and report is None
    assert "guidance.r_m" in proc.stderr, proc.stderr
    assert "starting" not in proc.stderr, "no process may start with a bad configuration"


def test_a_killed_process_is_restarted_and_its_topic_flows_again(tmp_path):
    # GIVEN the control process SIGKILLed 3 s into the landing
    fault = '[[faults]]\nkind = "kill"\nprocess = "control"\nat_s = 3.0\n'
    scenario = scenario_variant("paper-circle-025-vision", tmp_path, fault, measurement=True)
    proc, report = sitl(scenario, tmp_path)
    assert report is not None, proc.stderr
    control = next(p for p in report["sitl"]["processes"] if p["name"] == "control")
    # THEN it was restarted, commands flowed again after the kill, and nothing crashed
    assert control["restarts"] >= 1, report["sitl"]["events"]
    assert any("Restarted" in e and "control" in e for e in report["sitl"]["events"])
    assert report["sitl"]["last_command_world_s"] > 4.0
    assert report["outcome"] in ("landed", "aborted"), report["outcome"]


def test_a_one_second_marker_loss_holds_then_resumes_and_lands(tmp_path):
    fault = '[[faults]]\nkind = "marker_loss"\nat_s = 3.0\nduration_s = 1.0\n'
    scenario = scenario_variant("paper-circle-025-vision", tmp_path, fault, measurement=True)
    _, report, events = flown(scenario, tmp_path, "landed")
    assert report["sitl"]["holds"] >= 1, events


def test_a_ten_second_marker_loss_aborts_to_position_hold_without_descending(tmp_path):
    fault = '[[faults]]\nkind = "marker_loss"\nat_s = 3.0\nduration_s = 10.0\n'
    scenario = scenario_variant("paper-circle-025-vision", tmp_path, fault, measurement=True)
    proc, report, events = flown(scenario, tmp_path, "aborted")
    assert report["sitl"]["policy_reason"] == "MarkerLost"
    assert proc.returncode != 0
    # no descent while the marker was lost: at most the braking from the approach speed (≤ 0.3 m/s)
    # into the hold, measured 0.02–0.06 m
    assert report["sitl"]["max_descent_while_held_m"] < 0.10, report["sitl"]
    assert any("HandedBack" in e for e in events)


def phase_change_time(events: list[str], change: str) -> float | None:
    """World time (s) of the first policy event containing `change`, e.g. 'Acquiring -> InControl'."""
    for e in events:
        m = re.match(r"t ([0-9.]+) s: (.*)", e)
        if m and change in m.group(2):
            return float(m.group(1))
    return None


def flown(scenario: Path, tmp: Path, outcome: str,
          reasons: dict | None = None) -> tuple[subprocess.CompletedProcess, dict, list]:
    """Flies `scenario` (`sitl`); asserts that it reported `outcome` (and, given, these
    `reasons`: reason -> count). Returns the process, the report and the policy events."""
    proc, report = sitl(scenario, tmp)
    assert report is not None, proc.stderr
    events = report["sitl"]["events"]
    assert report["outcome"] == outcome, (proc.stderr, events)
    if reasons is not None:
        assert report["outcome_reasons"] == reasons, report["outcome_reasons"]
    return proc, report, events


def test_a_carrier_arriving_into_view_is_waited_for_then_landed_on(tmp_path):
    # GIVEN the Carrier 2.5 m away when offboard engages, arriving under the Follower at 0.4 m/s:
    # no marker at the start, so every process must be ready without one (the graph starts)
    # THEN the supervisor held position until the marker was acquired, then it landed
    proc, report, events = flown(SCENARIOS / "acquire-carrier-arriving.toml", tmp_path, "landed", {"landed": 1})
    acquired = phase_change_time(events, "Acquiring -> InControl")
    assert acquired is not None and acquired > 3.0, events
    assert report["ttl_s"]["median"] > acquired
    # no descent while waiting (the hold's own braking aside)
    assert report["sitl"]["max_descent_while_held_m"] < 0.10, report["sitl"]
    assert report["setpoint_gap_max_s"] < 0.5


def test_a_carrier_never_in_view_ends_not_acquired_without_descent(tmp_path):
    # GIVEN a Carrier flying away out of view, acquire_timeout_s = 5 s
    # THEN handed back for not acquiring the marker, after the timeout, without descending
    proc, report, events = flown(SCENARIOS / "acquire-carrier-never-seen.toml", tmp_path, "aborted",
                                 {"not_acquired": 1})
    assert report["sitl"]["policy_reason"] == "NotAcquired"
    assert proc.returncode != 0
    handed_back = phase_change_time(events, "Acquiring -> HandedBack")
    assert handed_back is not None and handed_back >= 5.0, events
    assert report["sitl"]["max_descent_while_held_m"] < 0.05, report["sitl"]
    # the setpoints never stopped while holding (the autopilot stayed in offboard under remora)
    assert report["setpoint_gap_max_s"] < 0.5


def last_counters(log: Path) -> dict:
    """The last `remora-mavlink: counters {json}` line of the bridge's log."""
    lines = [ln for ln in log.read_text().splitlines() if ln.startswith("remora-mavlink: counters ")]
    assert lines, log.read_text()[-2000:]
    return json.loads(lines[-1].split("counters ", 1)[1])


def test_a_rendezvous_on_the_carriers_mavlink_telemetry_lands(tmp_path):
    # GIVEN the Follower 6 m north of a Carrier on a line, out of view; the Carrier's autopilot
    # (remora-sim, system 2) sends GLOBAL_POSITION_INT at 5 Hz, 0.2 s late, 1 m sigma, biased
    # THEN it flew there on the telemetry, acquired the marker and landed
    proc, report, events = flown(SCENARIOS / "rendezvous" / "line-south-6m.toml", tmp_path, "landed", {"landed": 1})
    acquired = phase_change_time(events, "Acquiring -> InControl")
    assert acquired is not None and acquired > 1.0, events
    # the telemetry came over MAVLink: decoded by the bridge about the Follower's
    # GPS_GLOBAL_ORIGIN, published on carrier_telemetry, fused by the estimator
    counters = last_counters(tmp_path / "run" / "mavlink.log")
    assert counters["decode"]["origins"] > 0, counters["decode"]
    assert counters["carrier_telemetry_published"] >= 10, counters
    assert counters["decode"]["carrier_rejected_range"] == 0
    estimator = (tmp_path / "run" / "estimator.log").read_text()
    fused = [int(n) for n in re.findall(r"telemetry TelemetryCounts \{ accepted: (\d+)", estimator)]
    assert fused and fused[-1] >= 10, estimator[-2000:]
