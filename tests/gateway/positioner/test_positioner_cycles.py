"""The whole cell with the DKP-400: calibrated from two circles against the world's true axes, then a
bore measured in two positioner poses, its points fitted together, against the part's truth.

The cell is the demo's (simulated line devices over the real transports, virtual cell time); the
measurement service runs the cycles directly (the PLC's actions 10 and 11 call the same methods).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from gateway.demo import demo_cell
from gateway.hmi.plot import RunPlot
from gateway.metrology import fit_cylinder
from gateway.positioner.kinematics import calibrated_model, nominal_model
from gateway.report import write_report
from protocol.transforms import apply, compose, from_kuka, invert, rotate
from runtime.clock import Clock, run

AXIS1_DEG = [-60.0, -30.0, 30.0, 60.0]
AXIS2_DEG = [90.0, 180.0, 270.0]
TWO_POSES = (0.0, 0.0), (20.0, 90.0)

PLAN = """
[plan]
name = "bore-two-poses"
number = 41
fixture = [-100.0, 110.0, 0.0, 15.0, 0.0, 0.0]
measurement = "precise"

[[features]]
name = "pad"
type = "plane"
approach = [0.0, 0.0, -1.0]
pattern = { kind = "circle", center = [0.0, 0.0, 1.0], radius = 57.0, count = 8, start_deg = 15.0 }

[[features]]
name = "bore"
type = "cylinder"
side = "inside"
axis_datum = "pad"
# every point of the bore at E1 = E2 = 0 and again with the table tilted 20 deg and turned 90 deg
positioner = [[0.0, 0.0], [20.0, 90.0]]
pattern = { kind = "bore", center = [0.0, 0.0], radius = 30.0, heights = [10.0, 28.0], count = 8, start_deg = 22.5 }
tolerances = { diameter = { nominal = 60.0, band = [-0.5, 0.5] } }
"""


def _configure(plans: Path):
    def configure(config):
        calibration = {**config.cycles.calibration, "positioner_axis1_deg": AXIS1_DEG,
                       "positioner_axis2_deg": AXIS2_DEG}
        return dataclasses.replace(config, cycles=dataclasses.replace(config.cycles, calibration=calibration),
                                   plans=dataclasses.replace(config.plans, dir=str(plans)))
    return configure


async def _cycles(tmp_path: Path) -> dict:
    plans = tmp_path / "plans"
    plans.mkdir()
    (plans / "bore_two_poses.toml").write_text(PLAN, encoding="utf-8")
    cell = demo_cell(tmp_path, seed=0, configure=_configure(plans))
    clock = Clock()
    async with cell:
        for _ in range(200):  # WATCHDOG up, the KR C4 connected
            if cell.robot.side is not None and cell.robot.side.supervisor.ready:
                break
            await clock.sleep(0.1)
        world = cell.devices.world
        calibration = await cell.service.calibrate()
        stored = cell.store.calibration()
        inspection = await cell.service.inspect(41)
        features = {f["name"]: f["result"] for f in cell.store.features(inspection.run_id)}
        reports = [write_report(cell.store, run_id, tmp_path / f"run-{run_id}.html")
                   for run_id in (calibration.run_id, inspection.run_id)]
        export = cell.store.export_run(inspection.run_id)
        plot = RunPlot(cell).run()  # the HMI's run section after the inspection
        return {"plot": plot, "world": world, "calibration": calibration, "stored": stored, "inspection": inspection,
                "features": features, "positionings": cell.service.positioning_robot.positionings,
                "reports": reports, "export": export}


def test_positioner_calibration_and_a_bore_measured_in_two_poses(tmp_path):
    out = run(_cycles(tmp_path), virtual=True)
    world, calibration, stored = out["world"], out["calibration"], out["stored"]
    assert calibration.status == "done", calibration.reason
    model = calibrated_model(stored["transforms"])
    assert model is not None
    # The calibrated axes against the world's true ones (tracker frame). The c2 centre at each pose
    # scatters by the positioner's repeatability (0.1 mm RP at the rim: 0.03 mm at c2) plus the
    # tracker's 0.005 mm: tests/gateway/positioner/test_kinematics_and_fit.py shows the axes then
    # come out within 0.016 deg / 0.09 mm (axis 1) and 0.013 deg / 0.04 mm (axis 2) RMS for 0.04 mm;
    # the bounds are 3 of those RMS.
    truth = world.config.positioner
    errors = {}
    for n, point, direction, (max_deg, max_mm) in (
            (1, truth.axis1_point, truth.axis1_direction, (0.05, 0.27)),
            (2, truth.axis2_point, truth.axis2_direction, (0.04, 0.12))):
        p_true = apply(world.T_tracker_table0, point)
        d_true = rotate(world.T_tracker_table0, direction / np.linalg.norm(direction))
        p, d = model.axis(n)
        angle = math.degrees(math.acos(min(1.0, float(d @ d_true))))
        distance = float(np.linalg.norm(np.cross(p - p_true, d_true)))
        errors[n] = (angle, distance)
        assert angle < max_deg, (n, angle)
        assert distance < max_mm, (n, distance)
    quality = stored["quality"]["positioner"]
    assert quality["axis1_circle_rms_mm"] < 0.1 and quality["axis2_circle_rms_mm"] < 0.1
    print("positioner calibration errors (deg, mm):", errors, "circle rms:", quality["axis1_circle_rms_mm"],
          quality["axis2_circle_rms_mm"])

    inspection = out["inspection"]
    assert inspection.status == "passed", inspection.reason
    assert all(path.stat().st_size > 1000 for path in out["reports"])
    poses = [tuple(p["extra"]["positioner"]) for p in out["export"]["points"] if p["feature"] == "bore"]
    assert poses == [(0.0, 0.0)] * 16 + [(20.0, 90.0)] * 16  # every point's pose, in the export
    # the calibration left E2 at 270; the inspection turned back for the pad and on for the bore's
    # second pose, each time at the safe pose
    assert out["positionings"][-2:] == [((0.0, 270.0), (0.0, 0.0)), ((0.0, 0.0), (20.0, 90.0))]
    bore = out["features"]["bore"]
    points = np.asarray(bore["points_part"])
    assert len(points) == 32  # 16 points at each pose, fitted together
    # Truth in the nominal part frame: the part sits where the line seated it (T_placement)
    axis_true = rotate(world.T_placement, (0.0, 0.0, 1.0))
    point_true = apply(world.T_placement, (0.0, 0.0, 3.0))
    axis = np.asarray(bore["axis"])
    axis = axis if axis @ axis_true > 0 else -axis
    angle = math.degrees(math.acos(min(1.0, float(axis @ axis_true))))
    offset = float(np.linalg.norm(np.cross(np.asarray(bore["point"]) - point_true, axis_true)))
    diameter_error = bore["diameter"] - world.config.part.cylinder_inner_diameter
    print("two-pose bore vs truth: diameter", diameter_error, "mm, axis", angle, "deg, axis offset", offset,
          "mm, rms", bore.get("rms"))
    # The 16 points of the second pose carry that positioning's repeatability (0.03 mm at the part)
    # and the calibration's error at (20, 90) (0.08 mm RMS for the noise above): the bore still
    # comes out round and where it is.
    assert abs(diameter_error) < 0.03
    assert angle < 0.1
    assert offset < 0.15
    assert bore["rms"] < 0.05
    # The same points of the second pose mapped with the design kinematics (what the gateway would
    # do without the two circles) do not fit one cylinder with the first pose's: the built axes are
    # a few tenths of a millimetre and a few hundredths of a degree off the design.
    rows = bore["ball_centres"]
    second = np.array([r["seq"] >= 16 for r in rows])
    tracker = np.array([r["tracker"] for r in rows])
    T = stored["transforms"]
    design = nominal_model(T["T_tracker_table"], (0.0, 0.0, -259.0, 0.0, -1.0, 0.0))
    T_table_part = from_kuka(-100.0, 110.0, 0.0, 15.0, 0.0, 0.0)
    part = np.array([r["part"] for r in rows])
    part[second] = apply(invert(compose(design.T_ref_table(20.0, 90.0), T_table_part)), tracker[second])
    rings = np.array([r["ring"] for r in rows])
    calibrated_rms = fit_cylinder(np.array([r["part"] for r in rows]), rings=rings).rms
    design_rms = fit_cylinder(part, rings=rings).rms
    print("bore ball-centre cylinder rms: calibrated", calibrated_rms, "design kinematics", design_rms)
    assert design_rms > 3 * calibrated_rms

    # The HMI draws every point of both poses, each through the part's frame at its own pose: a bore
    # point measured again at (20, 90) lands where the same nominal point did at (0, 0), and the two
    # deviations from nominal differ only by where the part really sat at the second pose: a rigid
    # displacement (the DKP-400's 0.1 mm repeatability and the calibration's error at (20, 90)), which
    # shows around a bore as a + (b + b' z) cos(theta) + (c + c' z) sin(theta), plus the noise of two
    # touches (each about 0.015 mm: the latch's 0.0146 mm and the tracker's; 0.022 mm for the two).
    plot = out["plot"]
    measured = {(m["feature"], m["seq"]): m for m in plot["measured"]}
    assert len(measured) == 8 + 32 and plot["svg"].count('class="measured') == 40
    assert "at E1 20, E2 90 deg" in plot["svg"]
    assert all(measured[("bore", k + 16)]["positioner"] == [20.0, 90.0] for k in range(16))
    differences = np.array([measured[("bore", k + 16)]["deviation_mm"] - measured[("bore", k)]["deviation_mm"]
                            for k in range(16)])
    theta = np.radians(22.5 + 45.0 * (np.arange(16) % 8))
    z = np.where(np.arange(16) < 8, 10.0, 28.0)
    shift = np.column_stack([np.ones(16), np.cos(theta), np.sin(theta), z * np.cos(theta), z * np.sin(theta)])
    residual = differences - shift @ np.linalg.lstsq(shift, differences, rcond=None)[0]
    rms = float(np.sqrt(np.sum(residual**2) / (16 - 5)))
    print("HMI deviation at (20, 90) minus at (0, 0), bore points:", differences.min(), differences.max(),
          "rms after a rigid displacement:", rms)
    assert np.max(np.abs(differences)) < 0.2
    assert rms < 2 * 0.022
