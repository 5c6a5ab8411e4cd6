"""KUKA poses (X, Y, Z mm; A, B, C deg; R = Rz(A) Ry(B) Rx(C)) as a small value type."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.transforms import from_kuka, to_kuka


@dataclass(frozen=True)
class KukaPose:
    """A KUKA frame, e.g. a TCP pose in the robot base frame."""

    x: float
    y: float
    z: float
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0

    def as_tuple(self) -> tuple[float, float, float, float, float, float]:
        """(X, Y, Z, A, B, C)."""
        return (self.x, self.y, self.z, self.a, self.b, self.c)

    def to_matrix(self) -> NDArray[np.float64]:
        """The 4x4 transform of this frame."""
        return from_kuka(*self.as_tuple())

    @classmethod
    def from_matrix(cls, T: NDArray[np.float64]) -> KukaPose:
        """The KUKA frame of a 4x4 transform (B in [-90, 90] deg)."""
        return cls(*to_kuka(T))

    @property
    def position(self) -> NDArray[np.float64]:
        """(X, Y, Z) as an array."""
        return np.array([self.x, self.y, self.z])
