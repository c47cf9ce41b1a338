"""Bad input refused at the edge, with the key and the allowed range named: configuration
files (`remora check-config`, and the `[config]` overrides of a scenario), scenario files and
their `[[faults]]` (`remora sitl` and `remora sim` refuse them before anything starts), and a
signing key file readable by others (the flight does not start).

The other classes of bad input are flown in test_fault_flights.py (garbage and NaN on the link,
unsigned and wrongly signed frames, a stalled camera) and fuzzed in
services/mavlink/tests/fuzz_parser.rs (the MAVLink receive path).
"""

import json
import subprocess

import pytest

import faultlib


def remora(*args, timeout=60):
    return subprocess.run([faultlib.release_binary("remora"), *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=faultlib.ROOT)


@pytest.mark.parametrize("text,expected", [
    ("[supervisor]\nrate_hz = 500.0\n", ["supervisor.rate_hz: must be in [1, 200] (got 500)"]),
    ("[supervisor]\nmarker_hold_s = 4.0\n",
     ["supervisor.marker_hold_s: must be < supervisor.marker_abort_s = 3 (got 4)"]),
    ("[guidance]\nk3 = nan\n", ["guidance.k3: must be a finite number > 0 (got NaN)"]),
    ("[supervisor]\nmarker_hold = 1.0\n", ["supervisor.marker_hold: unknown field", "marker_hold_s"]),
    ("[mavlink]\nmax_body_rate_rad_s = \"fast\"\n", ["mavlink.max_body_rate_rad_s"]),
    # every invalid value is reported, not only the first
    ("[supervisor]\nrate_hz = 0.0\nsafe_height_m = -1.0\n[inputs]\nmarker_max_age_s = 100.0\n",
     ["supervisor.rate_hz", "supervisor.safe_height_m", "inputs.marker_max_age_s: must be in"]),
])
def test_config_errors_name_the_key_and_the_allowed_range(tmp_path, text, expected):
    path = tmp_path / "remora.toml"
    path.write_text(text)
    p = remora("check-config", path)
    assert p.returncode == 2, p
    for e in expected:
        assert e in p.stderr, p.stderr


def fault_processes():
    """The processes a fault may name: the flight processes of the SITL graph, in its order."""
    g = json.loads(remora("graph", "--json").stdout)
    return [p["name"] for p in g["sitl_render"] if p["role"] == "Flight"]


BAD_FAULTS = [
    (("kill", -1.0, "navigator", None),
     ["faults[0].at_s: must be a finite number >= 0 (got -1)",
      "faults[0].process: must be one of "
      + "[" + ", ".join(f'"{n}"' for n in fault_processes()) + "]" + ' (got "navigator")']),
    (("marker_loss", 2.0, None, None), ["faults[0].duration_s: is required for this kind of fault"]),
    (("stall", 1.0, "control", -0.5), ["faults[0].duration_s: must be a finite number > 0 (got -0.5)"]),
    (("link_loss", 1.0, "sim", 1.0), ['faults[0].process: is only allowed for kind = "kill" or "stall"']),
    (("kill", 1.0, None, None), ["faults[0].process: is required for this kind of fault"]),
]


@pytest.mark.parametrize("command", ["sitl", "sim"])
@pytest.mark.parametrize("fault,expected", BAD_FAULTS)
def test_scenario_fault_errors_name_the_key_and_what_is_allowed(tmp_path, command, fault, expected):
    path = tmp_path / "bad.toml"
    path.write_text(faultlib.scenario_text("bad", [fault]))
    p = remora(command, "--scenario", path, "--json")
    assert p.returncode == 2 and p.stdout == "", p
    for e in expected:
        assert e in p.stderr, p.stderr


def test_an_unknown_fault_kind_lists_the_kinds(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(faultlib.scenario_text("bad", [("kill", 1.0, "control", None)])
                    .replace('kind = "kill"', 'kind = "explode"'))
    p = remora("sitl", "--scenario", path, "--json")
    assert p.returncode == 2
    assert ("faults[0].kind: unknown variant `explode`, expected one of `kill`, `marker_loss`, "
            "`stall`, `link_loss`") in p.stderr, p.stderr


def test_scenario_config_overrides_are_validated_with_the_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(faultlib.scenario_text("bad", extra="\n[config.supervisor]\nmarker_abort_s = 0.1\n"))
    p = remora("sitl", "--scenario", path, "--json")
    assert p.returncode == 2
    assert "supervisor.marker_hold_s: must be < supervisor.marker_abort_s = 0.1" in p.stderr, p.stderr


def test_a_signing_key_readable_by_others_refuses_the_flight(tmp_path):
    key_file = tmp_path / "link.key"
    key_file.write_bytes(bytes(32))
    key_file.chmod(0o644)
    path = tmp_path / "signed.toml"
    path.write_text(faultlib.scenario_text(
        "signed", extra=f'\n[config.mavlink.signing]\nkey_file = "{key_file}"\nrequire = true\n'))
    run_dir = tmp_path / "run"
    p = remora("sitl", "--scenario", path, "--json", "--run-dir", run_dir,
               "--namespace", "f-badkey", timeout=120)
    assert p.returncode == 2 and p.stdout == "", p
    assert "exited during startup" in p.stderr, p.stderr
    logs = "".join(f.read_text() for f in run_dir.glob("*.log"))
    assert "is accessible by group or others (mode 0644)" in logs and "chmod 600" in logs, logs
