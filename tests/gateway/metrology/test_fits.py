"""Fits against ground truth with realistic noise, degenerate input, large inputs and memory."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from gateway.metrology import (
    DegenerateGeometryError,
    feature_distances,
    fit_circle_3d,
    fit_cylinder,
    fit_line,
    fit_plane,
    fit_sphere,
)
from runtime.errors import InputDataError

TRUE_CENTER = np.array([412.0, -233.0, 1018.0])


def noisy_sphere(rng: np.random.Generator, n: int, sigma: float, radius: float = 12.7) -> np.ndarray:
    """Points on a hemisphere (as a probe reaches it) with isotropic noise."""
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2])
    v /= np.linalg.norm(v, axis=1)[:, None]
    return TRUE_CENTER + radius * v + rng.normal(0, sigma, (n, 3))


def noisy_cylinder(rng: np.random.Generator, n: int, sigma: float, radius: float = 30.0) -> np.ndarray:
    """Three rings 9 mm apart on a cylinder along z through TRUE_CENTER."""
    theta = rng.uniform(0, 2 * np.pi, n)
    z = np.repeat([-9.0, 0.0, 9.0], n // 3 + 1)[:n]
    p = np.column_stack([radius * np.cos(theta), radius * np.sin(theta), z])
    return TRUE_CENTER + p + rng.normal(0, sigma, (n, 3))


def test_sphere_monte_carlo_errors_match_reported_std() -> None:
    rng = np.random.default_rng(1)
    sigma = 0.015
    z_scores = []
    for _ in range(200):
        fit = fit_sphere(noisy_sphere(rng, 25, sigma))
        z_scores.append((fit.center - TRUE_CENTER) / np.array([fit.std[k] for k in ("center_x_mm", "center_y_mm",
                                                                                      "center_z_mm")]))
        z_scores.append([(fit.radius - 12.7) / fit.std["radius_mm"]])
    flat = np.concatenate([np.ravel(z) for z in z_scores])
    assert abs(np.mean(flat)) < 0.15
    assert 0.8 < np.std(flat) < 1.2  # the Jacobian's uncertainty is honest


def test_cylinder_monte_carlo_recovers_diameter_and_axis() -> None:
    rng = np.random.default_rng(2)
    radius_errors, tilt = [], []
    for _ in range(60):
        fit = fit_cylinder(noisy_cylinder(rng, 24, 0.02))
        radius_errors.append(fit.radius - 30.0)
        tilt.append(np.degrees(np.arccos(abs(fit.axis[2]))))
    assert abs(np.mean(radius_errors)) < 0.005
    assert np.std(radius_errors) < 0.01
    assert np.max(tilt) < 0.2


def test_plane_normal_orientation_and_up() -> None:
    p = np.random.default_rng(3).uniform(-50, 50, (20, 3)) * [1, 1, 0]
    assert fit_plane(p).normal @ [0, 0, 1] == pytest.approx(1.0)
    assert fit_plane(p, up=[0, 0, -1]).normal @ [0, 0, 1] == pytest.approx(-1.0)


def test_steep_plane_where_z_regression_fails() -> None:
    """A vertical plane x = 5: regressing z on x, y is singular; the orthogonal fit is exact."""
    rng = np.random.default_rng(4)
    p = np.column_stack([np.full(12, 5.0), rng.uniform(-30, 30, 12), rng.uniform(0, 40, 12)])
    fit = fit_plane(p)
    assert np.allclose(fit.normal, [1, 0, 0], atol=1e-12)
    assert fit.point[0] == pytest.approx(5.0)


def test_residuals_and_distances_agree() -> None:
    rng = np.random.default_rng(5)
    pts = noisy_cylinder(rng, 30, 0.05)
    fit = fit_cylinder(pts)
    assert np.allclose(feature_distances(fit, pts), fit.residuals, atol=1e-12)
    assert fit.rms == pytest.approx(np.sqrt(np.mean(fit.residuals**2)))
    assert fit.max_abs == pytest.approx(np.max(np.abs(fit.residuals)))
    sphere = fit_sphere(noisy_sphere(rng, 30, 0.05))
    assert sphere.n == 30 and sphere.diameter == pytest.approx(2 * sphere.radius)


@pytest.mark.parametrize(
    ("fit", "points", "message"),
    [
        (fit_plane, [[0, 0, 0], [1, 1, 1]], "at least 3"),
        (fit_plane, [[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3]], "collinear"),
        (fit_plane, [[0, 0, 0], [1, 0, 0], [0, np.nan, 1]], "not finite"),
        (fit_sphere, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], "coplanar"),
        (fit_circle_3d, [[0, 0, 0], [1, 1, 0], [2, 2, 0]], "collinear"),
        (fit_cylinder, [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "at least 5"),
        (fit_line, [[1, 2, 3], [1, 2, 3]], "identical"),
        (fit_plane, [[1, 2], [3, 4], [5, 6]], "(n, 3)"),
    ],
)
def test_bad_input_raises_input_data_error(fit, points, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputDataError, match=message.replace("(", r"\(").replace(")", r"\)")):
        fit(points)


def test_cylinder_ring_labels_must_match_points() -> None:
    pts = noisy_cylinder(np.random.default_rng(6), 24, 0.01)
    with pytest.raises(DegenerateGeometryError, match="ring indices"):
        fit_cylinder(pts, rings=[0, 1, 2])


def test_one_million_points() -> None:
    """1,000,000 points work for the plane and the cylinder (the costliest fit)."""
    rng = np.random.default_rng(7)
    n = 1_000_000
    plane_pts = np.column_stack([rng.uniform(-100, 100, (n, 2)), rng.normal(0, 0.01, n)]) + 3000.0
    plane = fit_plane(plane_pts)
    assert np.degrees(np.arccos(plane.normal[2])) < 1e-4
    cyl = fit_cylinder(noisy_cylinder(rng, n, 0.01))
    assert abs(cyl.radius - 30.0) < 1e-4
    assert cyl.residuals.shape == (n,)


@pytest.mark.parametrize("fit", [fit_plane, fit_sphere, fit_circle_3d, fit_cylinder])
def test_memory_grows_linearly(fit) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(8)
    peaks = []
    for n in (20_000, 200_000):
        pts = noisy_cylinder(rng, n, 0.01) if fit is not fit_sphere else noisy_sphere(rng, n, 0.01)
        tracemalloc.start()
        fit(pts)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[1] / peaks[0] < 12  # 10x the points, about 10x the memory (an n x n matrix would be 100x)
    assert peaks[1] / 200_000 < 1000  # bytes per point


def test_circle_on_a_90_deg_arc_monte_carlo_is_unbiased_and_honest() -> None:
    """A 90 deg arc (a probe reaching a quarter of a boss): unbiased radius, honest reported std."""
    rng = np.random.default_rng(9)
    t = np.linspace(0.0, np.pi / 2, 12)
    exact = TRUE_CENTER + 25.0 * np.column_stack([np.cos(t), np.sin(t), np.zeros(12)])
    z = []
    for _ in range(200):
        fit = fit_circle_3d(exact + rng.normal(0, 0.01, exact.shape))
        z.append((fit.radius - 25.0) / fit.std["radius_mm"])
    assert abs(np.mean(z)) < 0.2
    assert 0.8 < np.std(z) < 1.25
