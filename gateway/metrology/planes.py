"""Orthogonal least-squares lines and planes (closed form: eigenvectors of the scatter matrix)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from gateway.metrology._points import as_points, covariance_from_jacobian, orient, scatter, tangent_basis
from gateway.metrology.errors import DegenerateGeometryError
from gateway.metrology.results import LineFit, PlaneFit, stats

#: sqrt(second / largest scatter eigenvalue) below this means collinear (eigh is accurate to ~1e-8 here).
COLLINEAR_RATIO = 1e-6


def fit_plane(points: ArrayLike, up: ArrayLike | None = None) -> PlaneFit:
    """Least-squares plane minimizing orthogonal distances.

    The normal is the eigenvector of the smallest eigenvalue of the centred scatter matrix (the
    exact optimum); it points along `up` when given, else its largest component is positive.
    Parameters of the covariance: offset along the normal (mm) and two tilts (rad).
    """
    p = as_points(points, 3, "plane")
    centroid, S = scatter(p)
    eigenvalues, eigenvectors = np.linalg.eigh(S)
    if eigenvalues[2] <= 0.0 or np.sqrt(max(eigenvalues[1], 0.0) / eigenvalues[2]) < COLLINEAR_RATIO:
        raise DegenerateGeometryError(
            "plane: the points are collinear (or identical); probe points spread over the surface"
        )
    normal = orient(eigenvectors[:, 0], up)
    q = p - centroid
    residuals = q @ normal
    u, v = tangent_basis(normal)
    J = np.empty((p.shape[0], 3))
    J[:, 0] = -1.0
    J[:, 1] = q @ u
    J[:, 2] = q @ v
    rms, max_abs = stats(residuals)
    return PlaneFit(
        residuals=residuals,
        rms=rms,
        max_abs=max_abs,
        n=p.shape[0],
        covariance=covariance_from_jacobian(J, residuals),
        parameter_names=("offset_mm", "tilt_u_rad", "tilt_v_rad"),
        point=centroid,
        normal=normal,
    )


def fit_line(points: ArrayLike, direction_hint: ArrayLike | None = None) -> LineFit:
    """Least-squares 3D line: the centroid and the eigenvector of the largest scatter eigenvalue.

    Residuals are the distances of the points to the line; covariance parameters are the two
    offsets across the line (mm) and two tilts (rad).
    """
    p = as_points(points, 2, "line")
    centroid, S = scatter(p)
    eigenvalues, eigenvectors = np.linalg.eigh(S)
    if eigenvalues[2] <= 0.0:
        raise DegenerateGeometryError("line: all points are identical; probe points along the edge")
    direction = orient(eigenvectors[:, 2], direction_hint)
    q = p - centroid
    along = q @ direction
    u, v = tangent_basis(direction)
    e_u, e_v = q @ u, q @ v
    residuals = np.hypot(e_u, e_v)
    n = p.shape[0]
    J = np.zeros((2 * n, 4))
    J[0::2, 0] = -1.0
    J[1::2, 1] = -1.0
    J[0::2, 2] = -along
    J[1::2, 3] = -along
    stacked = np.empty(2 * n)
    stacked[0::2], stacked[1::2] = e_u, e_v
    rms, max_abs = stats(residuals)
    return LineFit(
        residuals=residuals,
        rms=rms,
        max_abs=max_abs,
        n=n,
        covariance=covariance_from_jacobian(J, stacked),
        parameter_names=("offset_u_mm", "offset_v_mm", "tilt_u_rad", "tilt_v_rad"),
        point=centroid,
        direction=direction,
    )
