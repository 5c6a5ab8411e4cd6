"""Path generator: robot targets for every nominal point of a plan (SPEC 6.2 tilt rules).

For each point the robot TCP (the probe-ball centre) is sent to a start pose `standoff_mm`
before the contact position, along the approach direction, and then probes along the approach
until the tip touches (HALT falls). The nominal contact position of the ball centre is the
surface point minus `tip_radius` along the approach. On the way to each start pose the TCP
first rises (or descends) to `plan.clearance_mm` above the part frame's origin, so no move
crosses a wall of the part.

Tilts (source 5.1.4): the probe is tilted so it does not hit overhangs. Around a feature the
neighbourhood is split into 8 segments of 45 deg (angle of the point about the feature centre,
in the part frame): near +x tilt B negative, near -x B positive, near +y C positive, near -y C
negative, the diagonals combine both; for an inside feature the tilts are negated. Points at
the feature centre (within 1 mm) are not tilted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from gateway.cycles.orchestrator import FeatureSteps
from gateway.cycles.plan import Feature, InspectionPlan
from protocol.rotation import wrap_deg
from protocol.transforms import apply, rotate

# segment index (0 = +x, counter-clockwise in 45 deg steps) -> (sign of dB, sign of dC)
_SEGMENT_TILTS = {0: (-1, 0), 1: (-1, 1), 2: (0, 1), 3: (1, 1), 4: (1, 0), 5: (1, -1), 6: (0, -1), 7: (-1, -1)}


def tilt_offsets(point_part: NDArray[np.float64], centre_part: NDArray[np.float64] | None, side: str,
                 tilt_deg: float) -> tuple[float, float]:
    """(dB, dC) in degrees for a point around a feature centre, by the 8-segment rule."""
    if centre_part is None:
        return 0.0, 0.0
    dx, dy = float(point_part[0] - centre_part[0]), float(point_part[1] - centre_part[1])
    if math.hypot(dx, dy) < 1.0:
        return 0.0, 0.0
    segment = round(math.degrees(math.atan2(dy, dx)) / 45.0) % 8
    sign_b, sign_c = _SEGMENT_TILTS[segment]
    flip = -1.0 if side == "inside" else 1.0
    return flip * sign_b * tilt_deg, flip * sign_c * tilt_deg


Pose = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class ProbeTarget:
    """Where and how to probe one nominal point, in the robot frame (mm, KUKA degrees)."""

    feature: str
    seq: int
    ring: int
    surface_robot: NDArray[np.float64]     # nominal surface point
    approach_robot: NDArray[np.float64]    # unit direction of the probing motion
    contact_tip_robot: NDArray[np.float64]  # nominal ball centre at contact
    start_pose: tuple[float, float, float, float, float, float]  # KUKA X Y Z A B C of the TCP (tip)
    #: Poses passed on the way to the start pose: straight up to the clearance height and across.
    via_poses: tuple[tuple[float, float, float, float, float, float], ...] = ()

    @property
    def kuka_orientation(self) -> tuple[float, float, float]:
        """A, B, C of the start pose."""
        return self.start_pose[3], self.start_pose[4], self.start_pose[5]


def feature_targets(plan: InspectionPlan, feature: Feature, T_robot_part: NDArray[np.float64]) -> list[ProbeTarget]:
    """Probe targets of one feature, in measuring order.

    Tilt segments are taken in the robot frame (the tilts are robot B and C angles); between
    points the TCP retracts to `plan.clearance_mm` above the part frame's z = 0 and crosses there.
    """
    a0, b0, c0 = plan.tool_orientation
    centre_robot = None if feature.centre is None else apply(T_robot_part, feature.centre)
    up_robot = rotate(T_robot_part, np.array([0.0, 0.0, 1.0]))
    targets = []
    for seq, point in enumerate(feature.points):
        surface = apply(T_robot_part, point.position)
        approach = rotate(T_robot_part, point.approach)
        contact = surface - plan.tip_radius_mm * approach
        standoff = plan.standoff_mm if feature.standoff_mm is None else feature.standoff_mm
        start = contact - standoff * approach
        d_b, d_c = tilt_offsets(surface, centre_robot, feature.side, plan.tilt_deg)
        orientation = (a0, b0 + d_b, wrap_deg(c0 + d_c))
        pose = (float(start[0]), float(start[1]), float(start[2]), *orientation)
        above = start + (plan.clearance_mm - float((start - T_robot_part[:3, 3]) @ up_robot)) * up_robot
        via = ((float(above[0]), float(above[1]), float(above[2]), *orientation),)
        targets.append(ProbeTarget(feature.name, seq, point.ring, surface, approach, contact, pose, via))
    return targets


def plan_targets(plan: InspectionPlan, T_robot_part: NDArray[np.float64]) -> list[ProbeTarget]:
    """Probe targets of the whole plan, feature by feature."""
    return [t for f in plan.features for t in feature_targets(plan, f, T_robot_part)]


def chain_retracts(features: list[FeatureSteps], start_tcp: Pose | None = None) -> list[FeatureSteps]:
    """Prefix each step's vias with a retract from where the previous point left the robot.

    The previous point ends with the probe resting on the surface, `standoff` past its start pose;
    the retract goes to the previous start pose's x, y at this step's clearance height (straight up
    for a vertical approach, back to the middle and up in a bore), so the crossing never cuts
    through a wall of the part. `start_tcp` is where the robot stands before the first point.
    """
    previous = start_tcp
    out = []
    for feature in features:
        steps = []
        for step in feature.steps:
            if previous is not None and step.via:
                height = step.via[0][2]
                retract = (previous[0], previous[1], max(previous[2], height), *step.via[0][3:])
                step = replace(step, via=(retract, *step.via))
            steps.append(step)
            previous = step.pose
        out.append(replace(feature, steps=steps))
    return out
