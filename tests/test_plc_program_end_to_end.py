"""The shipped line programme (plc_programs/iec61131), executed scan by scan by the ST interpreter,
against the real gateway over Modbus TCP: calibration and a good part, refusals, a PLC-side
timeout, the heartbeat, and (wall clock) `gateway plc run` processes against one `gateway up`
process: calibration, a good and a bad part to Done, then an inspection with the gateway killed.

In cell time the gateway's simulated cell runs in the same virtual-time loop as the interpreter:
the programme's timers and the gateway's cycle share one clock.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gateway.demo import demo_cell
from gateway.plc.register_map import ErrorID
from gateway.st.modbus_block import ModbusClientBinding
from gateway.st.rehearsal import DEFAULT_PROGRAM_DIR, load_line_program, rehearse
from gateway.storage import Store
from runtime.modbus_client import CellModbusTcpClient
from sim_devices.world import load_world
from tests.test_end_to_end import _config_file, _points, _start_gateway

ERR_PLC_TIMEOUT, ERR_PLC_TRANSFER = 0xF001, 0xF002
#: F_ActionTimeout's entries for calibration and inspection (tests/plc_programs checks the table)
SHIPPED_CYCLE_TIMEOUT_S = 1860.0
#: the timeout FB_GatewayAction had before: shorter than every cycle
OLD_TIMEOUT_S = 120.0
#: nVerdict of a good part: 1 pass, or 3 undecided (a value within its expanded uncertainty of a limit)
GOOD_PART = (1, 3)
#: nVerdict of the part with deviations: failed (2), or undecided (3) within U of the limits
BAD_PART = (2, 3)


@pytest.mark.timeout(600)  # 780 s of cell time: about 16 s of wall time idle, several times that when loaded
async def test_calibration_and_a_good_part_run_to_done_through_the_st_programme(tmp_path) -> None:
    # the bad part: test_gateway_plc_run_drives_both_inspections_against_gateway_up_and_reports_it_killed
    cell = demo_cell(tmp_path)
    async with cell:
        port = cell.config.plc.port
        calibration = await rehearse("127.0.0.1", port, 10, clock=cell.clock)
        good = await rehearse("127.0.0.1", port, 11, 1, clock=cell.clock)
        _calibration_done(calibration.as_json(), cell.store)
        outputs = _part_done(good.as_json(), cell.store, 2, "default")
        assert (outputs["nVerdict"], outputs["xPartOk"]) == (1, True)  # one loop, one seed: the same every run
        assert cell.store.run(2).status == "passed"
    for result in (calibration, good):
        assert OLD_TIMEOUT_S < result.cell_time_s < SHIPPED_CYCLE_TIMEOUT_S  # T#120S would have given up
        assert result.scans >= result.cell_time_s / 0.01 - 1  # a scan every 10 ms of cell time


def _ran_to_done(result: dict) -> dict:
    """The programme's outputs, once it is checked that the action ended with Done and nothing failed."""
    assert result["done"] and not result["error"] and result["error_id"] == 0, result
    assert result["plc_error"] is None and result["modbus_failures"] == 0, result
    assert result["outputs"]["xGatewayAlive"] and not result["timed_out"]
    return result["outputs"]


def _calibration_done(result: dict, store: Store) -> None:
    """What `gateway plc run` printed for the cell's first run, a calibration, and what is stored."""
    outputs = _ran_to_done(result)
    assert outputs["nRunId"] == 1 and store.run(1).status == "done"
    assert outputs["nVerdict"] == 1 and 0 < outputs["rCalibResidualRms"] < 0.1  # robot repeatability 0.04 mm + noise


def _part_done(result: dict, store: Store, run_id: int, world: str, within_u: float = 1.5) -> dict:
    """What `gateway plc run` printed for inspection `run_id` of the part of `world` (plan 1), against
    the store and the simulated world's truth (diameter and axis angle within `within_u` U); returns the
    programme's outputs."""
    outputs, part = _ran_to_done(result), load_world(world).part
    assert outputs["nRunId"] == run_id and len(store.points(run_id)) == 48  # plan 1: every point
    assert store.run(run_id).status == {1: "passed", 2: "failed", 3: "undecided"}[outputs["nVerdict"]]
    assert (outputs["xPartOk"], outputs["xPartUndecided"]) == (outputs["nVerdict"] == 1, outputs["nVerdict"] == 3)
    stored = {r["name"]: r for r in store.results(run_id)}
    # the floats the ST decoded from the registers are the stored values (float32 on the wire)
    for name, var in (("diameter", "rDiameter"), ("axis_angle", "rAxisAngle"), ("thickness_min", "rThicknessMin")):
        assert outputs[var] == pytest.approx(stored[name]["actual"], rel=1e-6, abs=1e-6), name
    for name, var in (("diameter", "rDiameterU"), ("axis_angle", "rAxisAngleU")):
        assert outputs[var] == pytest.approx(stored[name]["expanded"], rel=1e-6), name
    # against the simulated world's truth, as tests/test_end_to_end.py on the full cell: within 1.5 U
    # (3 sigma) in the same loop (one seeded draw); against a `gateway up` process every run is a new
    # draw (the wall-time PLC starts each cycle at another cell time), so there 2 U (4 sigma) keeps the
    # test from failing on the tail of the noise; the angle is a magnitude, noise only adds to it
    assert abs(outputs["rDiameter"] - part.cylinder_inner_diameter) <= within_u * outputs["rDiameterU"]
    assert abs(outputs["rAxisAngle"] - part.cylinder_tilt_deg) <= within_u * outputs["rAxisAngleU"]
    # the thinnest of the ring's 12 points: each point's thickness has U about 0.04 mm (k = 2); the minimum
    # of the 12 on the good part lies about 1.6 sigma below the truth (0.038 mm, sd 0.012 mm in 19 runs
    # against gateway up, the lowest 0.071 mm), 5 sigma (2.5 U) at most; of the 2 points in the bad
    # part's thin segment, one lies below truth + U but for 1 in 2000
    thinnest, u = part.ring_thickness - part.thinning, stored["thickness_min"]["expanded"]
    assert thinnest - 2.5 * u < outputs["rThicknessMin"] < thinnest + u
    return outputs


async def test_refused_requests_end_with_the_gateways_error_id(tmp_path) -> None:
    cell = demo_cell(tmp_path)
    async with cell:
        port = cell.config.plc.port
        unknown = await rehearse("127.0.0.1", port, 99, clock=cell.clock)
        uncalibrated = await rehearse("127.0.0.1", port, 11, 1, clock=cell.clock)
    assert (unknown.done, unknown.error, unknown.error_id, unknown.plc_error) == (False, True,
                                                                                 ErrorID.UNKNOWN_ACTION, None)
    assert (uncalibrated.error, uncalibrated.error_id) == (True, ErrorID.NO_CALIBRATION)
    assert unknown.outputs["nErrorID"] == ErrorID.UNKNOWN_ACTION and not unknown.outputs["xPartOk"]


async def test_a_shortened_timeout_literal_makes_the_programme_report_its_own_timeout(tmp_path) -> None:
    program = tmp_path / "iec61131"
    shutil.copytree(DEFAULT_PROGRAM_DIR, program)
    table = program / "F_ActionTimeout.st"
    shipped = "ACTION_WORKSPACE_CALIBRATION:\n        F_ActionTimeout := T#1860S;"
    assert shipped in table.read_text()
    table.write_text(table.read_text().replace(shipped, shipped.replace("T#1860S", "T#5S")))
    cell = demo_cell(tmp_path)
    async with cell:
        result = await rehearse("127.0.0.1", cell.config.plc.port, 10, directory=program, clock=cell.clock)
        probe = CellModbusTcpClient("127.0.0.1", port=cell.config.plc.port)
        await probe.connect()
        flags = (await probe.read_discrete_inputs(0, count=4, device_id=1)).bits[:4]
        probe.close()
    assert (result.done, result.error, result.error_id) == (False, True, 0)
    assert (result.plc_error, result.plc_error_name) == (ERR_PLC_TIMEOUT, "ERR_PLC_TIMEOUT")
    # Execute edge in scan 1 (10 ms), the timer starts with Busy in scan 2 (20 ms), 5 s later Q
    assert result.cell_time_s == pytest.approx(5.02, abs=0.0011)
    assert flags[1] is True  # the gateway is still Busy with the calibration the PLC gave up on


async def test_the_heartbeat_is_checked_every_scan_idle_and_drops_2_s_after_the_gateway_stops(tmp_path) -> None:
    cell = demo_cell(tmp_path)
    alive_while_up, changes = [], []
    binding = ModbusClientBinding("127.0.0.1", cell.config.plc.port)
    prg = load_line_program(DEFAULT_PROGRAM_DIR, binding)  # no part: the programme idles
    clock = cell.clock
    t0 = clock.now()

    def scan() -> None:
        before = prg.get("aInputs")[0]
        prg.scan(round((clock.now() - t0) * 1000))
        if prg.get("aInputs")[0] != before:
            changes.append(clock.now())

    async with cell:
        while clock.now() - t0 < 10.0:  # five times the 2 s the old programme stayed alive while idle
            scan()
            if clock.now() - t0 > 0.2:
                alive_while_up.append(prg.get("xGatewayAlive"))
            await clock.sleep(0.01)
    stopped = clock.now()
    lost_at = None
    while clock.now() - stopped < 5.0 and lost_at is None:
        scan()
        if not prg.get("xGatewayAlive"):
            lost_at = clock.now()
        await clock.sleep(0.01)
    binding.close()
    assert alive_while_up and all(alive_while_up)
    assert len(changes) >= 18  # the heartbeat changes every 0.5 s, seen by the idle status poll
    assert prg.get("fbGateway.Busy") is False and binding.failures > 0  # the polls after the stop failed
    assert lost_at is not None
    # the TON starts the scan after the last change and runs T_HEARTBEAT_LOST = 2 s
    assert lost_at - changes[-1] == pytest.approx(2.01, abs=0.0011)


def _plc_run(port: int, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "gateway", "plc", "run", "--port", str(port), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen, timeout: float) -> tuple[int, dict]:
    out, err = proc.communicate(timeout=timeout)
    assert out.strip(), err
    return proc.returncode, json.loads(out)


def _paced_cell_config(tmp_path: Path) -> tuple[Path, int]:
    """tests.test_end_to_end's `gateway up` configuration, as fast as the simulated cell computes
    (docs/plc-runtime.md, "Against `gateway up`"): paced x100, which it reaches only while
    quiescent; the Automation Interface lines in-process ([io] backend "virtual") instead of its
    Modbus I/O module polled every 2-10 ms of cell time (that link is tested by the other
    end-to-end tests); no idle disconnect, as 60 cell seconds are 0.6 s of wall time at x100."""
    config, port = _config_file(tmp_path)
    text = config.read_text()
    for old, new in (("time_scale = 50.0", "time_scale = 100.0"), ('backend = "modbus"', 'backend = "virtual"'),
                     ("idle_timeout_s = 60.0", "idle_timeout_s = 0.0")):
        assert old in text
        text = text.replace(old, new)
    config.write_text(text)
    return config, port


@pytest.mark.wall_clock  # `gateway up` and `gateway plc run` are processes of their own, in wall time
@pytest.mark.timeout(900)  # four cycles: 24-29 s of wall time idle, 47-63 s beside two CPU burners
def test_gateway_plc_run_drives_both_inspections_against_gateway_up_and_reports_it_killed(tmp_path) -> None:
    config, port = _paced_cell_config(tmp_path)
    db = tmp_path / "gateway.sqlite3"
    gateway = _start_gateway(config)
    interrupted = None
    try:
        calibration = _done(_plc_run(port, "--action", "10"))
        good = _done(_plc_run(port, "--action", "11", "--plan", "1"))
        # the line seats the deviating part (SPEC 6.2) in the running cell, between two cycles
        seated = subprocess.run([sys.executable, "-m", "gateway", "sim", "fault", "deviating-part",
                                 "--config", str(config), "--timeout", "60"],
                                capture_output=True, text=True, timeout=120)
        assert seated.returncode == 0 and json.loads(seated.stdout)["kind"] == "deviating-part", seated.stderr
        bad = _done(_plc_run(port, "--action", "11", "--plan", "1"))
        interrupted = _plc_run(port, "--action", "11", "--plan", "1")
        deadline = time.monotonic() + 300
        while _points(db, 4) < 1:  # mid-run: the first point of run 4 is stored
            assert time.monotonic() < deadline and interrupted.poll() is None
            time.sleep(0.05)
        os.kill(gateway.pid, signal.SIGKILL)
        gateway.wait(timeout=30)
        rc, killed = _finish(interrupted, 120)
    finally:
        if gateway.poll() is None:
            gateway.kill()
        if interrupted is not None and interrupted.poll() is None:
            interrupted.kill()
    assert rc == 1 and not killed["done"] and killed["error"], killed
    assert (killed["plc_error"], killed["plc_error_name"], killed["error_id"]) == (ERR_PLC_TRANSFER,
                                                                                   "ERR_PLC_TRANSFER", 0)
    assert killed["modbus_failures"] >= 1 and killed["outputs"]["nErrorID"] == ERR_PLC_TRANSFER
    with Store(db) as store:
        _calibration_done(calibration, store)
        # the good part is not failed: passed, or undecided where a value's U reaches a limit (ISO 14253-1)
        assert _part_done(good, store, 2, "default", within_u=2.0)["nVerdict"] in GOOD_PART
        # the bad part is not passed: failed, or undecided where every deviating value measures within U of
        # its limit (its values against the truth: _part_done)
        assert _part_done(bad, store, 3, "deviating", within_u=2.0)["nVerdict"] in BAD_PART
        verdicts = {r["name"]: r["verdict"] for r in store.results(3)}
        # tilted 1.2 deg against at most 1 deg: fail, or undecided when it measures within U of 1 deg
        assert verdicts["axis_angle"] in ("fail", "undecided") and verdicts["diameter"] == "pass"
        # the 1.85 mm segment against 2 -0.1: undecided when its thinnest point measures within U of 1.9
        assert verdicts["thickness_min"] in ("fail", "undecided")
        assert store.run(4).status == "running" and len(store.points(4)) >= 1  # the gateway died mid-run


def _done(proc: subprocess.Popen) -> dict:
    rc, result = _finish(proc, 600)
    assert rc == 0, result
    return result
