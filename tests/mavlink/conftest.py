"""Fixtures of both MAVLink suites: a watchdog per test, a free UDP port per test. The helpers
they share are in mavlink_peer.py."""

import signal

import pytest

from mavlink_peer import WATCHDOG_S, free_udp_port


@pytest.fixture(autouse=True)
def watchdog():
    def expired(_sig, _frame):
        raise TimeoutError(f"test exceeded its {WATCHDOG_S} s watchdog")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(WATCHDOG_S)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


@pytest.fixture
def port():
    return free_udp_port()
