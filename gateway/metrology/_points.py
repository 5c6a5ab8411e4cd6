"""Input checks and small vector helpers shared by the fits."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gateway.metrology.errors import DegenerateGeometryError

Points = NDArray[np.float64]
Vector = NDArray[np.float64]

#: Floor of radial distances where the fits divide by them (a point on an axis or at a centre), mm.
TINY = 1e-300


def as_points(points: ArrayLike, min_count: int, feature: str) -> Points:
    """Return points as a finite (n, 3) float64 array with at least `min_count` rows, else raise."""
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise DegenerateGeometryError(f"{feature}: points must be numbers in rows of x, y, z") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise DegenerateGeometryError(f"{feature}: points must be an (n, 3) array of x, y, z, got shape {p.shape}")
    if p.shape[0] < min_count:
        raise DegenerateGeometryError(
            f"{feature}: needs at least {min_count} points, got {p.shape[0]}; measure more points"
        )
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        raise DegenerateGeometryError(f"{feature}: point {bad} is not finite (NaN or inf); remeasure or drop it")
    return p


def as_direction(v: ArrayLike, name: str) -> Vector:
    """A unit 3-vector from `v`, refusing zero or non-finite input."""
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0.0:
        raise DegenerateGeometryError(f"{name} must be a finite non-zero 3-vector")
    return a / np.linalg.norm(a)


def orient(v: Vector, reference: ArrayLike | None) -> Vector:
    """Flip v so it points along `reference`; without one, make its largest component positive."""
    if reference is not None:
        return -v if float(v @ np.asarray(reference, dtype=np.float64)) < 0 else v
    return -v if v[int(np.argmax(np.abs(v)))] < 0 else v


def cross3(a: Vector, b: Vector) -> Vector:
    """Cross product of two 3-vectors (np.cross costs ~50 us per call; the fits call this per iteration)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def tangent_basis(n: Vector) -> tuple[Vector, Vector]:
    """Two unit vectors u, v with (u, v, n) right-handed and orthonormal."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = cross3(n, helper)
    u /= np.linalg.norm(u)
    return u, cross3(n, u)


def scatter(points: Points) -> tuple[Vector, NDArray[np.float64]]:
    """Centroid and the 3x3 scatter matrix of centred points (two passes for accuracy far from the origin)."""
    centroid = points.mean(axis=0)
    q = points - centroid
    centroid = centroid + q.mean(axis=0)
    q = points - centroid
    return centroid, q.T @ q


def algebraic_hypersphere(q: NDArray[np.float64], message: str) -> tuple[NDArray[np.float64], float]:
    """Linear circle (2D) or sphere (3D) |q|^2 = 2 q.c + k (Kasa): a start value, biased on partial arcs.

    Raises DegenerateGeometryError(`message`) when the points fit no circle / sphere.
    """
    A = np.column_stack([q, np.ones(q.shape[0])])
    b = np.einsum("ij,ij->i", q, q)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    center = sol[:-1] / 2.0
    r2 = sol[-1] + center @ center
    if not np.isfinite(r2) or r2 <= 0.0:
        raise DegenerateGeometryError(message)
    return center, float(np.sqrt(r2))


def covariance_from_jacobian(J: NDArray[np.float64], residuals: NDArray[np.float64]) -> NDArray[np.float64]:
    """Parameter covariance s^2 (J^T J)^-1 with s^2 = SSR / (m - p); NaN when there is no redundancy."""
    m, p = J.shape
    H = J.T @ J
    if m <= p:
        return np.full((p, p), np.nan)
    s2 = float(residuals @ residuals) / (m - p)
    try:
        return s2 * np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return np.full((p, p), np.nan)
