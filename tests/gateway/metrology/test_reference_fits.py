"""SPEC 8 quality bar: every fit reproduces null-space reference solutions within 0.1 um and 0.1 urad."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from gateway.metrology import fit_circle_3d, fit_cylinder, fit_line, fit_plane, fit_sphere
from tests.gateway.metrology import reference_data as rd

#: 0.1 um in mm and 0.1 urad.
LENGTH_TOL_MM = 1e-4
ANGLE_TOL_RAD = 1e-7

OFFSETS = {"near": np.zeros(3), "far_3m": rd.FAR_OFFSET}
ARCS = [360.0, 120.0, 90.0]


def angle_between_lines(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two lines (sign-free), rad."""
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), abs(a @ b)))


def distance_to_line(p: np.ndarray, point: np.ndarray, direction: np.ndarray) -> float:
    """Distance from p to the line through point along direction."""
    d = p - point
    return float(np.linalg.norm(d - (d @ direction) * direction))


@pytest.mark.parametrize("where", OFFSETS)
@pytest.mark.parametrize("n_points", [4, 12, 500])
def test_plane_matches_reference(where: str, n_points: int) -> None:
    ref = rd.plane(n_points, np.random.default_rng(n_points), OFFSETS[where])
    fit = fit_plane(ref.points)
    assert abs((fit.point - ref.params["point"]) @ ref.params["normal"]) < LENGTH_TOL_MM
    assert angle_between_lines(fit.normal, ref.params["normal"]) < ANGLE_TOL_RAD
    assert fit.rms == pytest.approx(ref.residual_rms, rel=1e-9)


@pytest.mark.parametrize("where", OFFSETS)
def test_line_matches_reference(where: str) -> None:
    ref = rd.line(40, np.random.default_rng(7), OFFSETS[where])
    fit = fit_line(ref.points)
    assert distance_to_line(fit.point, ref.params["point"], ref.params["direction"]) < LENGTH_TOL_MM
    assert angle_between_lines(fit.direction, ref.params["direction"]) < ANGLE_TOL_RAD


@pytest.mark.parametrize("where", OFFSETS)
@pytest.mark.parametrize("irregular", [False, True])
@pytest.mark.parametrize("arc", ARCS)
def test_free_circle_matches_reference(where: str, irregular: bool, arc: float) -> None:
    ref = rd.circle(40, np.random.default_rng(int(arc) + irregular), OFFSETS[where], arc, irregular)
    fit = fit_circle_3d(ref.points)
    assert np.max(np.abs(fit.center - ref.params["center"])) < LENGTH_TOL_MM
    assert angle_between_lines(fit.normal, ref.params["normal"]) < ANGLE_TOL_RAD
    assert abs(fit.radius - ref.params["radius"]) < LENGTH_TOL_MM


@pytest.mark.parametrize("where", OFFSETS)
@pytest.mark.parametrize("irregular", [False, True])
@pytest.mark.parametrize("arc", ARCS)
def test_circle_in_given_plane_matches_reference(where: str, irregular: bool, arc: float) -> None:
    ref, plane = rd.circle_in_plane(16, np.random.default_rng(int(arc) + 2 * irregular), OFFSETS[where], arc, irregular)
    fit = fit_circle_3d(ref.points, plane=plane)
    assert np.max(np.abs(fit.center - ref.params["center"])) < LENGTH_TOL_MM
    assert abs(fit.radius - ref.params["radius"]) < LENGTH_TOL_MM
    assert fit.constrained


@pytest.mark.parametrize("where", OFFSETS)
@pytest.mark.parametrize("irregular", [False, True])
@pytest.mark.parametrize("cap", ARCS)
def test_sphere_matches_reference(where: str, irregular: bool, cap: float) -> None:
    ref = rd.sphere(60, np.random.default_rng(int(cap) + 3 * irregular), OFFSETS[where], cap, irregular)
    fit = fit_sphere(ref.points)
    assert np.max(np.abs(fit.center - ref.params["center"])) < LENGTH_TOL_MM
    assert abs(fit.radius - ref.params["radius"]) < LENGTH_TOL_MM


@pytest.mark.parametrize("where", OFFSETS)
@pytest.mark.parametrize("rings", [0, 3])
@pytest.mark.parametrize("irregular", [False, True])
@pytest.mark.parametrize("arc", ARCS)
def test_cylinder_matches_reference(where: str, rings: int, irregular: bool, arc: float) -> None:
    ref, labels = rd.cylinder(48, np.random.default_rng(int(arc) + 5 * irregular + rings), OFFSETS[where], arc,
                              irregular, rings)
    fit = fit_cylinder(ref.points, labels)
    assert distance_to_line(fit.point_on_axis, ref.params["point"], ref.params["axis"]) < LENGTH_TOL_MM
    assert angle_between_lines(fit.axis, ref.params["axis"]) < ANGLE_TOL_RAD
    assert abs(fit.radius - ref.params["radius"]) < LENGTH_TOL_MM


def test_reference_is_the_optimum_for_an_independent_solver() -> None:
    """The generator itself: scipy's solver started elsewhere lands on the reference sphere and cylinder."""
    ref = rd.sphere(40, np.random.default_rng(11), np.zeros(3), 120.0)

    def sphere_residuals(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(ref.points - x[:3], axis=1) - x[3]

    x0 = np.concatenate([ref.params["center"] + 0.5, [ref.params["radius"] + 0.3]])
    sol = least_squares(sphere_residuals, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    assert np.max(np.abs(sol[:3] - ref.params["center"])) < 1e-7
    assert abs(sol[3] - ref.params["radius"]) < 1e-7

    cref, _ = rd.cylinder(48, np.random.default_rng(12), np.zeros(3), 120.0)

    def cylinder_residuals(x: np.ndarray) -> np.ndarray:
        axis = np.array([x[3], x[4], 1.0]) / np.linalg.norm([x[3], x[4], 1.0])
        d = cref.points - np.array([x[0], x[1], 0.0])
        return np.linalg.norm(d - np.outer(d @ axis, axis), axis=1) - x[2]

    a = cref.params["axis"]
    p0 = cref.params["point"] - cref.params["point"][2] / a[2] * a  # the axis point with z = 0
    x_ref = np.array([p0[0], p0[1], cref.params["radius"], a[0] / a[2], a[1] / a[2]])
    sol = least_squares(cylinder_residuals, x_ref + np.array([0.3, -0.2, 0.1, 0.01, -0.01]), xtol=1e-15, ftol=1e-15,
                        gtol=1e-15).x
    assert np.max(np.abs(sol - x_ref)) < 1e-7


def test_a_perturbed_reference_is_detected() -> None:
    """The tolerance is tight enough to see a 1 um shift of the data (the test can fail)."""
    ref = rd.sphere(60, np.random.default_rng(4), np.zeros(3))
    fit = fit_sphere(ref.points + np.array([0.001, 0.0, 0.0]))
    assert np.max(np.abs(fit.center - ref.params["center"])) > 5 * LENGTH_TOL_MM
