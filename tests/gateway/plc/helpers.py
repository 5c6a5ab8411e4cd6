"""Test helpers for the PLC link: a running cell on a free port, small test-only actions, a test tracker.

The bench tracker (`BenchTracker`) implements the tracker API the actions are written against
(gateway.plc.tracker_actions.TrackerApi) with exact values and injectable failures, to test the
PLC side's mapping precisely; the end-to-end runs against the real tracker client and the
simulated AT960 over Zenoh are in test_actions_sim_tracker.py.
"""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass, field

from gateway.cell import CellConfig, PlcConfig, TrackerConfig, build_cell
from gateway.plc.actions import ActionFailed, ActionResult, LatchedArguments, ProgressReporter
from gateway.plc.tracker_actions import tracker_actions
from gateway.plc.tracker_watch import TrackerLinkWatch
from protocol.registers import WordOrder
from protocol.tracker_frames import TrackerMeasurement
from runtime.clock import Clock
from runtime.errors import GatewayError
from tests.conftest import free_tcp_port


class SleepAction:
    """Test-only action: sleeps `duration_s` cell seconds, counts its runs, returns a value."""

    def __init__(self, number: int, clock: Clock, duration_s: float = 1.0, timeout_s: float | None = 30.0,
                 fail_with: int | None = None, crash: bool = False) -> None:
        self.number = number
        self.clock = clock
        self.duration_s = duration_s
        self.timeout_s = timeout_s
        self.fail_with = fail_with
        self.crash = crash
        self.runs: list[LatchedArguments] = []

    async def run(self, args: LatchedArguments, progress: ProgressReporter) -> ActionResult:
        self.runs.append(args)
        progress.report(point=1, points=2, feature=3, run_id=77)
        await self.clock.sleep(self.duration_s)
        if self.crash:
            raise RuntimeError("handler bug")
        if self.fail_with is not None:
            raise ActionFailed(self.fail_with, "test failure")
        return ActionResult({"ResultVerdict": 1, "ResultDiameter": 59.665})


class BenchTrackerError(GatewayError):
    """Stands in for gateway.tracker.errors.TrackerCommandError (has .tracker_error and .reason)."""

    def __init__(self, tracker_error: int | None, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason} {detail}")
        self.tracker_error = tracker_error
        self.reason = reason


@dataclass
class BenchTracker:
    """Test tracker implementing the TrackerApi; durations in cell seconds as in SPEC 4.2."""

    clock: Clock
    online: bool = True
    measurement: TrackerMeasurement = field(default_factory=lambda: TrackerMeasurement(
        (1234.5678, -987.654321, 456.25), None, (0.9238795325112867, 0.0, 0.0, 0.3826834323650898), 2, 99, True))
    fail_next: BenchTrackerError | None = None
    calls: list[tuple] = field(default_factory=list)
    durations: tuple[float, float, float] = (2.0, 0.5, 5.0)  # standard, fast, precise

    def _maybe_fail(self) -> None:
        if self.fail_next is not None:
            err, self.fail_next = self.fail_next, None
            raise err

    async def go_to(self, hz_rad: float, v_rad: float, distance_m: float, find_target: bool) -> None:
        self.calls.append(("go_to", hz_rad, v_rad, distance_m, find_target))
        await self.clock.sleep(1.0)
        self._maybe_fail()

    async def stationary(self, mode: int) -> TrackerMeasurement:
        self.calls.append(("stationary", mode))
        await self.clock.sleep(self.durations[mode])
        self._maybe_fail()
        return self.measurement

    async def set_target(self, target_id: int) -> None:
        self.calls.append(("set_target", target_id))
        await self.clock.sleep(0.1)
        self._maybe_fail()

    async def shutdown(self) -> None:
        self.calls.append(("shutdown",))
        await self.clock.sleep(0.5)
        self.online = False

    async def abort(self) -> None:
        self.calls.append(("abort",))


def link_config(port: int, word_order: WordOrder = WordOrder.ABCD, unit_id: int = 1) -> CellConfig:
    """A cell with the PLC link only, on a loopback port."""
    return CellConfig(time_scale=50.0, plc=PlcConfig(port=port, unit_id=unit_id, word_order=word_order),
                      tracker=TrackerConfig(kind="none"))


@contextlib.asynccontextmanager
async def running_cell(clock: Clock | None = None, word_order: WordOrder = WordOrder.ABCD,
                       tracker: BenchTracker | None = None, actions=(), unit_id: int = 1) -> AsyncIterator:
    """Start a cell (PLC link, optional bench tracker with actions 1-4 and its link watch)."""
    clock = clock or Clock()
    cell = build_cell(link_config(free_tcp_port(), word_order, unit_id), clock)
    for action in actions:
        cell.registry.register(action)
    if tracker is not None:
        for action in tracker_actions(tracker, BenchTrackerError):
            cell.registry.register(action)
        cell.components.insert(0, TrackerLinkWatch(tracker, cell.handshake, clock))
    async with cell:
        yield cell
