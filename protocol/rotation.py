"""Rotations: quaternions (scalar first) and KUKA A, B, C angles <-> rotation matrices (SPEC 5).

The quaternion -> matrix route is the direct formula on the normalized quaternion
(`unit_quaternion_rows`, the one copy of it: the single-frame, the batch and the tracker-frame
paths all use it); the source's route through axis-angle divides by sin(theta/2), which is 0 at
zero rotation.

KUKA angles: R = Rz(A) @ Ry(B) @ Rx(C), degrees. Away from B = +-90 deg every matrix has two
angle triples, (A, B, C) and (A + 180, 180 - B, C + 180); at the poles only A - C (B = +90) or
A + C (B = -90) is defined, and we report C = 0.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocol.errors import InvalidQuaternionError, InvalidRotationError

#: Default tolerance on | |q| - 1 | before a quaternion is refused.
QUATERNION_NORM_TOLERANCE = 1e-6
#: |cos B| below this is treated as gimbal lock (B = +-90 deg).
GIMBAL_LOCK_EPSILON = 1e-9

Matrix3 = NDArray[np.float64]
#: A quaternion component: one float, or an array of them (one per quaternion of a batch).
Component = TypeVar("Component", float, NDArray[np.float64])


def quaternion_norm_ok(q: ArrayLike, tolerance: float = QUATERNION_NORM_TOLERANCE) -> bool:
    """True when q is finite and its norm is within `tolerance` of 1."""
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape != (4,) or not np.all(np.isfinite(qa)):
        return False
    return abs(math.sqrt(float(qa @ qa)) - 1.0) <= tolerance


def quaternion_to_matrix(
    q: ArrayLike, tolerance: float = QUATERNION_NORM_TOLERANCE
) -> Matrix3:
    """Rotation matrix of a scalar-first quaternion (w, x, y, z); refuses non-unit input."""
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape != (4,):
        raise InvalidQuaternionError(f"a quaternion has 4 components, got shape {qa.shape}")
    if not np.all(np.isfinite(qa)):
        raise InvalidQuaternionError("quaternion has non-finite components")
    norm = math.sqrt(float(qa @ qa))
    if abs(norm - 1.0) > tolerance:
        raise InvalidQuaternionError(f"quaternion norm {norm:.9g} differs from 1 by more than {tolerance:g}")
    w, x, y, z = (float(c) for c in qa / norm)
    return np.array(unit_quaternion_rows(w, x, y, z))


def unit_quaternion_rows(
    w: Component, x: Component, y: Component, z: Component
) -> tuple[tuple[Component, Component, Component], ...]:
    """The rows of the rotation matrix of a unit quaternion (w, x, y, z): the direct formula.

    Works on floats (one quaternion) and on arrays (a batch); the caller normalizes.
    """
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quaternions_to_matrices(q: ArrayLike) -> NDArray[np.float64]:
    """Vectorized direct formula for an (n, 4) array of quaternions (normalized first).

    Rows with a zero or non-finite norm give NaN matrices; check norms separately.
    """
    qa = np.asarray(q, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        qn = qa / np.linalg.norm(qa, axis=-1, keepdims=True)
    out = np.empty((*qa.shape[:-1], 3, 3))
    for i, row in enumerate(unit_quaternion_rows(qn[..., 0], qn[..., 1], qn[..., 2], qn[..., 3])):
        for j, value in enumerate(row):
            out[..., i, j] = value
    return out


def check_rotation(R: ArrayLike, tolerance: float = 1e-6) -> Matrix3:
    """Return R as an array if it is a proper rotation, else raise InvalidRotationError."""
    Ra = np.asarray(R, dtype=np.float64)
    if Ra.shape != (3, 3) or not np.all(np.isfinite(Ra)):
        raise InvalidRotationError(f"a rotation is a finite 3x3 matrix, got shape {Ra.shape}")
    if np.max(np.abs(Ra.T @ Ra - np.eye(3))) > tolerance or np.linalg.det(Ra) < 0:
        raise InvalidRotationError("matrix is not orthonormal with determinant +1")
    return Ra


def matrix_to_quaternion(R: ArrayLike) -> NDArray[np.float64]:
    """Scalar-first unit quaternion of a rotation matrix (Shepperd's method), with w >= 0."""
    m = check_rotation(R)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return -qa if qa[0] < 0 else qa


def rot_x(angle_rad: float) -> Matrix3:
    """Rotation about x by an angle in radians."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> Matrix3:
    """Rotation about y by an angle in radians."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> Matrix3:
    """Rotation about z by an angle in radians."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def kuka_abc_to_matrix(a_deg: float, b_deg: float, c_deg: float) -> Matrix3:
    """R = Rz(A) @ Ry(B) @ Rx(C) for KUKA angles in degrees."""
    return rot_z(math.radians(a_deg)) @ rot_y(math.radians(b_deg)) @ rot_x(math.radians(c_deg))


def wrap_deg(angle: float) -> float:
    """Wrap an angle to (-180, 180]."""
    wrapped = math.fmod(angle + 180.0, 360.0)
    if wrapped <= 0.0:
        wrapped += 360.0
    return wrapped - 180.0


def matrix_to_kuka_abc_solutions(R: ArrayLike) -> list[tuple[float, float, float]]:
    """All KUKA (A, B, C) triples in degrees, wrapped to (-180, 180], for a rotation matrix.

    Two solutions away from gimbal lock, one (with C = 0) at B = +-90 deg.
    """
    m = check_rotation(R)
    sin_b = -m[2, 0]
    cos_b = math.hypot(m[0, 0], m[1, 0])
    if cos_b < GIMBAL_LOCK_EPSILON:
        # B = +90: R = Rz(A - C) Ry(90); B = -90: R = Rz(A + C) Ry(-90). Choose C = 0.
        if sin_b > 0:
            a = math.atan2(m[1, 2], m[0, 2])  # R[0:2, 2] = (cos(A-C), sin(A-C))
            return [(wrap_deg(math.degrees(a)), 90.0, 0.0)]
        a = math.atan2(-m[1, 2], -m[0, 2])  # R[0:2, 2] = -(cos(A+C), sin(A+C))
        return [(wrap_deg(math.degrees(a)), -90.0, 0.0)]
    a1 = math.atan2(m[1, 0], m[0, 0])
    b1 = math.atan2(sin_b, cos_b)
    c1 = math.atan2(m[2, 1], m[2, 2])
    first = (math.degrees(a1), math.degrees(b1), math.degrees(c1))
    second = (first[0] + 180.0, 180.0 - first[1], first[2] + 180.0)
    return [tuple(wrap_deg(v) for v in sol) for sol in (first, second)]  # type: ignore[misc]


def matrix_to_kuka_abc(R: ArrayLike) -> tuple[float, float, float]:
    """The KUKA (A, B, C) triple with B in [-90, 90] degrees for a rotation matrix."""
    return matrix_to_kuka_abc_solutions(R)[0]
