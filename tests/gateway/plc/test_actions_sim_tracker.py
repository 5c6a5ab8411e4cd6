"""Actions 1-4 end to end: simulated line PLC -> Modbus TCP -> gateway -> Zenoh -> simulated AT960.

The cell is built by the composition root from a configuration (tracker kind "simulated"), so
this is the `gateway up` cell, in scaled time, on loopback ports.
"""

from __future__ import annotations

import numpy as np
import pytest

from gateway.cell import build_cell, parse_config
from gateway.plc.register_map import CellStatus, ErrorID
from protocol.rotation import kuka_abc_to_matrix, matrix_to_quaternion
from protocol.spherical import cartesian_to_spherical
from runtime.clock import Clock
from sim_devices.line_plc import SimLinePlc
from tests.conftest import free_tcp_port

TARGET_MM = (1200.0, 2500.0, -300.0)
TARGET_ABC = (45.0, 5.0, -170.0)


def cell_config(prefix: str) -> str:
    # timeouts generous enough for wall-clock jitter on a loaded 2-core machine at 20x
    return f"""
[plc]
port = {free_tcp_port()}
[tracker]
kind = "simulated"
endpoint = "tcp/127.0.0.1:{free_tcp_port()}"
key_prefix = "{prefix}"
offline_timeout_s = 5.0
ready_timeout_s = 10.0
state_timeouts = {{ waiting_init = 10.0, requested = 5.0, started = 5.0, releasing = 5.0, aborting = 5.0 }}
[sim.tracker]
noise = false
target_position_mm = {list(TARGET_MM)}
target_abc_deg = {list(TARGET_ABC)}
"""


@pytest.fixture
async def cell(request):
    clock = Clock()
    prefix = "plc" + request.node.name.replace("[", "_").replace("]", "").replace("-", "_")
    cell = build_cell(parse_config(cell_config(prefix), "test"), clock)
    async with cell:
        yield cell


async def plc_for(cell) -> SimLinePlc:
    plc = SimLinePlc(port=cell.config.plc.port, clock=cell.clock)
    plc.ready_timeout_s = 30.0  # the tracker boots and the link comes up first
    await plc.connect()
    return plc


async def test_all_four_actions_against_the_simulated_tracker(cell):
    plc = await plc_for(cell)
    try:
        measured = await plc.run_action(2, {"StationaryMode": 1}, ("measurement",))
        hz, v, d_mm = cartesian_to_spherical(*TARGET_MM)
        go_to = await plc.run_action(1, {"GoToHz": hz + 0.01, "GoToV": v, "GoToDistance": d_mm / 1000.0,
                                         "GoToFindTarget": 1})
        target = await plc.run_action(3, {"TargetId": 1})
        shutdown = await plc.run_action(4)
        await plc.wait_for(lambda f: not f.robot_ready, 30.0, "RobotReady low after shutdown")
        cell_status = await plc.read_value(3, "u16")
    finally:
        plc.close()
    assert [o.done for o in (measured, go_to, target, shutdown)] == [True] * 4
    r = measured.results
    np.testing.assert_allclose((r["x64"], r["y64"], r["z64"]), TARGET_MM, atol=1e-9)   # f64: the gateway's value
    np.testing.assert_allclose((r["x"], r["y"], r["z"]), np.float32(TARGET_MM), rtol=0)  # f32: rounded once
    q = matrix_to_quaternion(kuka_abc_to_matrix(*TARGET_ABC))
    q = q if q[0] >= 0 else -q
    got_q = np.array([r["q0"], r["q1"], r["q2"], r["q3"]])
    np.testing.assert_allclose(got_q if got_q[0] >= 0 else -got_q, q, atol=1e-6)
    assert r["valid"] == 1 and r["status"] & 0b10
    assert [e[2:] for e in cell.devices.tracker.command_log] == [
        ("STATIONARY_MEASUREMENT", "COMPLETED"), ("GO_TO_POSITION", "COMPLETED"), ("SET_TARGET", "COMPLETED"),
        ("SHUTDOWN", "COMPLETED")]
    assert cell.devices.tracker.selected_target_id == 1
    assert cell_status == CellStatus.TRACKER_OFFLINE


async def test_tracker_errors_reach_the_plc_as_error_ids(cell):
    plc = await plc_for(cell)
    try:
        unknown_target = await plc.run_action(3, {"TargetId": 99})
        tracker_code = await plc.read_value(13, "u16")
        cell.devices.tracker.lose_beam()
        no_beam = await plc.run_action(2, {"StationaryMode": 1}, ("measurement",))
        no_beam_code = await plc.read_value(13, "u16")
        cell.devices.tracker.restore_beam()
        ok = await plc.run_action(2, {"StationaryMode": 1}, ("measurement",))
    finally:
        plc.close()
    assert unknown_target.error and unknown_target.error_id == ErrorID.TRACKER_COMMAND_FAILED
    assert tracker_code == int(cell.tracker.client.profile.TrackerError["INVALID_ARGUMENTS"])
    # beam lost: the tracker refuses the measurement with its "no target" error
    assert no_beam.error and no_beam.error_id == ErrorID.TRACKER_COMMAND_FAILED
    assert no_beam_code == int(cell.tracker.client.profile.TrackerError[cell.devices.tracker.no_target_error])
    assert ok.done and ok.results["valid"] == 1


async def test_link_silence_holds_robot_ready_low_with_a_reason(cell):
    plc = await plc_for(cell)
    try:
        await plc.wait_for(lambda f: f.robot_ready, 30.0, "RobotReady")
        cell.devices.tracker.silence()
        await plc.wait_for(lambda f: not f.robot_ready, 30.0, "RobotReady low")
        status = await plc.read_value(3, "u16")
        await plc.start_action(3, {"TargetId": 1}, wait_ready=False)
        refused = await plc.finish_action(3)
        cell.devices.tracker.resume()
        await plc.wait_for(lambda f: f.robot_ready, 30.0, "RobotReady back")
        back = await plc.read_value(3, "u16")
    finally:
        plc.close()
    assert status == CellStatus.TRACKER_OFFLINE and back == CellStatus.READY
    assert refused.error and refused.error_id == ErrorID.NOT_READY
