"""Paths the vision tests need (a module of its own: `conftest` is a name every suite uses)."""

import os

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))


def echo_binary():
    """The Rust subscriber of the cross-language test (built by scripts/bootstrap)."""
    for profile in ("release", "debug"):
        p = os.path.join(ROOT, "target", profile, "remora-marker-echo")
        if os.path.exists(p):
            return p
    pytest.fail("target/release/remora-marker-echo missing: run scripts/bootstrap "
                "(or cargo build --release -p remora-pyext)")
