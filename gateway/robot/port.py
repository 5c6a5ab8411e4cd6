"""Adapter from RobotLink to the cycle orchestrator's robot port (`move(pose, approach, probing)`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gateway.robot.link import MoveResult, RobotLink
from gateway.robot.pose import KukaPose


@dataclass(frozen=True)
class PortOutcome:
    """Same fields as the orchestrator's MoveOutcome (reached, touched, measured_tcp, detail)."""

    reached: bool
    touched: bool
    measured_tcp: tuple[float, float, float, float, float, float] | None
    detail: str = ""
    result: MoveResult | None = None


class RobotLinkPort:
    """`await port.move(pose, approach, probing)` for the orchestrator; RobotLinkError propagates."""

    def __init__(self, link: RobotLink) -> None:
        self.link = link

    async def move(
        self, pose: tuple[float, float, float, float, float, float], approach: NDArray[np.float64] | None,
        probing: bool,
    ) -> PortOutcome:
        """One point: stream, confirmed go, wait for touch / reached."""
        approach_t = None if approach is None else tuple(float(v) for v in np.asarray(approach).reshape(3))
        result = await self.link.move_to(KukaPose(*pose), approach_t, probing)
        detail = "probing timed out after 4 s without HALT" if result.status == "probe_timeout" else result.status
        return PortOutcome(result.reached, result.touched, result.measured_tcp.as_tuple(), detail, result)
