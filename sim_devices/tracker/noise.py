"""Measurement noise of the simulated AT960 (SPEC 7), documented, configurable and seedable.

The AT960's maximum permissible error for a coordinate is U = +-(15 um + 6 um/m * d), d the
distance. We read U as a coverage of k = 2 standard deviations and apply it to a *stationary*
measurement, the quantity the MPE is specified for:

* along the line of sight (distance) and across it (two transverse axes), a stationary result
  has sigma(d) = U(d) / k per axis;
* a single cyclic sample is noisier: sigma_cyclic = cyclic_factor * sigma (default 2), because the
  stationary result averages many samples;
* the orientation of a 6DoF target gets a random rotation vector with sigma = rotation U / k per
  axis (T-Mac, rotation U = 0.01 deg), again divided by cyclic_factor for stationary results.

The averaging is modelled as sigma_stationary(T) = sigma * sqrt(floor^2 + (1 - floor^2) *
T_ref / T) for an averaging time T (T_ref = 2 s, the standard mode), so standard mode gives
exactly U / k, precise (5 s) a little less and fast (0.5 s) a little more, and the floor stands
for what averaging cannot remove. ``NoiseModel.off()`` gives exact values for tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from protocol.rotation import rot_x, rot_y, rot_z
from protocol.stationary import STANDARD

#: Averaging time of the standard stationary mode, the reference of the MPE (s).
STANDARD_AVERAGING_S = STANDARD.duration_s


@dataclass
class NoiseModel:
    """Gaussian position and orientation noise derived from the MPE (see module docstring)."""

    #: MPE constant term (um) and distance term (um per m of distance).
    mpe_constant_um: float = 15.0
    mpe_per_m_um: float = 6.0
    #: Coverage factor: U = k * sigma.
    coverage_k: float = 2.0
    #: A single cyclic sample's sigma relative to a standard stationary result.
    cyclic_factor: float = 2.0
    #: Fraction of the stationary sigma that averaging cannot remove.
    floor: float = 0.7
    #: Orientation MPE of the 6DoF target (deg).
    rotation_mpe_deg: float = 0.01
    #: Seed of the random generator (None: fresh entropy).
    seed: int | None = None
    enabled: bool = True
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    @classmethod
    def off(cls) -> NoiseModel:
        """A model that adds nothing (exact simulated values)."""
        return cls(enabled=False)

    def sigma_mm(self, distance_mm: float) -> float:
        """Per-axis sigma (mm) of a standard stationary measurement at a distance."""
        u_um = self.mpe_constant_um + self.mpe_per_m_um * distance_mm / 1000.0
        return u_um / 1000.0 / self.coverage_k

    def averaging_gain(self, averaging_s: float | None) -> float:
        """Sigma multiplier for a stationary result averaged over `averaging_s` (None = cyclic)."""
        if averaging_s is None:
            return self.cyclic_factor
        ratio = STANDARD_AVERAGING_S / max(averaging_s, 1e-9)
        return math.sqrt(self.floor**2 + (1.0 - self.floor**2) * ratio)

    def perturb(self, T_tracker_tmac: NDArray[np.float64], averaging_s: float | None = None) -> NDArray[np.float64]:
        """A noisy copy of a pose: radial and transverse position noise, a small random rotation."""
        if not self.enabled:
            return T_tracker_tmac.copy()
        gain = self.averaging_gain(averaging_s)
        out = T_tracker_tmac.copy()
        p = out[:3, 3]
        d = float(np.linalg.norm(p))
        sigma = self.sigma_mm(d) * gain
        out[:3, 3] = p + self._rng.normal(0.0, sigma, 3)
        rot_sigma = math.radians(self.rotation_mpe_deg) / self.coverage_k * gain
        rx, ry, rz = self._rng.normal(0.0, rot_sigma, 3)
        out[:3, :3] = rot_z(rz) @ rot_y(ry) @ rot_x(rx) @ out[:3, :3]
        return out
