"""Evaluation of fitted features: deviations, thickness, flatness, diameter, axis angle, tolerances."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gateway.metrology._points import as_direction, as_points
from gateway.metrology.errors import DegenerateGeometryError
from gateway.metrology.planes import fit_plane
from gateway.metrology.results import CircleFit, CylinderFit, PlaneFit, SphereFit

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class DeviationStats:
    """Signed point-to-plane distances and their statistics, mm."""

    distances: Array  # signed distance of each point, positive along the plane normal
    nominal: float
    deviations: Array  # distances - nominal, per point
    min: float
    max: float
    mean: float
    std: float  # sample standard deviation (n - 1)
    n: int


def point_plane_deviations(plane: PlaneFit, points: ArrayLike, nominal: float = 0.0) -> DeviationStats:
    """Distances of points to `plane` (signed along its normal) and their deviation from `nominal`."""
    p = as_points(points, 1, "deviation points")
    d = (p - plane.point) @ plane.normal
    return DeviationStats(
        distances=d,
        nominal=float(nominal),
        deviations=d - nominal,
        min=float(d.min()),
        max=float(d.max()),
        mean=float(d.mean()),
        std=float(d.std(ddof=1)) if d.size > 1 else 0.0,
        n=int(d.size),
    )


def thickness(reference_plane: PlaneFit, points: ArrayLike, nominal_mm: float) -> DeviationStats:
    """Layer thickness: distances of the top-surface points to the reference plane (SPEC 6.2)."""
    return point_plane_deviations(reference_plane, points, nominal_mm)


def flatness(plane_or_points: PlaneFit | ArrayLike) -> float:
    """Peak-to-valley of the residuals to the least-squares plane, mm.

    This is the flatness referred to the Gaussian plane; the minimum-zone flatness of ISO 1101 is
    never larger, so this value is conservative.
    """
    fit = plane_or_points if isinstance(plane_or_points, PlaneFit) else fit_plane(plane_or_points)
    return float(fit.residuals.max() - fit.residuals.min())


def diameter(fit: CircleFit | CylinderFit | SphereFit) -> float:
    """Twice the fitted radius, mm."""
    return 2.0 * float(fit.radius)


def axis_angle_deg(direction: ArrayLike, reference: ArrayLike = (0.0, 0.0, 1.0), as_line: bool = True) -> float:
    """Angle between a direction and a reference direction, deg.

    With `as_line` the directions are lines (sign-free), so the angle is in [0, 90].
    """
    a = as_direction(direction, "direction")
    b = as_direction(reference, "reference direction")
    c = float(a @ b)
    if as_line:
        c = abs(c)
    s = float(np.linalg.norm(np.cross(a, b)))
    return math.degrees(math.atan2(s, c))


@dataclass(frozen=True)
class ToleranceCheck:
    """A measured value against its limits: passed when lower <= value <= upper."""

    name: str
    value: float
    nominal: float
    lower_limit: float
    upper_limit: float
    passed: bool
    margin: float  # distance to the nearer limit, positive inside the tolerance, negative outside


def check_tolerance(
    value: float, nominal: float, minus: float, plus: float | None = None, name: str = ""
) -> ToleranceCheck:
    """Check `value` against nominal - minus .. nominal + plus (plus defaults to minus: symmetric)."""
    plus = minus if plus is None else plus
    if not (minus >= 0 and plus >= 0):
        raise DegenerateGeometryError(f"tolerance {name or ''}: minus and plus are non-negative widths")
    return check_limits(value, nominal - minus, nominal + plus, nominal, name)


def check_limits(
    value: float, lower: float = -math.inf, upper: float = math.inf, nominal: float | None = None, name: str = ""
) -> ToleranceCheck:
    """Check `value` against explicit limits (either may be infinite for a one-sided tolerance)."""
    if lower > upper:
        raise DegenerateGeometryError(f"tolerance {name}: lower limit {lower} above upper limit {upper}")
    if not math.isfinite(value):
        return ToleranceCheck(name, value, float("nan") if nominal is None else nominal, lower, upper, False, -math.inf)
    margin = min(value - lower, upper - value)
    nom = nominal if nominal is not None else (lower + upper) / 2 if math.isfinite(lower + upper) else float("nan")
    return ToleranceCheck(name, float(value), float(nom), float(lower), float(upper), bool(margin >= 0), float(margin))
