"""Evaluation: thickness statistics, flatness, diameter, axis angle, tolerance checks (SPEC 6.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.metrology import (
    DegenerateGeometryError,
    axis_angle_deg,
    check_limits,
    check_tolerance,
    diameter,
    fit_cylinder,
    fit_plane,
    flatness,
    point_plane_deviations,
    thickness,
)


def test_thickness_of_the_base_ring_over_the_pad() -> None:
    rng = np.random.default_rng(1)
    pad = np.column_stack([rng.uniform(-40, 40, (12, 2)), np.zeros(12)])
    top_heights = np.array([2.1, 1.9, 2.0, 2.05, 1.95, 2.2, 1.8, 2.0, 2.0, 2.1, 1.9, 2.0])
    top = np.column_stack([rng.uniform(-40, 40, (12, 2)), top_heights])
    result = thickness(fit_plane(pad, up=[0, 0, 1]), top, nominal_mm=2.0)
    assert result.min == pytest.approx(1.8) and result.max == pytest.approx(2.2)
    assert result.mean == pytest.approx(top_heights.mean())
    assert result.std == pytest.approx(np.std(top_heights, ddof=1))
    assert np.allclose(result.deviations, top_heights - 2.0)
    assert result.n == 12


def test_deviations_are_signed_along_the_normal() -> None:
    plane = fit_plane([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], up=[0, 0, -1])
    stats = point_plane_deviations(plane, [[0, 0, 1.5], [3, 3, -0.5]])
    assert stats.distances.tolist() == pytest.approx([-1.5, 0.5])


def test_flatness_is_peak_to_valley_of_the_lsq_residuals() -> None:
    pts = np.array([[0, 0, 0.01], [10, 0, -0.02], [0, 10, 0.0], [10, 10, 0.01], [5, 5, 0.0]])
    fit = fit_plane(pts)
    assert flatness(pts) == pytest.approx(fit.residuals.max() - fit.residuals.min())
    assert flatness(fit) == pytest.approx(0.02, abs=1e-6)  # the tilted LSQ plane leaves +-0.01


def test_diameter_and_axis_angle_of_a_tilted_cylinder() -> None:
    tilt = math.radians(0.8)
    axis = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    u = np.array([math.cos(tilt), 0.0, -math.sin(tilt)])
    v = np.array([0.0, 1.0, 0.0])
    t = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    rings = [h * axis + 29.85 * (np.outer(np.cos(t), u) + np.outer(np.sin(t), v)) for h in (2.0, 11.0, 20.0)]
    fit = fit_cylinder(np.vstack(rings), np.repeat([0, 1, 2], 8))
    assert diameter(fit) == pytest.approx(59.7, abs=1e-9)
    assert axis_angle_deg(fit.axis) == pytest.approx(0.8, abs=1e-9)
    assert axis_angle_deg(-fit.axis) == pytest.approx(0.8, abs=1e-9)  # a line has no sign
    assert axis_angle_deg(-fit.axis, as_line=False) == pytest.approx(179.2, abs=1e-9)
    assert check_tolerance(diameter(fit), 60.0, 0.5, name="inner diameter").passed
    assert check_limits(axis_angle_deg(fit.axis), upper=1.0, name="axis angle").margin == pytest.approx(0.2)


@pytest.mark.parametrize(
    ("value", "passed", "margin"),
    [(60.2, True, 0.3), (59.5, True, 0.0), (60.6, False, -0.1), (59.0, False, -0.5)],
)
def test_tolerance_pass_fail_and_margin(value: float, passed: bool, margin: float) -> None:
    check = check_tolerance(value, 60.0, 0.5, name="diameter")
    assert check.passed is passed
    assert check.margin == pytest.approx(margin)
    assert (check.lower_limit, check.upper_limit, check.nominal) == (59.5, 60.5, 60.0)


def test_asymmetric_and_invalid_tolerances() -> None:
    check = check_tolerance(2.15, 2.0, 0.1, 0.2)
    assert check.passed and check.margin == pytest.approx(0.05)
    assert not check_tolerance(float("nan"), 2.0, 0.1).passed
    with pytest.raises(DegenerateGeometryError):
        check_tolerance(1.0, 2.0, -0.1)
    with pytest.raises(DegenerateGeometryError):
        check_limits(1.0, lower=2.0, upper=1.0)
