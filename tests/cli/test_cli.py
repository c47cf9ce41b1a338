"""The command-line conventions of every binary: `--help`/`-h` prints the usage on stdout and
exits 0, `--version` prints `<name> <version>`, a bad option is an error on stderr with a
non-zero exit and nothing on stdout. The list of binaries is the process graph's (`remora graph
--json`: every Rust binary and Python module of the vehicle and SITL graphs), plus `remora` and
each of its subcommands, plus the test helpers. Binaries come from target/release (built by
scripts/bootstrap before pytest); Python modules run with this interpreter (the project's
.venv)."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RELEASE = ROOT / "target" / "release"
SUBCOMMANDS = ["sim", "sitl", "report", "check-config", "graph", "deploy-files"]
TEST_HELPERS = ["remora-mavlink-bridge-test", "remora-mavlink-feed", "remora-marker-echo"]
WATCHDOG_S = 120  # guards against a hang only


def release_binary(name):
    path = RELEASE / name
    assert path.exists(), f"{path} missing: run scripts/bootstrap (cargo build --release --workspace --bins)"
    return str(path)


def graph():
    out = subprocess.run([release_binary("remora"), "graph", "--json"], capture_output=True, text=True,
                         check=True, timeout=WATCHDOG_S)
    return json.loads(out.stdout)


def graph_commands():
    """argv prefix and name of every process binary of the graph, each once."""
    seen = {}
    g = graph()
    for p in g["vehicle"] + g.get("vehicle_optional", []) + g["sitl"] + g["sitl_render"]:
        if p["runtime"] == "rust":
            seen[p["binary"]] = [release_binary(p["binary"])]
        else:
            seen[p["binary"]] = [sys.executable, "-m", p["binary"]]
    return seen


def run(argv):
    return subprocess.run(argv, capture_output=True, text=True, timeout=WATCHDOG_S, cwd=ROOT)


def test_the_graph_lists_every_kind_of_process():
    names = set(graph_commands())
    # a Rust service, the Python vision process and the Python SITL camera are all covered
    assert {"remora-control", "remora-supervisor", "remora_vision", "remora_vision.render"} <= names, names


@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_every_graph_binary_answers_help(flag):
    for name, argv in graph_commands().items():
        r = run([*argv, flag])
        assert r.returncode == 0, (name, r.stderr)
        assert "usage" in r.stdout.lower() and "--config" in r.stdout, (name, r.stdout)


def test_every_graph_binary_answers_version_and_refuses_a_bad_option():
    for name, argv in graph_commands().items():
        r = run([*argv, "--version"])
        assert r.returncode == 0 and re.fullmatch(rf"{re.escape(name)} \d+\.\d+\.\d+\S*", r.stdout.strip()), (name, r.stdout, r.stderr)
        r = run([*argv, "--no-such-option"])
        assert r.returncode != 0 and r.stdout == "", (name, r.returncode, r.stdout)
        assert "no-such-option" in r.stderr, (name, r.stderr)


def test_remora_and_each_subcommand_answer_help():
    remora = release_binary("remora")
    for flag in ("--help", "-h"):
        r = run([remora, flag])
        assert r.returncode == 0, r.stderr
        for sub in SUBCOMMANDS:
            assert f"remora {sub}" in r.stdout, (sub, r.stdout)
    for sub in SUBCOMMANDS:
        for flag in ("--help", "-h"):
            r = run([remora, sub, flag])
            assert r.returncode == 0 and f"remora {sub}" in r.stdout, (sub, flag, r.stdout, r.stderr)
        r = run([remora, sub, "--no-such-option"])
        assert r.returncode == 2 and r.stdout == "" and "no-such-option" in r.stderr, (sub, r.returncode, r.stderr)
    r = run([remora, "--version"])
    assert r.returncode == 0 and r.stdout.startswith("remora "), r.stdout
    for argv in ([remora], [remora, "no-such-command"]):
        r = run(argv)
        assert r.returncode == 2 and r.stdout == "" and "usage" in r.stderr, (argv, r.stderr)


def test_the_test_helpers_answer_help_and_version():
    for name in TEST_HELPERS:
        binary = release_binary(name)
        r = run([binary, "--help"])
        assert r.returncode == 0 and "usage" in r.stdout, (name, r.stdout, r.stderr)
        r = run([binary, "--version"])
        assert r.returncode == 0 and r.stdout.startswith(f"{name} "), (name, r.stdout)
        r = run([binary, "--no-such-option"])
        assert r.returncode != 0 and r.stdout == "", (name, r.stdout)


@pytest.mark.parametrize("case", ["namespace", "config", "scenario"])
def test_sitl_with_ardupilot_checks_the_configuration_before_starting_anything(tmp_path, case):
    """`remora sitl --autopilot ardupilot` refuses a bad effective configuration before it looks
    for or starts ArduCopter (its takeoff alone takes about 50 s) and before it creates the run
    folder. The ArduCopter binary is a tripwire: a script that leaves a file when it runs."""
    tripwire = tmp_path / "arducopter"
    tripwire.write_text('#!/bin/sh\ntouch "$0.ran"\n')
    tripwire.chmod(0o755)
    scenario = ROOT / "scenarios" / "ardupilot" / "ship-025.toml"
    run_dir = tmp_path / "run"
    argv = [release_binary("remora"), "sitl", "--autopilot", "ardupilot", "--run-dir", str(run_dir)]
    if case == "namespace":
        argv += ["--scenario", str(scenario), "--namespace", "Bad NS"]
        key = "vehicle.namespace"
    elif case == "config":
        config = tmp_path / "bad.toml"
        config.write_text("[viewer]\nimage_rate_hz = 99.0\n")
        argv += ["--scenario", str(scenario), "--config", str(config)]
        key = "viewer.image_rate_hz"
    else:
        text = scenario.read_text()
        assert "position = [-1.0, 0.0, 1.5]" in text
        low = tmp_path / "low.toml"
        low.write_text(text.replace("position = [-1.0, 0.0, 1.5]", "position = [-1.0, 0.0, 0.2]"))
        argv += ["--scenario", str(low)]
        key = "follower.position"
    r = subprocess.run(argv, capture_output=True, text=True, timeout=WATCHDOG_S, cwd=ROOT,
                       env={**os.environ, "REMORA_ARDUPILOT_SITL": str(tripwire)})
    assert r.returncode != 0 and r.stdout == "", (r.returncode, r.stdout, r.stderr)
    assert key in r.stderr, r.stderr
    assert not (tmp_path / "arducopter.ran").exists(), "ArduCopter was started"
    assert not run_dir.exists(), "the run folder was created"
