"""Robot-to-tracker registration from pose pairs (SPEC 6.1).

Model, per pose i: T_tracker_tmac_i = T_tracker_robot @ T_robot_tcp_i @ T_tcp_tmac, the
robot-world / hand-eye problem A X = Y B with Y = T_tracker_robot, X = T_tcp_tmac. The robot
reports T_robot_tcp (KUKA X, Y, Z, A, B, C with its configured tool), the tracker measures the
T-Mac pose T_tracker_tmac. Rotations are handled as matrices and rotation vectors only; Euler
angles are never averaged, so angle wraps (A near +-180 deg) do not matter.

Methods:

- ``kabsch``: positions only (T_tcp_tmac = identity): best rigid fit of TCP positions onto T-Mac
  positions.
- ``chordal``: rotation = chordal L2 mean of the per-pose rotations R_tracker_tmac R_robot_tcp^T
  (SVD projection of their sum onto SO(3)); translation from the centroids.
- ``joint``: weighted least squares over positions (sigma_position_mm) and rotations
  (sigma_rotation_deg), started from ``chordal``; T_tcp_tmac = identity.
- ``handeye``: estimates T_tcp_tmac too: closed form (null vector of the Kronecker system for
  the rotations, linear least squares for the translations), refined by Levenberg-Marquardt
  (scipy.optimize.least_squares) on the same weighted residuals as ``joint``.

Residuals per pose are the measured minus the predicted T-Mac pose: position (mm) and rotation
angle (deg). Parameter standard deviations come from the weighted Jacobian scaled by the
reduced chi-square of the fit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from gateway.metrology.alignment import kabsch
from gateway.metrology.errors import DegenerateGeometryError
from protocol.errors import InvalidRotationError
from protocol.transforms import check_transform, make_transform

Array = NDArray[np.float64]
Method = Literal["kabsch", "chordal", "joint", "handeye"]
METHODS: tuple[str, ...] = ("kabsch", "chordal", "joint", "handeye")

#: Default standard deviation of one position residual component (robot + tracker), mm.
SIGMA_POSITION_MM = 0.03
#: Default standard deviation of one rotation residual component (robot + T-Mac), deg.
SIGMA_ROTATION_DEG = 0.01
#: A pose whose residual exceeds this many robust sigmas (chi, 3 degrees of freedom) is flagged.
OUTLIER_SIGMAS = 4.5
#: Minimum number of pose pairs per method.
MIN_POSES = {"kabsch": 3, "chordal": 3, "joint": 3, "handeye": 4}


@dataclass(frozen=True, eq=False)
class RegistrationResult:
    """T_tracker_robot (and T_tcp_tmac for hand-eye) with per-pose residuals and uncertainty."""

    method: str
    T_tracker_robot: Array
    T_tcp_tmac: Array
    position_residuals_mm: Array  # (n, 3) measured minus predicted T-Mac position
    rotation_residuals_deg: Array  # (n, 3) rotation vector of R_pred^T R_meas, deg
    outliers: NDArray[np.bool_]
    #: Standard deviations: rotation (deg, about x, y, z) and translation (mm) of T_tracker_robot,
    #: then of T_tcp_tmac (NaN when not estimated).
    robot_rotation_std_deg: Array
    robot_translation_std_mm: Array
    tool_rotation_std_deg: Array
    tool_translation_std_mm: Array

    @property
    def n(self) -> int:
        """Number of pose pairs."""
        return int(self.position_residuals_mm.shape[0])

    @property
    def position_errors_mm(self) -> Array:
        """Per-pose position residual magnitudes, mm."""
        return np.linalg.norm(self.position_residuals_mm, axis=1)

    @property
    def rotation_errors_deg(self) -> Array:
        """Per-pose rotation residual angles, deg."""
        return np.linalg.norm(self.rotation_residuals_deg, axis=1)

    @property
    def position_rms_mm(self) -> float:
        """Rms of the per-pose position residual magnitudes, mm."""
        return float(np.sqrt(np.mean(self.position_errors_mm**2)))

    @property
    def rotation_rms_deg(self) -> float:
        """Rms of the per-pose rotation residual angles, deg."""
        return float(np.sqrt(np.mean(self.rotation_errors_deg**2)))

    @property
    def T_robot_tracker(self) -> Array:
        """Inverse of T_tracker_robot."""
        T = np.eye(4)
        R = self.T_tracker_robot[:3, :3]
        T[:3, :3] = R.T
        T[:3, 3] = -R.T @ self.T_tracker_robot[:3, 3]
        return T


def _stack(poses: Sequence[ArrayLike], name: str) -> Array:
    out = []
    for i, T in enumerate(poses):
        try:
            out.append(check_transform(T, 1e-5))
        except InvalidRotationError as exc:
            raise DegenerateGeometryError(f"{name} pose {i}: {exc}") from None
    return np.asarray(out, dtype=np.float64).reshape(-1, 4, 4)


def _project_so3(M: Array) -> Array:
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    return U @ D @ Vt


def _chordal(A: Array, B: Array) -> tuple[Array, Array]:
    """R_tracker_robot and t from the chordal rotation mean, tool = identity."""
    R = _project_so3(np.einsum("nij,nkj->ik", B[:, :3, :3], A[:, :3, :3]))
    t = np.mean(B[:, :3, 3] - A[:, :3, 3] @ R.T, axis=0)
    return R, t


def _handeye_closed_form(A: Array, B: Array) -> tuple[Array, Array, Array, Array]:
    """Closed-form R_Y, t_Y, R_X, t_X of B_i = Y A_i X (Kronecker null vector, then linear translations)."""
    n = A.shape[0]
    I3 = np.eye(3)
    M = np.zeros((9 * n, 18))
    for i in range(n):
        # vec(R_Y R_Ai) = (R_Ai^T kron I) vec(R_Y);  vec(R_Bi R_X^T) = (I kron R_Bi) vec(R_X^T)
        M[9 * i : 9 * i + 9, :9] = np.kron(A[i, :3, :3].T, I3)
        M[9 * i : 9 * i + 9, 9:] = -np.kron(I3, B[i, :3, :3])
    v = np.linalg.svd(M)[2][-1]
    RY = v[:9].reshape(3, 3, order="F")
    RXt = v[9:].reshape(3, 3, order="F")
    if np.linalg.det(RY) < 0:
        RY, RXt = -RY, -RXt
    RY, RX = _project_so3(RY), _project_so3(RXt).T
    # t_Bi = R_Y t_Ai + t_Y + R_Y R_Ai t_X
    C = np.zeros((3 * n, 6))
    d = np.zeros(3 * n)
    for i in range(n):
        C[3 * i : 3 * i + 3, :3] = I3
        C[3 * i : 3 * i + 3, 3:] = RY @ A[i, :3, :3]
        d[3 * i : 3 * i + 3] = B[i, :3, 3] - RY @ A[i, :3, 3]
    sol = np.linalg.lstsq(C, d, rcond=None)[0]
    return RY, sol[:3], RX, sol[3:]


class _Model:
    """Weighted residuals of the pose pairs for a parameter vector of local perturbations."""

    def __init__(self, A: Array, B: Array, RY0: Array, RX0: Array, sp: float, sr: float, positions_only: bool) -> None:
        self.A, self.B, self.RY0, self.RX0 = A, B, RY0, RX0
        self.sp, self.sr = sp, sr
        self.positions_only = positions_only

    def transforms(self, x: Array) -> tuple[Array, Array, Array, Array]:
        RY = Rotation.from_rotvec(x[0:3]).as_matrix() @ self.RY0
        tY = x[3:6]
        RX = self.RX0 @ Rotation.from_rotvec(x[6:9]).as_matrix() if x.size > 6 else self.RX0
        tX = x[9:12] if x.size > 6 else np.zeros(3)
        return RY, tY, RX, tX

    def raw(self, x: Array) -> tuple[Array, Array]:
        RY, tY, RX, tX = self.transforms(x)
        RA, tA = self.A[:, :3, :3], self.A[:, :3, 3]
        R_pred = np.einsum("ij,njk,kl->nil", RY, RA, RX)
        t_pred = (np.einsum("njk,k->nj", RA, tX) + tA) @ RY.T + tY
        dp = self.B[:, :3, 3] - t_pred
        dr = Rotation.from_matrix(np.einsum("nji,njk->nik", R_pred, self.B[:, :3, :3])).as_rotvec()
        return dp, dr.reshape(-1, 3)

    def __call__(self, x: Array) -> Array:
        dp, dr = self.raw(x)
        if self.positions_only:
            return (dp / self.sp).ravel()
        return np.concatenate([(dp / self.sp).ravel(), (dr / self.sr).ravel()])


def _numeric_jacobian(model: _Model, x: Array) -> Array:
    steps = np.where(np.arange(x.size) % 6 < 3, 1e-7, 1e-5)  # rad for rotations, mm for translations
    cols = []
    for k in range(x.size):
        e = np.zeros(x.size)
        e[k] = steps[k]
        cols.append((model(x + e) - model(x - e)) / (2 * steps[k]))
    return np.column_stack(cols)


def register_robot_tracker(
    robot_poses: Sequence[ArrayLike],
    tracker_poses: Sequence[ArrayLike],
    method: Method = "handeye",
    sigma_position_mm: float = SIGMA_POSITION_MM,
    sigma_rotation_deg: float = SIGMA_ROTATION_DEG,
) -> RegistrationResult:
    """Estimate T_tracker_robot (and for ``handeye`` T_tcp_tmac) from pose pairs.

    `robot_poses` are 4x4 T_robot_tcp (mm), `tracker_poses` 4x4 T_tracker_tmac (mm), pairwise.
    """
    if method not in METHODS:
        raise DegenerateGeometryError(f"unknown registration method {method!r}; use one of {', '.join(METHODS)}")
    A = _stack(robot_poses, "robot")
    B = _stack(tracker_poses, "tracker")
    if A.shape[0] != B.shape[0]:
        raise DegenerateGeometryError(f"registration: {A.shape[0]} robot poses but {B.shape[0]} tracker poses")
    if A.shape[0] < MIN_POSES[method]:
        raise DegenerateGeometryError(
            f"registration ({method}) needs at least {MIN_POSES[method]} pose pairs, got {A.shape[0]}"
        )
    sp, sr = float(sigma_position_mm), math.radians(sigma_rotation_deg)
    if method == "kabsch":
        fit = kabsch(A[:, :3, 3], B[:, :3, 3])
        RY, tY, RX, tX = fit.T_target_source[:3, :3], fit.T_target_source[:3, 3], np.eye(3), np.zeros(3)
    elif method in ("chordal", "joint"):
        RY, tY = _chordal(A, B)
        RX, tX = np.eye(3), np.zeros(3)
    else:
        RY, tY, RX, tX = _handeye_closed_form(A, B)
    estimate_tool = method == "handeye"
    model = _Model(A, B, RY, RX, sp, sr, positions_only=method == "kabsch")
    x = np.concatenate([np.zeros(3), tY] + ([np.zeros(3), tX] if estimate_tool else []))
    if method in ("joint", "handeye"):
        x = least_squares(model, x, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000).x
    RY, tY, RX, tX = model.transforms(x)
    T_tracker_robot, T_tcp_tmac = make_transform(_project_so3(RY), tY), make_transform(_project_so3(RX), tX)

    dp, dr = model.raw(x)
    # Uncertainty: the Jacobian of the weighted residuals; kabsch/chordal use the joint residuals
    # (positions only for kabsch) at their own solution.
    J = _numeric_jacobian(model, x)
    r = model(x)
    dof = r.size - x.size
    std = np.full(12, np.nan)
    if dof > 0:
        try:
            cov = np.linalg.inv(J.T @ J) * float(r @ r) / dof
            std[: x.size] = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        except np.linalg.LinAlgError:
            pass
    outliers = _flag_outliers(dp) | (_flag_outliers(dr) if method != "kabsch" else False)
    return RegistrationResult(
        method=method,
        T_tracker_robot=T_tracker_robot,
        T_tcp_tmac=T_tcp_tmac,
        position_residuals_mm=dp,
        rotation_residuals_deg=np.degrees(dr),
        outliers=outliers,
        robot_rotation_std_deg=np.degrees(std[0:3]),
        robot_translation_std_mm=std[3:6],
        tool_rotation_std_deg=np.degrees(std[6:9]),
        tool_translation_std_mm=std[9:12],
    )


def _flag_outliers(residuals: Array) -> NDArray[np.bool_]:
    """Poses whose residual norm exceeds OUTLIER_SIGMAS robust sigmas (median norm / 1.538 for chi-3)."""
    norms = np.linalg.norm(residuals, axis=1)
    sigma = float(np.median(norms)) / 1.538
    if sigma == 0.0:
        return np.zeros(norms.shape[0], dtype=bool)
    return norms > OUTLIER_SIGMAS * sigma


def poses_needed(
    result: RegistrationResult, max_translation_std_mm: float, max_rotation_std_deg: float | None = None
) -> int:
    """How many more poses (like the ones measured) bring every estimated std below the targets.

    Standard deviations shrink as 1/sqrt(n) for poses drawn like the existing ones. Returns 0 when
    the targets are already met.
    """
    if not max_translation_std_mm > 0 or (max_rotation_std_deg is not None and not max_rotation_std_deg > 0):
        raise DegenerateGeometryError("target standard deviations must be positive")
    ratios = [np.nanmax(np.concatenate([result.robot_translation_std_mm, result.tool_translation_std_mm]))
              / max_translation_std_mm]
    if max_rotation_std_deg is not None:
        ratios.append(np.nanmax(np.concatenate([result.robot_rotation_std_deg, result.tool_rotation_std_deg]))
                      / max_rotation_std_deg)
    factor = max(float(r) for r in ratios)
    if not math.isfinite(factor):
        raise DegenerateGeometryError("registration has no uncertainty estimate; measure more poses first")
    total = math.ceil(result.n * factor * factor)
    return max(0, total - result.n)
