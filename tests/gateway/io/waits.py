"""Waiting on conditions in scaled cell time (shared by the I/O, robot and simulator tests)."""

from __future__ import annotations

from collections.abc import Callable

from runtime.clock import Clock


async def until(condition: Callable[[], bool], clock: Clock, timeout: float = 5.0, step: float = 0.01) -> None:
    """Poll `condition` every `step` cell seconds; AssertionError after `timeout` cell seconds."""
    start = clock.now()
    while not condition():
        if clock.now() - start > timeout:
            raise AssertionError(f"condition not met within {timeout} s cell time")
        await clock.sleep(step)
