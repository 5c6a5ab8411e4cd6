"""CSV input: round trips at full precision and one-line reasons for malformed files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gateway.metrology.csvio import read_points_csv, read_pose_pairs_csv, write_points_csv, write_pose_pairs_csv
from protocol.transforms import from_kuka, rotation_angle_deg
from runtime.errors import InputDataError


def test_points_round_trip_with_rings(tmp_path: Path) -> None:
    pts = np.random.default_rng(1).normal(size=(9, 3)) * 1000
    rings = np.repeat([0, 1, 2], 3)
    write_points_csv(tmp_path / "p.csv", pts, rings)
    table = read_points_csv(tmp_path / "p.csv")
    assert np.array_equal(table.points, pts)
    assert table.rings is not None and table.rings.tolist() == rings.tolist()
    write_points_csv(tmp_path / "q.csv", pts)
    assert read_points_csv(tmp_path / "q.csv").rings is None


def test_pose_pairs_round_trip(tmp_path: Path) -> None:
    robot = [from_kuka(100, 600, 800, 179.9, -20, 50), from_kuka(500, 900, 900, -179.9, 10, 90)]
    tracker = [from_kuka(2000, -1000, -300, 10, 20, 30), from_kuka(2100, -900, -250, -170, 5, -60)]
    write_pose_pairs_csv(tmp_path / "pairs.csv", robot, tracker)
    r, t = read_pose_pairs_csv(tmp_path / "pairs.csv")
    for a, b in zip(r + t, robot + tracker, strict=True):
        assert np.allclose(a[:3, 3], b[:3, 3], atol=1e-9)
        assert rotation_angle_deg(a, b) < 1e-9


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty"),
        ("x,y\n1,2\n", "lacks column"),
        ("x,y,z\n", "no data rows"),
        ("x,y,z\n1,2,abc\n", "line 2: z='abc' is not a number"),
        ("x,y,z\n1,2,3\n1,nan,3\n", "line 3: y is nan"),
        ("x,y,z\n1,2\n", "2 fields"),
        ("x,y,z,ring\n1,2,3,0.5\n", "integers"),
    ],
)
def test_malformed_points_csv(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputDataError, match=message):
        read_points_csv(path)


def test_missing_file_and_bad_quaternion(tmp_path: Path) -> None:
    with pytest.raises(InputDataError, match="cannot read"):
        read_points_csv(tmp_path / "missing.csv")
    path = tmp_path / "pairs.csv"
    path.write_text("rx,ry,rz,ra,rb,rc,tx,ty,tz,q0,q1,q2,q3\n1,2,3,0,0,0,4,5,6,0.9,0,0,0\n")
    with pytest.raises(InputDataError, match=r"line 2: .*quaternion"):
        read_pose_pairs_csv(path)
