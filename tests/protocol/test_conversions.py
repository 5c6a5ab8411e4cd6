"""Spherical conventions, quaternions, KUKA angles and transforms against known values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.errors import InvalidQuaternionError, InvalidRotationError
from protocol.rotation import (
    kuka_abc_to_matrix,
    matrix_to_kuka_abc,
    matrix_to_kuka_abc_solutions,
    matrix_to_quaternion,
    quaternion_to_matrix,
    quaternions_to_matrices,
    unit_quaternion_rows,
)
from protocol.spherical import (
    AngleConvention,
    cartesian_to_spherical,
    spherical_to_cartesian,
    spherical_to_cartesian_array,
)
from protocol.transforms import apply, compose, from_kuka, invert, make_transform, rotation_angle_deg, to_kuka

H = math.pi / 2
KNOWN_POINTS = [
    # convention, (hz, v, d), expected (x, y, z)
    (AngleConvention.ZENITH_CCW, (0.0, H, 2.0), (2.0, 0.0, 0.0)),
    (AngleConvention.ZENITH_CCW, (H, H, 2.0), (0.0, 2.0, 0.0)),
    (AngleConvention.ZENITH_CCW, (1.0, 0.0, 2.0), (0.0, 0.0, 2.0)),
    (AngleConvention.ZENITH_CCW, (math.pi / 4, math.pi / 4, 2.0), (1.0, 1.0, math.sqrt(2))),
    (AngleConvention.ZENITH_CW, (H, H, 2.0), (0.0, -2.0, 0.0)),
    (AngleConvention.ZENITH_CW, (0.0, H, 2.0), (2.0, 0.0, 0.0)),
    (AngleConvention.ELEVATION, (0.0, 0.0, 2.0), (2.0, 0.0, 0.0)),
    (AngleConvention.ELEVATION, (0.0, H, 2.0), (0.0, 0.0, 2.0)),
    (AngleConvention.ELEVATION, (H, 0.0, 2.0), (0.0, 2.0, 0.0)),
    # the source's formula: x = r sin(Hz) cos(V), y = r sin(Hz) sin(V), z = r cos(Hz)
    (AngleConvention.THESIS, (H, 0.0, 2.0), (2.0, 0.0, 0.0)),
    (AngleConvention.THESIS, (H, H, 2.0), (0.0, 2.0, 0.0)),
    (AngleConvention.THESIS, (0.0, 1.0, 2.0), (0.0, 0.0, 2.0)),
]


@pytest.mark.parametrize(("convention", "spherical", "expected"), KNOWN_POINTS)
def test_conventions_at_known_points(convention, spherical, expected) -> None:
    assert spherical_to_cartesian(*spherical, convention) == pytest.approx(expected, abs=1e-12)
    assert spherical_to_cartesian_array(*spherical, convention) == pytest.approx(expected, abs=1e-12)


coord = st.floats(-5000, 5000, allow_nan=False)


@pytest.mark.parametrize("convention", list(AngleConvention))
@given(x=coord, y=coord, z=coord)
def test_convention_round_trip(convention, x, y, z) -> None:
    if math.sqrt(x * x + y * y + z * z) < 1e-3:
        return
    back = spherical_to_cartesian(*cartesian_to_spherical(x, y, z, convention), convention)
    assert back == pytest.approx((x, y, z), abs=1e-9)


def _unit_quaternions():
    return st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(c * c for c in q) > 1e-3).map(
        lambda q: tuple(np.array(q) / np.linalg.norm(q))
    )


def test_quaternion_known_values() -> None:
    s = math.sqrt(0.5)
    assert quaternion_to_matrix([1, 0, 0, 0]) == pytest.approx(np.eye(3))  # zero rotation: no 0/0
    assert quaternion_to_matrix([s, 0, 0, s]) == pytest.approx(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]))
    assert quaternion_to_matrix([0, 1, 0, 0]) == pytest.approx(np.diag([1.0, -1.0, -1.0]))
    assert quaternion_to_matrix([s, s, 0, 0]) == pytest.approx(np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]))


@pytest.mark.parametrize("q", [[0, 0, 0, 0], [2, 0, 0, 0], [1, 0, 0, 0.01], [math.nan, 0, 0, 1], [1, 0, 0]])
def test_bad_quaternions_are_refused(q) -> None:
    with pytest.raises(InvalidQuaternionError):
        quaternion_to_matrix(q)


@given(_unit_quaternions())
def test_quaternion_round_trip(q) -> None:
    R = quaternion_to_matrix(q)
    assert R.T @ R == pytest.approx(np.eye(3), abs=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    back = matrix_to_quaternion(R)
    sign = 1.0 if np.dot(back, q) >= 0 else -1.0  # q and -q are the same rotation
    assert sign * back == pytest.approx(q, abs=1e-9)
    assert quaternions_to_matrices(np.array([q]))[0] == pytest.approx(R, abs=1e-12)


def test_one_formula_for_the_single_batch_and_tracker_frame_paths() -> None:
    from protocol.tracker_frames import InputFrame, convert_measurement

    rng = np.random.default_rng(7)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    batch = quaternions_to_matrices(q)
    rows = np.array(unit_quaternion_rows(*q.T)).transpose(2, 0, 1)
    for k, qk in enumerate(q):
        single = quaternion_to_matrix(qk)
        frame = convert_measurement(InputFrame(status=2, distance=1.0, quaternion=tuple(float(c) for c in qk)))
        # each path normalizes on its own (last-bit differences), then applies the same formula
        for other in (batch[k], rows[k], np.array(frame.rotation)):
            np.testing.assert_allclose(other, single, rtol=0, atol=1e-15)
    s = math.sqrt(0.5)
    assert np.array(unit_quaternion_rows(s, 0.0, 0.0, s)) == pytest.approx(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]))


def test_kuka_known_values() -> None:
    assert kuka_abc_to_matrix(90, 0, 0) == pytest.approx(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]))
    assert kuka_abc_to_matrix(0, 90, 0) == pytest.approx(np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]]))
    assert kuka_abc_to_matrix(0, 0, 90) == pytest.approx(np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]))
    # the source's nominal tool: A 180, B 0, C 180 is a rotation of 180 deg about y
    assert kuka_abc_to_matrix(180, 0, 180) == pytest.approx(np.diag([-1.0, 1.0, -1.0]))


@given(st.floats(-179.9, 180), st.floats(-89.5, 89.5), st.floats(-179.9, 180))
def test_kuka_both_solutions_give_the_matrix(a, b, c) -> None:
    R = kuka_abc_to_matrix(a, b, c)
    solutions = matrix_to_kuka_abc_solutions(R)
    assert len(solutions) == 2
    for sol in solutions:
        assert kuka_abc_to_matrix(*sol) == pytest.approx(R, abs=1e-9)
        assert all(-180 < v <= 180 for v in sol)
    a1, b1, c1 = matrix_to_kuka_abc(R)
    assert b1 == pytest.approx(b, abs=1e-6)
    assert abs((a1 - a + 180) % 360 - 180) < 1e-6 and abs((c1 - c + 180) % 360 - 180) < 1e-6


@pytest.mark.parametrize(("b", "combined"), [(90.0, 30.0 - 10.0), (-90.0, 30.0 + 10.0)])
def test_kuka_gimbal_lock_both_poles(b, combined) -> None:
    R = kuka_abc_to_matrix(30.0, b, 10.0)
    solutions = matrix_to_kuka_abc_solutions(R)
    assert len(solutions) == 1
    a, b_out, c = solutions[0]
    assert (a, b_out, c) == pytest.approx((combined, b, 0.0), abs=1e-9)
    assert kuka_abc_to_matrix(a, b_out, c) == pytest.approx(R, abs=1e-12)


def test_kuka_wrap_near_180() -> None:
    R = kuka_abc_to_matrix(179.999, 0.0, -179.999)
    a, _, c = matrix_to_kuka_abc(R)
    assert kuka_abc_to_matrix(a, 0.0, c) == pytest.approx(R, abs=1e-12)


def test_transform_naming_compose_invert_apply() -> None:
    T_a_b = from_kuka(100.0, 0.0, 0.0, 90.0, 0.0, 0.0)  # b is rotated 90 deg about z, 100 mm along x of a
    T_b_c = from_kuka(0.0, 10.0, 0.0, 0.0, 0.0, 0.0)
    p_c = np.array([1.0, 0.0, 0.0])
    p_b = apply(T_b_c, p_c)
    assert p_b == pytest.approx([1.0, 10.0, 0.0])
    # by hand: rotate (1, 10, 0) by 90 deg about z -> (-10, 1, 0), then + (100, 0, 0)
    assert apply(T_a_b, p_b) == pytest.approx([90.0, 1.0, 0.0])
    T_a_c = compose(T_a_b, T_b_c)
    assert apply(T_a_c, p_c) == pytest.approx([90.0, 1.0, 0.0])
    assert compose(T_a_c, invert(T_a_c)) == pytest.approx(np.eye(4), abs=1e-12)
    assert apply(invert(T_a_b), [90.0, 1.0, 0.0]) == pytest.approx(p_b)


@given(coord, coord, coord, st.floats(-180, 180), st.floats(-89, 89), st.floats(-180, 180))
def test_kuka_transform_round_trip(x, y, z, a, b, c) -> None:
    T = from_kuka(x, y, z, a, b, c)
    assert from_kuka(*to_kuka(T)) == pytest.approx(T, abs=1e-9)
    assert rotation_angle_deg(T[:3, :3], from_kuka(*to_kuka(T))[:3, :3]) < 1e-6


def test_make_transform_refuses_non_rotations() -> None:
    with pytest.raises(InvalidRotationError):
        make_transform(np.diag([1.0, 1.0, -1.0]), [0, 0, 0])
    with pytest.raises(InvalidRotationError):
        make_transform(np.ones((3, 3)), [0, 0, 0])


def test_rotation_angle_small_and_large() -> None:
    assert rotation_angle_deg(kuka_abc_to_matrix(1e-6, 0, 0)) == pytest.approx(1e-6, rel=1e-6)
    assert rotation_angle_deg(kuka_abc_to_matrix(180, 0, 0)) == pytest.approx(180.0)
