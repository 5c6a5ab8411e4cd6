"""Synthetic pose pairs for the registration tests: source pose ranges, realistic noise."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from protocol.transforms import compose, from_kuka, make_transform

Array = NDArray[np.float64]

#: Nominal tool from the source (flange -> TCP): x, y, z mm, A, B, C deg.
NOMINAL_TOOL = (-7.0, 44.7, 306.5, 180.0, 0.0, 180.0)
#: Registration ground truth: the robot base seen from the tracker, about 2.5 m away.
T_TRACKER_ROBOT = from_kuka(2100.0, -1450.0, -520.0, 33.0, 1.5, -0.8)


def kuka_poses(n: int, rng: np.random.Generator, a_range: tuple[float, float] = (55.0, 100.0)) -> Array:
    """KUKA X, Y, Z, A, B, C rows in (slightly widened) source ranges."""
    lo = np.array([60.0, 540.0, 760.0, a_range[0], -45.0, 35.0])
    hi = np.array([620.0, 970.0, 950.0, a_range[1], 20.0, 105.0])
    return rng.uniform(lo, hi, size=(n, 6))


def pose_pairs(
    rows: Array,
    rng: np.random.Generator,
    T_tcp_tmac: Array | None = None,
    robot_sigma_mm: float = 0.04 / 3,
    robot_sigma_deg: float = 0.002,
    tmac_sigma_deg: float = 0.005,
    T_tracker_robot: Array = T_TRACKER_ROBOT,
) -> tuple[list[Array], list[Array]]:
    """(reported T_robot_tcp, measured T_tracker_tmac) with robot and tracker noise.

    The robot's true pose differs from the reported one by its repeatability; the tracker adds
    15 um + 6 um/m (taken as 1 sigma per axis) and an orientation error.
    """
    T_tcp_tmac = np.eye(4) if T_tcp_tmac is None else T_tcp_tmac
    robot, tracker = [], []
    for row in rows:
        reported = from_kuka(*row)
        noise = make_transform(
            Rotation.from_rotvec(np.radians(rng.normal(0, robot_sigma_deg, 3))).as_matrix(),
            rng.normal(0, robot_sigma_mm, 3),
        )
        true_tcp = compose(reported, noise)
        T = compose(T_tracker_robot, true_tcp, T_tcp_tmac)
        distance_m = np.linalg.norm(T[:3, 3]) / 1000.0
        sigma = 0.015 + 0.006 * distance_m
        T_meas = make_transform(
            Rotation.from_rotvec(np.radians(rng.normal(0, tmac_sigma_deg, 3))).as_matrix() @ T[:3, :3],
            T[:3, 3] + rng.normal(0, sigma, 3),
        )
        robot.append(reported)
        tracker.append(T_meas)
    return robot, tracker
