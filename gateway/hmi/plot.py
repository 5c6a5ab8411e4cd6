"""The current (or last) run: plan, feature, point k of n, its points against the nominal
geometry as inline SVG (top view of the part frame) and each feature's checked values.

A point's deviation is measured along its nominal approach direction: the probe-ball centre at
the touch (the resting centre less the robot's overtravel, `gateway.metrology.overtravel`, as the
evaluation takes it) moved one tip radius along the approach (the contact point on a flat or round surface) minus
the nominal surface point; + means the surface lies farther along the approach than nominal
(material missing), - nearer. The part frame comes from the run's calibration and the plan's
fixture, exactly as the measurement service computes it: a point taken at a positioner pose
(E1, E2) maps through the part's frame at that pose (`gateway.positioner.part_frames`), so the
points of every pose land on the same drawing.
"""

from __future__ import annotations

import html
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from gateway.cycles.plan import InspectionPlan
from gateway.metrology.overtravel import ball_centre_at_touch
from gateway.positioner.kinematics import HOME, calibrated_model
from gateway.positioner.part_frames import PartFrames, part_frames
from protocol.transforms import apply, from_kuka, invert
from runtime.errors import InputDataError

if TYPE_CHECKING:
    from gateway.cell import Cell

#: |deviation| bands (mm) of the point colours, with the words shown beside them.
BANDS = ((0.05, "ok", "#1a7f37"), (0.2, "watch", "#b35900"), (math.inf, "off", "#c62828"))
SIZE = 360


def band(deviation: float) -> tuple[str, str]:
    """(word, colour) of a deviation."""
    for limit, word, colour in BANDS:
        if abs(deviation) <= limit:
            return word, colour
    return BANDS[-1][1], BANDS[-1][2]  # pragma: no cover - the last band is unbounded


class RunPlot:
    """Builds the run section of the snapshot; re-reads the store only when the progress moved."""

    def __init__(self, cell: Cell) -> None:
        self.cell = cell
        self._key: object = None
        self._run: dict[str, Any] | None = None
        self._frames: dict[int, Any] = {}

    def run(self) -> dict[str, Any] | None:
        """The run section (None before the first run)."""
        store, service, image = self.cell.store, self.cell.service, self.cell.image
        if store is None:
            return None
        current = service.current if service is not None else None
        progress = current.progress if current is not None else None
        key = (int(image.get("RunId")), bool(image.get("Busy")), int(image.get("ProgressPoint")),
               progress.run_id if progress else 0, progress.point if progress else -1,
               progress.state if progress else "")
        if key != self._key:
            self._key = key
            self._run = self._build(progress)
        if self._run is not None and progress is not None:  # the live part is cheap: always fresh
            self._run.update(state=progress.state, feature=progress.feature, point=progress.point,
                             points=progress.points, feature_index=progress.feature_index, live=True)
        return self._run

    def _build(self, progress: Any) -> dict[str, Any] | None:
        store = self.cell.store
        assert store is not None
        if progress is not None and progress.run_id:
            run = store.run(progress.run_id)
        else:
            runs = store.runs(limit=1)
            if not runs:
                return None
            run = runs[0]
        points = store.points(run.id)
        out: dict[str, Any] = {
            "id": run.id, "kind": run.kind, "plan": run.plan, "status": run.status, "reason": run.reason,
            "calibration": run.calibration, "live": False, "state": run.status,
            "feature": points[-1]["feature"] if points else "", "point": len(points),
            "points": (run.summary or {}).get("point", len(points)), "feature_index": None,
            "results": [{**r, "verdict": r.get("verdict") or {True: "pass", False: "fail", None: "info"}[r["passed"]]}
                        for r in store.results(run.id)],
            "svg": None, "plot_note": "",
        }
        plan = self._plan(run.params.get("plan_number")) if run.kind == "inspection" else None
        if plan is None:
            out["plot_note"] = ("calibration run: registration poses and table touches, no part geometry to draw"
                                if run.kind == "calibration" else "no plan geometry for this run")
            return out
        frames = self._part_frames(run.calibration, plan)
        if frames is None:
            out["plot_note"] = f"calibration version {run.calibration} is not stored"
            return out
        measured = deviations(plan, points, frames)
        out["svg"] = svg(plan, measured)
        out["measured"] = [{k: v for k, v in m.items() if k != "xy"} for m in measured]
        return out

    def _plan(self, number: Any) -> InspectionPlan | None:
        service = self.cell.service
        if service is None or number is None:
            return None
        return service.plans.get(int(number))

    def _part_frames(self, version: int | None, plan: InspectionPlan) -> PartFrames | None:
        store, service = self.cell.store, self.cell.service
        if version is None or store is None or service is None:
            return None
        key = (version, plan.number)
        if key not in self._frames:
            cal = store.calibration(version)
            if cal is None:
                return None
            T = cal["transforms"]
            self._frames[key] = part_frames(T, from_kuka(*plan.fixture), service.calibration_settings.dkp_offset_mm,
                                            calibrated_model(T))
        return self._frames[key]


def deviations(plan: InspectionPlan, points: list[dict[str, Any]], frames: PartFrames) -> list[dict[str, Any]]:
    """Each recorded point (latest attempt) with its nominal and its deviation along the approach (mm), mapped
    through the part's frame at the positioner pose it was taken at. A point at a turned pose of a calibration
    without positioner axes cannot be placed and is left out (the service refuses to run such a plan)."""
    latest: dict[tuple[str, int], dict[str, Any]] = {}
    T_tracker_robot = invert(frames.T_robot_tracker)
    for p in points:
        latest[(p["feature"], p["seq"])] = p
    out = []
    for (feature_name, seq), p in latest.items():
        try:
            feature = plan.feature(feature_name)
        except InputDataError:  # a point of a feature the plan does not have: not drawable
            continue
        count = len(feature.points)  # seq numbers on across the feature's positioner poses
        if not 0 <= seq < count * len(plan.poses(feature)):
            continue
        nominal = feature.points[seq % count]
        pose = tuple(float(a) for a in (p.get("extra") or {}).get("positioner") or HOME)
        if p["tip_tracker"] is None or (pose != HOME and frames.model is None):
            continue
        at_touch = ball_centre_at_touch(p["tip_tracker"], p.get("robot_tcp"), (p.get("extra") or {}).get("touch_tcp"),
                                        T_tracker_robot)
        tip = apply(frames.T_part_tracker(pose), at_touch[None, :])[0]
        contact = tip + plan.tip_radius_mm * nominal.approach
        deviation = float(np.dot(contact - nominal.position, nominal.approach))
        word, _ = band(deviation)
        out.append({"feature": feature_name, "seq": seq, "positioner": list(pose), "deviation_mm": deviation,
                    "band": word, "xy": (float(contact[0]), float(contact[1]))})
    return out


def _pose_text(measured: dict[str, Any]) -> str:
    pose = tuple(measured.get("positioner") or HOME)
    return "" if pose == HOME else f" at E1 {pose[0]:g}, E2 {pose[1]:g} deg"


def svg(plan: InspectionPlan, measured: list[dict[str, Any]]) -> str:
    """Top view (x right, y up) of the nominal points and circles with the measured points in colour."""
    nominal = np.array([p.position[:2] for f in plan.features for p in f.points])
    extent = float(np.max(np.abs(nominal))) * 1.12 + 1.0
    scale = (SIZE / 2 - 8) / extent

    def sx(x: float) -> float:
        return round(SIZE / 2 + x * scale, 2)

    def sy(y: float) -> float:
        return round(SIZE / 2 - y * scale, 2)

    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {SIZE} {SIZE}" width="{SIZE}" height="{SIZE}" '
             f'role="img" aria-label="measured points of {html.escape(plan.name)} against the nominal geometry, '
             f'top view">',
             f'<line x1="{sx(-extent)}" y1="{sy(0)}" x2="{sx(extent)}" y2="{sy(0)}" class="axis"/>',
             f'<line x1="{sx(0)}" y1="{sy(-extent)}" x2="{sx(0)}" y2="{sy(extent)}" class="axis"/>']
    for f in plan.features:
        xy = np.array([p.position[:2] for p in f.points])
        centre = f.centre[:2] if f.centre is not None else xy.mean(axis=0)
        radius = float(np.median(np.hypot(*(xy - centre).T)))
        if radius > 0:
            parts.append(f'<circle cx="{sx(centre[0])}" cy="{sy(centre[1])}" r="{round(radius * scale, 2)}" '
                         f'class="nominal"><title>{html.escape(f.name)} nominal</title></circle>')
        for k, (x, y) in enumerate(xy):
            parts.append(f'<circle cx="{sx(x)}" cy="{sy(y)}" r="2.5" class="nominal-point">'
                         f'<title>{html.escape(f.name)} point {k} nominal</title></circle>')
    for m in measured:
        word, colour = band(m["deviation_mm"])
        x, y = m["xy"]
        parts.append(f'<circle cx="{sx(x)}" cy="{sy(y)}" r="5" fill="{colour}" class="measured {word}" '
                     f'data-feature="{html.escape(m["feature"])}" data-seq="{m["seq"]}">'
                     f'<title>{html.escape(m["feature"])} point {m["seq"]}{_pose_text(m)}: '
                     f'{m["deviation_mm"]:+.4f} mm ({word})</title></circle>')
    parts.append("</svg>")
    return "".join(parts)
