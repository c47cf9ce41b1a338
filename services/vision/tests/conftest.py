import uuid

import pytest


@pytest.fixture
def namespace():
    """A namespace of its own per test (iceoryx2 services never collide)."""
    return "t" + uuid.uuid4().hex[:12]
