"""remora flying with a real autopilot: ArduCopter SITL (scripts/ardupilot-sitl finds it) as the
Follower's autopilot, its ship (SIM_SHIP_*) as the Carrier, the whole graph in real time with the
render camera and the real ArUco detector (`remora sitl --autopilot ardupilot`).

Each flight takes ≈ 40 s for ArduCopter's EKF to allow arming, ≈ 10 s of takeoff and hover, the
graph's start and the landing: 80–100 s of wall time (stated by each test's output). The tests
fail, never skip, when no ArduCopter binary can be had. One flight at a time: ArduPilot's ship
connects to the fixed TCP port 127.0.0.1:5762.
"""

import os
import subprocess

import pytest

from aplib import ROOT, SCENARIOS, SocketWatch, fly, release_binary, scenario_with, sitl_binary


def test_the_script_finds_a_binary_or_names_the_three_ways(tmp_path):
    path = sitl_binary()
    assert os.access(path, os.X_OK), path
    env = dict(os.environ, REMORA_ARDUPILOT_SITL=str(tmp_path / "missing"))
    p = subprocess.run([str(ROOT / "scripts" / "ardupilot-sitl")], capture_output=True, text=True,
                       env=env)
    assert p.returncode == 1 and "REMORA_ARDUPILOT_SITL" in p.stderr, p.stderr
    # Without the variable and without the two places: the error names the three ways.
    fake_root = tmp_path / "clone"
    (fake_root / "scripts").mkdir(parents=True)
    script = fake_root / "scripts" / "ardupilot-sitl"
    script.write_text((ROOT / "scripts" / "ardupilot-sitl").read_text())
    script.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k != "REMORA_ARDUPILOT_SITL"}
    p = subprocess.run([str(script)], capture_output=True, text=True, env=env)
    assert p.returncode == 1, p.stdout
    for way in ("REMORA_ARDUPILOT_SITL", "shared/ardupilot/arducopter", "--build"):
        assert way in p.stderr, p.stderr


def test_bad_autopilot_choices_are_refused_with_the_key(tmp_path):
    remora = release_binary("remora")
    p = subprocess.run([remora, "sitl", "--autopilot", "px5", "--scenario",
                        str(SCENARIOS / "ship-025.toml")], capture_output=True, text=True)
    assert p.returncode != 0 and "--autopilot" in p.stderr and "ardupilot" in p.stderr, p.stderr
    line = (ROOT / "scenarios" / "paper-line-040-vision.toml").read_text()
    scenario = tmp_path / "line.toml"
    scenario.write_text(line)
    p = subprocess.run([remora, "sitl", "--autopilot", "ardupilot", "--scenario", str(scenario),
                        "--run-dir", str(tmp_path / "run")], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode != 0 and "carrier.trajectory" in p.stderr, p.stderr
    assert not (tmp_path / "run" / "arducopter.log").exists(), "ArduPilot started anyway"


def test_the_world_binary_answers_help_version_and_refuses_bad_input():
    world = release_binary("remora-ardupilot-world")
    for flag in ("--help", "-h"):
        p = subprocess.run([world, flag], capture_output=True, text=True, timeout=30)
        assert p.returncode == 0 and "usage" in p.stdout and "--config" in p.stdout, p.stdout
    p = subprocess.run([world, "--version"], capture_output=True, text=True, timeout=30)
    assert p.returncode == 0 and p.stdout.startswith("remora-ardupilot-world "), p.stdout
    p = subprocess.run([world, "--no-such-option"], capture_output=True, text=True, timeout=30)
    assert p.returncode != 0 and p.stdout == "" and "no-such-option" in p.stderr, p.stderr
    scenario = str(SCENARIOS / "ship-025.toml")
    for args, key in ((["--scenario", scenario, "--link", "udpin:127.0.0.1:0"], "--home"),
                      (["--scenario", scenario, "--link", "udpin:127.0.0.1:0", "--home", "95,0,0"],
                       "--home"),
                      (["--link", "udpin:127.0.0.1:0", "--home", "-35,149,584"], "--scenario")):
        p = subprocess.run([world, *args], capture_output=True, text=True, timeout=30)
        assert p.returncode != 0 and key in p.stderr, (args, p.stderr)


def assert_landed_by_ardupilot(f):
    r, link, ap = f.report, f.link, f.report["ardupilot"]
    assert f.outcome == "landed", f.describe()
    assert r["touchdown_offset_m"]["max"] < ap["deck_radius_m"], f.describe()
    # ArduPilot disarmed itself: remora asked for GUIDED then LAND, never for a disarm.
    assert link["disarms_sent"] == 0, f.describe()
    assert link["mode_requests"][-1] == "LAND", f.describe()
    assert link["ardupilot_modes"][-1] == ["disarmed", "LAND"], f.describe()
    assert ap["disarmed"], f.describe()
    # remora was in control, streaming, with no gap near GUID_TIMEOUT (3 s) on the wire.
    assert link["setpoints_in_control"] > 100, f.describe()
    assert 0.0 < link["setpoint_gap_max_s"] <= 0.5, f.describe()
    assert link["n_violations"] == 0, f.describe()


@pytest.mark.parametrize("name", ["ship-025", "ship-050"])
def test_lands_on_ardupilots_ship(tmp_path, name):
    with SocketWatch() as watch:
        f = fly(tmp_path, SCENARIOS / f"{name}.toml")
    print(f"{name}: {f.describe()}")
    assert_landed_by_ardupilot(f)
    # Every socket of ArduPilot and remora is on loopback, ArduPilot's RC input (bound to
    # 0.0.0.0:5501 in its source) included: remora runs it with the loopback-bind shim.
    assert any(s[2] == "arducopter" for s in watch.sockets), watch.sockets
    assert watch.public() == [], watch.public()


def test_a_one_second_marker_loss_still_lands(tmp_path):
    scenario = scenario_with(tmp_path, "ship-025",
                             '[[faults]]\nkind = "marker_loss"\nat_s = 3.0\nduration_s = 1.0\n')
    f = fly(tmp_path, scenario)
    print(f"marker loss 1 s: {f.describe()}")
    assert_landed_by_ardupilot(f)
    assert f.report["sitl"]["holds"] >= 1, f.describe()


def test_a_kill_of_control_mid_approach_lands_or_holds_never_crashes(tmp_path):
    scenario = scenario_with(tmp_path, "ship-025",
                             '[[faults]]\nkind = "kill"\nprocess = "control"\nat_s = 3.0\n')
    f = fly(tmp_path, scenario)
    print(f"kill control: {f.describe()}")
    assert f.outcome in ("landed", "aborted"), f.describe()
    assert any("fault kill control" in e for e in f.report["sitl"]["events"]), f.describe()
    if f.outcome == "landed":
        assert_landed_by_ardupilot(f)
    else:
        # Aborted: handed back to ArduPilot's own hold (BRAKE), still armed and flying.
        assert f.link["ardupilot_modes"][-1] == ["armed", "BRAKE"], f.describe()
    assert f.link["n_violations"] == 0, f.describe()
