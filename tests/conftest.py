"""Fixtures shared by the whole suite."""

from __future__ import annotations

import socket

import pytest

from runtime.clock import ScaledClock


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picked it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def tcp_port() -> int:
    """A free loopback TCP port."""
    return free_tcp_port()


@pytest.fixture
def fast_clock() -> ScaledClock:
    """Cell time running 50x faster than the wall clock."""
    return ScaledClock(50.0)
