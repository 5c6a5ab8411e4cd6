"""RobotLink's table state by state, with the test playing the robot on a virtual I/O module
and a real Zenoh session (so every failure path can be forced)."""

from __future__ import annotations

import asyncio
import json

import pytest
import zenoh

from gateway.io.supervisor import AutomationInterfaceSupervisor
from gateway.io.virtual import VirtualDigitalIO, VirtualIOModule
from gateway.robot import KukaPose, RobotLink, RobotLinkError
from protocol.io_lines import Line
from runtime.clock import Clock
from runtime.zenoh_pubsub import CellPublisher, CellSubscriber, wait_for_routes
from runtime.zenoh_session import ZenohEndpoints, loopback, open_session
from tests.conftest import free_tcp_port
from tests.gateway.io.waits import until

POSE = KukaPose(700.0, 0.0, 1000.0, 180.0, 0.0, 0.0)


class FakeRobotSide:
    """The robot's end, by hand: reads targets, publishes reports, drives DIG IN 1/2."""

    def __init__(self, session: zenoh.Session, module: VirtualIOModule, loop: asyncio.AbstractEventLoop) -> None:
        self.module = module
        self.targets: asyncio.Queue[dict] = asyncio.Queue()
        # counted by the cell clock like the real robot stream: a report in flight keeps the time still
        self.publisher = CellPublisher(session, "cell/robot/state")
        self.subscriber = CellSubscriber(session, "cell/robot/target",
                                         lambda payload: self.targets.put_nowait(json.loads(payload)))

    def report(self, seq: int, status: str = "reached", **extra) -> None:
        doc = {"seq": seq, "status": status, "pose_act_mes": list(POSE.as_tuple()), "cell_time": 1.0,
               "touch_cell_time": None, "message": ""}
        doc.update(extra)
        self.publisher.put(json.dumps(doc).encode())


@pytest.fixture
async def rig():
    clock = Clock()
    port = free_tcp_port()
    gw_session = open_session(ZenohEndpoints(listen=(loopback(port),)))
    robot_session = open_session(ZenohEndpoints(connect=(loopback(port),)))
    module = VirtualIOModule()
    io = VirtualDigitalIO(clock, module)
    supervisor = AutomationInterfaceSupervisor(io, clock)
    link = RobotLink(io, supervisor, gw_session, clock)
    link.program_active_timeout = 0.5
    link.handshake_timeout = 0.5
    await io.start()
    await supervisor.start()
    await link.start()
    module.set_inputs(halt=True, watchdog=True, dig_in_1=True)
    robot = FakeRobotSide(robot_session, module, asyncio.get_running_loop())
    # the two Zenoh sessions have met once each side's publisher sees the other's subscriber
    await link.wait_stream_ready()
    await until(lambda: robot.publisher.matching, clock)
    await wait_for_routes()
    states: list[str] = []
    link.machine.after_state_change = [lambda *a, **k: states.append(link.state)]
    yield clock, module, link, robot, states
    await link.stop()
    await supervisor.stop()
    await io.stop()
    robot_session.close()
    gw_session.close()


async def _play_robot(robot: FakeRobotSide, module: VirtualIOModule, clock, *, status="reached",
                      raise_reached=True, drop_reached=True):
    target = await robot.targets.get()
    await until(lambda: module.output(Line.DIG_OUT_1), clock)
    robot.report(target["seq"], status)
    if raise_reached:
        module.set_input(Line.DIG_IN_2, True)
        await until(lambda: not module.output(Line.DIG_OUT_1), clock)
        if drop_reached:
            module.set_input(Line.DIG_IN_2, False)
    return target


async def test_happy_path_visits_commanding_moving_releasing_idle(rig):
    clock, module, link, robot, states = rig
    player = asyncio.create_task(_play_robot(robot, module, clock))
    result = await link.move_to(POSE, approach=(0.0, 0.0, -1.0), probing=True)
    target = await player
    assert target["probing"] is True and target["approach"] == [0.0, 0.0, -1.0]
    assert target["pose"] == list(POSE.as_tuple())
    assert result.status == "reached" and result.measured_tcp == POSE
    assert states == ["commanding", "moving", "releasing", "idle"]


async def test_program_not_active_aborts_from_commanding(rig):
    _clock, module, link, robot, states = rig
    module.set_input(Line.DIG_IN_1, False)
    with pytest.raises(RobotLinkError, match="program active"):
        await link.move_to(POSE)
    assert states == ["commanding", "aborted", "idle"]
    assert robot.targets.empty()  # nothing was streamed


async def test_stale_position_reached_aborts_before_streaming(rig):
    _clock, module, link, _robot, states = rig
    module.set_input(Line.DIG_IN_2, True)
    with pytest.raises(RobotLinkError, match="stuck high"):
        await link.move_to(POSE)
    assert states == ["commanding", "aborted", "idle"]


async def test_silent_robot_times_out_from_moving(rig):
    _clock, module, link, _robot, states = rig
    with pytest.raises(RobotLinkError, match="did not report"):
        await link.move_to(POSE, timeout=0.3)
    assert states == ["commanding", "moving", "aborted", "idle"]
    assert not module.output(Line.DIG_OUT_1)


async def test_position_reached_that_never_falls_aborts_from_releasing(rig):
    clock, module, link, robot, states = rig
    player = asyncio.create_task(_play_robot(robot, module, clock, drop_reached=False))
    with pytest.raises(RobotLinkError, match="did not fall"):
        await link.move_to(POSE)
    await player
    assert states == ["commanding", "moving", "releasing", "aborted", "idle"]


async def test_report_without_position_reached_and_malformed_reports(rig):
    clock, module, link, robot, states = rig
    robot.publisher.put(b"not json")
    player = asyncio.create_task(_play_robot(robot, module, clock, raise_reached=False))
    with pytest.raises(RobotLinkError, match="did not rise"):
        await link.move_to(POSE)
    await player
    assert link.malformed_reports == 1
    assert states == ["commanding", "moving", "aborted", "idle"]

