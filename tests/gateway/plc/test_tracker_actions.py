"""Actions 1-4 over the wire, driven by the simulated line PLC, against the bench tracker.

The bench tracker implements the tracker API (TrackerApi) with exact values and injectable
failures; end-to-end runs against the simulated AT960 are in test_actions_sim_tracker.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from gateway.plc.register_map import CellStatus, ErrorID
from runtime.clock import Clock
from sim_devices.line_plc import SimLinePlc
from tests.gateway.plc.helpers import BenchTracker, BenchTrackerError, running_cell


@pytest.fixture
def clock():
    return Clock()


def f32(x: float) -> float:
    return float(np.float32(x))


async def test_action_1_laser_go_to_passes_the_latched_arguments(clock):
    tracker = BenchTracker(clock)
    async with running_cell(clock, tracker=tracker) as cell:
        async with SimLinePlc(port=cell.config.plc.port, clock=clock) as plc:
            out = await plc.run_action(1, {"GoToHz": 0.5, "GoToV": 1.2, "GoToDistance": 2.5, "GoToFindTarget": 1})
    assert (out.done, out.error, out.error_id, out.latched_action) == (True, False, 0, 1)
    assert tracker.calls == [("go_to", 0.5, f32(1.2), 2.5, True)]


async def test_action_2_stationary_result_lands_in_the_result_registers(clock):
    tracker = BenchTracker(clock)
    async with running_cell(clock, tracker=tracker) as cell:
        async with SimLinePlc(port=cell.config.plc.port, clock=clock) as plc:
            out = await plc.run_action(2, {"StationaryMode": 2}, ("measurement",))
    m = tracker.measurement
    assert out.done and tracker.calls == [("stationary", 2)]
    r = out.results
    assert (r["x64"], r["y64"], r["z64"]) == m.position_mm                 # float64: exact
    assert (r["x"], r["y"], r["z"]) == tuple(f32(v) for v in m.position_mm)  # float32: rounded once
    assert (r["q0"], r["q1"], r["q2"], r["q3"]) == tuple(f32(v) for v in m.quaternion)
    assert (r["status"], r["valid"]) == (2, 1)


async def test_action_2_invalid_measurement_is_an_error_with_the_values(clock):
    tracker = BenchTracker(clock)
    tracker.measurement = type(tracker.measurement)((1.0, 2.0, 3.0), None, (1.0, 0, 0, 0), 0, 1, False)
    async with running_cell(clock, tracker=tracker) as cell:
        async with SimLinePlc(port=cell.config.plc.port, clock=clock) as plc:
            out = await plc.run_action(2, {"StationaryMode": 1}, ("measurement",))
    assert out.error and out.error_id == ErrorID.MEASUREMENT_INVALID
    assert (out.results["x64"], out.results["valid"], out.results["status"]) == (1.0, 0, 0)


async def test_action_3_set_target_and_tracker_error_code(clock):
    tracker = BenchTracker(clock)
    async with running_cell(clock, tracker=tracker) as cell:
        async with SimLinePlc(port=cell.config.plc.port, clock=clock) as plc:
            ok = await plc.run_action(3, {"TargetId": 7})
            tracker.fail_next = BenchTrackerError(4, "tracker error", "invalid driving arguments")
            bad = await plc.run_action(3, {"TargetId": 9})
            code = await plc.read_value(13, "u16")
            again = await plc.run_action(3, {"TargetId": 9})
            code_after = await plc.read_value(13, "u16")
    assert ok.done and tracker.calls[:2] == [("set_target", 7), ("set_target", 9)]
    assert bad.error and bad.error_id == ErrorID.TRACKER_COMMAND_FAILED and code == 4
    assert again.done and code_after == 0


async def test_action_4_shutdown_takes_the_tracker_offline_and_blocks_robot_ready(clock):
    tracker = BenchTracker(clock)
    async with running_cell(clock, tracker=tracker) as cell:
        async with SimLinePlc(port=cell.config.plc.port, clock=clock) as plc:
            out = await plc.run_action(4)
            await plc.wait_for(lambda f: not f.robot_ready, 5.0, "RobotReady low")
            status = await plc.read_value(3, "u16")
            await plc.start_action(2, {"StationaryMode": 1}, wait_ready=False)
            refused = await plc.finish_action(2)
            tracker.online = True
            await plc.wait_for(lambda f: f.robot_ready, 5.0, "RobotReady back")
    assert out.done and tracker.calls == [("shutdown",)]
    assert status == CellStatus.TRACKER_OFFLINE
    assert refused.error and refused.error_id == ErrorID.NOT_READY


async def test_timeout_aborts_the_tracker_command(clock):
    tracker = BenchTracker(clock, durations=(2.0, 0.5, 500.0))
    async with running_cell(clock, tracker=tracker) as cell:
        cell.registry.handler(2).timeout_s = 2.0
        async with SimLinePlc(port=cell.config.plc.port, clock=clock) as plc:
            out = await plc.run_action(2, {"StationaryMode": 2})
            status = await plc.read_value(3, "u16")
    assert out.error and out.error_id == ErrorID.ACTION_TIMEOUT and status == CellStatus.FAULT_LATCHED
    assert tracker.calls == [("stationary", 2), ("abort",)]


@pytest.mark.parametrize(("reason", "error_id"), [("link offline", ErrorID.TRACKER_OFFLINE),
                                                  ("slave not initialized", ErrorID.TRACKER_OFFLINE),
                                                  ("timeout", ErrorID.TRACKER_COMMAND_FAILED),
                                                  ("busy", ErrorID.TRACKER_COMMAND_FAILED)])
async def test_failure_reasons_map_to_error_ids(clock, reason, error_id):
    tracker = BenchTracker(clock)
    async with running_cell(clock, tracker=tracker) as cell:
        async with SimLinePlc(port=cell.config.plc.port, clock=clock) as plc:
            tracker.fail_next = BenchTrackerError(None, reason)
            out = await plc.run_action(1, {"GoToHz": 0.1, "GoToV": 1.5, "GoToDistance": 3.0})
            code = await plc.read_value(13, "u16")
    assert out.error and out.error_id == error_id and code == 0
