"""Reference data sets with exactly known least-squares solutions (the null-space method).

Foot points lie on the exact feature; each point is moved off it along the surface normal(s) by
a residual vector chosen orthogonal to the column space of the residual Jacobian evaluated at the
displaced points. The gradient J^T r then vanishes at the reference parameters, so they ARE the
least-squares optimum (residuals are small compared with the feature, so it is the minimum).
The Jacobian depends on the residuals for some features, so the projection is iterated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Offset that puts a data set about 3 m (here 3 m along each axis) from the origin.
FAR_OFFSET = np.array([3000.0, -3000.0, 3000.0])


def unit(v: Array) -> Array:
    """v / |v|."""
    return np.asarray(v, dtype=np.float64) / np.linalg.norm(v)


def basis(n: Array) -> tuple[Array, Array]:
    """Two unit vectors completing n to an orthonormal frame (independent of the library's choice)."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.8 else np.array([0.0, 1.0, 0.0])
    u = unit(np.cross(helper, n))
    return u, np.cross(n, u)


@dataclass(frozen=True)
class Reference:
    """Data points and the reference parameters that minimize their sum of squared distances."""

    points: Array
    params: dict[str, Array | float]
    residual_rms: float


def _null_space_residuals(
    feet: Array, directions: list[Array], jacobian: Callable[[Array], Array], rms: float, rng: np.random.Generator
) -> Array:
    k, n = len(directions), feet.shape[0]
    e = rng.normal(size=k * n)

    def points_of(e: Array) -> Array:
        return feet + sum(e[i * n : (i + 1) * n, None] * d for i, d in enumerate(directions))

    for _ in range(50):
        J = jacobian(points_of(e))
        e = e - J @ np.linalg.lstsq(J, e, rcond=None)[0]
        e *= rms / np.sqrt(np.mean(e * e) * k)
        J = jacobian(points_of(e))
        gradient = np.abs(J.T @ e).max() / (np.abs(J).max() * np.abs(e).max() * e.size)
        if gradient < 1e-17:
            break
    return points_of(e)


def plane(n_points: int, rng: np.random.Generator, offset: Array, rms: float = 0.02) -> Reference:
    """Irregularly sampled plane patch (clustered points)."""
    normal = unit(np.array([0.3, -0.2, 0.93]))
    point = np.array([12.0, -40.0, 7.0]) + offset
    u, v = basis(normal)
    half = n_points // 2
    xy = np.concatenate([rng.uniform(-80, 80, size=(half, 2)), rng.normal(30, 5, size=(n_points - half, 2))])
    feet = point + xy[:, :1] * u + xy[:, 1:] * v

    def jac(p: Array) -> Array:
        return np.column_stack([np.ones(len(p)), (p - point) @ u, (p - point) @ v])

    pts = _null_space_residuals(feet, [np.tile(normal, (n_points, 1))], jac, rms, rng)
    return Reference(pts, {"point": point, "normal": normal}, rms)


def line(n_points: int, rng: np.random.Generator, offset: Array, rms: float = 0.02) -> Reference:
    """Irregularly spaced points along a line."""
    direction = unit(np.array([0.5, 0.7, -0.2]))
    point = np.array([-5.0, 3.0, 60.0]) + offset
    u, v = basis(direction)
    t = np.sort(rng.uniform(-100, 100, n_points) ** 3 / 1e4)
    feet = point + t[:, None] * direction
    z = np.zeros(n_points)
    one = np.ones(n_points)

    def jac(p: Array) -> Array:
        tt = (p - point) @ direction
        top = np.column_stack([one, z, tt, z])
        bottom = np.column_stack([z, one, z, tt])
        return np.vstack([top, bottom])

    pts = _null_space_residuals(feet, [np.tile(u, (n_points, 1)), np.tile(v, (n_points, 1))], jac, rms, rng)
    return Reference(pts, {"point": point, "direction": direction}, rms)


def _angles(n_points: int, arc_deg: float, rng: np.random.Generator, irregular: bool) -> Array:
    if irregular:
        return np.sort(rng.uniform(0.0, 1.0, n_points) ** 1.7) * np.radians(arc_deg)
    if arc_deg >= 360.0:
        return np.linspace(0.0, 2 * np.pi, n_points, endpoint=False)
    return np.linspace(0.0, np.radians(arc_deg), n_points)


def circle(
    n_points: int, rng: np.random.Generator, offset: Array, arc_deg: float = 360.0, irregular: bool = False,
    rms: float = 0.01,
) -> Reference:
    """Free 3D circle: residuals along the plane normal and the radial direction."""
    normal = unit(np.array([0.1, 0.25, 0.96]))
    center = np.array([30.0, 20.0, -15.0]) + offset
    radius = 30.0
    u, v = basis(normal)
    theta = _angles(n_points, arc_deg, rng, irregular) + 0.4
    radial = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    feet = center + radius * radial

    def jac(p: Array) -> Array:
        d = p - center
        h = d @ normal
        w = d - h[:, None] * normal
        what = w / np.linalg.norm(w, axis=1)[:, None]
        top = np.column_stack([-np.tile(normal, (len(p), 1)), d @ u, d @ v, np.zeros(len(p))])
        bottom = np.column_stack([-what, -h * (what @ u), -h * (what @ v), -np.ones(len(p))])
        return np.vstack([top, bottom])

    pts = _null_space_residuals(feet, [np.tile(normal, (n_points, 1)), radial], jac, rms, rng)
    return Reference(pts, {"center": center, "normal": normal, "radius": radius}, rms)


def circle_in_plane(
    n_points: int, rng: np.random.Generator, offset: Array, arc_deg: float = 360.0, irregular: bool = False
) -> tuple[Reference, tuple[Array, Array]]:
    """Circle constrained to a known plane: radial residuals only, points scattered off the plane."""
    normal = unit(np.array([-0.2, 0.1, 0.97]))
    center = np.array([-8.0, 14.0, 3.0]) + offset
    radius = 5.0
    u, v = basis(normal)
    theta = _angles(n_points, arc_deg, rng, irregular) - 1.0
    radial = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    feet = center + radius * radial

    def jac(p: Array) -> Array:
        d = p - center
        w = d - (d @ normal)[:, None] * normal
        what = w / np.linalg.norm(w, axis=1)[:, None]
        return np.column_stack([-(what @ u), -(what @ v), -np.ones(len(p))])

    pts = _null_space_residuals(feet, [radial], jac, 0.01, rng)
    pts = pts + rng.normal(0.0, 0.05, size=(n_points, 1)) * normal  # heights do not enter the fit
    return Reference(pts, {"center": center, "normal": normal, "radius": radius}, 0.01), (center + 0.0 * u, normal)


def sphere(
    n_points: int, rng: np.random.Generator, offset: Array, cap_deg: float = 360.0, irregular: bool = False,
    rms: float = 0.01,
) -> Reference:
    """Sphere, optionally a cap of opening angle `cap_deg` around a pole."""
    center = np.array([100.0, -50.0, 20.0]) + offset
    radius = 12.7
    pole = unit(np.array([0.2, 0.3, 0.93]))
    u, v = basis(pole)
    if cap_deg >= 360.0:
        cos_polar = rng.uniform(-1.0, 1.0, n_points)
    else:
        cos_min = np.cos(np.radians(cap_deg / 2.0))
        cos_polar = rng.uniform(cos_min, 1.0, n_points)
    if irregular:
        cos_polar = np.sort(cos_polar)[: n_points // 3 * 2].repeat(2)[:n_points] + rng.normal(0, 1e-3, n_points)
        cos_polar = np.clip(cos_polar, -1.0, 1.0)
    azimuth = rng.uniform(0.0, 2 * np.pi, n_points)
    sin_polar = np.sqrt(1.0 - cos_polar**2)
    s = cos_polar[:, None] * pole + sin_polar[:, None] * (np.cos(azimuth)[:, None] * u + np.sin(azimuth)[:, None] * v)
    feet = center + radius * s

    def jac(p: Array) -> Array:
        d = p - center
        return np.column_stack([-d / np.linalg.norm(d, axis=1)[:, None], -np.ones(len(p))])

    pts = _null_space_residuals(feet, [s], jac, rms, rng)
    return Reference(pts, {"center": center, "radius": radius}, rms)


def cylinder(
    n_points: int, rng: np.random.Generator, offset: Array, arc_deg: float = 360.0, irregular: bool = False,
    n_rings: int = 0, rms: float = 0.01,
) -> tuple[Reference, Array | None]:
    """Cylinder: rings at several heights (ring labels returned) or scattered points."""
    axis = unit(np.array([0.15, -0.1, 0.98]))
    point = np.array([40.0, 60.0, 0.0]) + offset
    radius = 30.0
    u, v = basis(axis)
    if n_rings:
        per = n_points // n_rings
        heights = np.repeat(np.arange(n_rings) * 9.0 - 9.0, per)
        theta = np.tile(_angles(per, arc_deg, rng, irregular), n_rings)
        rings = np.repeat(np.arange(n_rings), per)
    else:
        heights = rng.uniform(-20.0, 25.0, n_points)
        theta = _angles(n_points, arc_deg, rng, irregular)
        rings = None
    theta = theta + 0.3
    radial = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    feet = point + heights[:, None] * axis + radius * radial

    def jac(p: Array) -> Array:
        d = p - point
        t = d @ axis
        w = d - t[:, None] * axis
        what = w / np.linalg.norm(w, axis=1)[:, None]
        return np.column_stack([-(what @ u), -(what @ v), -t * (what @ u), -t * (what @ v), -np.ones(len(p))])

    pts = _null_space_residuals(feet, [radial], jac, rms, rng)
    return Reference(pts, {"point": point, "axis": axis, "radius": radius}, rms), rings
