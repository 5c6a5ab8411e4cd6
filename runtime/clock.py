"""One clock for everything that waits: real time, or time scaled by a factor K.

With ``ScaledClock(k)`` a 5 s precise measurement takes 5 s of *cell time* but 5/k s of wall
time, and every timeout shrinks the same way, so tests and the demo run fast without any change
of logic. Cell time is derived from the system-wide monotonic clock (CLOCK_MONOTONIC is the same
for every process on a Linux host), so processes given the same ``origin`` and factor agree on
the time.

Code never calls ``time.sleep``/``asyncio.sleep`` or reads ``time.monotonic`` directly; it asks
its clock.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable
from typing import TypeVar

T = TypeVar("T")


class Clock:
    """Real time (factor 1). Subclasses scale it."""

    def __init__(self, factor: float = 1.0, origin: float | None = None) -> None:
        if not factor > 0:
            raise ValueError(f"time scale factor must be > 0, got {factor}")
        self.factor = float(factor)
        #: Monotonic wall time (s) at which cell time is zero.
        self.origin = time.monotonic() if origin is None else float(origin)

    def now(self) -> float:
        """Cell time in seconds since the origin."""
        return (time.monotonic() - self.origin) * self.factor

    def to_wall(self, cell_seconds: float) -> float:
        """Wall-clock seconds that a cell-time duration takes."""
        return cell_seconds / self.factor

    def to_cell(self, wall_seconds: float) -> float:
        """Cell-time seconds that a wall-clock duration amounts to."""
        return wall_seconds * self.factor

    async def sleep(self, cell_seconds: float) -> None:
        """Sleep for a cell-time duration."""
        await asyncio.sleep(max(0.0, cell_seconds) / self.factor)

    async def sleep_until(self, cell_time: float) -> None:
        """Sleep until the cell time reaches `cell_time` (returns at once if it has)."""
        await self.sleep(cell_time - self.now())

    def sleep_sync(self, cell_seconds: float) -> None:
        """Blocking sleep for a cell-time duration (for threads that are not asyncio)."""
        time.sleep(max(0.0, cell_seconds) / self.factor)

    def timeout(self, cell_seconds: float | None) -> asyncio.Timeout:
        """``async with clock.timeout(s):`` raises TimeoutError after s cell seconds."""
        return asyncio.timeout(None if cell_seconds is None else cell_seconds / self.factor)

    async def wait_for(self, awaitable: Awaitable[T], cell_seconds: float | None) -> T:
        """asyncio.wait_for with a cell-time timeout."""
        return await asyncio.wait_for(awaitable, None if cell_seconds is None else cell_seconds / self.factor)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(factor={self.factor:g})"


class RealClock(Clock):
    """Wall-clock time."""

    def __init__(self, origin: float | None = None) -> None:
        super().__init__(1.0, origin)


class ScaledClock(Clock):
    """Cell time running `factor` times faster than the wall clock."""


def make_clock(time_scale: float = 1.0, origin: float | None = None) -> Clock:
    """RealClock for a factor of 1, ScaledClock otherwise."""
    return RealClock(origin) if time_scale == 1.0 else ScaledClock(time_scale, origin)
