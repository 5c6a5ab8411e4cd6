"""Least-squares sphere minimizing orthogonal distances |p - c| - r."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gateway.metrology._points import TINY, algebraic_hypersphere, as_points, covariance_from_jacobian, scatter
from gateway.metrology.errors import DegenerateGeometryError
from gateway.metrology.results import SphereFit, stats
from gateway.metrology.solver import levenberg_marquardt

Array = NDArray[np.float64]

#: sqrt(smallest / largest scatter eigenvalue) below this means the points are coplanar.
COPLANAR_RATIO = 1e-6


def algebraic_sphere(q: Array) -> tuple[Array, float]:
    """Linear sphere |q|^2 = 2 q.c + k of centred points: a start value."""
    return algebraic_hypersphere(q, "sphere: the points do not lie on a sphere; probe points spread over it")


def fit_sphere(points: ArrayLike) -> SphereFit:
    """Geometric least-squares sphere: algebraic start, then Levenberg-Marquardt on |p - c| - r.

    Covariance parameters: centre x, y, z and radius (mm).
    """
    p = as_points(points, 4, "sphere")
    origin, S = scatter(p)
    eigenvalues = np.linalg.eigvalsh(S)
    if eigenvalues[2] <= 0.0 or np.sqrt(max(eigenvalues[0], 0.0) / eigenvalues[2]) < COPLANAR_RATIO:
        raise DegenerateGeometryError("sphere: the points are coplanar; probe points off one circle of the sphere")
    q = p - origin
    c0, r0 = algebraic_sphere(q)

    def evaluate(state: tuple[Array, float]) -> tuple[Array, Array]:
        c, r = state
        d = q - c
        dist = np.linalg.norm(d, axis=1)
        J = np.empty((q.shape[0], 4))
        J[:, :3] = -d / np.maximum(dist, TINY)[:, None]  # a point at the centre has no direction
        J[:, 3] = -1.0
        return dist - r, J

    def retract(state: tuple[Array, float], delta: Array) -> tuple[Array, float]:
        return state[0] + delta[:3], state[1] + float(delta[3])

    (c, r), res, J, it = levenberg_marquardt(evaluate, retract, (c0, r0), np.ones(4), "sphere")
    rms, max_abs = stats(res)
    return SphereFit(
        residuals=res,
        rms=rms,
        max_abs=max_abs,
        n=p.shape[0],
        covariance=covariance_from_jacobian(J, res),
        parameter_names=("center_x_mm", "center_y_mm", "center_z_mm", "radius_mm"),
        iterations=it,
        center=c + origin,
        radius=r,
    )
