"""`gateway register`: pose pairs CSV in, T_tracker_robot and residuals as JSON out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gateway.cli.main import main
from gateway.metrology.csvio import write_pose_pairs_csv
from protocol.transforms import rotation_angle_deg
from tests.gateway.metrology.pose_data import T_TRACKER_ROBOT, kuka_poses, pose_pairs
from tests.gateway.metrology.test_registration import TOOL_OFFSET


@pytest.mark.parametrize("method", ["kabsch", "chordal", "joint", "handeye"])
def test_register_methods(tmp_path: Path, capsys: pytest.CaptureFixture[str], method: str) -> None:
    rng = np.random.default_rng(1)
    tool = TOOL_OFFSET if method == "handeye" else np.eye(4)
    robot, tracker = pose_pairs(kuka_poses(30, rng), rng, T_tcp_tmac=tool)
    write_pose_pairs_csv(tmp_path / "pairs.csv", robot, tracker)
    assert main(["register", "--pairs", str(tmp_path / "pairs.csv"), "--method", method]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"T_tracker_robot", "T_tcp_tmac", "position_rms_mm", "rotation_rms_deg", "per_pose", "method"} <= set(out)
    assert out["method"] == method
    T = np.asarray(out["T_tracker_robot"])
    assert T.shape == (4, 4) and rotation_angle_deg(T, T_TRACKER_ROBOT) < 0.01
    assert np.allclose(np.asarray(out["T_tcp_tmac"]), tool, atol=0.05)
    assert len(out["per_pose"]) == 30 and out["position_rms_mm"] < 0.09
    assert {"position_error_mm", "rotation_error_deg", "outlier"} <= set(out["per_pose"][0])


def test_register_rejects_malformed_pairs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "pairs.csv"
    path.write_text("rx,ry,rz,ra,rb,rc,tx,ty,tz,q0,q1,q2\n1,2,3,4,5,6,7,8,9,1,0,0\n")
    assert main(["register", "--pairs", str(path)]) != 0
    err = capsys.readouterr().err
    assert "q3" in err and err.count("\n") == 1
    path.write_text("rx,ry,rz,ra,rb,rc,tx,ty,tz,q0,q1,q2,q3\n1,2,3,4,5,6,7,8,9,1,0,0,0\n")
    assert main(["register", "--pairs", str(path)]) != 0
    assert "at least 4 pose pairs" in capsys.readouterr().err
