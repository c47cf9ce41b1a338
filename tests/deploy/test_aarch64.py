"""Smoke test of the aarch64 bundle under qemu-aarch64 (functional only: nothing here measures
or asserts time; the waits are watchdogs against a hang).

- every binary is an aarch64 ELF, prints its version and validates the shipped config;
- two aarch64 processes exchange samples over iceoryx2: remora-supervisor publishes its
  command stream (it needs no input to do so), remora-recorder records it;
- the same pair again, each process in its own sandbox built the way the units' hardening
  builds it (ProtectSystem=strict: every mount read-only but ReadWritePaths=/tmp/iceoryx2
  /dev/shm and the log folder; capability bounding set empty; no_new_privs): iceoryx2 needs
  nothing else, and two units see the same /tmp/iceoryx2 and /dev/shm."""

import os
import re
import signal
import subprocess
import threading
import time
import uuid

import pytest

from deploylib import VERSION

QEMU = ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"]
# the bundle's binary beyond the graph's vehicle processes (the bundle holds nothing else:
# tests/deploy/test_install.py)
SERVICES_BEYOND_GRAPH = {"remora"}
WATCHDOG_S = 300  # emulated start-up of a process is slow; this only guards against a hang


def qemu(bundle, name, *args, **kw):
    return subprocess.run([*QEMU, bundle / "bin" / name, *args], capture_output=True, text=True,
                          timeout=WATCHDOG_S, **kw)


def binaries(bundle):
    return sorted(p.name for p in (bundle / "bin").iterdir())


def test_every_binary_is_aarch64(bundle):
    names = binaries(bundle)
    for required in ("remora", "remora-recorder", "remora-mavlink", "remora-estimator",
                     "remora-guidance", "remora-control", "remora-supervisor"):
        assert required in names
    for name in names:
        head = (bundle / "bin" / name).read_bytes()[:20]
        assert head[:4] == b"\x7fELF" and head[18:20] == (183).to_bytes(2, "little"), name


def test_each_binary_prints_its_version_and_validates_the_shipped_config(bundle, graph):
    config = bundle / "remora.toml"
    services = {p["binary"] for p in graph["vehicle"] if p["runtime"] == "rust"}
    services |= SERVICES_BEYOND_GRAPH
    assert services <= set(binaries(bundle)), services - set(binaries(bundle))
    for name in sorted(services):
        v = qemu(bundle, name, "--version")
        assert v.returncode == 0 and v.stdout.split() == [name, VERSION], (name, v.stdout, v.stderr)
        if name == "remora":
            c = qemu(bundle, name, "check-config", str(config))
            assert c.returncode == 0 and "valid" in c.stdout, c.stderr
        else:
            c = qemu(bundle, name, "--config", str(config), "--check-config")
            assert c.returncode == 0 and "configuration valid" in c.stdout, (name, c.stderr)


def sandbox(argv, writable):
    """argv run in a private mount namespace, the way systemd runs a hardened unit: every mount
    read-only except `writable`, no capabilities, no_new_privs. (The uid stays 0 here so that
    the container's /tmp/iceoryx2 stays writable; on the board it is the remora user's.)"""
    binds = " ".join(f"mount --bind {w} {w};" for w in writable)
    keep = "|".join(re.escape(w) for w in writable)
    script = f"""
set -e
mount --make-rprivate /
{binds}
awk '{{print $5}}' /proc/self/mountinfo | grep -Ev '^/(dev|proc|sys)(/|$)' | grep -Ev '^({keep})$' |
while read -r mp; do mount -o remount,bind,ro "$mp" 2>/dev/null || true; done
touch /remora-sandbox-probe 2>/dev/null && {{ echo "sandbox: / is writable" >&2; exit 97; }}
exec setpriv --no-new-privs --bounding-set=-all --inh-caps=-all -- "$@"
"""
    return ["unshare", "--mount", "sh", "-c", script, "sandbox", *map(str, argv)]


def exchange(bundle, tmp_path, wrap=lambda argv, writable: argv):
    """The supervisor publishes for 2 s; the recorder, started first, must record its samples."""
    ns = f"deploy{uuid.uuid4().hex[:8]}"
    log = tmp_path / f"{ns}.mcap"
    config = bundle / "remora.toml"
    writable = ["/tmp/iceoryx2", "/dev/shm", str(tmp_path)]
    recorder = subprocess.Popen(
        wrap([*QEMU, bundle / "bin/remora-recorder", "--config", config, "--namespace", ns,
              "--output", log], writable),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    timer = threading.Timer(WATCHDOG_S, recorder.kill)
    timer.start()
    try:
        lines = []
        for line in recorder.stderr:
            lines.append(line)
            if "ready" in line:
                break
        assert any("ready" in ln for ln in lines), "".join(lines)
        supervisor = subprocess.Popen(
            wrap([*QEMU, bundle / "bin/remora-supervisor", "--config", config, "--namespace", ns],
                 writable),
            stderr=subprocess.PIPE, text=True)
        try:
            for line in supervisor.stderr:
                if "ready" in line:
                    break
            time.sleep(2)  # let it publish (20 Hz); not a timing check
        finally:
            supervisor.send_signal(signal.SIGTERM)
            err = supervisor.communicate(timeout=WATCHDOG_S)[1]
        assert supervisor.returncode == 0, err
        recorder.send_signal(signal.SIGTERM)
        rest = recorder.stderr.read()
        assert recorder.wait() == 0, "".join(lines) + rest
    finally:
        timer.cancel()
        if recorder.poll() is None:
            recorder.kill()
    m = re.search(r"wrote (\d+) samples", rest)
    assert m, rest
    assert int(m.group(1)) > 0, rest
    assert log.exists() and log.stat().st_size > 0
    return int(m.group(1))


def test_two_aarch64_processes_exchange_samples_over_iceoryx2(bundle, tmp_path):
    exchange(bundle, tmp_path)


def can_sandbox() -> bool:
    probe = subprocess.run(["unshare", "--mount", "true"], capture_output=True)
    return os.geteuid() == 0 and probe.returncode == 0


def test_the_units_sandbox_leaves_iceoryx2_working_across_processes(bundle, tmp_path):
    # Needs root and mount namespaces (the CI container has both): asserted, not skipped.
    assert can_sandbox(), "needs root and unshare --mount to emulate the units' sandbox"
    exchange(bundle, tmp_path, wrap=sandbox)


@pytest.mark.parametrize("writable", [["/dev/shm"]])
def test_the_sandbox_is_real_iceoryx2_fails_without_tmp_iceoryx2(bundle, tmp_path, writable):
    """Control: the same recorder with /tmp/iceoryx2 read-only cannot open its ports."""
    assert can_sandbox()
    argv = sandbox([*QEMU, bundle / "bin/remora-recorder", "--config", bundle / "remora.toml",
                    "--namespace", f"deploy{uuid.uuid4().hex[:8]}", "--output",
                    tmp_path / "x.mcap"], [*writable, str(tmp_path)])
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=WATCHDOG_S)
    assert proc.returncode != 0 and "iceoryx2" in proc.stderr, proc.stderr
