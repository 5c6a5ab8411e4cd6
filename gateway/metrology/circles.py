"""Least-squares circles: in 2D, in 3D (free: minimizing 3D distances), or in a given plane."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gateway.metrology._points import (
    TINY,
    algebraic_hypersphere,
    as_direction,
    as_points,
    covariance_from_jacobian,
    orient,
    tangent_basis,
)
from gateway.metrology.errors import DegenerateGeometryError
from gateway.metrology.planes import fit_plane
from gateway.metrology.results import CircleFit, PlaneFit, stats
from gateway.metrology.solver import levenberg_marquardt

Array = NDArray[np.float64]
PlaneLike = PlaneFit | tuple[ArrayLike, ArrayLike]


def kasa_circle(xy: Array) -> tuple[Array, float]:
    """Algebraic (Kasa) circle of 2D points: a start value only, biased on partial arcs."""
    return algebraic_hypersphere(
        xy, "circle: the points do not lie on a circle; probe at least 3 points around it")


def fit_circle_2d(xy: ArrayLike) -> tuple[Array, float, Array, Array, int]:
    """Geometric 2D circle: (center, radius, radial residuals, Jacobian, iterations)."""
    pts = np.asarray(xy, dtype=np.float64)
    origin = pts.mean(axis=0)
    q = pts - origin
    extent = float(np.max(np.abs(q))) if q.size else 0.0
    if extent == 0.0:
        raise DegenerateGeometryError("circle: all points are identical; probe points around the circle")
    _, sv, _ = np.linalg.svd(q, full_matrices=False)
    if sv[1] / sv[0] < 1e-9:
        raise DegenerateGeometryError("circle: the points are collinear; probe points around the circle")
    center0, r0 = kasa_circle(q)

    def evaluate(state: tuple[Array, float]) -> tuple[Array, Array]:
        c, r = state
        d = q - c
        rho = np.hypot(d[:, 0], d[:, 1])
        safe = np.maximum(rho, TINY)  # a point at the centre has no radial direction
        J = np.empty((q.shape[0], 3))
        J[:, 0] = -d[:, 0] / safe
        J[:, 1] = -d[:, 1] / safe
        J[:, 2] = -1.0
        return rho - r, J

    def retract(state: tuple[Array, float], delta: Array) -> tuple[Array, float]:
        return state[0] + delta[:2], state[1] + float(delta[2])

    (c, r), res, J, it = levenberg_marquardt(evaluate, retract, (center0, r0), np.ones(3), "circle")
    return c + origin, float(r), res, J, it


def fit_circle_3d(points: ArrayLike, plane: PlaneLike | None = None, up: ArrayLike | None = None) -> CircleFit:
    """Least-squares circle in space.

    Free (`plane=None`): minimizes the sum of squared 3D distances to the circle, starting from a
    plane fit and a 2D circle in it. Constrained: the circle lies in `plane` (a PlaneFit or a
    (point, normal) pair) and the fit minimizes in-plane radial deviations of the projected points.
    The normal points along `up` (or the given plane's normal), else its largest component is positive.
    """
    p = as_points(points, 3, "circle")
    if plane is not None:
        return _fit_circle_in_plane(p, plane, up)
    start = fit_plane(p, up)
    u0, v0 = tangent_basis(start.normal)
    q0 = p - start.point
    c2, r0, *_ = fit_circle_2d(np.column_stack([q0 @ u0, q0 @ v0]))
    origin = start.point
    q = p - origin
    c_start = c2[0] * u0 + c2[1] * v0

    def evaluate(state: tuple[Array, Array, float]) -> tuple[Array, Array]:
        c, n, r = state
        u, v = tangent_basis(n)
        d = q - c
        h = d @ n
        w = d - np.outer(h, n)
        rho = np.linalg.norm(w, axis=1)
        safe = np.maximum(rho, TINY)
        wu, wv = (w @ u) / safe, (w @ v) / safe
        m = q.shape[0]
        J = np.zeros((2 * m, 6))
        # rows 0::2 height h, rows 1::2 radial rho - r; columns: centre along u, v, n; tilts; radius
        J[0::2, 2] = -1.0
        J[0::2, 3] = d @ u
        J[0::2, 4] = d @ v
        J[1::2, 0] = -wu
        J[1::2, 1] = -wv
        J[1::2, 3] = -h * wu
        J[1::2, 4] = -h * wv
        J[1::2, 5] = -1.0
        res = np.empty(2 * m)
        res[0::2], res[1::2] = h, rho - r
        return res, J

    def retract(state: tuple[Array, Array, float], delta: Array) -> tuple[Array, Array, float]:
        c, n, r = state
        u, v = tangent_basis(n)
        n_new = n + delta[3] * u + delta[4] * v
        return c + delta[0] * u + delta[1] * v + delta[2] * n, n_new / np.linalg.norm(n_new), r + float(delta[5])

    r_scale = max(r0, 1.0)
    scale = np.array([1.0, 1.0, 1.0, r_scale, r_scale, 1.0])
    (c, n, r), res, J, it = levenberg_marquardt(evaluate, retract, (c_start, start.normal, r0), scale, "circle")
    n_out = orient(n, up)
    heights, radial = res[0::2] * (1.0 if n_out @ n > 0 else -1.0), res[1::2]
    n = n_out
    residuals = np.sign(radial) * np.hypot(heights, radial)
    rms, max_abs = stats(residuals)
    return CircleFit(
        residuals=residuals,
        rms=rms,
        max_abs=max_abs,
        n=p.shape[0],
        covariance=covariance_from_jacobian(J, res),
        parameter_names=("center_u_mm", "center_v_mm", "center_n_mm", "tilt_u_rad", "tilt_v_rad", "radius_mm"),
        iterations=it,
        center=c + origin,
        normal=n,
        radius=r,
        radial=radial,
        heights=heights,
        constrained=False,
    )


def _fit_circle_in_plane(p: Array, plane: PlaneLike, up: ArrayLike | None) -> CircleFit:
    if isinstance(plane, PlaneFit):
        point, normal = plane.point, plane.normal
    else:
        point = np.asarray(plane[0], dtype=np.float64).reshape(3)
        normal = as_direction(plane[1], "circle plane normal")
    normal = orient(normal, up) if up is not None else normal
    u, v = tangent_basis(normal)
    q = p - point
    heights = q @ normal
    c2, r, radial, J, it = fit_circle_2d(np.column_stack([q @ u, q @ v]))
    rms, max_abs = stats(radial)
    return CircleFit(
        residuals=radial,
        rms=rms,
        max_abs=max_abs,
        n=p.shape[0],
        covariance=covariance_from_jacobian(J, radial),
        parameter_names=("center_u_mm", "center_v_mm", "radius_mm"),
        iterations=it,
        center=point + c2[0] * u + c2[1] * v,
        normal=normal,
        radius=r,
        radial=radial,
        heights=heights,
        constrained=True,
    )
