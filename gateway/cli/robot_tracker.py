"""The tracker-measured tip centre for `gateway robot probe`, when the tracker link is available.

Uses the simulated AT960 (`sim_devices.tracker.SimTracker`) with the world as its target source
and the gateway's `TrackerClient`, over Zenoh, and takes a stationary measurement while the robot
stands at the touch. Falls back to the world's T-Mac pose plus AT960-like noise when the tracker
packages are not installed (they come from another branch).
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
from collections.abc import AsyncIterator
from typing import Any

import numpy as np
import zenoh

from gateway.clock import Clock
from protocol.transforms import apply, make_transform


def tracker_available() -> bool:
    """True when the tracker client and the tracker simulator can be imported."""
    return all(importlib.util.find_spec(name) is not None for name in ("gateway.tracker", "sim_devices.tracker"))


class TrackerProbe:
    """A started SimTracker + TrackerClient pair measuring the world's T-Mac."""

    def __init__(self, client: Any) -> None:
        self.client = client

    async def tip_centre(self, p_tmac_tip: np.ndarray, mode: str = "fast") -> dict[str, Any]:
        """Stationary measurement -> measured T_tracker_tmac and tip centre."""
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
    # imported by name: the tracker packages live on another branch until integration
    tracker = importlib.import_module("gateway.tracker")
    master_transport = importlib.import_module("gateway.tracker.client").master_transport
    SimTracker = importlib.import_module("sim_devices.tracker").SimTracker
    sim_tracker_transport = importlib.import_module("sim_devices.tracker.zenoh_link").sim_tracker_transport
    TrackerClient, TrackerLinkConfig = tracker.TrackerClient, tracker.TrackerLinkConfig

    config = TrackerLinkConfig(key_prefix="cell", tracker_id="probe", offline_timeout_s=5.0, ready_timeout_s=10.0)
    sim = SimTracker(sim_tracker_transport(sim_session, config.key_prefix, config.tracker_id), clock, world,
                     seed=seed)
    client = TrackerClient(master_transport(gateway_session, config), clock, config)
    sim.start()
    client.start()
    try:
        await client.wait_ready(timeout=10.0)
        yield TrackerProbe(client)
    finally:
        await client.stop()
        await sim.stop()
