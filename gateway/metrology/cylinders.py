"""Least-squares cylinder minimizing orthogonal distances (distance to the axis minus the radius).

Start values never rest on one guess: with ring indices the axis comes from the ring circles'
centres (and their mean normal as a second candidate); without, a set of candidate axes (the
three principal directions plus a Fibonacci grid of the hemisphere) is scored by a quick circle
fit across each axis on a subsample, and the best few are refined; the lowest cost wins.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gateway.metrology._points import TINY, as_points, covariance_from_jacobian, orient, scatter, tangent_basis
from gateway.metrology.circles import kasa_circle
from gateway.metrology.errors import DegenerateGeometryError, FitDidNotConvergeError
from gateway.metrology.planes import fit_line, fit_plane
from gateway.metrology.results import CylinderFit, stats
from gateway.metrology.solver import levenberg_marquardt

Array = NDArray[np.float64]

#: Number of Fibonacci-grid directions tried as start axes when no rings are given.
CANDIDATE_DIRECTIONS = 30
#: The candidate axes are scored on at most this many points.
SCORING_SUBSAMPLE = 2000
#: How many of the best-scoring candidate axes are refined by Levenberg-Marquardt.
REFINED_CANDIDATES = 3
#: Points needed per ring to use the ring centres as a start.
MIN_RING_POINTS = 3


def fit_cylinder(points: ArrayLike, rings: ArrayLike | None = None, axis_hint: ArrayLike | None = None) -> CylinderFit:
    """Geometric least-squares cylinder.

    `rings` (one integer per point) groups points measured as circles at several heights. The axis
    points along `axis_hint` when given, else its largest component is positive. Covariance
    parameters: axis offsets along u, v (mm), axis tilts about them (rad), radius (mm).
    """
    p = as_points(points, 5, "cylinder")
    origin, S = scatter(p)
    q = p - origin
    starts = _ring_starts(q, rings) if rings is not None else []
    if not starts:
        starts = _candidate_starts(q, S)
    best = None
    for start in starts:
        try:
            result = _refine(q, *start)
        except (FitDidNotConvergeError, DegenerateGeometryError, np.linalg.LinAlgError):
            continue
        if best is None or result[2] < best[2]:
            best = result
    if best is None:
        raise DegenerateGeometryError("cylinder: no start value converged; the points do not show a cylinder")
    (x0, a, r), res, _, J, it = best
    a_out = orient(a, axis_hint)
    rms, max_abs = stats(res)
    return CylinderFit(
        residuals=res,
        rms=rms,
        max_abs=max_abs,
        n=p.shape[0],
        covariance=covariance_from_jacobian(J, res),
        parameter_names=("axis_offset_u_mm", "axis_offset_v_mm", "tilt_u_rad", "tilt_v_rad", "radius_mm"),
        iterations=it,
        point_on_axis=x0 + origin,
        axis=a_out,
        radius=r,
    )


def _refine(q: Array, x0: Array, a: Array, r: float):  # type: ignore[no-untyped-def]
    half_length = max(float(np.max(np.abs(q @ a))), 1.0)

    def evaluate(state: tuple[Array, Array, float]) -> tuple[Array, Array]:
        x, axis, radius = state
        u, v = tangent_basis(axis)
        d = q - x
        t = d @ axis
        w = d - np.outer(t, axis)
        rho = np.linalg.norm(w, axis=1)
        safe = np.maximum(rho, TINY)  # a point on the axis has no radial direction
        wu, wv = (w @ u) / safe, (w @ v) / safe
        J = np.empty((q.shape[0], 5))
        J[:, 0] = -wu
        J[:, 1] = -wv
        J[:, 2] = -t * wu
        J[:, 3] = -t * wv
        J[:, 4] = -1.0
        return rho - radius, J

    def retract(state: tuple[Array, Array, float], delta: Array) -> tuple[Array, Array, float]:
        x, axis, radius = state
        u, v = tangent_basis(axis)
        x = x + delta[0] * u + delta[1] * v
        axis = axis + delta[2] * u + delta[3] * v
        axis /= np.linalg.norm(axis)
        return x - (x @ axis) * axis, axis, radius + float(delta[4])

    a = a / np.linalg.norm(a)
    scale = np.array([1.0, 1.0, half_length, half_length, 1.0])
    state, res, J, it = levenberg_marquardt(evaluate, retract, (x0 - (x0 @ a) * a, a, r), scale, "cylinder")
    if not np.all(np.isfinite(res)):
        raise FitDidNotConvergeError("cylinder: fit diverged")
    return state, res, float(res @ res), J, it


def _circle_across(q: Array, a: Array) -> tuple[Array, float, float]:
    """Kasa circle of the points projected across axis a: (point on axis, radius, rms)."""
    u, v = tangent_basis(a)
    xy = np.column_stack([q @ u, q @ v])
    c, r = kasa_circle(xy)
    rms = float(np.sqrt(np.mean((np.hypot(*(xy - c).T) - r) ** 2)))
    return c[0] * u + c[1] * v, r, rms


def _candidate_starts(q: Array, S: Array) -> list[tuple[Array, Array, float]]:
    step = max(1, q.shape[0] // SCORING_SUBSAMPLE)
    sub = q[::step]
    directions = list(np.linalg.eigh(S)[1].T)
    k = np.arange(CANDIDATE_DIRECTIONS) + 0.5
    z = k / CANDIDATE_DIRECTIONS  # upper hemisphere, evenly in area
    phi = np.pi * (1.0 + 5.0**0.5) * k
    rxy = np.sqrt(1.0 - z * z)
    directions += list(np.column_stack([rxy * np.cos(phi), rxy * np.sin(phi), z]))
    scored = []
    for a in directions:
        try:
            x0, r, rms = _circle_across(sub, a)
        except (DegenerateGeometryError, np.linalg.LinAlgError):
            continue
        if np.isfinite(rms):
            scored.append((rms, x0, a, r))
    scored.sort(key=lambda item: item[0])
    return [(x0, a, r) for _, x0, a, r in scored[:REFINED_CANDIDATES]]


def _ring_starts(q: Array, rings: ArrayLike) -> list[tuple[Array, Array, float]]:
    labels = np.asarray(rings).reshape(-1)
    if labels.shape[0] != q.shape[0]:
        raise DegenerateGeometryError(f"cylinder: {labels.shape[0]} ring indices for {q.shape[0]} points")
    centres, normals, radii = [], [], []
    for label in np.unique(labels):
        ring = q[labels == label]
        if ring.shape[0] < MIN_RING_POINTS:
            continue
        try:  # a start only: plane fit and algebraic circle in it, no iteration
            plane = fit_plane(ring)
            centre_offset, radius = _circle_across(ring - plane.point, plane.normal)[:2]
        except (DegenerateGeometryError, np.linalg.LinAlgError):
            continue
        centres.append(plane.point + centre_offset)
        normals.append(plane.normal if not normals or plane.normal @ normals[0] >= 0 else -plane.normal)
        radii.append(radius)
    if not centres:
        return []
    mean_normal = np.sum(normals, axis=0)
    mean_normal /= np.linalg.norm(mean_normal)
    r0 = float(np.mean(radii))
    centre = np.mean(centres, axis=0)
    starts = [(centre, mean_normal, r0)]
    if len(centres) >= 2 and np.max(np.linalg.norm(np.asarray(centres) - centre, axis=1)) > 1e-6 * r0:
        line = fit_line(np.asarray(centres), mean_normal)
        starts.insert(0, (line.point, line.direction, r0))
    return starts
