"""Modbus RTU slave over a real socat pty pair: the same map and handshake as TCP."""

from __future__ import annotations

import asyncio
import dataclasses
import os
import shutil
import subprocess

import pytest
from pymodbus.client import AsyncModbusSerialClient
from pymodbus.framer import FramerType

from gateway.cell import RtuConfig, build_cell
from gateway.plc.register_map import ErrorID
from runtime.clock import Clock
from tests.conftest import free_tcp_port
from tests.gateway.plc.helpers import SleepAction, link_config


@pytest.fixture
async def pty_pair(tmp_path):
    exe = shutil.which("socat")
    assert exe, "socat is not installed: run .ci/run or `apt-get install socat`"
    a, b = tmp_path / "gateway-tty", tmp_path / "plc-tty"
    proc = subprocess.Popen([exe, f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(200):
            if a.exists() and b.exists():
                break
            await asyncio.sleep(0.01)
        assert a.exists() and b.exists(), "socat did not create the pty pair"
        yield str(a), str(b)
    finally:
        proc.terminate()
        proc.wait(timeout=5)


@pytest.mark.wall_clock  # the bytes travel through socat, another process: wall time
async def test_full_action_and_refusals_over_rtu(pty_pair):
    gateway_tty, plc_tty = pty_pair
    clock = Clock()
    config = link_config(free_tcp_port())
    # Linux ptys reject parity settings (EINVAL), so the test line runs 8N1.
    config = dataclasses.replace(config, plc=dataclasses.replace(
        config.plc, rtu=RtuConfig(enabled=True, port=gateway_tty, baudrate=115200, parity="N")))
    cell = build_cell(config, clock)
    action = SleepAction(3, clock, duration_s=1.0)
    cell.registry.register(action)
    async with cell:
        c = AsyncModbusSerialClient(plc_tty, framer=FramerType.RTU, baudrate=115200, parity="N", timeout=1,
                                    retries=0)
        assert await c.connect()
        try:
            assert (await c.read_discrete_inputs(0, count=4, device_id=1)).bits[:4] == [True, False, False, False]
            await c.write_register(18, 5, device_id=1)
            await c.write_register(0, 3, device_id=1)
            await c.write_coil(0, True, device_id=1)
            await c.write_coil(0, False, device_id=1)
            assert (await c.read_discrete_inputs(0, count=4, device_id=1)).bits[:4] == [False, True, False, False]
            for _ in range(100):
                if (await c.read_input_registers(1, count=1, device_id=1)).registers[0] == 0b0101:
                    break
                await clock.sleep(0.1)
            assert (await c.read_input_registers(1, count=2, device_id=1)).registers == [0b0101, 0]
            assert dict(action.runs[0].values) == {"TargetId": 5}
            rr = await c.write_register(1, 1, device_id=1)
            assert rr.isError() and rr.exception_code == 2
            rr = await c.write_register(17, 9, device_id=1)
            assert rr.isError() and rr.exception_code == 3
            await c.write_register(0, 77, device_id=1)
            await c.write_coil(0, True, device_id=1)
            await c.write_coil(0, False, device_id=1)
            assert (await c.read_input_registers(2, count=1, device_id=1)).registers == [ErrorID.UNKNOWN_ACTION]
        finally:
            c.close()
    assert len(cell.events.of_kind("modbus_refused")) == 2
    assert os.path.exists(gateway_tty)
