"""Property: fits commute with rigid motions (fit(T p) = T fit(p)), wherever the data sits."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.metrology import fit_circle_3d, fit_cylinder, fit_plane, fit_sphere
from protocol.rotation import quaternion_to_matrix
from protocol.transforms import apply, make_transform, rotate
from tests.gateway.metrology import reference_data as rd

quaternions = st.tuples(*[st.floats(-1, 1) for _ in range(4)]).filter(lambda q: np.linalg.norm(q) > 0.1)
translations = st.tuples(*[st.floats(-5000, 5000) for _ in range(3)])


def motion(q: tuple[float, ...], t: tuple[float, ...]) -> np.ndarray:
    """A rigid transform from a (non-normalized) quaternion and a translation."""
    qa = np.asarray(q) / np.linalg.norm(q)
    return make_transform(quaternion_to_matrix(qa), t)


def same_line(a: np.ndarray, b: np.ndarray) -> bool:
    """Parallel unit vectors (sign-free) to 1e-9 rad."""
    return float(np.linalg.norm(np.cross(a, b))) < 1e-9


@settings(max_examples=25, deadline=None)
@given(quaternions, translations)
def test_plane_sphere_circle_commute_with_rigid_motions(q: tuple[float, ...], t: tuple[float, ...]) -> None:
    T = motion(q, t)
    rng = np.random.default_rng(1)
    plane_pts = rd.plane(30, rng, np.zeros(3)).points
    a, b = fit_plane(plane_pts), fit_plane(apply(T, plane_pts))
    assert same_line(rotate(T, a.normal), b.normal)
    assert np.allclose(apply(T, a.point), b.point, atol=1e-9)
    sphere_pts = rd.sphere(30, rng, np.zeros(3), 120.0).points
    s1, s2 = fit_sphere(sphere_pts), fit_sphere(apply(T, sphere_pts))
    assert np.allclose(apply(T, s1.center), s2.center, atol=1e-8) and abs(s1.radius - s2.radius) < 1e-8
    circle_pts = rd.circle(20, rng, np.zeros(3), 90.0).points
    c1, c2 = fit_circle_3d(circle_pts), fit_circle_3d(apply(T, circle_pts))
    assert np.allclose(apply(T, c1.center), c2.center, atol=1e-8) and same_line(rotate(T, c1.normal), c2.normal)


@settings(max_examples=15, deadline=None)
@given(quaternions, translations, st.booleans())
def test_cylinder_commutes_with_rigid_motions(q: tuple[float, ...], t: tuple[float, ...], rings: bool) -> None:
    T = motion(q, t)
    ref, labels = rd.cylinder(36, np.random.default_rng(2), np.zeros(3), 120.0, n_rings=3 if rings else 0)
    a, b = fit_cylinder(ref.points, labels), fit_cylinder(apply(T, ref.points), labels)
    assert same_line(rotate(T, a.axis), b.axis)
    d = b.point_on_axis - apply(T, a.point_on_axis)
    assert np.linalg.norm(d - (d @ b.axis) * b.axis) < 1e-8
    assert abs(a.radius - b.radius) < 1e-8
