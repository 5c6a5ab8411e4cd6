"""Simulated robot: probing increments, accuracy model, stops; driven in-process (no gateway)."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from protocol.io_lines import CONFIRMED_GO, Line, pack_outputs
from protocol.transforms import compose, from_kuka, invert, rotate
from runtime.clock import Clock
from sim_devices.automation_interface import AutomationInterface
from sim_devices.robot import RobotTarget, SimRobot
from sim_devices.world import World, load_world
from tests.gateway.io.waits import until


class Harness:
    """Plays the gateway's part on the lines directly: heartbeat and confirmed go."""

    def __init__(self, clock: Clock, seed: int = 0) -> None:
        self.clock = clock
        self.world = World(load_world())
        self.ai = AutomationInterface(clock)
        self.world.add_contact_listener(lambda touching, _t: self.ai.set_contact(touching))
        self.robot = SimRobot(clock, self.world, self.ai, seed=seed)
        self._hb = False
        self._go = False

    def beat(self) -> None:
        self._hb = not self._hb
        self.ai.apply_output_image(pack_outputs({Line.HEARTBEAT: self._hb, CONFIRMED_GO: self._go}))

    def go(self, level: bool) -> None:
        self._go = level
        self.beat()

    async def move(self, target: RobotTarget):
        n = len(self.robot.reports)
        self.robot.submit(target)
        self.go(True)
        while len(self.robot.reports) == n:
            self.beat()
            await self.clock.sleep(0.05)
        report = self.robot.reports[-1]
        self.go(False)
        await until(lambda: not self.ai.input_image() & 0b10, self.clock)
        return report


async def _harness(seed: int = 0) -> Harness:
    h = Harness(Clock(), seed)
    await h.ai.start()
    h.beat()
    await h.robot.start()
    return h


async def _close(h: Harness) -> None:
    await h.robot.stop()
    await h.ai.stop()


async def test_diagonal_probing_moves_0_035_mm_per_axis_per_cycle():
    h = await _harness()
    try:
        start = (700.0, 0.0, 1000.0, 180.0, 0.0, 0.0)
        await h.move(RobotTarget(1, start))
        positions = []
        h.world.add_contact_listener(lambda *_: None)
        original = h.world.set_flange

        def spy(T, t):
            positions.append(h.robot.T_robot_tip[:3, 3].copy())
            return original(T, t)

        h.world.set_flange = spy
        report = await h.move(RobotTarget(2, start, approach=(1.0, 1.0, 0.0), probing=True))
        assert report.status == "probe_timeout"
        steps = np.diff(np.array(positions), axis=0)[1:]  # the first update is the (zero-length) LIN to the start
        assert np.allclose(steps[:, 0], 0.05 / math.sqrt(2), atol=1e-9)  # 0.035 mm per axis
        assert np.allclose(steps[:, 1], 0.05 / math.sqrt(2), atol=1e-9)
        assert np.allclose(steps[:, 2], 0.0, atol=1e-9)
        assert len(steps) == round(SimRobot.probe_timeout / SimRobot.cycle)  # the RSI timer counts cycles
    finally:
        await _close(h)


async def test_accuracy_model_systematic_error_and_repeatability():
    h = await _harness(seed=7)
    try:
        pose = (650.0, 100.0, 950.0, 180.0, 0.0, 0.0)
        away = (700.0, -100.0, 1000.0, 180.0, 0.0, 0.0)
        offsets = []
        T_nominal_flange = compose(from_kuka(*pose), invert(h.robot.T_flange_tip_nominal))
        expected = compose(h.world.config.robot.T_error, T_nominal_flange)
        for k in range(12):
            await h.move(RobotTarget(2 * k + 1, away))
            report = await h.move(RobotTarget(2 * k + 2, pose))
            assert report.pose_act_mes == pytest.approx(pose, abs=1e-9)  # $POS_ACT_MES is the nominal pose
            physical = h.robot.physical_flange(from_kuka(*report.pose_act_mes))
            offsets.append(physical[:3, 3] - expected[:3, 3])
        offsets = np.array(offsets)
        distances = np.linalg.norm(offsets - offsets.mean(axis=0), axis=1)
        rp = distances.mean() + 3 * distances.std(ddof=1)
        assert 0.015 < rp < 0.08  # ISO 9283 RP of the configured 0.04 mm, from 12 stops
        # the systematic error is what the robot gets wrong on average
        assert np.linalg.norm(offsets.mean(axis=0)) < 0.03
    finally:
        await _close(h)


async def test_go_dropped_mid_move_stops_at_once():
    h = await _harness()
    try:
        await h.move(RobotTarget(1, (700.0, -200.0, 1000.0, 180.0, 0.0, 0.0)))
        h.robot.submit(RobotTarget(2, (700.0, 250.0, 1000.0, 180.0, 0.0, 0.0)))
        h.go(True)
        await h.clock.sleep(0.5)
        h.go(False)
        t_drop = h.clock.now()
        await until(lambda: h.robot.reports[-1].seq == 2, h.clock, step=0.001)
        report = h.robot.reports[-1]
        assert report.status == "aborted" and "confirmed go" in report.message
        # cell time: the robot notices at its next interpolation cycle, however busy the host is
        assert 0.0 <= report.cell_time - t_drop <= SimRobot.cycle + 1e-9
        assert -200.0 < report.pose_act_mes[1] < 250.0
        assert not h.ai.input_image() & 0b10  # no position reached for an aborted move
    finally:
        await _close(h)


async def test_next_move_lifts_off_after_a_touch_but_a_new_contact_is_a_collision():
    h = await _harness()
    try:
        reports, contacts = [], []
        for k, (x, y) in enumerate([(100.0, -100.0), (150.0, 60.0)]):
            surface = h.world.to_robot(h.world.table_point(x, y))
            start = (*(float(v) for v in surface + [0.0, 0.0, 12.5]), 180.0, 0.0, 0.0)
            reports.append(await h.move(RobotTarget(2 * k + 1, start)))  # lifts off the previous touch
            reports.append(await h.move(RobotTarget(2 * k + 2, start, approach=(0.0, 0.0, -1.0), probing=True)))
            contacts.append(h.world.last_contact)
        assert [r.status for r in reports] == ["reached", "touched", "reached", "touched"]
        assert np.linalg.norm(contacts[1].point - contacts[0].point) > 100.0  # two real touches, not one
        # driving into the table from above is still a collision (HALT falls during the move)
        above = h.world.to_robot(h.world.table_point(-120.0, -60.0))
        await h.move(RobotTarget(5, (*(float(v) for v in above + [0.0, 0.0, 20.0]), 180.0, 0.0, 0.0)))
        crash = await h.move(RobotTarget(6, (*(float(v) for v in above - [0.0, 0.0, 5.0]), 180.0, 0.0, 0.0)))
        assert crash.status == "collision" and "collision" in crash.message
    finally:
        await _close(h)


class SleepLog(Clock):
    """The cell clock, noting every cell-time sleep the robot program asks for."""

    def __init__(self) -> None:
        super().__init__()
        self.robot_sleeps: list[float] = []

    async def sleep(self, cell_seconds: float) -> None:
        task = asyncio.current_task()
        if task is not None and task.get_name() == "sim-robot":
            self.robot_sleeps.append(cell_seconds)
        await super().sleep(cell_seconds)


async def _probe_table(motion_time_scale: float):
    clock = SleepLog()
    h = Harness(clock, seed=4)
    h.robot.motion_time_scale = motion_time_scale
    h.robot.input_poll_period = 0.003
    await h.ai.start()
    h.beat()
    await h.robot.start()
    try:
        world = h.world
        normal = rotate(world.T_tracker_table, (0.0, 0.0, 1.0))
        start = world.to_robot(world.table_point(100.0, -100.0) + (10.0 + world.tip_radius) * normal)
        approach = tuple(-world.direction_to_robot(normal))
        reached = await h.move(RobotTarget(1, (*start, 180.0, 0.0, 0.0)))
        touched = await h.move(RobotTarget(2, (*start, 180.0, 0.0, 0.0), approach, probing=True))
        motion_sleeps = [s for s in clock.robot_sleeps if s != h.robot.input_poll_period]
        return reached, touched, motion_sleeps
    finally:
        await _close(h)


async def test_zero_motion_time_scale_keeps_the_geometry_and_never_waits():
    reached0, touched0, sleeps0 = await _probe_table(0.0)
    reached1, touched1, sleeps1 = await _probe_table(1.0)
    assert (reached0.status, touched0.status) == (reached1.status, touched1.status) == ("reached", "touched")
    # same interpolation targets, same 0.05 mm probing steps: the same stop and touch poses
    np.testing.assert_allclose(reached0.pose_act_mes, reached1.pose_act_mes, atol=1e-9)
    np.testing.assert_allclose(touched0.pose_act_mes, touched1.pose_act_mes, atol=1e-9)
    assert max(sleeps0) <= 0.0  # every motion cycle is due at once
    assert max(sleeps1) > 0.5 * SimRobot.cycle  # the real-time robot waits out its 12 ms cycles
