"""Alignments: Plane-Axis-Centre (SPEC 6.1), 3-2-1, and best-fit point sets (Kabsch / Umeyama).

Every function returns transforms named by the frames they map (p_a = T_a_b @ p_b). The input
points are in the measuring frame (the tracker for the workspace calibration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gateway.metrology._points import as_direction, as_points
from gateway.metrology.circles import fit_circle_3d
from gateway.metrology.errors import DegenerateGeometryError
from gateway.metrology.planes import fit_line, fit_plane
from gateway.metrology.probe import compensate_probe
from gateway.metrology.results import CircleFit, PlaneFit, stats
from protocol.transforms import compose, make_transform

Array = NDArray[np.float64]

#: Distance of the DKP-400 root below the table surface (SPEC 6.1), mm.
DKP_ROOT_BELOW_TABLE_MM = 259.0
#: The two circle centres must be at least this far apart to define the x axis, mm.
MIN_AXIS_LENGTH_MM = 1.0


@dataclass(frozen=True, eq=False)
class PlaneAxisCentre:
    """Result of the Plane-Axis-Centre alignment of the positioner table."""

    T_tracker_table: Array
    T_tracker_dkp: Array
    plane: PlaneFit  # the table surface (probe-compensated)
    circle1: CircleFit  # large centre circle, in the table plane
    circle2: CircleFit  # small circle giving the x direction


def plane_axis_centre(
    plane_points: ArrayLike,
    c1_points: ArrayLike,
    c2_points: ArrayLike,
    dkp_offset_mm: float = DKP_ROOT_BELOW_TABLE_MM,
    up: ArrayLike = (0.0, 0.0, 1.0),
    tip_radius_mm: float = 0.0,
    circle_side: str = "inside",
) -> PlaneAxisCentre:
    """T_tracker_table and T_tracker_dkp from table plane points and two circles (SPEC 6.1).

    Plane p1 from `plane_points`; its normal z points along `up` (a direction in the measuring
    frame, the tracker's vertical by default), the side the probe touches the table from. With
    `tip_radius_mm` the points are probe-ball centres and the surface is one radius against z.
    Circles c1 (large, centre) and c2 (small) are fitted in p1 (their points projected along z),
    so their centres lie in p1. Origin = centre of c1, x towards the centre of c2, z = normal,
    y = z x x. The DKP root is `dkp_offset_mm` below the table surface along -z.
    `circle_side` is the probe side for the circle radii ("inside" for holes, "outside" for bosses).
    """
    up_dir = as_direction(up, "up direction")
    plane = fit_plane(as_points(plane_points, 3, "table plane"), up=up_dir)
    if tip_radius_mm:
        plane = compensate_probe(plane, tip_radius_mm, "outside")
    c1 = fit_circle_3d(as_points(c1_points, 3, "centre circle c1"), plane=plane)
    c2 = fit_circle_3d(as_points(c2_points, 3, "circle c2"), plane=plane)
    if tip_radius_mm:
        c1 = compensate_probe(c1, tip_radius_mm, circle_side)  # type: ignore[arg-type]
        c2 = compensate_probe(c2, tip_radius_mm, circle_side)  # type: ignore[arg-type]
    x = c2.center - c1.center
    length = float(np.linalg.norm(x))
    if length < MIN_AXIS_LENGTH_MM:
        raise DegenerateGeometryError(
            f"Plane-Axis-Centre: circle centres only {length:.3f} mm apart; probe the two different circles"
        )
    z = plane.normal
    x /= length
    y = np.cross(z, x)
    T_tracker_table = make_transform(np.column_stack([x, y, z]), c1.center)
    T_table_dkp = make_transform(np.eye(3), (0.0, 0.0, -float(dkp_offset_mm)))
    return PlaneAxisCentre(T_tracker_table, compose(T_tracker_table, T_table_dkp), plane, c1, c2)


def three_two_one(
    plane_points: ArrayLike, line_points: ArrayLike, origin_point: ArrayLike, up: ArrayLike | None = None
) -> Array:
    """3-2-1 alignment: T_meas_part (part coordinates -> measuring frame).

    z: normal of the plane through `plane_points` (along `up` if given); x: the line through
    `line_points` projected into the plane, pointing from the first towards the last point;
    origin: where the plane, the projected line and the plane through `origin_point` normal to x
    meet (so the origin point has part coordinates x = 0, and the line y = 0, z = 0).
    """
    plane = fit_plane(as_points(plane_points, 3, "3-2-1 primary plane"), up=up)
    lp = as_points(line_points, 2, "3-2-1 secondary line")
    z = plane.normal
    line = fit_line(lp, lp[-1] - lp[0])
    x = line.direction - (line.direction @ z) * z
    if np.linalg.norm(x) < 1e-6:
        raise DegenerateGeometryError("3-2-1: the secondary line is normal to the primary plane; probe along the edge")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    o = np.asarray(origin_point, dtype=np.float64).reshape(3)
    line_point = line.point - ((line.point - plane.point) @ z) * z  # the line's point, projected into the plane
    origin = line_point + ((o - line_point) @ x) * x
    return make_transform(np.column_stack([x, y, z]), origin)


@dataclass(frozen=True, eq=False)
class PointSetAlignment:
    """Best-fit rigid (or similarity) transform between corresponding point sets."""

    T_target_source: Array
    scale: float
    residuals: Array  # per-point distance |target - (s R source + t)|, mm
    rms: float
    max_abs: float


def best_fit_transform(
    source: ArrayLike, target: ArrayLike, with_scale: bool = False, weights: ArrayLike | None = None
) -> PointSetAlignment:
    """Kabsch (rigid) or Umeyama (with scale) least-squares alignment: target ~ s R source + t.

    The transform maps source coordinates into the target frame (T_target_source); with a scale
    the rotation block of the returned matrix is R only and the scale is reported separately.
    """
    src = as_points(source, 3, "alignment source")
    dst = as_points(target, 3, "alignment target")
    if src.shape != dst.shape:
        raise DegenerateGeometryError(f"alignment: {src.shape[0]} source points but {dst.shape[0]} target points")
    w = np.ones(src.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape[0] != src.shape[0] or np.any(w < 0) or w.sum() <= 0:
        raise DegenerateGeometryError("alignment: weights must be non-negative, one per point, not all zero")
    w = w / w.sum()
    mu_s, mu_t = w @ src, w @ dst
    a, b = src - mu_s, dst - mu_t
    H = (a * w[:, None]).T @ b
    U, sv, Vt = np.linalg.svd(H)
    if sv[1] < 1e-12 * max(sv[0], 1e-300):
        raise DegenerateGeometryError("alignment: the points are collinear; the rotation is not determined")
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    scale = float(np.trace(np.diag(sv) @ D) / (w @ np.einsum("ij,ij->i", a, a))) if with_scale else 1.0
    t = mu_t - scale * R @ mu_s
    residuals = np.linalg.norm(dst - (scale * src @ R.T + t), axis=1)
    rms, max_abs = stats(residuals)
    return PointSetAlignment(make_transform(R, t), scale, residuals, rms, max_abs)


def kabsch(source: ArrayLike, target: ArrayLike, weights: ArrayLike | None = None) -> PointSetAlignment:
    """Rigid best fit target ~ R source + t (Kabsch)."""
    return best_fit_transform(source, target, False, weights)


def umeyama(source: ArrayLike, target: ArrayLike, weights: ArrayLike | None = None) -> PointSetAlignment:
    """Similarity best fit target ~ s R source + t (Umeyama)."""
    return best_fit_transform(source, target, True, weights)
