"""The vision process speaks systemd's notify protocol: READY=1 once its ports are open, then
WATCHDOG=1 from its loop while it turns (also with no camera frame at all), as its Type=notify +
WatchdogSec= unit expects; nothing is sent outside systemd."""

import os
import signal
import socket
import subprocess
import sys

from remora_vision import sd_notify

WATCHDOG_S = 60  # guards against a hang only


def test_pings_are_rate_limited_to_half_the_period(tmp_path, monkeypatch):
    path = str(tmp_path / "notify")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(path)
    server.settimeout(5)
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    monkeypatch.setenv("WATCHDOG_USEC", "2000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    now = [0.0]
    wd = sd_notify.Watchdog(clock=lambda: now[0])
    assert wd.half_period_s == 1.0
    wd.kick()
    now[0] = 0.5
    wd.kick()  # within half a period: not sent
    now[0] = 1.0
    wd.kick()
    assert [server.recv(64), server.recv(64)] == [b"WATCHDOG=1", b"WATCHDOG=1"]
    server.setblocking(False)
    try:
        extra = server.recv(64)
    except BlockingIOError:
        extra = None
    assert extra is None
    monkeypatch.setenv("WATCHDOG_PID", "1")  # another process's watchdog
    assert sd_notify.Watchdog().half_period_s is None
    monkeypatch.delenv("NOTIFY_SOCKET")
    assert not sd_notify.notify("READY=1")


def test_the_vision_process_reports_ready_then_liveness(tmp_path, namespace):
    path = str(tmp_path / "notify")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(path)
    server.settimeout(WATCHDOG_S)
    env = dict(os.environ, NOTIFY_SOCKET=path, WATCHDOG_USEC="400000")
    env.pop("WATCHDOG_PID", None)
    proc = subprocess.Popen([sys.executable, "-m", "remora_vision", "--namespace", namespace, "--source", "shm"],
                            env=env, stderr=subprocess.PIPE, text=True)
    try:
        got = [server.recv(64) for _ in range(3)]
        assert got == [b"READY=1", b"WATCHDOG=1", b"WATCHDOG=1"], got
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=WATCHDOG_S)
    assert proc.returncode == 0, err
