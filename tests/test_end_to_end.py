"""End to end over the real transports: the demo's numbers against the simulated world's truth,
WATCHDOG loss mid-cycle, exports that reproduce the stored values. (A gateway killed mid-run and
restarted: tests/gateway/recovery/test_restart_and_cli.py.)

The simulated line PLC talks Modbus TCP to the gateway, the gateway reaches the simulated
Automation Interface as a Modbus TCP I/O module, the tracker over Zenoh and the robot (simulated
KR C4) over EthernetKRL XML on TCP, all on
127.0.0.1, in scaled time.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gateway.cell import default_config_text
from gateway.demo import DemoResult, demo_cell, run_demo
from gateway.plc.register_map import ErrorID
from gateway.storage import Store
from runtime.clock import run
from runtime.zenoh_session import ZenohEndpoints, open_session
from sim_devices.line_plc import SimLinePlc
from tests.conftest import free_tcp_port


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> tuple[DemoResult, list[str], list[dict], Path]:
    """Run the whole demo once (about a minute); collect its output and the plant-bus messages."""
    workdir = tmp_path_factory.mktemp("demo")
    lines: list[str] = []
    published: list[dict] = []
    lock = threading.Lock()
    opened: list = []

    def subscribe(cell) -> None:  # a plant system on the cell's Zenoh router, as a client
        session = open_session(ZenohEndpoints(mode="client", connect=(cell.config.tracker.endpoint,)))

        def on_sample(sample) -> None:
            with lock:
                published.append(json.loads(sample.payload.to_string()))

        prefix = f"{cell.config.cycles.plant_prefix}/cell/{cell.config.cycles.cell_id}/runs/*"
        opened.extend([session.declare_subscriber(prefix, on_sample), session])

    try:
        result = run(run_demo(workdir, out=lines.append, tty=False, on_started=subscribe), virtual=True)
        deadline = time.monotonic() + 10.0  # the plant system is outside the cell: its samples come in wall time
        while time.monotonic() < deadline:
            with lock:
                if {m["run_id"] for m in published} >= {2, 3}:
                    break
            time.sleep(0.01)
    finally:
        if opened:
            opened[0].undeclare()
            opened[1].close()
    return result, lines, published, workdir


def test_calibration_recovers_the_true_transforms(demo) -> None:
    result, _, _, _ = demo
    for name, row in result.calibration["transforms"].items():
        assert row["translation_error_mm"] < 0.05, name
        assert row["rotation_error_deg"] < 0.01, name
    assert result.calibration["position_rms_mm"] < 0.1  # robot repeatability 0.04 mm + tracker noise
    # the table alignment's uncertainty from the noise model covers its error against the truth
    quality, dkp = result.calibration["quality"], result.calibration["transforms"]["T_tracker_dkp"]
    assert 0.001 < quality["dkp_position_u_mm"] < 0.02 and 0.0002 < quality["dkp_rotation_u_deg"] < 0.01
    assert dkp["translation_error_mm"] <= 2 * quality["dkp_position_u_mm"]
    assert dkp["rotation_error_deg"] <= 2 * quality["dkp_rotation_u_deg"]
    assert 0 < quality["c1_diameter_u_mm"] < 0.02  # 8 touches, each with the tracker's and the latch's noise


def test_inspection_values_match_ground_truth(demo) -> None:
    result, _, _, workdir = demo
    outside_U: list[str] = []
    for inspection in result.inspections:
        rows = {r["name"]: r for r in inspection["rows"]}
        # Within the noise: 3 sigma of the fit's own diameter uncertainty (about 0.007 mm from 24
        # points with the AT960's noise and the robot's touch latch), and never worse than 0.02 mm.
        with Store(workdir / "gateway.sqlite3") as store:
            bore = {f["name"]: f["result"] for f in store.features(inspection["run_id"])}["bore"]
        sigma_diameter = 2.0 * bore["std"]["radius_mm"]
        assert 0.001 < sigma_diameter < 0.01
        assert abs(rows["diameter"]["error"]) < min(3.0 * sigma_diameter, 0.02)
        # the angle is a magnitude: noise (~0.03 deg per axis from 3 rings 9 mm apart) only adds to it
        assert abs(rows["axis_angle"]["error"]) < 0.1
        for name in ("thickness_min", "thickness_max", "thickness_mean"):
            assert abs(rows[name]["error"]) < 0.05, name
        assert inspection["thickness_point_error_max_mm"] < 0.06
        # every part is seated with its own placement error (0.3 mm / 0.3 deg / 0.1 deg 1-sigma):
        # the cycle finds it from the measured pad plane and bore axis
        placement = {r["name"]: r for r in inspection["rows"] if r["feature"] == "placement"}
        for axis in "xyz":
            assert abs(placement[f"offset_{axis}"]["error"]) < 0.03, axis
        assert abs(placement["tilt"]["error"]) < 0.03
        # the reported expanded uncertainty against the error vs the truth on the full simulated cell: U
        # (k = 2) covers about 95 % of errors, so of 14 values one may lie outside U; none lies beyond
        # 1.5 U (3 sigma). The 95 % coverage itself is the Monte Carlo over held-out parts
        # (tests/gateway/cycles/test_uncertainty_coverage.py).
        for name in ("diameter", "axis_angle", "thickness_mean", "offset_x", "offset_y", "offset_z", "tilt"):
            row = rows[name] if name in rows else placement[name]
            assert row["U"] is not None and 0 < row["U"] < 0.2, name  # mm or deg: a sane size
            assert abs(row["error"]) <= 1.5 * row["U"], (name, row["error"], row["U"])
            assert row["within_U"] is (abs(row["error"]) <= row["U"])
            if abs(row["error"]) > row["U"]:
                outside_U.append(name)
    assert len(outside_U) <= 1, outside_U
    truths = [tuple(r["truth"] for r in i["rows"] if r["feature"] == "placement") for i in result.inspections]
    assert truths[0] != truths[1]  # a new placement per part


def test_good_part_passes_and_the_deviating_part_fails_on_the_right_features(demo) -> None:
    result, _, _, _ = demo
    good, bad = result.inspections
    assert good["passed"] and all(good["feature_verdicts"].values())
    assert not bad["passed"]
    verdicts = {r["name"]: r["passed"] for r in bad["rows"]}
    assert verdicts["axis_angle"] is False  # tilted 1.2 deg, tolerance 1 deg
    assert verdicts["thickness_min"] is False  # 1.85 mm segment, tolerance 2 -0.1
    assert verdicts["diameter"] is True  # 59.6 is inside 60 +-0.5
    assert bad["feature_verdicts"] == {"pad": True, "ring_thickness": False, "bore": False}


def test_summary_holds_every_printed_value(demo) -> None:
    result, _, _, workdir = demo
    summary = json.loads((workdir / "summary.json").read_text())
    assert summary["seed"] == 0 and summary["calibration"] == json.loads(json.dumps(result.calibration))
    assert [r["run_id"] for r in summary["runs"]] == [i["run_id"] for i in result.inspections]
    for run_doc, inspection in zip(summary["runs"], result.inspections, strict=True):
        assert run_doc["verdict"] == inspection["verdict"] == ("PASS" if inspection["passed"] else "FAIL")
        assert "ISO 14253-1" in summary["decision_rule"]
        assert all(("U" in f and "status" in f) for f in run_doc["features"])
        assert [(f["feature"], f["name"], f["measured"], f["truth"], f["error"]) for f in run_doc["features"]] == [
            (r["feature"], r["name"], r["actual"], r["truth"], r["error"]) for r in inspection["rows"]]


def test_demo_output_reports_and_plant_bus(demo) -> None:
    result, lines, published, workdir = demo
    text = "\n".join(lines)
    assert "Run 2: PASS" in text and "Run 3: FAIL" in text and "point 48 of 48" in text
    for path in result.reports:
        assert path.read_text().startswith("<!doctype html>")
    for path in result.reports[1:]:  # inspection reports: thickness colour map and cylinder plot
        assert path.read_text().count("data:image/png;base64,") == 2
    assert {m["run_id"] for m in published} >= {2, 3}
    by_run = {m["run_id"]: m for m in published}
    assert by_run[2]["passed"] is True and by_run[3]["passed"] is False
    assert by_run[2]["verdict"] == "pass" and by_run[3]["verdict"] == "fail"
    diameter = by_run[2]["features"]["bore"]["checks"]["diameter"]
    assert 0 < diameter["U"] < 0.02 and diameter["U"] == pytest.approx(2 * diameter["u"])
    with Store(workdir / "gateway.sqlite3") as store:
        assert [r.status for r in store.runs()][:3] == ["failed", "passed", "done"]
        assert len(store.points(2)) == 48 and all(len(bytes.fromhex(p["raw_frame"])) == 88
                                                  for p in store.points(2))


async def test_watchdog_loss_mid_inspection_aborts_records_and_holds_robot_ready(tmp_path) -> None:
    cell = demo_cell(tmp_path)
    async with cell:
        plc = SimLinePlc("127.0.0.1", cell.config.plc.port, clock=cell.clock)
        plc.ready_timeout_s = 120.0
        async with plc:
            calibration = await plc.run_cycle(10)
            assert calibration.done
            seen = []

            def cut(point: int, points: int, feature: int) -> None:
                seen.append(point)
                if point >= 5:
                    cell.devices.sim.interface.watchdog_forced_low = True

            outcome = await plc.run_cycle(11, {"PlanNumber": 1}, on_progress=cut)
            assert outcome.error and outcome.error_id == ErrorID.ABORTED_WATCHDOG_LOST  # its own code (docs/faults.md)
            run_id = int(outcome.results["RunId"])
            run = cell.store.run(run_id)
            assert run.status == "aborted" and "WATCHDOG" in run.reason
            assert 5 <= len(cell.store.points(run_id)) < 48  # everything measured before the loss is kept
            assert any("WATCHDOG" in e["message"] for e in cell.store.events(run_id))
            flags = await plc.flags()
            assert not flags.robot_ready  # held 0 until the condition clears and a reset is requested
            cell.devices.sim.interface.watchdog_forced_low = False
            await cell.clock.sleep(0.5)
            assert not (await plc.flags()).robot_ready
            await plc.start_action(90, wait_ready=False)  # fault reset is accepted while RobotReady is 0
            reset = await plc.finish_action(90)
            assert reset.done, reset
            await plc.wait_for(lambda f: f.robot_ready, 60.0, "RobotReady after reset")


def _config_file(tmp_path: Path) -> tuple[Path, int]:
    port = free_tcp_port()
    text = (default_config_text()
            .replace("time_scale = 1.0", "time_scale = 50.0")  # paced: the line PLC below runs in wall time
            .replace("rate_hz = 250.0", "rate_hz = 20.0")  # every frame costs CPU; the points are stationary
            .replace("port = 5020", f"port = {port}")
            .replace("port = 5021", f"port = {free_tcp_port()}")
            .replace("port = 8080", f"port = {free_tcp_port()}")  # the HMI
            .replace("port = 54600", f"port = {free_tcp_port()}")  # the robot's EKI channel
            .replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{free_tcp_port()}")
            .replace('path = "gateway.sqlite3"', f'path = "{tmp_path / "gateway.sqlite3"}"'))
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path, port


def _start_gateway(config: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "up", "--config", str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    proc.output = []  # type: ignore[attr-defined]
    ready = threading.Event()

    def drain() -> None:  # keep reading, so a chatty gateway never blocks on a full pipe
        for line in proc.stdout:
            proc.output.append(line)  # type: ignore[attr-defined]
            if "gateway up: Modbus TCP" in line:
                ready.set()

    threading.Thread(target=drain, daemon=True).start()
    if not ready.wait(60):
        proc.kill()
        raise AssertionError("gateway up did not start: " + "".join(proc.output[-20:]))  # type: ignore[attr-defined]
    return proc


def _points(db: Path, run_id: int) -> int:
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
        return int(con.execute("SELECT COUNT(*) FROM points WHERE run_id = ?", (run_id,)).fetchone()[0])


def _export_rows(db: Path, run_id: int) -> list[dict[str, str]]:
    import csv
    import io

    out = subprocess.run([sys.executable, "-m", "gateway", "runs", "export", str(run_id), "--format", "csv",
                          "--db", str(db)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return list(csv.DictReader(io.StringIO(out.stdout)))


def _xyz(rows: list[dict[str, str]], prefix: str):
    import numpy as np

    return np.array([[float(r[f"{prefix}_{c}"]) for c in "xyz"] for r in rows])


def test_refitting_the_exported_inspection_reproduces_its_stored_values(demo) -> None:
    """`gateway runs export --format csv` carries the overtravel-corrected ball centres the evaluation
    fitted: refitting them reproduces every stored value within 1e-6 mm; the resting centres do not."""
    import numpy as np

    from gateway.metrology import compensate_probe, fit_cylinder

    _, _, _, workdir = demo
    db = workdir / "gateway.sqlite3"
    with Store(db) as store:
        stored = {(r["feature"], r["name"]): r["actual"] for r in store.results(2)}
    rows = _export_rows(db, 2)
    assert len(rows) == 48 and all(r["touch_tcp_x"] and r["ball_part_x"] for r in rows)
    assert all(0.001 < float(r[f"u_part_{a}"]) < 0.05 for r in rows for a in "xyz")  # the noise model per point
    by_feature = {name: [r for r in rows if r["feature"] == name] for name in ("pad", "ring_thickness", "bore")}
    bore = by_feature["bore"]
    rings = np.array([int(r["ring"]) for r in bore])
    diameter = compensate_probe(fit_cylinder(_xyz(bore, "ball_part"), rings=rings, axis_hint=[0, 0, 1]),
                                2.5, "inside").diameter
    assert abs(diameter - stored[("bore", "diameter")]) < 1e-6
    # the same fit in the tracker frame (a rigid motion away) gives the same diameter
    diameter_tracker = compensate_probe(fit_cylinder(_xyz(bore, "ball"), rings=rings), 2.5, "inside").diameter
    assert abs(diameter_tracker - stored[("bore", "diameter")]) < 1e-6
    # the resting centres (before the overtravel correction) sit past the wall: the bore comes out too large
    diameter_resting = compensate_probe(fit_cylinder(_xyz(bore, "resting"), rings=rings), 2.5, "inside").diameter
    assert diameter_resting - diameter > 0.02
    # every stored check, refitted from the export by the gateway's own evaluation
    from gateway.cycles.evaluate import evaluate_feature
    from gateway.cycles.plan import shipped_plans

    plan = shipped_plans()[1]
    earlier: dict = {}
    for feature in plan.features:
        feature_rows = by_feature[feature.name]
        rings_or_none = np.array([int(r["ring"]) for r in feature_rows]) if feature.type == "cylinder" else None
        ev = evaluate_feature(plan, feature, _xyz(feature_rows, "ball_part"), _xyz(feature_rows, "approach_part"),
                              rings_or_none, earlier)
        earlier[feature.name] = ev
        for check in ev.checks:
            assert abs(check.actual - stored[(check.feature, check.name)]) < 1e-6, (check.feature, check.name)
    assert len(stored) == sum(len(ev.checks) for ev in earlier.values())
    # the JSON export carries the same centres per point
    out = subprocess.run([sys.executable, "-m", "gateway", "runs", "--db", str(db), "export", "2"],
                         capture_output=True, text=True, timeout=120)
    points = [p for p in json.loads(out.stdout)["points"] if p["feature"] == "bore"]
    assert np.array([p["ball_part"] for p in points]) == pytest.approx(_xyz(bore, "ball_part"), abs=1e-9)
    assert [p["touch_tcp"][0] for p in points] == pytest.approx([float(r["touch_tcp_x"]) for r in bore])


def test_the_exported_calibration_touches_reproduce_the_table_circles(demo) -> None:
    from gateway.metrology import compensate_probe, fit_circle_3d, fit_plane

    _, _, _, workdir = demo
    db = workdir / "gateway.sqlite3"
    rows = _export_rows(db, 1)
    assert len(rows) == 66 and not any(r["ball_x"] for r in rows if r["feature"] == "registration")
    with Store(db) as store:
        quality = store.calibration(1)["quality"]
        T_tracker_robot = store.calibration(1)["transforms"]["T_tracker_robot"]
    touches = {name: _xyz([r for r in rows if r["feature"] == name], "ball") for name in ("table_plane", "c1", "c2")}
    plane = fit_plane(touches["table_plane"], up=T_tracker_robot[:3, 2])
    for name in ("c1", "c2"):
        circle = compensate_probe(fit_circle_3d(touches[name], plane=plane), 2.5, "inside")
        assert abs(circle.diameter - quality[f"{name}_diameter_mm"]) < 1e-6, name
