"""The gateway's codec of the robot pose stream (see sim_devices/robot/stream.py for the keys).

Targets go out as JSON {"seq", "pose", "approach", "probing"}; reports come back as JSON
{"seq", "status", "pose_act_mes", "cell_time", "touch_cell_time", "message", "pose_at_touch"}.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from gateway.robot.pose import KukaPose
from protocol.errors import ProtocolError

#: Statuses a robot report can carry.
REPORT_STATUSES = ("reached", "touched", "probe_timeout", "collision", "aborted", "rejected")


class RobotWireError(ProtocolError):
    """A robot report is malformed."""


@dataclass(frozen=True)
class RobotReport:
    """One move report from the robot."""

    seq: int
    status: str
    pose_act_mes: KukaPose
    cell_time: float
    touch_cell_time: float | None
    message: str
    #: TCP pose latched at the HALT edge (fast measurement), None without a touch.
    pose_at_touch: KukaPose | None = None


def encode_target(seq: int, pose: KukaPose, approach: tuple[float, float, float] | None, probing: bool,
                  via: tuple[KukaPose, ...] = ()) -> bytes:
    """A target message (`via`: poses passed on the way without a stop)."""
    return json.dumps({
        "seq": seq, "pose": list(pose.as_tuple()),
        "approach": None if approach is None else [float(v) for v in approach], "probing": bool(probing),
        "via": [list(v.as_tuple()) for v in via],
    }).encode()


def decode_report(payload: bytes) -> RobotReport:
    """A report message -> RobotReport; RobotWireError when malformed."""
    try:
        doc = json.loads(payload)
        pose = [float(v) for v in doc["pose_act_mes"]]
        status = str(doc["status"])
        touch = doc.get("touch_cell_time")
        latched = doc.get("pose_at_touch")
        latched_pose = None if latched is None else [float(v) for v in latched]
        if latched_pose is not None and (len(latched_pose) != 6 or not all(math.isfinite(v) for v in latched_pose)):
            raise RobotWireError(f"malformed robot report: pose_at_touch {latched}")
        report = RobotReport(
            int(doc["seq"]), status, KukaPose(*pose), float(doc["cell_time"]),
            None if touch is None else float(touch), str(doc.get("message", "")),
            None if latched_pose is None else KukaPose(*latched_pose),
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise RobotWireError(f"malformed robot report: {exc}") from None
    if status not in REPORT_STATUSES or len(pose) != 6 or not all(math.isfinite(v) for v in pose):
        raise RobotWireError(f"malformed robot report: status {status!r}, pose {pose}")
    return report
