"""Plane-Axis-Centre (SPEC 6.1), 3-2-1 and best-fit point-set alignment against known frames."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.metrology import (
    DKP_ROOT_BELOW_TABLE_MM,
    DegenerateGeometryError,
    best_fit_transform,
    kabsch,
    plane_axis_centre,
    three_two_one,
    umeyama,
)
from protocol.transforms import apply, compose, from_kuka, invert, rotation_angle_deg

TIP = 2.5
#: Ground truth: the positioner table seen from the tracker (about 2 m away, slightly tilted).
T_TRACKER_TABLE = from_kuka(1650.0, 720.0, -410.0, 37.0, 0.4, -0.25)


def table_probe_points(rng: np.random.Generator, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Probe-ball centres in the tracker frame: 12 on the table top, 8 in each of the two holes."""
    plane_table = np.column_stack([rng.uniform(-180, 180, (12, 2)), np.full(12, TIP)])

    def hole(center_xy: tuple[float, float], radius: float) -> np.ndarray:
        t = np.linspace(0, 2 * np.pi, 8, endpoint=False) + rng.uniform(0, 1)
        return np.column_stack(
            [center_xy[0] + (radius - TIP) * np.cos(t), center_xy[1] + (radius - TIP) * np.sin(t), np.full(8, -4.0)]
        )

    sets = [plane_table, hole((0.0, 0.0), 40.0), hole((150.0, 0.0), 10.0)]
    return tuple(apply(T_TRACKER_TABLE, s) + rng.normal(0, sigma, s.shape) for s in sets)  # type: ignore[return-value]


def test_plane_axis_centre_exact() -> None:
    plane, c1, c2 = table_probe_points(np.random.default_rng(1), 0.0)
    result = plane_axis_centre(plane, c1, c2, tip_radius_mm=TIP)
    assert np.allclose(result.T_tracker_table, T_TRACKER_TABLE, atol=1e-9)
    T_table_dkp = compose(invert(result.T_tracker_table), result.T_tracker_dkp)
    assert np.allclose(T_table_dkp[:3, 3], [0, 0, -DKP_ROOT_BELOW_TABLE_MM])
    assert np.allclose(T_table_dkp[:3, :3], np.eye(3))
    assert result.circle1.diameter == pytest.approx(80.0)
    assert result.circle2.diameter == pytest.approx(20.0)


def test_plane_axis_centre_with_noise_and_custom_offset() -> None:
    plane, c1, c2 = table_probe_points(np.random.default_rng(2), 0.01)
    result = plane_axis_centre(plane, c1, c2, dkp_offset_mm=300.0, tip_radius_mm=TIP)
    assert np.linalg.norm(result.T_tracker_table[:3, 3] - T_TRACKER_TABLE[:3, 3]) < 0.03
    assert rotation_angle_deg(result.T_tracker_table, T_TRACKER_TABLE) < 0.02
    dkp_true = apply(T_TRACKER_TABLE, [0.0, 0.0, -300.0])
    assert np.linalg.norm(result.T_tracker_dkp[:3, 3] - dkp_true) < 0.2  # tilt error times the 300 mm lever


def test_plane_axis_centre_without_tip_radius_keeps_the_centre_plane() -> None:
    plane, c1, c2 = table_probe_points(np.random.default_rng(3), 0.0)
    result = plane_axis_centre(plane, c1, c2)
    origin_in_table = apply(invert(T_TRACKER_TABLE), result.T_tracker_table[:3, 3])
    assert np.allclose(origin_in_table, [0, 0, TIP], atol=1e-9)


def test_plane_axis_centre_z_points_up_even_if_the_table_is_seen_from_below() -> None:
    plane, c1, c2 = table_probe_points(np.random.default_rng(4), 0.0)
    down = plane_axis_centre(plane, c1, c2, up=(0, 0, -1))
    assert down.T_tracker_table[2, 2] < 0
    with pytest.raises(DegenerateGeometryError, match="apart"):
        plane_axis_centre(plane, c1, c1)


def test_three_two_one_recovers_the_part_frame() -> None:
    T_meas_part = from_kuka(220.0, -40.0, 75.0, -120.0, 2.0, 1.0)
    rng = np.random.default_rng(5)
    primary = np.column_stack([rng.uniform(5, 80, (3, 2)), np.zeros(3)])
    secondary = np.array([[10.0, 0.0, -3.0], [60.0, 0.0, -5.0]])  # on the face y = 0
    tertiary = np.array([0.0, 25.0, -4.0])  # on the face x = 0
    T = three_two_one(apply(T_meas_part, primary), apply(T_meas_part, secondary), apply(T_meas_part, tertiary),
                      up=T_meas_part[:3, 2])
    assert np.allclose(T, T_meas_part, atol=1e-9)


@pytest.mark.parametrize("with_scale", [False, True])
def test_best_fit_transform_recovers_pose_and_scale(with_scale: bool) -> None:
    rng = np.random.default_rng(6)
    T = from_kuka(10.0, -500.0, 3000.0, 170.0, -30.0, 95.0)
    scale = 1.0002 if with_scale else 1.0
    src = rng.uniform(-500, 500, (30, 3))
    dst = scale * src @ T[:3, :3].T + T[:3, 3] + rng.normal(0, 0.01, (30, 3))
    fit = umeyama(src, dst) if with_scale else kabsch(src, dst)
    assert rotation_angle_deg(fit.T_target_source, T) < 0.002
    assert np.linalg.norm(fit.T_target_source[:3, 3] - T[:3, 3]) < 0.05
    assert fit.scale == pytest.approx(scale, abs=1.5e-5)  # noise-limited: about 4e-6 per sigma
    assert 0.01 < fit.rms < 0.03
    assert fit.residuals.shape == (30,)


def test_best_fit_never_returns_a_reflection() -> None:
    rng = np.random.default_rng(7)
    src = rng.normal(size=(10, 3))
    fit = best_fit_transform(src, src * [1, 1, -1])
    assert np.linalg.det(fit.T_target_source[:3, :3]) == pytest.approx(1.0)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        kabsch(np.outer(np.arange(5.0), [1, 2, 3]), np.outer(np.arange(5.0), [1, 2, 3]))
    with pytest.raises(DegenerateGeometryError, match="target points"):
        kabsch(src, src[:5])
