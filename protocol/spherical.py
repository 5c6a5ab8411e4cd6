"""Spherical (Hz, V, distance) <-> Cartesian conversions under named conventions (SPEC 5).

=============  ====================================================  ======================
convention     forward formula                                       V means
=============  ====================================================  ======================
zenith_ccw     x = D sinV cosHz,  y = D sinV sinHz,  z = D cosV      angle from the zenith
zenith_cw      x = D sinV cosHz,  y = -D sinV sinHz, z = D cosV      angle from the zenith
elevation      x = D cosV cosHz,  y = D cosV sinHz,  z = D sinV      angle above horizon
thesis         x = D sinHz cosV,  y = D sinHz sinV,  z = D cosHz     (the source's eq. 1-3)
=============  ====================================================  ======================

Inverse functions return Hz in [0, 2 pi) and V in [0, pi] (zenith) or [-pi/2, pi/2] (elevation).
Angles are radians; distance and coordinates share one length unit.
"""

from __future__ import annotations

import enum
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

TWO_PI = 2.0 * math.pi


class AngleConvention(enum.StrEnum):
    """How a tracker's (Hz, V) angles map to Cartesian axes."""

    ZENITH_CCW = "zenith_ccw"
    ZENITH_CW = "zenith_cw"
    ELEVATION = "elevation"
    THESIS = "thesis"


def spherical_to_cartesian(
    hz: float, v: float, distance: float, convention: AngleConvention = AngleConvention.ZENITH_CCW
) -> tuple[float, float, float]:
    """Convert one (Hz, V, D) triple to (x, y, z)."""
    if convention is AngleConvention.ZENITH_CCW:
        s = distance * math.sin(v)
        return s * math.cos(hz), s * math.sin(hz), distance * math.cos(v)
    if convention is AngleConvention.ZENITH_CW:
        s = distance * math.sin(v)
        return s * math.cos(hz), -s * math.sin(hz), distance * math.cos(v)
    if convention is AngleConvention.ELEVATION:
        c = distance * math.cos(v)
        return c * math.cos(hz), c * math.sin(hz), distance * math.sin(v)
    s = distance * math.sin(hz)
    return s * math.cos(v), s * math.sin(v), distance * math.cos(hz)


def cartesian_to_spherical(
    x: float, y: float, z: float, convention: AngleConvention = AngleConvention.ZENITH_CCW
) -> tuple[float, float, float]:
    """Convert one (x, y, z) point to (Hz, V, D); the origin gives (0, 0, 0)."""
    distance = math.sqrt(x * x + y * y + z * z)
    if distance == 0.0:
        return 0.0, 0.0, 0.0
    polar = math.atan2(math.hypot(x, y), z)  # well conditioned near the poles, unlike acos
    azimuth = math.atan2(y, x) % TWO_PI
    if convention is AngleConvention.ZENITH_CCW:
        return azimuth, polar, distance
    if convention is AngleConvention.ZENITH_CW:
        return (-math.atan2(y, x)) % TWO_PI, polar, distance
    if convention is AngleConvention.ELEVATION:
        return azimuth, math.pi / 2.0 - polar, distance
    return polar, azimuth, distance


def spherical_to_cartesian_array(
    hz: ArrayLike, v: ArrayLike, distance: ArrayLike, convention: AngleConvention = AngleConvention.ZENITH_CCW
) -> NDArray[np.float64]:
    """Vectorized `spherical_to_cartesian`: returns an (n, 3) array."""
    hz_a, v_a, d_a = (np.asarray(a, dtype=np.float64) for a in (hz, v, distance))
    out = np.empty((*np.broadcast(hz_a, v_a, d_a).shape, 3), dtype=np.float64)
    if convention is AngleConvention.THESIS:
        hz_a, v_a = v_a, hz_a  # the source uses Hz as the polar angle
    if convention is AngleConvention.ELEVATION:
        ring = d_a * np.cos(v_a)
        out[..., 2] = d_a * np.sin(v_a)
    else:
        ring = d_a * np.sin(v_a)
        out[..., 2] = d_a * np.cos(v_a)
    out[..., 0] = ring * np.cos(hz_a)
    out[..., 1] = ring * np.sin(hz_a)
    if convention is AngleConvention.ZENITH_CW:
        out[..., 1] *= -1.0
    return out
