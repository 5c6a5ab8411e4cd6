"""The handshake machine in-process: every transition of HANDSHAKE_TABLE, blockers, faults, heartbeat."""

from __future__ import annotations

import asyncio
import math

import pytest

from gateway.plc.actions import ActionRegistry
from gateway.plc.events import EventLog
from gateway.plc.handshake import HANDSHAKE_TABLE, Handshake
from gateway.plc.image import RegisterImage
from gateway.plc.register_map import CellStatus, ErrorID
from runtime.clock import Clock
from tests.gateway.plc.helpers import SleepAction

STATUS = ("RobotReady", "Busy", "Done", "Error")


def make(clock, *actions):
    image = RegisterImage()
    registry = ActionRegistry()
    for a in actions:
        registry.register(a)
    return image, Handshake(image, registry, clock, EventLog(clock.now))


def flags(image):
    return tuple(int(image.get(n)) for n in STATUS)


async def request(hs, image, action, **args):
    for name, value in args.items():
        image.set(name, value)
    image.set("PlcAction", action)
    await hs.request_edge()


async def test_table_has_every_state_reachable():
    dests = {t.dest for t in HANDSHAKE_TABLE.transitions}
    assert set(HANDSHAKE_TABLE.state_names) - {HANDSHAKE_TABLE.initial} <= dests


async def test_idle_busy_done_then_done_busy_error_then_error_busy_done(fast_clock):
    ok = SleepAction(3, fast_clock)
    bad = SleepAction(2, fast_clock, fail_with=ErrorID.TRACKER_COMMAND_FAILED)
    image, hs = make(fast_clock, ok, bad)
    assert hs.state == "idle" and flags(image) == (1, 0, 0, 0)
    await request(hs, image, 3)                                   # idle -> busy
    assert hs.state == "busy" and flags(image) == (0, 1, 0, 0)
    assert int(image.get("CellStatus")) == CellStatus.BUSY
    await asyncio.sleep(0.001)                                    # let the action task start
    assert (int(image.get("ProgressPoint")), int(image.get("RunId"))) == (1, 77)
    await hs.wait_idle()                                          # busy -> done
    assert hs.state == "done" and flags(image) == (1, 0, 1, 0)
    assert image.get("ResultDiameter") == pytest.approx(59.665, abs=1e-5)
    await request(hs, image, 2, StationaryMode=1)                 # done -> busy
    assert flags(image) == (0, 1, 0, 0)
    await hs.wait_idle()                                          # busy -> error
    assert flags(image) == (1, 0, 0, 1) and int(image.get("ErrorID")) == ErrorID.TRACKER_COMMAND_FAILED
    await request(hs, image, 3)                                   # error -> busy
    assert flags(image) == (0, 1, 0, 0) and int(image.get("ErrorID")) == 0
    await hs.wait_idle()
    assert flags(image) == (1, 0, 1, 0)
    assert int(image.get("RequestCount")) == 3 and len(ok.runs) == 2 and len(bad.runs) == 1


async def test_refusals_from_idle_done_and_error(fast_clock):
    ok = SleepAction(3, fast_clock, duration_s=0.0)
    image, hs = make(fast_clock, ok)
    await request(hs, image, 77)                                  # idle -> error (unknown)
    assert hs.state == "error" and int(image.get("ErrorID")) == ErrorID.UNKNOWN_ACTION
    await request(hs, image, 11, PlanNumber=3)                    # error -> error (reserved, no handler)
    assert int(image.get("ErrorID")) == ErrorID.ACTION_NOT_AVAILABLE
    await request(hs, image, 3)
    await hs.wait_idle()
    assert hs.state == "done"
    await request(hs, image, 10)                                  # done -> error
    assert hs.state == "error" and int(image.get("ErrorID")) == ErrorID.ACTION_NOT_AVAILABLE
    assert int(image.get("RefusalCount")) == 3 and ok.runs and len(ok.runs) == 1
    assert len(hs.events.of_kind("request_refused")) == 3


async def test_request_while_busy_is_refused_in_place(fast_clock):
    slow = SleepAction(3, fast_clock, duration_s=5.0)
    image, hs = make(fast_clock, slow)
    await request(hs, image, 3)
    await request(hs, image, 77)                                  # busy -> busy
    assert hs.state == "busy" and flags(image) == (0, 1, 0, 0)
    assert int(image.get("LastRefusal")) == ErrorID.REQUEST_WHILE_BUSY and int(image.get("ErrorID")) == 0
    await hs.wait_idle()
    assert flags(image) == (1, 0, 1, 0) and len(slow.runs) == 1


@pytest.mark.parametrize("args", [{"GoToHz": math.nan}, {"GoToDistance": -1.0}, {"GoToV": 7.0}])
async def test_float_argument_out_of_range_gives_errorid_and_runs_nothing(fast_clock, args):
    goto = SleepAction(1, fast_clock)
    image, hs = make(fast_clock, goto)
    await request(hs, image, 1, **{"GoToHz": 0.5, "GoToV": 1.2, "GoToDistance": 2.5, **args})
    assert hs.state == "error" and int(image.get("ErrorID")) == ErrorID.ARGUMENT_OUT_OF_RANGE and not goto.runs


async def test_arguments_are_latched_at_the_edge(fast_clock):
    goto = SleepAction(1, fast_clock)
    image, hs = make(fast_clock, goto)
    await request(hs, image, 1, GoToHz=0.5, GoToV=1.25, GoToDistance=2.5, GoToFindTarget=1)
    image.set("GoToHz", -1.0)  # the PLC overwrites while busy: the action keeps the latched value
    await hs.wait_idle()
    assert dict(goto.runs[0].values) == {"GoToHz": 0.5, "GoToV": 1.25, "GoToDistance": 2.5, "GoToFindTarget": 1}


async def test_blocker_holds_robot_ready_and_refuses_requests(fast_clock):
    ok = SleepAction(3, fast_clock, duration_s=0.0)
    image, hs = make(fast_clock, ok)
    hs.set_blocker("watchdog", True, CellStatus.AUTOMATION_WATCHDOG_LOW)
    hs.set_blocker("tracker", True, CellStatus.TRACKER_OFFLINE)
    assert flags(image) == (0, 0, 0, 0) and int(image.get("CellStatus")) == CellStatus.TRACKER_OFFLINE
    await request(hs, image, 3)
    assert int(image.get("ErrorID")) == ErrorID.NOT_READY and not ok.runs
    hs.set_blocker("tracker", False, CellStatus.TRACKER_OFFLINE)
    assert int(image.get("CellStatus")) == CellStatus.AUTOMATION_WATCHDOG_LOW and not hs.robot_ready
    hs.set_blocker("watchdog", False, CellStatus.AUTOMATION_WATCHDOG_LOW)
    assert int(image.get("CellStatus")) == CellStatus.READY and flags(image) == (1, 0, 0, 1)


@pytest.mark.parametrize("kind", ["timeout", "crash"])
async def test_timeout_or_crash_latches_a_fault_until_fault_reset(fast_clock, kind):
    bad = SleepAction(3, fast_clock, duration_s=10.0, timeout_s=1.0) if kind == "timeout" else \
        SleepAction(3, fast_clock, duration_s=0.0, crash=True)
    image, hs = make(fast_clock, bad)
    await request(hs, image, 3)
    await hs.wait_idle()
    expected = ErrorID.ACTION_TIMEOUT if kind == "timeout" else ErrorID.INTERNAL_ERROR
    assert flags(image) == (0, 0, 0, 1) and int(image.get("ErrorID")) == expected
    assert int(image.get("CellStatus")) == CellStatus.FAULT_LATCHED
    await request(hs, image, 3)
    assert int(image.get("ErrorID")) == ErrorID.FAULT_LATCHED and len(bad.runs) == 1
    await request(hs, image, 90)
    await hs.wait_idle()
    assert flags(image) == (1, 0, 1, 0) and int(image.get("CellStatus")) == CellStatus.READY


async def test_heartbeat_increments_once_per_period():
    clock = Clock()  # 50 ms of wall time per beat: a loaded CI machine stays well inside the band
    image, hs = make(clock)
    hs.heartbeat_period_s = 0.5
    await hs.start()
    start = clock.now()
    await clock.sleep(5.0)
    beats = int(image.get("Heartbeat"))
    elapsed = clock.now() - start
    await hs.stop()
    assert int(elapsed / 0.5) - 2 <= beats <= int(elapsed / 0.5)
    assert int(image.get("HoldingHeartbeat")) == beats


async def test_stop_cancels_a_running_action(fast_clock):
    slow = SleepAction(3, fast_clock, duration_s=100.0)
    image, hs = make(fast_clock, slow)
    await request(hs, image, 3)
    await hs.stop()
    await asyncio.sleep(0)
    assert hs.state == "busy"  # nothing reported: the gateway is going down
