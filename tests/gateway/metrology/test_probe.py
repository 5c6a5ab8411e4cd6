"""Probe compensation: fits of ball centres give the touched surface on the material side."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.metrology import (
    DEFAULT_TIP_RADIUS_MM,
    DegenerateGeometryError,
    compensate_probe,
    fit_circle_3d,
    fit_cylinder,
    fit_line,
    fit_plane,
    fit_sphere,
)

TIP = DEFAULT_TIP_RADIUS_MM


def ring(radius: float, z: float, n: int = 8) -> np.ndarray:
    """n points on a circle about the z axis at height z."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.1
    return np.column_stack([radius * np.cos(t), radius * np.sin(t), np.full(n, z)])


def test_default_tip_radius_is_the_cells_ruby() -> None:
    assert TIP == 2.5


def test_bore_inside_adds_the_tip_radius() -> None:
    """A 60 mm bore probed from inside: ball centres lie on a 27.5 mm circle."""
    centres = np.vstack([ring(30.0 - TIP, z) for z in (1.0, 10.0, 19.0)])
    rings = np.repeat([0, 1, 2], 8)
    fit = compensate_probe(fit_cylinder(centres, rings), TIP, "inside")
    assert fit.diameter == pytest.approx(60.0, abs=1e-9)
    circle = compensate_probe(fit_circle_3d(ring(30.0 - TIP, 0.0)), TIP, "inside")
    assert circle.radius == pytest.approx(30.0, abs=1e-9)


def test_boss_and_ball_outside_subtract_the_tip_radius() -> None:
    centres = np.vstack([ring(50.0 + TIP, z) for z in (0.0, 5.0)])
    assert compensate_probe(fit_cylinder(centres), TIP, "outside").radius == pytest.approx(50.0, abs=1e-9)
    rng = np.random.default_rng(1)
    v = rng.normal(size=(30, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    sphere = fit_sphere((12.7 + TIP) * v + [100, 200, 300])
    fit = compensate_probe(sphere, TIP, "outside")
    assert fit.radius == pytest.approx(12.7, abs=1e-9)
    assert np.allclose(fit.center, [100, 200, 300])
    assert np.array_equal(fit.residuals, sphere.residuals)  # the shape is the centres' shape


def test_plane_offset_goes_against_the_outward_normal() -> None:
    """Probe on top of a table at z = 0: centres at z = +2.5, normal up, surface at z = 0."""
    pts = np.random.default_rng(2).uniform(-100, 100, (12, 3)) * [1, 1, 0] + [0, 0, TIP]
    plane = fit_plane(pts, up=[0, 0, 1])
    assert compensate_probe(plane, TIP, "outside").point[2] == pytest.approx(0.0, abs=1e-12)
    assert compensate_probe(plane, TIP, "inside").point[2] == pytest.approx(2 * TIP, abs=1e-12)


def test_compensation_refuses_nonsense() -> None:
    small = fit_circle_3d(ring(2.0, 0.0))
    with pytest.raises(DegenerateGeometryError, match="not positive"):
        compensate_probe(small, TIP, "outside")
    with pytest.raises(DegenerateGeometryError, match="inside"):
        compensate_probe(small, TIP, "left")  # type: ignore[arg-type]
    with pytest.raises(DegenerateGeometryError, match="non-negative"):
        compensate_probe(small, float("nan"))
    with pytest.raises(DegenerateGeometryError, match="LineFit"):
        compensate_probe(fit_line([[0, 0, 0], [1, 0, 0]]), TIP)  # type: ignore[type-var]
