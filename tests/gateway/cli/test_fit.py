"""`gateway fit`: JSON keys and values from CSV files, one-line errors and a non-zero exit on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gateway.cli.main import main
from gateway.metrology.csvio import write_points_csv
from tests.gateway.metrology import reference_data as rd


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict | None, str]:
    """Exit code, parsed stdout JSON (if any) and stderr of one CLI call."""
    code = main(argv)
    out, err = capsys.readouterr()
    return code, (json.loads(out) if out.strip() else None), err


def test_fit_plane(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref = rd.plane(20, np.random.default_rng(1), np.zeros(3))
    write_points_csv(tmp_path / "plane.csv", ref.points)
    code, out, _ = run(["fit", "plane", "--points", str(tmp_path / "plane.csv")], capsys)
    assert code == 0 and out is not None
    assert set(out) >= {"point", "normal", "rms", "max_abs", "n"}
    assert np.allclose(out["point"], ref.points.mean(axis=0))
    assert abs(abs(np.dot(out["normal"], ref.params["normal"])) - 1) < 1e-12
    assert out["n"] == 20 and out["rms"] == pytest.approx(ref.residual_rms)


def test_fit_cylinder_with_rings_and_tip_compensation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref, rings = rd.cylinder(24, np.random.default_rng(2), np.zeros(3), n_rings=3)
    write_points_csv(tmp_path / "bore.csv", ref.points, rings)
    code, out, _ = run(["fit", "cylinder", "--points", str(tmp_path / "bore.csv"), "--tip-radius", "2.5",
                        "--side", "inside"], capsys)
    assert code == 0 and out is not None
    assert out["radius"] == pytest.approx(ref.params["radius"] + 2.5, abs=1e-6)
    assert out["diameter"] == pytest.approx(2 * out["radius"])
    assert abs(abs(np.dot(out["axis"], ref.params["axis"])) - 1) < 1e-12
    assert {"point", "axis", "rms", "max_abs", "n"} <= set(out)


def test_fit_circle_in_a_plane_and_sphere(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref, (point, normal) = rd.circle_in_plane(12, np.random.default_rng(3), np.zeros(3))
    u = np.cross(normal, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    plane_pts = point + np.array([[0, 0], [30, 0], [0, 30], [30, 30]]) @ np.vstack([u, v])
    write_points_csv(tmp_path / "c.csv", ref.points)
    write_points_csv(tmp_path / "p.csv", plane_pts)
    code, out, _ = run(["fit", "circle", "--points", str(tmp_path / "c.csv"), "--plane", str(tmp_path / "p.csv")],
                       capsys)
    assert code == 0 and out is not None
    assert np.allclose(out["center"], ref.params["center"], atol=1e-6)
    assert out["radius"] == pytest.approx(ref.params["radius"], abs=1e-6)
    sref = rd.sphere(30, np.random.default_rng(4), np.zeros(3))
    write_points_csv(tmp_path / "s.csv", sref.points)
    code, out, _ = run(["fit", "sphere", "--points", str(tmp_path / "s.csv")], capsys)
    assert code == 0 and out is not None
    assert np.allclose(out["center"], sref.params["center"], atol=1e-6)
    assert {"center", "radius", "diameter", "rms", "max_abs", "n"} <= set(out)


@pytest.mark.parametrize(
    ("feature", "text", "message"),
    [
        ("plane", "x,y,z\n0,0,0\n1,1,1\n", "at least 3 points"),
        ("plane", "x,y,z\n0,0,0\n1,1,1\n2,2,2\n", "collinear"),
        ("sphere", "x,y,z\n0,0,0\n1,0,nan\n0,1,0\n0,0,1\n", "nan"),
        ("cylinder", "a,b,c\n1,2,3\n", "header lacks"),
    ],
)
def test_bad_input_exits_non_zero_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], feature: str, text: str, message: str
) -> None:
    (tmp_path / "bad.csv").write_text(text)
    code, out, err = run(["fit", feature, "--points", str(tmp_path / "bad.csv")], capsys)
    assert code != 0 and out is None
    assert err.count("\n") == 1 and message in err and err.startswith("gateway: error:")


def test_plane_option_is_for_circles_only(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_points_csv(tmp_path / "p.csv", np.eye(3))
    code, _, err = run(["fit", "plane", "--points", str(tmp_path / "p.csv"), "--plane", str(tmp_path / "p.csv")],
                       capsys)
    assert code != 0 and "circles only" in err
