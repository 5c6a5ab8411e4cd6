"""Signed orthogonal distances of arbitrary points to a fitted feature (positive outside / above)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gateway.metrology.results import CircleFit, CylinderFit, LineFit, PlaneFit, SphereFit

Array = NDArray[np.float64]


def feature_distances(fit: LineFit | PlaneFit | CircleFit | SphereFit | CylinderFit, points: ArrayLike) -> Array:
    """Signed distances of `points` (n, 3) to the feature of `fit`.

    Plane: along the normal. Line: distance to the line (>= 0). Circle: 3D distance to the
    circle, signed by the radial deviation. Sphere and cylinder: radial deviation.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if isinstance(fit, PlaneFit):
        return (p - fit.point) @ fit.normal
    if isinstance(fit, LineFit):
        d = p - fit.point
        return np.linalg.norm(d - np.outer(d @ fit.direction, fit.direction), axis=1)
    if isinstance(fit, SphereFit):
        return np.linalg.norm(p - fit.center, axis=1) - fit.radius
    if isinstance(fit, CylinderFit):
        d = p - fit.point_on_axis
        return np.linalg.norm(d - np.outer(d @ fit.axis, fit.axis), axis=1) - fit.radius
    if isinstance(fit, CircleFit):
        d = p - fit.center
        h = d @ fit.normal
        radial = np.linalg.norm(d - np.outer(h, fit.normal), axis=1) - fit.radius
        if fit.constrained:
            return radial
        return np.sign(radial) * np.hypot(h, radial)
    raise TypeError(f"no distance for {type(fit).__name__}")
