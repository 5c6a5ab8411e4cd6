"""Black box: the outside tool mbpoll drives one full action, with addresses from `gateway regmap --format json`.

mbpoll is installed by .ci/run (and on this development machine); a missing mbpoll fails the test.
"""

from __future__ import annotations

import asyncio
import json
import re
import shutil
import subprocess
import sys
from typing import ClassVar

import numpy as np
import pytest

from runtime.clock import Clock
from tests.gateway.plc.helpers import BenchTracker, running_cell

_VALUE = re.compile(r"^\[(\d+)\]:\s+(\S+)", re.MULTILINE)


@pytest.fixture(scope="module")
def regmap() -> dict[str, dict]:
    out = subprocess.run([sys.executable, "-m", "gateway", "regmap", "--format", "json"], check=True,
                         capture_output=True, text=True).stdout
    return {r["name"]: r for r in json.loads(out)}


class Mbpoll:
    """mbpoll against one TCP port, 0-based addresses, one poll per call."""

    TYPES: ClassVar[dict[tuple[str, str], str]] = {
        ("coil", "bool"): "0", ("discrete", "bool"): "1", ("input", "u16"): "3", ("holding", "u16"): "4",
        ("input", "f32"): "3:float", ("holding", "f32"): "4:float", ("input", "u32"): "3:int",
    }

    def __init__(self, port: int) -> None:
        exe = shutil.which("mbpoll")
        assert exe, "mbpoll is not installed: run .ci/run or `apt-get install mbpoll`"
        self.exe, self.port = exe, port
        self.clock = Clock()

    async def __call__(self, reg: dict, *values: str, count: int = 1) -> dict[int, str]:
        kind = self.TYPES[(reg["table"], reg["type"])]
        args = [self.exe, "-m", "tcp", "-p", str(self.port), "-a", "1", "-0", "-1", "-B", "-o", "2",
                "-t", kind, "-r", str(reg["address"]), *([] if values else ["-c", str(count)]), "127.0.0.1", *values]
        # mbpoll is a participant the cell clock cannot see: the cell time stands still while it runs
        with self.clock.hold("mbpoll"):
            proc = await asyncio.create_subprocess_exec(*args, stdout=asyncio.subprocess.PIPE,
                                                        stderr=asyncio.subprocess.PIPE)
            out, err = await proc.communicate()
        assert proc.returncode == 0, f"mbpoll failed: {' '.join(args)}\n{out.decode()}\n{err.decode()}"
        return {int(a): v for a, v in _VALUE.findall(out.decode())}


async def test_mbpoll_drives_a_stationary_measurement(regmap):
    clock = Clock()  # cell time: it stands still while mbpoll runs, so mbpoll sees Busy during the 5 s
    tracker = BenchTracker(clock)
    async with running_cell(clock, tracker=tracker) as cell:
        mb = Mbpoll(cell.config.plc.port)
        await clock.sleep(1.0)  # let the cell come up (RobotReady)
        ready = regmap["RobotReady"]
        assert (await mb(ready, count=4))[ready["address"]] == "1"
        await mb(regmap["StationaryMode"], "2")
        await mb(regmap["PlcAction"], "2")
        await mb(regmap["PlcActionRequest"], "1")
        await mb(regmap["PlcActionRequest"], "0")
        busy = await mb(ready, count=4)
        for _ in range(200):
            flags = await mb(ready, count=4)
            if flags[regmap["Done"]["address"]] == "1" or flags[regmap["Error"]["address"]] == "1":
                break
            await clock.sleep(0.2)
        x = regmap["MeasX"]
        meas = await mb(x, count=3)
        error_id = await mb(regmap["ErrorID"])
        status = await mb(regmap["MeasTrackerStatus"])
    assert busy[regmap["Busy"]["address"]] == "1" and busy[ready["address"]] == "0"
    assert flags[regmap["Done"]["address"]] == "1" and error_id[regmap["ErrorID"]["address"]] == "0"
    got = [float(meas[x["address"] + 2 * i]) for i in range(3)]
    expected = [float(np.float32(v)) for v in tracker.measurement.position_mm]
    assert got == pytest.approx(expected, rel=5e-6)  # mbpoll prints 6 significant digits
    assert int(status[regmap["MeasTrackerStatus"]["address"]]) == tracker.measurement.status
    assert tracker.calls == [("stationary", 2)]


async def test_mbpoll_sees_exception_2_on_a_read_only_write(regmap):
    clock = Clock()
    async with running_cell(clock) as cell:
        exe = shutil.which("mbpoll")
        assert exe, "mbpoll is not installed: run .ci/run or `apt-get install mbpoll`"
        reg = regmap["HoldingHeartbeat"]
        with clock.hold("mbpoll"):
            proc = await asyncio.create_subprocess_exec(
                exe, "-m", "tcp", "-p", str(cell.config.plc.port), "-a", "1", "-0", "-1", "-o", "2", "-t", "4", "-r",
                str(reg["address"]), "127.0.0.1", "5", stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.STDOUT)
            out, _ = await proc.communicate()
        assert proc.returncode != 0 and "Illegal data address" in out.decode()
        assert cell.events.of_kind("modbus_refused")[-1].fields["exception"] == 2
