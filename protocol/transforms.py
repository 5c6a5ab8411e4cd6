"""Homogeneous 4x4 transforms named by the frames they map (SPEC 3).

``T_a_b`` maps coordinates expressed in frame ``b`` into frame ``a``: ``p_a = T_a_b @ p_b``,
so ``T_a_c = compose(T_a_b, T_b_c)`` reads left to right. Lengths are millimetres unless a
caller says otherwise.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocol.errors import InvalidRotationError
from protocol.rotation import check_rotation, kuka_abc_to_matrix, matrix_to_kuka_abc

Transform = NDArray[np.float64]


def make_transform(R: ArrayLike, t: ArrayLike) -> Transform:
    """A 4x4 transform from a rotation matrix and a translation vector."""
    T = np.eye(4)
    T[:3, :3] = check_rotation(R)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def check_transform(T: ArrayLike, tolerance: float = 1e-6) -> Transform:
    """Return T as an array if it is a rigid 4x4 transform, else raise InvalidRotationError."""
    Ta = np.asarray(T, dtype=np.float64)
    if Ta.shape != (4, 4):
        raise InvalidRotationError(f"a transform is 4x4, got shape {Ta.shape}")
    if np.max(np.abs(Ta[3] - [0.0, 0.0, 0.0, 1.0])) > tolerance:
        raise InvalidRotationError("last row of a transform must be 0 0 0 1")
    check_rotation(Ta[:3, :3], tolerance)
    return Ta


def compose(*transforms: ArrayLike) -> Transform:
    """Product of transforms left to right: compose(T_a_b, T_b_c) is T_a_c."""
    out = np.eye(4)
    for T in transforms:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def invert(T_a_b: ArrayLike) -> Transform:
    """T_b_a from T_a_b, using R^T instead of a general matrix inverse."""
    T = np.asarray(T_a_b, dtype=np.float64)
    out = np.eye(4)
    Rt = T[:3, :3].T
    out[:3, :3] = Rt
    out[:3, 3] = -Rt @ T[:3, 3]
    return out


def apply(T_a_b: ArrayLike, points_b: ArrayLike) -> NDArray[np.float64]:
    """Map a point (3,) or points (n, 3) from frame b into frame a."""
    T = np.asarray(T_a_b, dtype=np.float64)
    p = np.asarray(points_b, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def rotate(T_a_b: ArrayLike, vectors_b: ArrayLike) -> NDArray[np.float64]:
    """Map a direction (3,) or directions (n, 3) from frame b into frame a (no translation)."""
    T = np.asarray(T_a_b, dtype=np.float64)
    return np.asarray(vectors_b, dtype=np.float64) @ T[:3, :3].T


def from_kuka(x: float, y: float, z: float, a_deg: float, b_deg: float, c_deg: float) -> Transform:
    """Transform of a KUKA frame (X, Y, Z mm; A, B, C deg; R = Rz(A) Ry(B) Rx(C))."""
    return make_transform(kuka_abc_to_matrix(a_deg, b_deg, c_deg), (x, y, z))


def to_kuka(T: ArrayLike) -> tuple[float, float, float, float, float, float]:
    """KUKA (X, Y, Z, A, B, C) of a transform, B in [-90, 90] deg."""
    Ta = check_transform(T)
    a, b, c = matrix_to_kuka_abc(Ta[:3, :3])
    return float(Ta[0, 3]), float(Ta[1, 3]), float(Ta[2, 3]), a, b, c


def rotation_angle_deg(R_a: ArrayLike, R_b: ArrayLike | None = None) -> float:
    """Angle in degrees of the rotation R_a (or of R_a^T R_b when R_b is given)."""
    Ra = np.asarray(R_a, dtype=np.float64)[:3, :3]
    R = Ra if R_b is None else Ra.T @ np.asarray(R_b, dtype=np.float64)[:3, :3]
    cos_angle = (np.trace(R) - 1.0) / 2.0
    # arccos is ill-conditioned near 0; use the skew part for small angles.
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return float(np.degrees(np.arctan2(np.linalg.norm(skew), cos_angle)))
