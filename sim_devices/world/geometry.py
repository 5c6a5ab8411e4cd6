"""Solids of the simulated world as signed distance functions (negative inside), in local frames.

Every solid here is rotationally symmetric about its local z axis, so its exact signed distance
is the 2D distance to a rectangle in the (radius, height) half-plane; holes and the thinner
segment of the ring are combined with max/min, which keeps the sign exact and the distance
exact away from the combined edges (all that contact detection needs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Points = NDArray[np.float64]


def _rect_sdf(u: NDArray[np.float64], v: NDArray[np.float64], u0: float, u1: float, v0: float, v1: float):
    """Signed distance to the rectangle [u0,u1] x [v0,v1] in 2D (vectorised)."""
    cu, cv = (u0 + u1) / 2, (v0 + v1) / 2
    hu, hv = (u1 - u0) / 2, (v1 - v0) / 2
    du = np.abs(u - cu) - hu
    dv = np.abs(v - cv) - hv
    outside = np.hypot(np.maximum(du, 0.0), np.maximum(dv, 0.0))
    inside = np.minimum(np.maximum(du, dv), 0.0)
    return outside + inside


@dataclass(frozen=True)
class Annulus:
    """A flat ring (a disc when r_inner = 0) between heights z_bottom and z_top, axis = local z."""

    r_inner: float
    r_outer: float
    z_bottom: float
    z_top: float
    #: Optional angular segment (deg, counter-clockwise from local x) whose top is lower.
    thin_from_deg: float = 0.0
    thin_to_deg: float = 0.0
    thinning: float = 0.0

    def sdf(self, p: Points) -> NDArray[np.float64]:
        """Signed distance of local points (n, 3)."""
        r = np.hypot(p[:, 0], p[:, 1])
        top = np.full(len(p), self.z_top)
        if self.thinning:
            theta = np.degrees(np.arctan2(p[:, 1], p[:, 0])) % 360.0
            lo, hi = self.thin_from_deg % 360.0, self.thin_to_deg % 360.0
            in_segment = (theta >= lo) & (theta <= hi) if lo <= hi else (theta >= lo) | (theta <= hi)
            top = np.where(in_segment, self.z_top - self.thinning, top)
        if self.r_inner <= 0:
            # a disc: mirror r so the axis is interior
            return _rect_sdf_var_top(r, p[:, 2], -self.r_outer, self.r_outer, self.z_bottom, top)
        return _rect_sdf_var_top(r, p[:, 2], self.r_inner, self.r_outer, self.z_bottom, top)


def _rect_sdf_var_top(u, v, u0, u1, v0, v1):
    cu, hu = (u0 + u1) / 2, (u1 - u0) / 2
    cv, hv = (v0 + v1) / 2, (v1 - v0) / 2
    du = np.abs(u - cu) - hu
    dv = np.abs(v - cv) - hv
    return np.hypot(np.maximum(du, 0.0), np.maximum(dv, 0.0)) + np.minimum(np.maximum(du, dv), 0.0)


@dataclass(frozen=True)
class Bore:
    """A vertical cylindrical hole of radius r at (x, y), from z_bottom upwards (subtracted)."""

    x: float
    y: float
    radius: float
    z_bottom: float = -math.inf

    def sdf(self, p: Points) -> NDArray[np.float64]:
        """Signed distance of the hole volume (negative inside the hole)."""
        r = np.hypot(p[:, 0] - self.x, p[:, 1] - self.y)
        d_side = r - self.radius
        if math.isinf(self.z_bottom):
            return d_side
        return _rect_sdf(np.where(r >= 0, r, 0), p[:, 2], -self.radius, self.radius, self.z_bottom, 1e9)


@dataclass(frozen=True)
class Solid:
    """An annulus minus bores, placed in its parent frame by T_parent_local."""

    name: str
    body: Annulus
    T_parent_local: NDArray[np.float64]
    bores: tuple[Bore, ...] = ()

    def sdf_local(self, p_local: Points) -> NDArray[np.float64]:
        """Signed distance of local points."""
        d = self.body.sdf(p_local)
        for bore in self.bores:
            d = np.maximum(d, -bore.sdf(p_local))
        return d

    def sdf(self, p_parent: Points) -> NDArray[np.float64]:
        """Signed distance of points given in the parent frame."""
        T = self.T_parent_local
        p_local = (np.asarray(p_parent, dtype=np.float64) - T[:3, 3]) @ T[:3, :3]
        return self.sdf_local(p_local)
