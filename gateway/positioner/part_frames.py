"""Where the part is at each positioner pose, from the calibration: the frames an inspection plans
its paths in (robot) and maps its measured points through (tracker -> part).

At E1 = E2 = 0 the part is where the table alignment put it (`T_tracker_dkp`, the DKP root below
the surface, the plan's fixture), exactly as without a positioner; at any other pose the table is
turned by the calibrated kinematics (`gateway.positioner.kinematics.PositionerModel`, tracker
frame) and the part turns with it. Points of one feature taken at several poses, each mapped
through the frame of its own pose, share the part frame and are fitted together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gateway.positioner.kinematics import HOME, Angles, PositionerModel
from protocol.transforms import compose, invert

Transform = NDArray[np.float64]


@dataclass(frozen=True)
class PartFrames:
    """The part's frames by positioner pose."""

    T_tracker_part0: Transform  #: the part at E1 = E2 = 0 (tracker frame)
    T_robot_part0: Transform  #: the same in the robot frame
    T_robot_tracker: Transform
    T_table_part: Transform  #: the plan's fixture
    model: PositionerModel | None = None  #: the calibrated positioner (tracker frame), if measured

    def T_tracker_part(self, pose: Angles) -> Transform:
        """The part at `pose` in the tracker frame; ValueError without a positioner calibration."""
        if tuple(pose) == HOME:
            return self.T_tracker_part0
        if self.model is None:
            raise ValueError(f"positioner pose E1={pose[0]:g}, E2={pose[1]:g} needs a positioner calibration")
        return compose(self.model.T_ref_table(*pose), self.T_table_part)

    def T_part_tracker(self, pose: Angles) -> Transform:
        """Tracker -> part at `pose`."""
        return invert(self.T_tracker_part(pose))

    def T_robot_part(self, pose: Angles) -> Transform:
        """The part at `pose` in the robot frame (for the paths)."""
        if tuple(pose) == HOME:
            return self.T_robot_part0
        return compose(self.T_robot_tracker, self.T_tracker_part(pose))


def T_dkp_table(dkp_offset_mm: float) -> Transform:
    """The table surface frame in the DKP root frame: `dkp_offset_mm` straight up."""
    T = np.eye(4)
    T[2, 3] = dkp_offset_mm
    return T


def part_frames(transforms: dict[str, Transform], T_table_part: Transform, dkp_offset_mm: float,
                model: PositionerModel | None) -> PartFrames:
    """The part's frames from a stored calibration's transforms and the plan's fixture."""
    T_surface = T_dkp_table(dkp_offset_mm)
    return PartFrames(compose(transforms["T_tracker_dkp"], T_surface, T_table_part),
                      compose(transforms["T_robot_dkp"], T_surface, T_table_part),
                      invert(transforms["T_tracker_robot"]), T_table_part, model)


def to_part(frames: PartFrames, poses: list[Angles], tips_tracker: NDArray[np.float64],
            approach_robot: NDArray[np.float64], T_tracker_robot: Transform
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ball centres (tracker frame) and approach directions (robot frame) of points taken at `poses`
    (one a point) in the part frame: each through the part's frame at its own pose."""
    tips = np.empty_like(np.asarray(tips_tracker, dtype=np.float64))
    approach = np.empty_like(np.asarray(approach_robot, dtype=np.float64))
    for pose in set(poses):
        rows = [i for i, p in enumerate(poses) if p == pose]
        T_part_tracker = frames.T_part_tracker(pose)
        tips[rows] = np.asarray(tips_tracker)[rows] @ T_part_tracker[:3, :3].T + T_part_tracker[:3, 3]
        R = (T_part_tracker @ T_tracker_robot)[:3, :3]
        approach[rows] = np.asarray(approach_robot)[rows] @ R.T
    return tips, approach
