"""The systemd units against systemd itself (systemd-analyze) and against the process graph.

systemd-analyze runs here without a running systemd: `verify --root=TREE --man=no` loads the
units from the installed tree (completed with systemd's own units and the board's python3) and
checks every key, dependency and ExecStart path; it exits 0 even on an unknown key or a bad
value (it only warns), so any output fails the test too. `security --offline=yes` scores the
sandbox (0 = locked down, 10 = exposed)."""

import json
import subprocess
from pathlib import Path

from deploylib import DEPLOY, ROOT, UNITS, one, parse_unit, verify_root, words

RUST_BIN = "/opt/remora/current/bin/"
VENV_PYTHON = "/opt/remora/current/venv/bin/python"
CONFIG = "/etc/remora/remora.toml"
# The sandbox's exposure (systemd-analyze security, x10): every unit scores 3.7-3.8 today.
MAX_EXPOSURE = 45


def unit_files():
    return sorted(UNITS.glob("remora-*.service"))


def vehicle(graph):
    """Every process with a unit: the target's and the optional ones (the viewer)."""
    return {p["name"]: p for p in graph["vehicle"] + graph.get("vehicle_optional", [])}


def test_systemd_analyze_verify_passes_on_every_installed_unit(installed, tmp_path_factory):
    root = verify_root(installed, tmp_path_factory)
    unitdir = root / "etc/systemd/system"
    files = sorted(unitdir.glob("remora-*.service")) + [unitdir / "remora.target"]
    assert len(files) == len(unit_files()) + 1
    proc = subprocess.run(
        ["systemd-analyze", "verify", f"--root={root}", "--man=no", *map(str, files)],
        capture_output=True, text=True,
    )
    output = (proc.stdout + proc.stderr).strip()
    assert proc.returncode == 0 and output == "", output
    # the real-time drop-ins are part of what was verified
    assert (unitdir / "remora-control.service.d/50-realtime.conf").exists()


def test_systemd_analyze_catches_a_bad_unit(installed, tmp_path_factory):
    """The check above would see a mistake: a unit with an unknown key and a bad Type."""
    root = verify_root(installed, tmp_path_factory)
    bad = root / "etc/systemd/system/remora-bad.service"
    text = (UNITS / "remora-control.service").read_text()
    bad.write_text(text.replace("Type=notify", "Type=bogus\nRestartFoo=1"))
    proc = subprocess.run(["systemd-analyze", "verify", f"--root={root}", "--man=no", str(bad)],
                          capture_output=True, text=True)
    output = proc.stdout + proc.stderr
    assert "RestartFoo" in output and "bogus" in output


def test_every_unit_is_sandboxed(installed, tmp_path_factory):
    root = verify_root(installed, tmp_path_factory)
    for f in sorted((root / "etc/systemd/system").glob("remora-*.service")):
        proc = subprocess.run(
            ["systemd-analyze", "security", "--offline=yes", f"--root={root}",
             f"--threshold={MAX_EXPOSURE}", "--json=short", str(f)],
            capture_output=True, text=True,
        )
        assert proc.returncode == 0, f"{f.name}: exposure above {MAX_EXPOSURE / 10}\n{proc.stderr}"
        json.loads(proc.stdout)


def test_one_unit_per_vehicle_process_and_the_target_wants_them_all(graph):
    names = set(vehicle(graph))
    assert {f.name for f in unit_files()} == {f"remora-{n}.service" for n in names}
    target = parse_unit(UNITS / "remora.target")
    wanted = {p["name"] for p in graph["vehicle"]}
    assert set(words(target, "Unit", "Wants")) == {f"remora-{n}.service" for n in wanted}
    assert "viewer" in names - wanted  # installed, not enabled
    assert one(target, "Install", "WantedBy") == "multi-user.target"


def test_dependencies_match_the_graph_without_restart_propagation(graph):
    procs = vehicle(graph)
    for name, p in procs.items():
        unit = parse_unit(UNITS / f"remora-{name}.service")
        # the graph's `after` among the vehicle's processes (sim is SITL only)
        expected = {f"remora-{d}.service" for d in p["after"] if d in procs}
        after = {w for w in words(unit, "Unit", "After") if w.startswith("remora-")}
        wants = {w for w in words(unit, "Unit", "Wants") if w.startswith("remora-")}
        assert after == expected, f"{name}: After= {after} != graph {expected}"
        assert wants == expected, f"{name}: Wants= {wants} != graph {expected}"
        # a restart of one unit never restarts or stops another: no hard dependencies
        for key in ("Requires", "BindsTo", "Requisite", "PropagatesReloadTo", "PartOf"):
            others = [w for w in words(unit, "Unit", key) if w != "remora.target"]
            assert others == [], f"{name}: {key}= {others} would propagate restarts"
        # ... but the whole stack restarts with the target
        assert words(unit, "Unit", "PartOf") == ["remora.target"]


def test_exec_start_runs_the_graphs_binary_with_the_shipped_config(graph):
    for name, p in vehicle(graph).items():
        unit = parse_unit(UNITS / f"remora-{name}.service")
        argv = one(unit, "Service", "ExecStart").split()
        if p["runtime"] == "rust":
            assert argv[0] == RUST_BIN + p["binary"], name
            rest = argv[1:]
        else:
            assert argv[:3] == [VENV_PYTHON, "-m", p["binary"]], name
            rest = argv[3:]
        assert rest == ["--config", CONFIG], name


def rust_main_sources() -> dict:
    """Binary name -> its main source file (cargo metadata)."""
    out = subprocess.run(["cargo", "metadata", "--no-deps", "--format-version", "1"],
                         cwd=ROOT, check=True, capture_output=True, text=True)
    return {t["name"]: Path(t["src_path"])
            for pkg in json.loads(out.stdout)["packages"] for t in pkg["targets"]
            if "bin" in t["kind"]}


def test_type_notify_and_watchdog_where_the_graph_says_and_the_process_reports_them(graph):
    """Every unit is Type=notify; WatchdogSec= is the graph's watchdog_s, and the process's main
    source both notifies readiness and pings the watchdog from its loop."""
    sources = rust_main_sources()
    for name, p in vehicle(graph).items():
        unit = parse_unit(UNITS / f"remora-{name}.service")
        if p["runtime"] == "rust":
            src = sources[p["binary"]].read_text()
            ready, kicks = "sd_notify::ready()" in src, "watchdog.kick()" in src
        else:
            src = (ROOT / "services/vision" / p["binary"] / "service.py").read_text()
            ready, kicks = 'sd_notify.notify("READY=1")' in src, "alive=watchdog.kick" in src
        assert one(unit, "Service", "Type") == "notify" and ready, name
        assert one(unit, "Service", "NotifyAccess") == "main", name
        watchdog = one(unit, "Service", "WatchdogSec")
        if p["watchdog_s"] > 0:
            assert kicks and float(watchdog) == p["watchdog_s"], (name, watchdog)
        else:
            assert watchdog is None, name


def test_restart_policy_and_start_limits():
    for f in unit_files():
        unit = parse_unit(f)
        assert one(unit, "Service", "Restart") in ("always", "on-failure"), f.name
        assert float(one(unit, "Service", "RestartSec")) > 0, f.name
        assert int(one(unit, "Unit", "StartLimitBurst")) >= 3, f.name
        assert int(one(unit, "Unit", "StartLimitIntervalSec")) > 0, f.name


def test_every_unit_shares_the_iceoryx2_directories_and_is_hardened():
    for f in unit_files():
        unit = parse_unit(f)
        s = unit["Service"]
        assert one(unit, "Service", "User") == "remora", f.name
        assert one(unit, "Service", "NoNewPrivileges") == "yes", f.name
        assert one(unit, "Service", "ProtectSystem") == "strict", f.name
        assert one(unit, "Service", "ProtectHome") == "yes", f.name
        assert s.get("CapabilityBoundingSet") == [""], f.name
        # iceoryx2: the same /tmp/iceoryx2 and /dev/shm for every unit, writable
        assert one(unit, "Service", "PrivateTmp") == "no", f.name
        assert {"/tmp/iceoryx2", "/dev/shm"} <= set(words(unit, "Service", "ReadWritePaths")), f.name
        for key in ("PrivateDevices", "PrivateIPC", "RemoveIPC", "PrivateUsers",
                    "TemporaryFileSystem", "InaccessiblePaths"):
            assert one(unit, "Service", key) in (None, "no"), f"{f.name}: {key}"
    tmpfiles = (DEPLOY / "tmpfiles.d/remora.conf").read_text().split("\n")
    assert any(line.split()[:2] == ["d", "/tmp/iceoryx2"] for line in tmpfiles if line.strip())


def test_device_groups_and_flight_logs():
    mavlink = parse_unit(UNITS / "remora-mavlink.service")
    vision = parse_unit(UNITS / "remora-vision.service")
    recorder = parse_unit(UNITS / "remora-recorder.service")
    assert "dialout" in words(mavlink, "Service", "SupplementaryGroups")
    assert "video" in words(vision, "Service", "SupplementaryGroups")
    assert "remora/flights" in words(recorder, "Service", "StateDirectory")
    config = (DEPLOY / "remora.toml").read_text()
    assert 'directory = "/var/lib/remora/flights"' in config


def test_realtime_drop_ins_match_the_graphs_priorities(graph):
    wanted = {n: p["realtime_priority"] for n, p in vehicle(graph).items() if p["realtime_priority"]}
    assert {"mavlink", "control"} <= set(wanted)
    have = {d.name.removeprefix("remora-").removesuffix(".service.d") for d in (UNITS / "realtime").iterdir()}
    assert have == set(wanted)
    for name, prio in wanted.items():
        conf = parse_unit(UNITS / f"realtime/remora-{name}.service.d/50-realtime.conf")
        assert one(conf, "Service", "CPUSchedulingPolicy") == "fifo"
        assert int(one(conf, "Service", "CPUSchedulingPriority")) == prio, name
        # a reset on fork would drop the priority of every thread the process starts
        assert one(conf, "Service", "CPUSchedulingResetOnFork") == "no", name
    install = (DEPLOY / "install.sh").read_text()
    line = next(ln for ln in install.splitlines() if ln.startswith("realtime_units="))
    assert set(line.split("=(")[1].rstrip(")").split()) == {f"remora-{n}" for n in wanted}
    for f in unit_files():  # RestrictRealtime=yes would forbid the drop-ins' policy
        assert one(parse_unit(f), "Service", "RestrictRealtime") in (None, "no"), f.name
