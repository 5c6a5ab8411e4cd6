"""The tracker-measured tip centre for `gateway robot probe`.

Runs the simulated AT960 (`gateway.simulated_cell.world_tracker`) with the world as its target source
and the gateway's `TrackerClient`, over Zenoh, and takes a stationary measurement while the
robot stands at the touch: tip centre = T_tracker_tmac @ p_tmac_tip.
"""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator
from typing import Any

import numpy as np
import zenoh

from gateway.simulated_cell import world_tracker
from gateway.tracker import TrackerClient, TrackerLinkConfig
from gateway.tracker.client import master_transport
from protocol.transforms import apply, make_transform
from runtime.clock import Clock


class TrackerProbe:
    """A started SimTracker + TrackerClient pair measuring the world's T-Mac."""

    def __init__(self, client: TrackerClient) -> None:
        self.client = client

    async def tip_centre(self, p_tmac_tip: np.ndarray, mode: str = "standard") -> dict[str, Any]:
        """Stationary measurement -> measured T_tracker_tmac and tip centre (tracker frame, mm)."""
        m = await self.client.stationary(mode)
        if not m.valid or m.rotation is None:
            raise RuntimeError(f"tracker measurement invalid (status {m.status:#x})")
        T = make_transform(np.array(m.rotation), np.array(m.position_mm))
        return {"tip_centre": apply(T, p_tmac_tip), "T_tracker_tmac": T,
                "source": f"simulated AT960 stationary measurement ({mode}) via TrackerClient",
                "tracker_cell_time": m.cell_time}


@contextlib.asynccontextmanager
async def tracker_probe(world: Any, clock: Clock, gateway_session: zenoh.Session, sim_session: zenoh.Session,
                        seed: int) -> AsyncIterator[TrackerProbe]:
    """Start the simulated tracker (target source: the world) and the gateway's client on Zenoh."""
    config = TrackerLinkConfig(key_prefix="cell", tracker_id="probe", offline_timeout_s=20.0, ready_timeout_s=20.0)
    sim = world_tracker(sim_session, clock, config, world, seed)
    client = TrackerClient(master_transport(gateway_session, config), clock, config)
    sim.start()
    client.start()
    try:
        await client.wait_ready(timeout=10.0)
        yield TrackerProbe(client)
    finally:
        await client.stop()
        await sim.stop()
