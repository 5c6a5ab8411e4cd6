"""Robot-to-tracker registration: noise-limited recovery, angle wraps, tool offset, outliers, pose count."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.metrology import DegenerateGeometryError, poses_needed, register_robot_tracker
from protocol.transforms import apply, compose, from_kuka, invert, rotation_angle_deg, to_kuka
from tests.gateway.metrology.pose_data import NOMINAL_TOOL, T_TRACKER_ROBOT, kuka_poses, pose_pairs

#: Centre of the source's pose ranges in the robot frame: errors are judged where the robot works.
WORKSPACE_CENTRE = np.array([342.0, 753.0, 857.0])
#: A deliberate TCP -> T-Mac offset: about 1 mm and 0.5 deg.
TOOL_OFFSET = from_kuka(0.6, -0.7, 0.45, 0.3, -0.25, 0.3)


def workspace_error_mm(T_est: np.ndarray, T_true: np.ndarray = T_TRACKER_ROBOT) -> float:
    """Distance between where the estimate and the truth put the workspace centre."""
    return float(np.linalg.norm(apply(T_est, WORKSPACE_CENTRE) - apply(T_true, WORKSPACE_CENTRE)))


@pytest.mark.parametrize("method", ["kabsch", "chordal", "joint", "handeye"])
def test_recovers_known_transform_to_the_noise_limit(method: str) -> None:
    rng = np.random.default_rng(10)
    robot, tracker = pose_pairs(kuka_poses(30, rng), rng)
    result = register_robot_tracker(robot, tracker, method)  # type: ignore[arg-type]
    # per-pose noise is about 0.03 mm; 30 poses average it down to below 0.01 mm at the centre
    # (hand-eye also estimates the tool, which costs a little of that precision)
    assert workspace_error_mm(result.T_tracker_robot) < (0.05 if method == "handeye" else 0.03)
    assert rotation_angle_deg(result.T_tracker_robot, T_TRACKER_ROBOT) < 0.01
    assert 0.02 < result.position_rms_mm < 0.09
    assert not result.outliers.any()
    dt = result.T_tracker_robot[:3, 3] - T_TRACKER_ROBOT[:3, 3]
    assert np.all(np.abs(dt) < 4.5 * result.robot_translation_std_mm)
    if method == "handeye":
        assert np.linalg.norm(result.T_tcp_tmac[:3, 3]) < 0.05
        assert rotation_angle_deg(result.T_tcp_tmac) < 0.02
    else:
        assert np.array_equal(result.T_tcp_tmac, np.eye(4))
        assert np.all(np.isnan(result.tool_translation_std_mm))


def test_handeye_estimates_a_tool_offset_the_others_cannot() -> None:
    rng = np.random.default_rng(11)
    robot, tracker = pose_pairs(kuka_poses(30, rng), rng, T_tcp_tmac=TOOL_OFFSET)
    handeye = register_robot_tracker(robot, tracker, "handeye")
    assert np.linalg.norm(handeye.T_tcp_tmac[:3, 3] - TOOL_OFFSET[:3, 3]) < 0.05
    assert rotation_angle_deg(handeye.T_tcp_tmac, TOOL_OFFSET) < 0.02
    assert workspace_error_mm(handeye.T_tracker_robot) < 0.05
    assert handeye.position_rms_mm < 0.09 and handeye.rotation_rms_deg < 0.02
    assert np.all(handeye.tool_translation_std_mm < 0.05)
    for method in ("kabsch", "chordal", "joint"):
        biased = register_robot_tracker(robot, tracker, method)  # type: ignore[arg-type]
        assert biased.position_rms_mm > 3 * handeye.position_rms_mm or biased.rotation_rms_deg > 0.3


def test_survives_a_near_plus_minus_180_deg() -> None:
    """Robot poses with A on both sides of the +-180 deg wrap, and a registration with A near 180."""
    rng = np.random.default_rng(12)
    rows = kuka_poses(30, rng, a_range=(165.0, 195.0))
    rows[:, 3] = (rows[:, 3] + 180.0) % 360.0 - 180.0  # reported as KUKA does: -180..180
    assert (rows[:, 3] > 170).any() and (rows[:, 3] < -170).any()
    T_true = from_kuka(-1800.0, 950.0, -300.0, 179.999, 0.2, -179.9)  # per-pose estimates straddle the wrap
    robot, tracker = pose_pairs(rows, rng, T_tcp_tmac=TOOL_OFFSET, T_tracker_robot=T_true)
    result = register_robot_tracker(robot, tracker, "handeye")
    assert workspace_error_mm(result.T_tracker_robot, T_true) < 0.05
    assert rotation_angle_deg(result.T_tracker_robot, T_true) < 0.01
    assert rotation_angle_deg(result.T_tcp_tmac, TOOL_OFFSET) < 0.02
    # averaging per-pose KUKA angles (the source's method) breaks at the wrap:
    per_pose = [to_kuka(compose(T, invert(compose(R, TOOL_OFFSET)))) for R, T in zip(robot, tracker, strict=True)]
    naive_a = np.mean([p[3] for p in per_pose])
    assert abs(abs(naive_a) - 179.999) > 10.0


def test_a_corrupted_pose_is_flagged() -> None:
    rng = np.random.default_rng(13)
    robot, tracker = pose_pairs(kuka_poses(30, rng), rng)
    tracker[7] = tracker[7].copy()
    tracker[7][:3, 3] += [0.8, -0.5, 0.3]
    result = register_robot_tracker(robot, tracker, "joint")
    assert np.flatnonzero(result.outliers).tolist() == [7]
    assert result.position_errors_mm[7] > 0.5


def test_reported_uncertainty_matches_monte_carlo_spread() -> None:
    rows = kuka_poses(25, np.random.default_rng(14))
    errors, stds = [], []
    for seed in range(25):
        rng = np.random.default_rng(100 + seed)
        robot, tracker = pose_pairs(rows, rng, T_tcp_tmac=TOOL_OFFSET)
        result = register_robot_tracker(robot, tracker, "handeye")
        errors.append(result.T_tcp_tmac[:3, 3] - TOOL_OFFSET[:3, 3])
        stds.append(result.tool_translation_std_mm)
    z = np.asarray(errors) / np.asarray(stds)
    assert 0.6 < np.std(z) < 1.6


def test_poses_needed_scales_with_the_target() -> None:
    rng = np.random.default_rng(15)
    rows = kuka_poses(10, rng)
    robot, tracker = pose_pairs(rows, rng, T_tcp_tmac=TOOL_OFFSET)
    result = register_robot_tracker(robot, tracker, "handeye")
    worst = float(np.max(np.concatenate([result.robot_translation_std_mm, result.tool_translation_std_mm])))
    assert poses_needed(result, worst * 1.01) == 0
    more = poses_needed(result, worst / 2)
    assert 28 <= more <= 31  # four times the poses halve the uncertainty
    # and it holds: measuring that many more poses (like the first ones) reaches the target
    rows_all = np.vstack([rows, kuka_poses(more, rng)])
    robot2, tracker2 = pose_pairs(rows_all, rng, T_tcp_tmac=TOOL_OFFSET)
    bigger = register_robot_tracker(robot2, tracker2, "handeye")
    assert np.max(np.concatenate([bigger.robot_translation_std_mm, bigger.tool_translation_std_mm])) < worst / 2 * 1.3
    assert poses_needed(result, 1.0, max_rotation_std_deg=float(np.max(result.robot_rotation_std_deg)) / 3) >= 70


def test_bad_pose_input_is_refused() -> None:
    rng = np.random.default_rng(16)
    robot, tracker = pose_pairs(kuka_poses(5, rng), rng)
    with pytest.raises(DegenerateGeometryError, match="at least 4"):
        register_robot_tracker(robot[:3], tracker[:3], "handeye")
    with pytest.raises(DegenerateGeometryError, match="5 robot poses but 4"):
        register_robot_tracker(robot, tracker[:4], "joint")
    with pytest.raises(DegenerateGeometryError, match="unknown registration method"):
        register_robot_tracker(robot, tracker, "euler-average")  # type: ignore[arg-type]
    sheared = tracker[0].copy()
    sheared[0, 1] += 0.1
    with pytest.raises(DegenerateGeometryError, match="tracker pose 0"):
        register_robot_tracker(robot, [sheared, *tracker[1:]], "joint")
    with pytest.raises(DegenerateGeometryError, match="positive"):
        poses_needed(register_robot_tracker(robot, tracker, "joint"), 0.0)


def test_handeye_recovers_the_whole_nominal_tool_from_flange_poses() -> None:
    """With flange poses (no tool configured) hand-eye finds the source's tool x -7, y 44.7, z 306.5, A 180, C 180."""
    rng = np.random.default_rng(17)
    tool = from_kuka(*NOMINAL_TOOL)
    flange_rows = np.array([to_kuka(compose(from_kuka(*row), invert(tool))) for row in kuka_poses(30, rng)])
    robot, tracker = pose_pairs(flange_rows, rng, T_tcp_tmac=tool)
    result = register_robot_tracker(robot, tracker, "handeye")
    assert np.linalg.norm(result.T_tcp_tmac[:3, 3] - tool[:3, 3]) < 0.05
    assert rotation_angle_deg(result.T_tcp_tmac, tool) < 0.02
    assert workspace_error_mm(result.T_tracker_robot) < 0.05
