"""CSV input of the metrology CLI: probe points (x, y, z[, ring]) and registration pose pairs."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from protocol.errors import ProtocolError
from protocol.rotation import matrix_to_quaternion, quaternion_to_matrix
from protocol.transforms import from_kuka, make_transform, to_kuka
from runtime.errors import InputDataError

POINT_COLUMNS = ("x", "y", "z")
PAIR_COLUMNS = ("rx", "ry", "rz", "ra", "rb", "rc", "tx", "ty", "tz", "q0", "q1", "q2", "q3")


@dataclass(frozen=True, eq=False)
class PointTable:
    """Points (n, 3) in mm and, when the CSV has a `ring` column, one integer ring index per point."""

    points: NDArray[np.float64]
    rings: NDArray[np.int64] | None


def _rows(path: str | Path, required: tuple[str, ...]) -> tuple[list[str], list[list[str]]]:
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = [row for row in csv.reader(f) if row and any(cell.strip() for cell in row)]
    except OSError as exc:
        raise InputDataError(f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InputDataError(f"{path} is not a UTF-8 text CSV") from None
    if not rows:
        raise InputDataError(f"{path} is empty; expected a header {','.join(required)}")
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise InputDataError(f"{path}: header lacks column(s) {', '.join(missing)}; expected {','.join(required)}")
    return header, rows[1:]


def _number(text: str, path: str | Path, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputDataError(f"{path} line {line}: {column}={text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise InputDataError(f"{path} line {line}: {column} is {text.strip()}; every value must be finite")
    return value


def _table(path: str | Path, columns: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict[str, list[float]]:
    header, rows = _rows(path, columns)
    wanted = [c for c in (*columns, *optional) if c in header]
    index = {c: header.index(c) for c in wanted}
    out: dict[str, list[float]] = {c: [] for c in wanted}
    for k, row in enumerate(rows, start=2):
        if len(row) < len(header):
            raise InputDataError(f"{path} line {k}: {len(row)} fields, the header has {len(header)}")
        for c in wanted:
            out[c].append(_number(row[index[c]], path, k, c))
    if not rows:
        raise InputDataError(f"{path} has a header but no data rows")
    return out


def read_points_csv(path: str | Path) -> PointTable:
    """Points from a CSV with header x,y,z and an optional integer `ring` column."""
    table = _table(path, POINT_COLUMNS, ("ring",))
    points = np.column_stack([table[c] for c in POINT_COLUMNS])
    rings = None
    if "ring" in table:
        values = np.asarray(table["ring"])
        if np.any(values != np.round(values)):
            raise InputDataError(f"{path}: ring indices must be integers")
        rings = values.astype(np.int64)
    return PointTable(points, rings)


def read_pose_pairs_csv(path: str | Path) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """(T_robot_tcp list, T_tracker_tmac list) from a CSV with header rx,ry,rz,ra,rb,rc,tx,ty,tz,q0,q1,q2,q3.

    Robot: KUKA X, Y, Z (mm), A, B, C (deg). Tracker: position (mm), scalar-first unit quaternion.
    """
    table = _table(path, PAIR_COLUMNS)
    robot, tracker = [], []
    for i in range(len(table["rx"])):
        v = {c: table[c][i] for c in PAIR_COLUMNS}
        robot.append(from_kuka(v["rx"], v["ry"], v["rz"], v["ra"], v["rb"], v["rc"]))
        try:
            R = quaternion_to_matrix([v["q0"], v["q1"], v["q2"], v["q3"]], tolerance=1e-4)
        except ProtocolError as exc:
            raise InputDataError(f"{path} line {i + 2}: {exc}; check the quaternion (scalar first)") from None
        tracker.append(make_transform(R, (v["tx"], v["ty"], v["tz"])))
    return robot, tracker


def write_points_csv(path: str | Path, points: NDArray[np.float64], rings: NDArray[np.int64] | None = None) -> None:
    """Write points (and ring indices) in the format read_points_csv reads (full float precision)."""
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow([*POINT_COLUMNS, "ring"] if rings is not None else POINT_COLUMNS)
        for k, p in enumerate(np.asarray(points, dtype=np.float64)):
            row = [repr(float(c)) for c in p]
            w.writerow([*row, int(rings[k])] if rings is not None else row)


def write_pose_pairs_csv(
    path: str | Path, robot_poses: list[NDArray[np.float64]], tracker_poses: list[NDArray[np.float64]]
) -> None:
    """Write pose pairs in the format read_pose_pairs_csv reads (KUKA angles, scalar-first quaternions)."""
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(PAIR_COLUMNS)
        for T_robot_tcp, T_tracker_tmac in zip(robot_poses, tracker_poses, strict=True):
            q = matrix_to_quaternion(T_tracker_tmac[:3, :3])
            values = [*to_kuka(T_robot_tcp), *T_tracker_tmac[:3, 3], *q]
            w.writerow([repr(float(v)) for v in values])
