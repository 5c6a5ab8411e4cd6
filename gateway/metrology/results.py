"""Fit results: frozen dataclasses holding numpy arrays, lengths in mm, angles in radians.

Every result carries the per-point residuals (signed orthogonal distances, positive outside /
above the feature), their rms and maximum magnitude, the point count, and the covariance of the
fit's local parameters (`parameter_names`) scaled by the residual variance, so
`std["normal_rad"]`-style standard deviations can be read directly.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class _FitStats:
    residuals: Array
    rms: float
    max_abs: float
    n: int
    covariance: Array
    parameter_names: tuple[str, ...]
    iterations: int = 0

    @property
    def std(self) -> dict[str, float]:
        """Standard deviation of each local parameter (mm for lengths, rad for angles)."""
        d = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        return {name: float(v) for name, v in zip(self.parameter_names, d, strict=True)}

    def replace(self, **changes: object):  # type: ignore[no-untyped-def]
        """A copy with some fields changed (used by probe compensation)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, eq=False)
class LineFit(_FitStats):
    """A line: `point` (the centroid) and unit `direction`; residuals are distances to the line."""

    point: Array = field(default_factory=lambda: np.zeros(3))
    direction: Array = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))


@dataclass(frozen=True, eq=False)
class PlaneFit(_FitStats):
    """A plane: `point` (the centroid, projected onto the plane) and unit `normal`."""

    point: Array = field(default_factory=lambda: np.zeros(3))
    normal: Array = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def signed_distances(self, points: Array) -> Array:
        """Signed distances of points to the plane, positive on the side the normal points to."""
        return (np.asarray(points, dtype=np.float64) - self.point) @ self.normal


@dataclass(frozen=True, eq=False)
class CircleFit(_FitStats):
    """A circle in 3D: `center`, unit `normal` of its plane, `radius`.

    `residuals` are the signed 3D distances to the circle (sign of the radial deviation) for a
    free fit and the in-plane radial deviations for a fit constrained to a given plane; `radial`
    holds the radial deviations rho - r and `heights` the distances from the circle plane.
    """

    center: Array = field(default_factory=lambda: np.zeros(3))
    normal: Array = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    radius: float = 0.0
    radial: Array = field(default_factory=lambda: np.zeros(0))
    heights: Array = field(default_factory=lambda: np.zeros(0))
    constrained: bool = False

    @property
    def diameter(self) -> float:
        """Twice the radius."""
        return 2.0 * self.radius


@dataclass(frozen=True, eq=False)
class SphereFit(_FitStats):
    """A sphere: `center` and `radius`; residuals are |p - c| - r."""

    center: Array = field(default_factory=lambda: np.zeros(3))
    radius: float = 0.0

    @property
    def diameter(self) -> float:
        """Twice the radius."""
        return 2.0 * self.radius


@dataclass(frozen=True, eq=False)
class CylinderFit(_FitStats):
    """A cylinder: `point_on_axis` (the foot of the centroid on the axis), unit `axis`, `radius`."""

    point_on_axis: Array = field(default_factory=lambda: np.zeros(3))
    axis: Array = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    radius: float = 0.0

    @property
    def diameter(self) -> float:
        """Twice the radius."""
        return 2.0 * self.radius


def stats(residuals: Array) -> tuple[float, float]:
    """(rms, max_abs) of residuals."""
    r = np.asarray(residuals, dtype=np.float64)
    if r.size == 0:
        return 0.0, 0.0
    return float(np.sqrt(np.mean(r * r))), float(np.max(np.abs(r)))


def fit_json(fit: PlaneFit | CircleFit | SphereFit | CylinderFit) -> dict[str, Any]:
    """The JSON view of a fit result (mm, unit vectors)."""
    out: dict[str, Any]
    if isinstance(fit, PlaneFit):
        out = {"point": fit.point, "normal": fit.normal}
    elif isinstance(fit, CircleFit):
        out = {"center": fit.center, "normal": fit.normal, "radius": fit.radius, "diameter": fit.diameter}
    elif isinstance(fit, SphereFit):
        out = {"center": fit.center, "radius": fit.radius, "diameter": fit.diameter}
    else:
        out = {"point": fit.point_on_axis, "axis": fit.axis, "radius": fit.radius, "diameter": fit.diameter}
    out.update({"rms": fit.rms, "max_abs": fit.max_abs, "n": fit.n, "std": fit.std})
    return out
