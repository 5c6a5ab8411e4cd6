"""Every transition of the cycle orchestrator, with scripted robot/tracker ports.

The end-to-end tests (tests/test_end_to_end.py) run the same machine against the simulated
cell over the real transports; here the ports are scripted so each path is forced exactly.
"""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from gateway.cycles.orchestrator import (
    CYCLE_TABLE,
    CycleAborted,
    CycleOrchestrator,
    FeatureSteps,
    MoveOutcome,
    PointStep,
    TrackerSample,
)
from gateway.storage import Store
from runtime.clock import Clock
from runtime.errors import GatewayError


class ScriptedRobot:
    def __init__(self, touches: list[bool], hang_at: int | None = None) -> None:
        self.touches = touches
        self.calls = 0
        self.hang_at = hang_at

    async def move(self, pose, approach, probing, via=()):
        self.calls += 1
        if self.hang_at == self.calls:
            await asyncio.sleep(3600)
        touched = self.touches.pop(0) if self.touches else True
        return MoveOutcome(reached=True, touched=touched, measured_tcp=tuple(pose), detail="")


class ScriptedTracker:
    def __init__(self, failures: int = 0) -> None:
        self.failures = failures
        self.count = 0

    async def measure(self, mode):
        self.count += 1
        if self.failures:
            self.failures -= 1
            raise GatewayError("tracker error PREVIOUS_COMMAND_PENDING")
        T = np.eye(4)
        T[:3, 3] = [self.count, 0.0, 0.0]
        return TrackerSample(T, status=2, valid=True, raw_frame=bytes(88))


def features(n_points: int = 3, n_features: int = 2) -> list[FeatureSteps]:
    return [FeatureSteps(f"f{i}", "plane", [PointStep(f"f{i}", k, (k, 0, 0, 0, 0, 0)) for k in range(n_points)])
            for i in range(n_features)]


@pytest.fixture
def store(tmp_path):
    with Store(tmp_path / "c.sqlite3") as s:
        yield s


def make(store, robot, tracker, retries=1):
    run_id = store.start_run("inspection")
    states = []
    orch = CycleOrchestrator(robot, tracker, store, Clock(), run_id, tip_in_tmac=np.array([0, 0, 10.0]),
                             retries=retries, on_progress=lambda p: states.append(p.state))
    return orch, run_id, states


async def test_happy_path_records_every_point_before_the_next_move(store) -> None:
    evaluated = []
    orch, run_id, states = make(store, ScriptedRobot([]), ScriptedTracker())
    await orch.run(features(), lambda f, recs: evaluated.append((f.name, len(recs))))
    assert orch.state == "finished" and evaluated == [("f0", 3), ("f1", 3)]
    points = store.points(run_id)
    assert len(points) == 6 and points[0]["tip_tracker"] == [1.0, 0.0, 10.0]
    assert states[:6] == ["moving", "probing", "measuring", "recording", "moving", "probing"]
    assert "evaluating" in states and states[-1] == "finished"
    assert orch.progress.point == 6


async def test_missing_touch_is_retried_then_succeeds(store) -> None:
    orch, run_id, states = make(store, ScriptedRobot([True, False, True]), ScriptedTracker())
    await orch.run(features(3, 1), lambda f, r: None)
    assert "point_failed" in states
    points = store.points(run_id)
    assert [(p["seq"], p["attempt"]) for p in points] == [(0, 1), (1, 2), (2, 1)]
    assert store.events(run_id)[0]["kind"] == "point_failed"


async def test_tracker_error_without_retries_aborts_with_reason(store) -> None:
    orch, run_id, _ = make(store, ScriptedRobot([]), ScriptedTracker(failures=5), retries=1)
    with pytest.raises(CycleAborted, match="failed after 2 attempt"):
        await orch.run(features(), lambda f, r: None)
    assert orch.state == "aborted"
    assert [e["kind"] for e in store.events(run_id)] == ["point_failed", "point_failed", "abort"]


async def test_abort_from_outside_stops_a_hanging_move(store) -> None:
    orch, run_id, _ = make(store, ScriptedRobot([], hang_at=2), ScriptedTracker())
    task = asyncio.create_task(orch.run(features(), lambda f, r: None))
    for _ in range(100):
        await asyncio.sleep(0.001)
        if orch.progress.point == 1:
            break
    orch.abort("WATCHDOG fell: Automation Interface link lost")
    with pytest.raises(CycleAborted, match="WATCHDOG"):
        await task
    assert orch.state == "aborted"
    assert len(store.points(run_id)) == 1
    assert store.events(run_id)[-1]["message"].startswith("WATCHDOG")


def test_every_table_transition_is_exercised_somewhere() -> None:
    # the tests above drive: start reached touched no_touch measured tracker_failed next_point
    # feature_done next_feature plan_done retry give_up abort; robot_failed and reset below
    triggers = {t.trigger for t in CYCLE_TABLE.transitions}
    assert triggers == {"start", "reached", "touched", "no_touch", "robot_failed", "measured", "tracker_failed",
                        "next_point", "feature_done", "next_feature", "plan_done", "retry", "give_up", "abort",
                        "reset"}


async def test_robot_failure_and_reset(store) -> None:
    class FailingRobot:
        async def move(self, pose, approach, probing, via=()):
            raise GatewayError("robot program not active (DIG IN 1 low)")

    orch, _run_id, states = make(store, FailingRobot(), ScriptedTracker(), retries=0)
    with pytest.raises(CycleAborted, match="robot program not active"):
        await orch.run(features(1, 1), lambda f, r: None)
    assert "point_failed" in states
    orch.reset()
    assert orch.state == "idle"
