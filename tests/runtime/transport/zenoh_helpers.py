"""Two real Zenoh sessions on loopback: one listens, one connects, multicast scouting off."""

from __future__ import annotations

import zenoh

from runtime.clock import Clock
from runtime.zenoh_session import ZenohEndpoints, loopback, open_session
from tests.conftest import free_tcp_port


def session_pair() -> tuple[zenoh.Session, zenoh.Session]:
    """(listening session, connected session) on a fresh loopback port."""
    port = free_tcp_port()
    a = open_session(ZenohEndpoints(listen=(loopback(port),)))
    b = open_session(ZenohEndpoints(connect=(loopback(port),)))
    clock = Clock()
    deadline = clock.now() + 5.0  # setup only: wait until the peers see each other
    while not list(b.info.peers_zid()) and clock.now() < deadline:
        clock.sleep_sync(0.005)
    return a, b
