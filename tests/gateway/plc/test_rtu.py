"""Modbus RTU slave over a real socat pty pair: the same map, handshake and conformance as TCP.

The frames are built here by hand with a CRC computed independently of the gateway (bit by bit,
no table); the expected answers are the TCP conformance tables' (tests/gateway/plc/
test_modbus_conformance.py), plus what only a serial line has: bad CRCs, garbage, other slave
addresses, the broadcast address (MODBUS over Serial Line V1.02).
"""

from __future__ import annotations

import asyncio
import dataclasses
import os
import re
import shutil
import struct
import subprocess
import time

import pytest
import serial
from pymodbus.client import AsyncModbusSerialClient
from pymodbus.framer import FramerType

from gateway.cell import RtuConfig, build_cell
from gateway.plc.register_map import ErrorID, Table, entry
from gateway.plc.rtu import REST_ALLOWANCE_S, silence_s
from runtime.clock import Clock
from tests.conftest import free_tcp_port
from tests.gateway.plc.helpers import SleepAction, link_config
from tests.gateway.plc.modbus_raw import read_pdu
from tests.gateway.plc.test_modbus_conformance import (
    ACCEPTED,
    COILS,
    DISCRETES,
    ILLEGAL_ADDRESSES,
    ILLEGAL_VALUES,
    REQUEST_COUNT,
    UNSUPPORTED,
)

BAUD = 115200
_VALUE = re.compile(r"^\[(\d+)\]:\s+(\S+)", re.MULTILINE)  # one value of mbpoll's output
NO_ANSWER_S = 0.1  # wall seconds a test waits to be sure no answer comes (the slave answers within ~1 ms)


def crc16_modbus(data: bytes) -> bytes:
    """CRC-16/MODBUS (poly 0xA001 reflected, init 0xFFFF), low byte first: computed bit by bit."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc.to_bytes(2, "little")


def rtu(pdu: bytes, unit: int = 1) -> bytes:
    frame = bytes([unit]) + pdu
    return frame + crc16_modbus(frame)


def test_the_crc_matches_the_specifications_example():
    # MODBUS over Serial Line V1.02, 6.2.2: the example frame 02 07 has the CRC 41 12 (low byte first)
    assert crc16_modbus(b"\x02\x07") == b"\x41\x12"


@dataclasses.dataclass
class Answer:
    unit: int
    function_code: int
    data: bytes

    @property
    def exception(self) -> int | None:
        return self.data[0] if self.function_code & 0x80 else None


class RtuLine:
    """The PLC's end of the line: raw bytes out, answers parsed (length by function code, CRC checked)."""

    def __init__(self, port: str, clock: Clock, baudrate: int = BAUD) -> None:
        self.serial = serial.Serial(port, baudrate=baudrate, timeout=0)
        self.clock = clock
        self._buffer = bytearray()
        self._arrived = asyncio.Event()
        self._loop = asyncio.get_running_loop()
        self._loop.add_reader(self.serial.fileno(), self._readable)

    def _readable(self) -> None:
        self._buffer += self.serial.read(1024)
        self._arrived.set()

    def write(self, data: bytes) -> None:
        self.serial.write(data)
        self.serial.flush()

    @staticmethod
    def _length(buffer: bytearray) -> int | None:
        if len(buffer) < 3:
            return None
        fc = buffer[1]
        if fc & 0x80:
            return 5
        if fc in (1, 2, 3, 4, 23):
            return 5 + buffer[2]
        return {5: 8, 6: 8, 15: 8, 16: 8, 22: 10}[fc]

    async def answer(self, timeout_s: float = 2.0) -> Answer:
        # the answer travels through socat, which the cell clock cannot see: hold it meanwhile
        with self.clock.hold("RTU answer through socat"):
            async with asyncio.timeout(timeout_s):
                while (size := self._length(self._buffer)) is None or len(self._buffer) < size:
                    self._arrived.clear()
                    await self._arrived.wait()
        frame, self._buffer = bytes(self._buffer[:size]), self._buffer[size:]
        assert crc16_modbus(frame[:-2]) == frame[-2:], frame.hex()
        return Answer(frame[0], frame[1], frame[2:-2])

    async def exchange(self, pdu: bytes, unit: int = 1) -> Answer:
        self.write(rtu(pdu, unit))
        return await self.answer()

    async def no_answer(self) -> bool:
        """True when nothing at all arrives within NO_ANSWER_S (wall time: the wall_clock tests)."""
        await asyncio.sleep(NO_ANSWER_S)
        return not self._buffer

    async def until(self, condition, timeout_s: float = 5.0) -> None:
        """Wait (wall time) until the slave has handled what was written: on a busy machine socat may
        relay the bytes later than NO_ANSWER_S."""
        async with asyncio.timeout(timeout_s):
            while not condition():
                await asyncio.sleep(0.01)

    def close(self) -> None:
        self._loop.remove_reader(self.serial.fileno())
        self.serial.close()


@pytest.fixture
def pty_pair(tmp_path):
    exe = shutil.which("socat")
    assert exe, "socat is not installed: run .ci/run or `apt-get install socat`"
    a, b = tmp_path / "gateway-tty", tmp_path / "plc-tty"
    proc = subprocess.Popen([exe, f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 5.0  # socat is another process: wait in wall time (any loop)
        while not (a.exists() and b.exists()) and time.monotonic() < deadline:
            time.sleep(0.005)
        assert a.exists() and b.exists(), "socat did not create the pty pair"
        yield str(a), str(b)
    finally:
        proc.terminate()
        proc.wait(timeout=5)


def rtu_cell(gateway_tty: str, clock: Clock, baudrate: int = BAUD, unit_id: int = 1):
    config = link_config(free_tcp_port(), unit_id=unit_id)
    # Linux ptys reject parity settings (EINVAL), so the test line runs 8N1.
    config = dataclasses.replace(config, plc=dataclasses.replace(
        config.plc, rtu=RtuConfig(enabled=True, port=gateway_tty, baudrate=baudrate, parity="N")))
    return build_cell(config, clock)


def rtu_server(cell):
    (slave,) = [c for c in cell.components if type(c).__name__ == "PlcRtuSlave"]
    return slave.server


@pytest.mark.wall_clock  # the bytes travel through socat, another process: wall time
async def test_full_action_and_refusals_over_rtu(pty_pair):
    gateway_tty, plc_tty = pty_pair
    clock = Clock()
    cell = rtu_cell(gateway_tty, clock)
    action = SleepAction(3, clock, duration_s=1.0)
    cell.registry.register(action)
    async with cell:
        c = AsyncModbusSerialClient(plc_tty, framer=FramerType.RTU, baudrate=BAUD, parity="N", timeout=1,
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


REFUSED = [(name, pdu, 1) for name, pdu in UNSUPPORTED] + [(name, pdu, 3) for name, pdu in ILLEGAL_VALUES] \
    + [(name, pdu, 2) for name, pdu in ILLEGAL_ADDRESSES]


@pytest.mark.wall_clock
async def test_every_conformance_case_of_the_tcp_server_gets_the_same_answer_over_rtu(pty_pair, gateway_log):
    gateway_tty, plc_tty = pty_pair
    clock = Clock()
    cell = rtu_cell(gateway_tty, clock)
    async with cell:
        line = RtuLine(plc_tty, clock)
        try:
            for name, pdu, code in REFUSED:
                answer = await line.exchange(pdu)
                assert (answer.unit, answer.function_code, answer.exception) == (1, pdu[0] | 0x80, code), name
                event = cell.events.of_kind("modbus_refused")[-1]
                assert (event.fields["function_code"], event.fields["exception"]) == (pdu[0], code), name
            assert len(cell.events.of_kind("modbus_refused")) == len(REFUSED)
            # FC 5 with 0x1234 (and every other refusal) stored nothing and was no request edge
            assert cell.image.bits[Table.COIL][0] is False
            counts = await line.exchange(read_pdu(4, REQUEST_COUNT, 3))
            assert counts.data == b"\x06" + bytes(6)  # RequestCount, LastRefusal, RefusalCount all 0
            for name, pdu, data in ACCEPTED:
                answer = await line.exchange(pdu)
                assert (answer.function_code, answer.exception) == (pdu[0], None), name
                if data is not None:
                    assert answer.data == data, name
                else:
                    assert answer.data[0] == 2 * struct.unpack(">H", pdu[3:5])[0] == len(answer.data) - 1, name
            assert len(cell.events.of_kind("modbus_refused")) == len(REFUSED)
        finally:
            line.close()


@pytest.mark.wall_clock
async def test_bad_frames_garbage_other_slaves_and_broadcasts(pty_pair, gateway_log):
    gateway_tty, plc_tty = pty_pair
    clock = Clock()
    cell = rtu_cell(gateway_tty, clock)
    action, arg = entry("PlcAction").address, entry("TargetId").address
    read_action = read_pdu(3, action, 1)
    async with cell:
        server = rtu_server(cell)
        line = RtuLine(plc_tty, clock)
        try:
            # a bad CRC: discarded without an answer, recorded; the next good frame is answered
            bad = bytearray(rtu(struct.pack(">BHH", 6, action, 7)))
            bad[-1] ^= 0x01
            line.write(bytes(bad))
            assert await line.no_answer()
            await line.until(lambda: cell.events.of_kind("modbus_undecodable"))
            (event,) = cell.events.of_kind("modbus_undecodable")
            assert event.fields["bytes"] == 8 and event.fields["reason"] == "CRC check failed"
            assert (await line.exchange(read_action)).data == b"\x02\x00\x00"  # the write was not executed
            # garbage, then (in the same write, no silence between) a good frame: answered
            line.write(bytes([0x55, 0x03, 0xFF, 0x10, 0x99]) + rtu(struct.pack(">BHH", 6, action, 3)))
            answer = await line.answer()
            assert (answer.function_code, answer.data) == (6, struct.pack(">HH", action, 3))
            assert cell.events.of_kind("modbus_undecodable")[-1].fields["bytes"] == 5
            # garbage with a silence before the good frame
            line.write(bytes(range(0x80, 0xA8)))  # function code 0x81: no defined length
            await asyncio.sleep(20 * silence_s(BAUD))
            assert (await line.exchange(read_action)).data == b"\x02\x00\x03"
            assert len(cell.events.of_kind("modbus_undecodable")) == 3
            # only the first of each kind in 10 s is logged, and never the bytes
            lines = [r.getMessage() for r in gateway_log.records if "modbus_undecodable" in r.getMessage()]
            assert len(lines) == 1 and "0x55" not in lines[0] and "55 03" not in lines[0], lines
            # a frame in two pieces is one frame: without a pause, and with one longer than the silence
            # (a USB adapter's packets) but shorter than the allowance for the rest of a frame of known length
            whole = rtu(read_action)
            line.write(whole[:3])
            line.write(whole[3:])
            assert (await line.answer()).data == b"\x02\x00\x03"
            line.write(whole[:3])
            await asyncio.sleep(6 * silence_s(BAUD))
            assert 6 * silence_s(BAUD) < REST_ALLOWANCE_S
            line.write(whole[3:])
            assert (await line.answer()).data == b"\x02\x00\x03"
            # another slave's request: no answer, no event (other slaves share the line)
            line.write(rtu(read_action, unit=2))
            line.write(rtu(struct.pack(">BHH", 6, action, 9), unit=247))
            assert await line.no_answer()
            await line.until(lambda: server.other_units >= 2)
            assert server.other_units == 2
            # broadcast (address 0): a write is executed and never answered
            line.write(rtu(struct.pack(">BHH", 6, arg, 4), unit=0))
            assert await line.no_answer()
            assert (await line.exchange(read_pdu(3, arg, 1))).data == b"\x02\x00\x04"
            # a broadcast read, and a refused broadcast write: not executed, not answered, recorded
            refused = len(cell.events.of_kind("modbus_refused"))
            line.write(rtu(read_action, unit=0))
            line.write(rtu(struct.pack(">BHH", 5, 0, 0x1234), unit=0))
            line.write(rtu(struct.pack(">BHH", 6, entry("HoldingHandshakeStatus").address, 1), unit=0))  # read-only
            assert await line.no_answer()
            await line.until(lambda: len(cell.events.of_kind("modbus_refused")) >= refused + 3)
            late = cell.events.of_kind("modbus_refused")[refused:]
            assert [(e.fields["function_code"], e.fields["exception"], e.fields.get("answered")) for e in late] == [
                (3, 1, False), (5, 3, False), (6, 2, None)]  # the last refused by the register map
            assert cell.image.bits[Table.COIL][0] is False
            assert (await line.exchange(read_pdu(4, REQUEST_COUNT, 3))).data == b"\x06" + bytes(6)
        finally:
            line.close()


@pytest.mark.wall_clock
async def test_mbpoll_talks_to_the_rtu_slave(pty_pair, gateway_log):
    exe = shutil.which("mbpoll")
    assert exe, "mbpoll is not installed: run .ci/run or `apt-get install mbpoll`"
    gateway_tty, plc_tty = pty_pair
    clock = Clock()
    cell = rtu_cell(gateway_tty, clock)
    arg = entry("TargetId").address
    async with cell:

        async def mbpoll(*args: str) -> tuple[int, str]:
            proc = await asyncio.create_subprocess_exec(exe, "-m", "rtu", "-b", str(BAUD), "-P", "none", "-a", "1",
                                                        "-0", "-1", "-o", "1", *args, stdout=asyncio.subprocess.PIPE,
                                                        stderr=asyncio.subprocess.STDOUT)
            out, _ = await proc.communicate()
            return proc.returncode or 0, out.decode()

        rc, out = await mbpoll("-t", "4", "-r", str(arg), plc_tty, "6")
        assert rc == 0, out
        assert cell.image.words[Table.HOLDING][arg] == 6
        rc, out = await mbpoll("-t", "4", "-r", str(arg), plc_tty)
        assert rc == 0 and dict(_VALUE.findall(out)) == {str(arg): "6"}, out
        rc, out = await mbpoll("-t", "1", "-r", "0", "-c", str(DISCRETES), plc_tty)  # RobotReady, Busy, Done, Error
        assert rc == 0 and dict(_VALUE.findall(out)) == {"0": "1", "1": "0", "2": "0", "3": "0"}, out
        rc, out = await mbpoll("-t", "0", "-r", "0", "-c", str(COILS + 1), plc_tty)  # past the last coil
        assert rc != 0 and "Illegal data address" in out, out
        # FC 17 report slave id (not served): mbpoll 1.0 prints no error for it, but -v shows the frames
        rc, out = await mbpoll("-v", "-u", plc_tty)
        assert "[01][11][C0][2C]" in out and "<01><91><01><8C><50>" in out, out  # exception 1
    refused = cell.events.of_kind("modbus_refused")
    assert [(e.fields["function_code"], e.fields["exception"]) for e in refused] == [(1, 2), (17, 1)]


async def first_piece(cell, line: RtuLine, piece: bytes) -> None:
    """Write `piece` and wait (cell time held) until the slave has it."""
    handler = rtu_server(cell).handler
    line.write(piece)
    with line.clock.hold("the first piece through socat"):
        while not handler.pending_bytes:
            await asyncio.sleep(0)


async def test_a_frame_in_pieces_is_not_cut_by_a_jump_of_the_virtual_time(pty_pair, gateway_log):
    """On the VirtualTimeLoop: the rest of a frame still in socat is invisible to the loop, which would
    jump to the silence timer at once; the slave holds the cell time and measures the silence in wall time."""
    gateway_tty, plc_tty = pty_pair
    clock = Clock()
    baud = 600  # a silence of 64 ms of wall time (+ 50 ms for the rest of a frame): socat relays far faster
    cell = rtu_cell(gateway_tty, clock, baudrate=baud)
    async with cell:
        assert clock.virtual
        line = RtuLine(plc_tty, clock, baudrate=baud)
        try:
            whole = rtu(read_pdu(3, 0, 1))
            await first_piece(cell, line, whole[:3])
            line.write(whole[3:])  # in flight in socat: the loop sees nothing to do
            # without the slave's hold the loop would jump to the silence timer (64 ms of cell time) now
            await clock.sleep(0.5)
            assert not cell.events.of_kind("modbus_undecodable")
            answer = await line.answer()
            assert (answer.function_code, answer.exception, answer.data) == (3, None, b"\x02\x00\x00")
            # an unfinished frame is discarded once the line has been silent that long in wall time
            await first_piece(cell, line, whole[:3])
            await clock.sleep(0.5)
            assert [e.fields["bytes"] for e in cell.events.of_kind("modbus_undecodable")] == [3]
            assert (await line.exchange(read_pdu(3, 0, 1))).exception is None
        finally:
            line.close()


@pytest.mark.wall_clock
async def test_unit_id_0_answers_every_slave_address_on_a_point_to_point_line(pty_pair, gateway_log):
    gateway_tty, plc_tty = pty_pair
    clock = Clock()
    cell = rtu_cell(gateway_tty, clock, unit_id=0)
    async with cell:
        line = RtuLine(plc_tty, clock)
        try:
            for unit in (1, 17, 247):
                answer = await line.exchange(read_pdu(2, 0, 1), unit=unit)
                assert (answer.unit, answer.function_code, answer.data) == (unit, 2, b"\x01\x01")
            line.write(rtu(read_pdu(2, 0, 1), unit=248))  # reserved address
            line.write(rtu(struct.pack(">BHH", 6, entry("TargetId").address, 2), unit=0))  # broadcast
            assert await line.no_answer()
            await line.until(lambda: cell.image.words[Table.HOLDING][entry("TargetId").address] == 2)
            assert not cell.events.of_kind("modbus_refused")
        finally:
            line.close()
