"""Convenience: the simulated tracker's end of the process-data link on Zenoh."""

from __future__ import annotations

import zenoh

from gateway.transport.keys import tracker_pdo_keys
from gateway.transport.zenoh_link import ZenohFrameTransport


def sim_tracker_transport(
    session: zenoh.Session,
    key_prefix: str = "cell",
    tracker_id: str | int = "1",
    *,
    congestion_control: zenoh.CongestionControl = zenoh.CongestionControl.DROP,
) -> ZenohFrameTransport:
    """Slave end: publishes 88-byte frames on ``.../pdo/in``, receives requests on ``.../pdo/out``.

    The cyclic stream uses DROP by default: a frame that is late is worth nothing (the next
    cycle carries the current state), and a slow consumer must not stall the bus cycle. The
    master's requests use BLOCK (see gateway.tracker).
    """
    tx, rx = tracker_pdo_keys(key_prefix, tracker_id).slave()
    return ZenohFrameTransport(session, tx, rx, congestion_control=congestion_control)
