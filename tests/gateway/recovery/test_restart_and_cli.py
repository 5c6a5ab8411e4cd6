"""`gateway up` killed mid-run and restarted: every committed point is kept and the interrupted run
is marked aborted; the PLC sees Error, ErrorID 320 and the interrupted RunId until it acknowledges;
`gateway sim fault` rehearses a fault on the running cell from another process.

The gateway runs in its own process (paced virtual time x100, virtual I/O); the line PLC here runs in wall time.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys

import pytest

from gateway.plc.register_map import CellStatus, ErrorID
from gateway.storage import Store
from runtime.clock import Clock
from sim_devices.line_plc import SimLinePlc
from sim_devices.line_plc import addresses as addr
from tests.conftest import free_tcp_port
from tests.test_end_to_end import _points, _start_gateway
from tests.test_plc_program_end_to_end import _paced_cell_config


def sim_fault(config, *args: str, timeout: str = "10") -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gateway", "sim", "fault", *args, "--config", str(config),
                           "--timeout", timeout], capture_output=True, text=True, timeout=60)


async def cell_status(plc: SimLinePlc) -> int:
    return int(await plc.read_value(addr.CELL_STATUS, "u16"))


async def wait_status(plc: SimLinePlc, wanted: set[int], timeout_s: float = 30.0) -> int:
    deadline = asyncio.get_running_loop().time() + timeout_s
    while (status := await cell_status(plc)) not in wanted:
        assert asyncio.get_running_loop().time() < deadline, f"CellStatus stayed {status}, wanted {wanted}"
        await asyncio.sleep(0.02)
    return status


def stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=90)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise AssertionError("gateway up did not stop on SIGTERM: " + "".join(proc.output[-20:])) from None
    return "".join(proc.output)  # type: ignore[attr-defined]


@pytest.mark.timeout(600)  # two gateway processes, a calibration and an inspection: minutes on a loaded machine
@pytest.mark.wall_clock
async def test_restart_mid_run_is_reported_until_acknowledged_and_faults_rehearse_from_the_cli(tmp_path) -> None:
    # paced x100 with the Automation Interface lines in-process (the PLC here waits in wall time): an
    # inspection lasts seconds, time enough to kill it mid-run
    config, port = _paced_cell_config(tmp_path)
    db = tmp_path / "gateway.sqlite3"
    proc = _start_gateway(config)
    try:
        plc = SimLinePlc("127.0.0.1", port, clock=Clock())
        plc.ready_timeout_s = 120.0
        async with plc:
            assert (await plc.run_cycle(10)).done
            await plc.start_action(11, {"PlanNumber": 1})
            while _points(db, 2) < 5:
                await asyncio.sleep(0.05)
        committed = _points(db, 2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        first_output = stop(proc)
    assert Store(db).run(2).status == "running"  # killed mid-run: nobody closed it
    proc = _start_gateway(config)
    try:
        plc = SimLinePlc("127.0.0.1", port, clock=Clock())
        plc.ready_timeout_s = 120.0
        plc.action_timeout_s = 120.0
        async with plc:
            # the PLC is told at once: Error, ErrorID 320, the interrupted run in RunId
            flags = await plc.flags()
            assert flags.error and not flags.busy and not flags.done and not flags.robot_ready
            assert int(await plc.read_value(addr.ERROR_ID, "u16")) == ErrorID.RUN_INTERRUPTED_BY_RESTART
            assert int(await plc.read_value(addr.RUN_ID, "u32")) == 2
            assert await wait_status(plc, {CellStatus.RESTART_UNACKNOWLEDGED}) == CellStatus.RESTART_UNACKNOWLEDGED
            with Store(db) as store:  # kill -9 lost nothing: every committed point, the calibration and its run
                assert store.run(2).status == "aborted" and "restarted" in store.run(2).reason
                assert len(store.points(2)) >= committed
                assert store.run(1).status == "done" and store.calibration() is not None
            # any other request is answered with 320 and the RunId stays shown
            await plc.start_action(11, {"PlanNumber": 1}, wait_ready=False)
            refused = await plc.finish_action(11)
            assert refused.error and refused.error_id == ErrorID.RUN_INTERRUPTED_BY_RESTART
            assert int(await plc.read_value(addr.RUN_ID, "u32")) == 2
            assert int(await plc.read_value(addr.LAST_REFUSAL, "u16")) == ErrorID.RUN_INTERRUPTED_BY_RESTART

            # rehearse a fault from another process: WATCHDOG held low until cleared
            applied = sim_fault(config, "watchdog-loss", "--duration", "0")
            assert applied.returncode == 0, applied.stderr
            answer = json.loads(applied.stdout)
            assert answer["kind"] == "watchdog-loss" and answer["until"] is None and answer["applied_at"] > 0
            assert await wait_status(plc, {CellStatus.AUTOMATION_WATCHDOG_LOW}) == CellStatus.AUTOMATION_WATCHDOG_LOW
            await plc.start_action(90, wait_ready=False)  # refused while the condition lasts
            early = await plc.finish_action(90)
            assert early.error and early.error_id == ErrorID.NOT_READY
            cleared = sim_fault(config, "clear")
            assert cleared.returncode == 0 and "watchdog-loss" in json.loads(cleared.stdout)["effect"]
            assert await wait_status(plc, {CellStatus.FAULT_LATCHED}) == CellStatus.FAULT_LATCHED  # a reset is due
            bad = sim_fault(config, "io-mute", "--duration", "-1")
            assert bad.returncode == 2 and "--duration must be" in bad.stderr

            # action 90 acknowledges the interrupted run and resets the supervisor; the next cycle passes
            await plc.start_action(90, wait_ready=False)
            reset = await plc.finish_action(90)
            assert reset.done and reset.error_id == 0, reset
            await plc.wait_for(lambda f: f.robot_ready, 60.0, "RobotReady after the acknowledgement")
            assert await cell_status(plc) == CellStatus.READY
            again = await plc.run_cycle(11, {"PlanNumber": 1})
            assert again.done and int(again.results["RunId"]) == 3, again
    finally:
        second_output = stop(proc)
    with Store(db) as store:
        # the good part is not failed: passed, or undecided where a value's U reaches a limit
        assert store.run(3).status in ("passed", "undecided") and len(store.points(3)) == 48
    for output in (first_output, second_output):
        assert "Traceback" not in output, output[-3000:]
    assert "run 2 was interrupted by a restart" in second_output


@pytest.mark.wall_clock
def test_sim_fault_without_a_cell_says_so(tmp_path) -> None:
    config = tmp_path / "cell.toml"
    config.write_text(f"[tracker]\nkind = \"simulated\"\nendpoint = \"tcp/127.0.0.1:{free_tcp_port()}\"\n")
    result = sim_fault(config, "beam-lost", timeout="1")
    assert result.returncode == 2 and "no simulated cell reachable at tcp/127.0.0.1:" in result.stderr
    assert "is `gateway up` running" in result.stderr
    assert "Traceback" not in result.stderr
