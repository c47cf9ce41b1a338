import os
import sys
import uuid

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))


@pytest.fixture
def namespace():
    """A namespace of its own per test (iceoryx2 services never collide)."""
    return "t" + uuid.uuid4().hex[:12]


def echo_binary():
    for profile in ("release", "debug"):
        p = os.path.join(ROOT, "target", profile, "remora-marker-echo")
        if os.path.exists(p):
            return p
    pytest.skip("target/*/remora-marker-echo not built (cargo build --release -p remora-pyext)")
