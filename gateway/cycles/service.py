"""The measurement service: runs calibration and inspection cycles end to end.

It binds the orchestrator to the robot and tracker ports, the durable store and the plant bus:
a run is recorded as `running` before the first move, every point is committed before the next
move, features and checked values are stored when evaluated, the run is finished (passed /
failed / done / aborted) with a summary, and the summary is published on the plant bus.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gateway.cycles.ball_centres import BALL_CENTRES, ball_centre_rows
from gateway.cycles.calibration import (
    CalibrationResult,
    CalibrationSettings,
    calibration_features,
    evaluate_calibration,
    more_registration_poses,
)
from gateway.cycles.calibration_uncertainty import table_alignment_uncertainty
from gateway.cycles.causes import AbortCause
from gateway.cycles.evaluate import FeatureEvaluation, datum_placement, evaluate_feature
from gateway.cycles.orchestrator import (
    CycleAborted,
    CycleOrchestrator,
    CycleProgress,
    FeatureSteps,
    PointRecord,
    PointStep,
    RobotPort,
    TrackerPort,
)
from gateway.cycles.paths import chain_retracts, feature_targets
from gateway.cycles.plan import InspectionPlan
from gateway.metrology.decision import combine, passed
from gateway.metrology.point_noise import UncertaintySettings, ball_covariances, rotate_covariances
from gateway.metrology.uncertainty import PointNoise
from gateway.plant_bus import PlantBus
from gateway.positioner.kinematics import HOME, calibrated_model
from gateway.positioner.moves import PositioningRobotPort
from gateway.positioner.part_frames import PartFrames, part_frames, to_part
from gateway.storage import Store
from protocol.transforms import compose, from_kuka, invert, rotate
from runtime.clock import Clock
from runtime.errors import GatewayError

log = logging.getLogger(__name__)

ProgressCallback = Callable[[CycleProgress], None]

#: The stored status of an inspection run by its verdict.
RUN_STATUS = {"pass": "passed", "fail": "failed", "undecided": "undecided"}
#: How verdicts are decided (docs/metrology.md, gateway.metrology.decision), recorded in every summary.
DECISION_RULE = ("ISO 14253-1: pass when the value lies inside the tolerance band reduced by U = k u at each "
                 "limit, fail when outside the band widened by U, else undecided")


class NoCalibrationError(GatewayError):
    """An inspection was asked for before any workspace calibration was stored."""


@dataclass
class CycleOutcome:
    """What a finished (or aborted) run gives back to its caller (e.g. the PLC action)."""

    run_id: int
    kind: str
    status: str
    summary: dict[str, Any]
    reason: str | None = None
    #: Why an aborted run aborted (None for a run that was not aborted).
    cause: AbortCause | None = None

    @property
    def passed(self) -> bool | None:
        """Inspection verdict: True pass, False fail; None when undecided, for a calibration or an aborted run."""
        return self.summary.get("passed")

    @property
    def verdict(self) -> str | None:
        """Inspection verdict: "pass", "fail" or "undecided" (None for a calibration or an aborted run)."""
        return self.summary.get("verdict")


@dataclass
class MeasurementService:
    """Runs cycles against a robot port and a tracker port, durably."""

    robot: RobotPort
    tracker: TrackerPort
    store: Store
    clock: Clock
    plans: dict[int, InspectionPlan]
    calibration_settings: CalibrationSettings = field(default_factory=CalibrationSettings)
    plant_bus: PlantBus | None = None
    #: Probe-ball centre in the T-Mac frame (mm), from the probe's definition.
    tip_in_tmac: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 0.0, -130.0]))
    #: Retries of a failed point ([cycles] retries): calibrations, and inspections whose plan names none.
    retries: int = 1
    #: The noise model propagated into every result and the decision rule's coverage factor ([uncertainty]).
    uncertainty: UncertaintySettings = field(default_factory=UncertaintySettings)
    current: CycleOrchestrator | None = None
    #: Where the robot's TCP stood after the last point of the last cycle (None: at home, in free space).
    last_tcp: tuple[float, float, float, float, float, float] | None = None
    _positioning: PositioningRobotPort | None = field(default=None, repr=False)

    def abort(self, reason: str, cause: AbortCause = AbortCause.CANCELLED) -> bool:
        """Abort the running cycle (WATCHDOG loss, I/O link loss, the PLC ...) with a recorded reason and
        cause; False when no cycle runs."""
        if self.current is None:
            return False
        self.current.abort(reason, cause)
        return True

    @property
    def running(self) -> bool:
        """True while a cycle runs."""
        return self.current is not None

    def _orchestrator(self, run_id: int, measurement: str, tip: NDArray[np.float64],
                      progress: ProgressCallback | None, retries: int | None = None) -> CycleOrchestrator:
        self.current = CycleOrchestrator(self.positioning_robot, self.tracker, self.store, self.clock, run_id,
                                         tip_in_tmac=tip,
                                         measurement=measurement, retries=self.retries if retries is None else retries,
                                         on_progress=progress)
        return self.current

    def _aborted(self, run_id: int, kind: str, orchestrator: CycleOrchestrator, exc: CycleAborted) -> CycleOutcome:
        summary = {"point": orchestrator.progress.point, "abort_cause": str(exc.cause)}
        return self._finish(run_id, kind, "aborted", summary, exc.reason, exc.cause)

    def _finish(self, run_id: int, kind: str, status: str, summary: dict[str, Any],
                reason: str | None = None, cause: AbortCause | None = None) -> CycleOutcome:
        if self.current is not None:  # remember where the robot was left, for the next cycle's retract
            done = [r for recs in self.current.records.values() for r in recs]
            if done:
                self.last_tcp = done[-1].step.pose
        self.store.finish_run(run_id, status, summary, reason)
        outcome = CycleOutcome(run_id, kind, status, summary, reason, cause)
        if self.plant_bus is not None:
            self.plant_bus.publish_run(run_id, {"kind": kind, "status": status, "reason": reason, **summary})
            self.plant_bus.set_state(state="idle", last_run=run_id)
        self.current = None
        return outcome

    # -- calibration ------------------------------------------------------------------------
    async def calibrate(self, progress: ProgressCallback | None = None) -> CycleOutcome:
        """Run the workspace calibration and store it as a new calibration version."""
        settings = self.calibration_settings
        run_id = self.store.start_run("calibration", {"n_poses": settings.n_poses, "seed": settings.seed})
        if self.plant_bus is not None:
            self.plant_bus.set_state(state="calibrating", run_id=run_id)
        # Registration poses measure the T-Mac itself; touches measure the ball centre.
        features = chain_retracts(calibration_features(settings), self.last_tcp)
        orchestrator = self._orchestrator(run_id, settings.measurement, self.tip_in_tmac, progress)

        def more_poses(feature: FeatureSteps, recs: list[PointRecord]) -> list[FeatureSteps]:
            if feature.type != "poses":
                return []
            extra = more_registration_poses(orchestrator.records, settings)
            if extra:
                self.store.record_event("cycle", "info", f"registration: adding {len(extra[0].steps)} poses to reach "
                                        f"{settings.target_translation_std_mm} mm", run_id=run_id)
            return extra

        try:
            records = await orchestrator.run(features, more_poses)
            cal: CalibrationResult = evaluate_calibration(records, settings)
            cal.quality.update(table_alignment_uncertainty(records, cal, settings, self.uncertainty,
                                                           self.tip_in_tmac))
        except CycleAborted as exc:
            return self._aborted(run_id, "calibration", orchestrator, exc)
        except GatewayError as exc:
            self.store.record_event("cycle", "error", f"calibration evaluation failed: {exc}", run_id=run_id)
            return self._finish(run_id, "calibration", "error", {}, str(exc))
        types = {f.name: f.type for f in features}
        for name, tips_tracker in cal.ball_centres.items():  # the fits' inputs, for the export
            self.store.record_feature(run_id, name, types[name],
                                      {BALL_CENTRES: ball_centre_rows(records[name], tips_tracker)})
        if cal.quality["verdict"] != "pass":
            reason = "calibration rejected: " + "; ".join(cal.quality["failures"])
            self.store.record_event("cycle", "error", reason, run_id=run_id)
            return self._finish(run_id, "calibration", "failed", {**cal.quality, "T_robot_dkp": cal.T_robot_dkp,
                                "T_tracker_robot": cal.T_tracker_robot, "T_tracker_dkp": cal.T_tracker_dkp}, reason)
        version = self.store.save_calibration(cal.transforms(), cal.quality, run_id=run_id)
        summary = {"calibration_version": version, **cal.quality, "T_robot_dkp": cal.T_robot_dkp,
                   "T_tracker_robot": cal.T_tracker_robot, "T_tracker_dkp": cal.T_tracker_dkp}
        return self._finish(run_id, "calibration", "done", summary)

    # -- inspection -------------------------------------------------------------------------
    def inspection_features(self, plan: InspectionPlan, frames: PartFrames) -> list[FeatureSteps]:
        """The plan's probe targets as orchestrator steps: each feature's points at each of its
        positioner poses in turn (seq numbered on across the poses)."""
        return chain_retracts([FeatureSteps(f.name, f.type, [
            PointStep(t.feature, k * len(f.points) + t.seq, t.start_pose, t.approach_robot, True, t.ring,
                      t.via_poses, pose)
            for k, pose in enumerate(plan.poses(f)) for t in feature_targets(plan, f, frames.T_robot_part(pose))],
            f.measurement)
            for f in plan.features], self.last_tcp)

    @property
    def positioning_robot(self) -> PositioningRobotPort:
        """The robot port that turns the positioner at the safe pose when a point needs another pose."""
        if self._positioning is None or self._positioning.robot is not self.robot:
            self._positioning = PositioningRobotPort(self.robot, self.calibration_settings.positioner_safe_pose)
        return self._positioning

    async def inspect(self, plan_number: int, progress: ProgressCallback | None = None) -> CycleOutcome:
        """Run an inspection plan against the latest calibration."""
        plan = self.plans.get(plan_number)
        if plan is None:
            raise GatewayError(f"no inspection plan number {plan_number}; known: {sorted(self.plans)}")
        calibration = self.store.calibration()
        if calibration is None:
            raise NoCalibrationError("no workspace calibration stored: run the calibration action first")
        T = calibration["transforms"]
        frames = part_frames(T, from_kuka(*plan.fixture), self.calibration_settings.dkp_offset_mm,
                             calibrated_model(T))
        turned = sorted({pose for f in plan.features for pose in plan.poses(f)} - {HOME})
        if turned and frames.model is None:
            raise NoCalibrationError(f"plan {plan.name!r} measures at positioner poses {turned} (E1, E2 deg) but "
                                     f"calibration {calibration['version']} has no positioner axes: set "
                                     "[cycles.calibration] positioner_axis1_deg / positioner_axis2_deg and calibrate")
        retries = self.retries if plan.retries is None else plan.retries  # the plan's own, else the cell's
        run_id = self.store.start_run("inspection", {"plan_number": plan_number, "retries": retries,
                                                     "measurement": plan.measurement}, plan=plan.name,
                                      calibration=calibration["version"])
        if self.plant_bus is not None:
            self.plant_bus.set_state(state="inspecting", run_id=run_id, plan=plan.name)
        evaluations: dict[str, FeatureEvaluation] = {}

        def evaluate(feature_steps: FeatureSteps, records: list[PointRecord]) -> None:
            feature = plan.feature(feature_steps.name)
            tips_tracker = np.array([r.tip_at_touch(T["T_tracker_robot"]) for r in records])
            tips, approach = to_part(frames, [r.step.positioner or HOME for r in records], tips_tracker,
                                     np.array([r.step.approach for r in records]), T["T_tracker_robot"])
            rings = np.array([r.step.ring for r in records])
            noise = self.point_noise(feature.name, records, T["T_tracker_robot"], frames,
                                     feature_steps.measurement or plan.measurement)
            ev = evaluate_feature(plan, feature, tips, approach, rings if feature.type == "cylinder" else None,
                                  evaluations, noise, self.uncertainty)
            evaluations[feature.name] = ev
            self.store.record_feature(run_id, ev.feature, ev.type, {
                **ev.result, BALL_CENTRES: ball_centre_rows(records, tips_tracker, tips, approach,
                                                            np.sqrt(np.einsum("nij,nij->ni", noise.L, noise.L)))})
            for c in ev.checks:
                self.store.record_result(run_id, c.feature, c.name, actual=c.actual, nominal=c.nominal,
                                         lower_tol=c.lower, upper_tol=c.upper, unit=c.unit, passed=c.passed,
                                         uncertainty=c.u, expanded_uncertainty=c.expanded, verdict=c.verdict)

        orchestrator = self._orchestrator(run_id, plan.measurement, self.tip_in_tmac, progress, retries)
        try:
            await orchestrator.run(self.inspection_features(plan, frames), evaluate)
        except CycleAborted as exc:
            return self._aborted(run_id, "inspection", orchestrator, exc)
        except GatewayError as exc:
            self.store.record_event("cycle", "error", f"inspection evaluation failed: {exc}", run_id=run_id)
            return self._finish(run_id, "inspection", "error", {}, str(exc))
        verdict = combine(ev.verdict for ev in evaluations.values())
        placement = with_calibration_share(datum_placement(plan, evaluations, self.uncertainty),
                                           calibration.get("quality") or {}, T.get("T_tracker_dkp"),
                                           frames.T_tracker_part0, self.uncertainty)
        if placement is not None:
            self.store.record_event("cycle", "info", "part found from its datums: offset "
                                    f"{np.round(placement['offset_mm'], 4).tolist()} mm, tilt "
                                    f"{placement['tilt_deg']:.4f} deg", run_id=run_id, data=placement)
        summary = {"plan": plan.name, "plan_number": plan_number, "verdict": verdict, "passed": passed(verdict),
                   "placement": placement, "calibration_version": calibration["version"],
                   "coverage_factor": self.uncertainty.coverage_factor, "decision_rule": DECISION_RULE,
                   "features": {name: {"verdict": ev.verdict, "passed": ev.passed,
                                       "checks": {c.name: {"actual": c.actual, "nominal": c.nominal,
                                                           "deviation": c.deviation, "u": c.u, "U": c.expanded,
                                                           "verdict": c.verdict, "passed": c.passed}
                                                  for c in ev.checks}}
                                for name, ev in evaluations.items()}}
        return self._finish(run_id, "inspection", RUN_STATUS[verdict], summary)

    def point_noise(self, key: str, records: list[PointRecord], T_tracker_robot: NDArray[np.float64],
                    frames: PartFrames, mode: str) -> PointNoise:
        """The noise model of a feature's ball centres at the touch, in the part frame (`[uncertainty]`):
        each point's covariance rotated through the part frame of its own positioner pose."""
        T_tmac = np.array([r.sample.T_tracker_tmac for r in records])
        approach = np.array([r.step.approach if r.step.approach is not None else np.zeros(3) for r in records],
                            dtype=np.float64)
        probing = bool(np.all(np.linalg.norm(approach, axis=1) > 0))
        approach_tracker = rotate(T_tracker_robot, approach) if probing else None
        cov = ball_covariances(self.uncertainty, T_tmac, self.tip_in_tmac, approach_tracker, mode)
        cov_part = np.empty_like(cov)
        poses = [r.step.positioner or HOME for r in records]
        for pose in set(poses):
            rows = [i for i, p in enumerate(poses) if p == pose]
            cov_part[rows] = rotate_covariances(frames.T_part_tracker(pose), cov[rows])
        return PointNoise.from_covariances(key, cov_part)


def with_calibration_share(placement: dict[str, Any] | None, quality: dict[str, Any],
                           T_tracker_dkp: NDArray[np.float64] | None, T_tracker_part: NDArray[np.float64],
                           settings: UncertaintySettings) -> dict[str, Any] | None:
    """The placement's uncertainty with the calibration's share added in quadrature.

    The placement is measured against the nominal part frame, which the calibration's table
    alignment (T_tracker_dkp) puts in the tracker frame: its error moves the apparent placement. Its
    position u (3-D) counts 1/sqrt(3) per axis, its rotation u (3-D) on the lever arm from the table
    alignment's origin to the part sqrt(2/3) per axis (two of the three rotations move a point along
    an axis), and sqrt(2/3) of it on the tilt (rotations about x and y tilt the part; about z not).
    """
    if placement is None or "uncertainty" not in placement or "dkp_position_u_mm" not in quality \
            or T_tracker_dkp is None:
        return placement
    u_pos = float(quality["dkp_position_u_mm"])
    u_rot = math.radians(float(quality["dkp_rotation_u_deg"]))
    lever = float(np.linalg.norm(compose(invert(np.asarray(T_tracker_dkp)), T_tracker_part)[:3, 3]))
    share_offset = math.sqrt(u_pos**2 / 3.0 + (lever * u_rot) ** 2 * 2.0 / 3.0)
    share_tilt = math.degrees(u_rot) * math.sqrt(2.0 / 3.0)
    k = settings.coverage_factor
    u_offset = np.sqrt(np.asarray(placement["uncertainty"]["offset_mm"]["u"], dtype=np.float64) ** 2 + share_offset**2)
    u_tilt = math.hypot(float(placement["uncertainty"]["tilt_deg"]["u"]), share_tilt)
    return {**placement, "uncertainty": {"offset_mm": {"u": u_offset, "U": k * u_offset},
                                         "tilt_deg": {"u": u_tilt, "U": k * u_tilt},
                                         "calibration_share": {"offset_mm": share_offset, "tilt_deg": share_tilt}}}
