"""The orchestrator's TrackerPort over the gateway's tracker client."""

from __future__ import annotations

from typing import Any

import numpy as np

from gateway.cycles.orchestrator import TrackerSample
from protocol.transforms import make_transform
from runtime.errors import GatewayError


class ClientTrackerPort:
    """`measure("touch")` takes the next valid cyclic sample; "fast" | "standard" | "precise" a stationary one."""

    #: Cell seconds to wait for the next valid cyclic sample after a touch.
    touch_sample_timeout_s = 2.0

    def __init__(self, client: Any) -> None:
        self.client = client

    async def measure(self, mode: str) -> TrackerSample:
        """One measurement of the T-Mac pose (T_tracker_tmac, mm)."""
        if mode == "touch":
            m = await self.client.next_valid(self.touch_sample_timeout_s)
        else:
            m = await self.client.stationary(mode)
        if m.rotation is None:
            raise GatewayError("tracker measurement has no valid 6DoF rotation (is the T-Mac in view?)")
        T = make_transform(np.array(m.rotation), np.array(m.position_mm))
        return TrackerSample(T, m.status, m.valid, getattr(m, "raw", None), getattr(m, "cell_time", None))
