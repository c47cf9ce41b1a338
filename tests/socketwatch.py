"""Which sockets a flight binds: `ss` sampled while it runs, so a test can check that every
server remora or ArduPilot starts listens on loopback only (the user binds other addresses
explicitly)."""

import subprocess
import threading


class SocketWatch:
    """Samples `ss` every `period_s` while a flight runs: every UDP and TCP socket that a
    process named arducopter or remora-* has bound, as (protocol flag, local address, process
    name, pid)."""

    def __init__(self, period_s: float = 1.0):
        self.sockets = set()
        self._period_s = period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=10)

    def _run(self):
        while not self._stop.wait(self._period_s):
            for args in (["ss", "-lnupH"], ["ss", "-lntpH"]):
                out = subprocess.run(args, capture_output=True, text=True).stdout
                for line in out.splitlines():
                    if "arducopter" in line or "remora" in line:
                        fields = line.split()
                        users = fields[-1]
                        pid = int(users.split("pid=")[1].split(",")[0])
                        self.sockets.add((args[1], fields[3], users.split('"')[1], pid))

    def of(self, pids):
        """The sockets of these processes (a flight's, from its report: other flights on the
        machine are not this test's)."""
        return sorted(s for s in self.sockets if s[3] in set(pids))

    def public(self, pids=None):
        """The sockets bound to anything but 127.0.0.1 (of `pids` only, if given)."""
        chosen = self.sockets if pids is None else self.of(pids)
        return sorted(s for s in chosen if not s[1].startswith("127.0.0.1:"))
