"""CANopen CiA 401 backend against the simulated node on python-can's virtual bus."""

from __future__ import annotations

import asyncio
import itertools

import pytest

from gateway.io.canopen_node import CanopenIONode
from gateway.io.supervisor import AutomationInterfaceSupervisor
from protocol.io_lines import Line
from runtime.clock import Clock
from sim_devices.automation_interface import AutomationInterface
from sim_devices.automation_interface.canopen_node import SimCanopenIONode
from tests.gateway.io.waits import until

_channels = itertools.count()
NODE_ID = 0x21


# The CANopen stack runs on python-can's notifier threads, which the cell clock does not count:
# these tests run in wall time.
pytestmark = pytest.mark.wall_clock

async def _cell(clock: Clock):
    channel = f"io-test-{next(_channels)}"
    ai = AutomationInterface(clock)
    device = SimCanopenIONode(ai, clock, NODE_ID, channel)
    await ai.start()
    await device.start()
    io = CanopenIONode(clock, NODE_ID, channel, interface="virtual")
    supervisor = AutomationInterfaceSupervisor(io, clock)
    await io.start()
    await supervisor.start()
    return ai, device, io, supervisor


async def _teardown(ai, device, io, supervisor):
    await supervisor.stop()
    await io.stop()
    await device.stop()
    await ai.stop()


async def test_nmt_start_sdo_pdo_and_heartbeat():
    clock = Clock()
    ai, device, io, supervisor = await _cell(clock)
    try:
        await until(lambda: supervisor.ready, clock)
        assert device.nmt_state == "OPERATIONAL"  # NMT start from the gateway
        # SDO: the gateway set the producer heartbeat time it monitors
        assert device.node.sdo[0x1017].raw == round(CanopenIONode.heartbeat_period * 1000)
        await until(lambda: io.last_nmt_state == "OPERATIONAL", clock, timeout=1.0)  # heartbeat monitored
        # SDO upload from the gateway side reads the live input image (0x6000:01)
        ai.set_robot_output(3, True)
        image = await asyncio.to_thread(lambda: io.node.sdo[0x6000][1].raw)
        assert image == ai.input_image() and image & 0b10
        # the node's device type: CiA 401 with digital inputs and outputs, no analog I/O
        assert await asyncio.to_thread(lambda: io.node.sdo[0x1000].raw) == 0x00030191
        ai.set_robot_output(3, False)
        # TPDO on change: robot program active -> DIG IN 1
        ai.set_robot_output(2, True)
        event = await io.wait_for_edge(Line.DIG_IN_1, True, timeout=1.0)
        assert event.rising
        ai.set_contact(True)
        await io.wait_for_level(Line.HALT, False, timeout=1.0)
        # RPDO: confirmed go reaches the robot's $IN[1]
        await io.write(Line.DIG_OUT_1, True)
        await until(lambda: ai.robot_input(1), clock, timeout=1.0)
        await io.write(Line.DIG_OUT_1, False)
        await until(lambda: not ai.robot_input(1), clock, timeout=1.0)
    finally:
        await _teardown(ai, device, io, supervisor)


async def test_node_that_stops_its_heartbeat_is_lost_then_recovered():
    clock = Clock()
    ai, device, io, supervisor = await _cell(clock)
    reasons = []
    supervisor.on_fault(reasons.append)
    try:
        await until(lambda: supervisor.ready, clock)
        device.stop_heartbeat()
        t_silent = clock.now()
        await until(lambda: not io.link_up, clock, timeout=3 * io.effective_heartbeat_timeout)
        assert clock.now() - t_silent >= io.effective_heartbeat_timeout - CanopenIONode.heartbeat_period
        assert supervisor.state == "faulted"
        assert "heartbeat silent" in reasons[0]
        assert not io.level(Line.WATCHDOG)  # a lost node reads as all lines low
        device.resume_heartbeat()
        await until(lambda: supervisor.state == "awaiting_reset", clock, timeout=10.0)
        assert await supervisor.reset()
    finally:
        await _teardown(ai, device, io, supervisor)
