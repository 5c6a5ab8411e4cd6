"""Probe-radius compensation: fits to probe-ball centres, offset by the tip radius onto the surface.

The touch probe's ball centre is one tip radius away from the touched surface, on the side the
probe came from. The fit of the centres is therefore offset by the radius towards the material:

- sphere, circle, cylinder, side="outside" (a ball, boss or shaft): the surface radius is the
  fitted radius minus the tip radius; side="inside" (a bore, hole, cavity): plus the tip radius;
- plane: side="outside" means the fitted normal points from the material towards the probe
  (the usual outward surface normal), so the surface lies one tip radius against the normal;
  side="inside" means the normal points into the material.

Residuals and uncertainties are those of the centre fit (an offset surface has the same shape).
"""

from __future__ import annotations

from typing import Literal, TypeVar

from gateway.metrology.errors import DegenerateGeometryError
from gateway.metrology.results import CircleFit, CylinderFit, PlaneFit, SphereFit

#: Radius of the ruby tip of the cell's touch probe (SPEC 1), mm.
DEFAULT_TIP_RADIUS_MM = 2.5

Side = Literal["inside", "outside"]
Fit = TypeVar("Fit", PlaneFit, CircleFit, SphereFit, CylinderFit)


def compensate_probe(fit: Fit, tip_radius: float = DEFAULT_TIP_RADIUS_MM, side: Side = "outside") -> Fit:
    """The surface feature measured by a probe ball of radius `tip_radius` whose centres gave `fit`."""
    if side not in ("inside", "outside"):
        raise DegenerateGeometryError(f"probe side must be 'inside' or 'outside', got {side!r}")
    if not tip_radius >= 0.0:
        raise DegenerateGeometryError(f"tip radius must be a non-negative number of mm, got {tip_radius!r}")
    sign = -1.0 if side == "outside" else 1.0
    if isinstance(fit, PlaneFit):
        return fit.replace(point=fit.point + sign * tip_radius * fit.normal)
    if isinstance(fit, (CircleFit, SphereFit, CylinderFit)):
        radius = fit.radius + sign * tip_radius
        if radius <= 0.0:
            raise DegenerateGeometryError(
                f"compensated radius {radius:.4f} mm is not positive: "
                "check --side (inside for a hole, outside for a boss)"
            )
        return fit.replace(radius=radius)
    raise DegenerateGeometryError(
        f"cannot compensate a {type(fit).__name__}; use a plane, circle, sphere or cylinder fit"
    )
