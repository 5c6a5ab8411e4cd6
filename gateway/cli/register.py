"""`gateway register --pairs FILE.csv`: robot-to-tracker registration from pose pairs, as JSON."""

from __future__ import annotations

import argparse
from typing import Any

from gateway.cli.common import print_json
from gateway.metrology.csvio import read_pose_pairs_csv
from gateway.metrology.registration import METHODS, RegistrationResult, register_robot_tracker


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `register` subcommand."""
    reg = subparsers.add_parser("register", help="estimate T_tracker_robot (and the tool offset) from pose pairs")
    reg.add_argument(
        "--pairs",
        required=True,
        help="CSV with header rx,ry,rz,ra,rb,rc,tx,ty,tz,q0,q1,q2,q3 "
        "(robot: KUKA mm and deg; tracker: mm and quaternion, scalar first)",
    )
    reg.add_argument("--method", choices=METHODS, default="handeye", help="estimator (default handeye)")
    reg.set_defaults(func=_run)


def registration_json(result: RegistrationResult) -> dict[str, Any]:
    """The JSON view of a registration result."""
    per_pose = [
        {
            "index": i,
            "position_error_mm": float(result.position_errors_mm[i]),
            "rotation_error_deg": float(result.rotation_errors_deg[i]),
            "position_residual_mm": result.position_residuals_mm[i],
            "outlier": bool(result.outliers[i]),
        }
        for i in range(result.n)
    ]
    return {
        "method": result.method,
        "T_tracker_robot": result.T_tracker_robot,
        "T_tcp_tmac": result.T_tcp_tmac,
        "position_rms_mm": result.position_rms_mm,
        "rotation_rms_deg": result.rotation_rms_deg,
        "n": result.n,
        "std": {
            "robot_rotation_deg": result.robot_rotation_std_deg,
            "robot_translation_mm": result.robot_translation_std_mm,
            "tool_rotation_deg": result.tool_rotation_std_deg,
            "tool_translation_mm": result.tool_translation_std_mm,
        },
        "per_pose": per_pose,
    }


def _run(args: argparse.Namespace) -> int:
    robot, tracker = read_pose_pairs_csv(args.pairs)
    print_json(registration_json(register_robot_tracker(robot, tracker, args.method)))
    return 0
