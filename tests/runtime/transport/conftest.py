"""A pair of real Zenoh sessions shared by a test module."""

from __future__ import annotations

import pytest

from tests.runtime.transport.zenoh_helpers import session_pair


@pytest.fixture(scope="module")
def zenoh_pair():
    a, b = session_pair()
    yield a, b
    b.close()
    a.close()
