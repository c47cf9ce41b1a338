"""systemd readiness and liveness (sd_notify(3)) for the vision process, spoken directly: one
datagram to the unix socket named by $NOTIFY_SOCKET (a path, or "@name" for the abstract
namespace), as remora_bus::sd_notify does for the Rust services. Outside systemd (no
$NOTIFY_SOCKET) every call is a no-op; a socket error is never fatal."""

import os
import socket
import time


def notify(state: str) -> bool:
    """Sends one notification ("READY=1", "WATCHDOG=1", "STOPPING=1"); whether it was sent."""
    path = os.environ.get("NOTIFY_SOCKET")
    if not path:
        return False
    address = "\0" + path[1:] if path.startswith("@") else path
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
            s.sendto(state.encode(), address)
        return True
    except OSError:
        return False


def watchdog_period_s():
    """The watchdog period systemd asks for ($WATCHDOG_USEC, for this process if $WATCHDOG_PID
    is set), s, or None."""
    pid = os.environ.get("WATCHDOG_PID")
    if pid is not None and pid != str(os.getpid()):
        return None
    try:
        usec = int(os.environ.get("WATCHDOG_USEC", ""))
    except ValueError:
        return None
    return usec * 1e-6 if usec > 0 else None


class Watchdog:
    """Liveness for WatchdogSec=: kick() from the loop, which sends WATCHDOG=1 at most every half
    period. A loop that stops turning stops the pings, and systemd restarts the unit."""

    def __init__(self, clock=time.monotonic):
        period = watchdog_period_s()
        self.half_period_s = None if period is None else period / 2
        self._clock = clock
        self._last = None

    def kick(self) -> None:
        if self.half_period_s is None:
            return
        now = self._clock()
        if self._last is None or now - self._last >= self.half_period_s:
            notify("WATCHDOG=1")
            self._last = now
