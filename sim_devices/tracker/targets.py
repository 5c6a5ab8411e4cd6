"""Where the simulated tracker's target is: the target source protocol and a fixed pose."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocol.transforms import check_transform


class TargetSource(Protocol):
    """Anything that tells the simulated tracker where its 6DoF target is at a cell time.

    ``tmac_pose(cell_time)`` returns T_tracker_tmac (4x4, millimetres) or None when the beam is
    blocked or there is no target. The simulated world of a later issue supplies its own object.
    """

    def tmac_pose(self, cell_time: float) -> NDArray[np.float64] | None:
        """T_tracker_tmac in mm at `cell_time`, or None (beam blocked / no target)."""
        ...


class FixedTarget:
    """A target that never moves (or none at all with ``FixedTarget(None)``)."""

    def __init__(self, T_tracker_tmac: ArrayLike | None) -> None:
        self.T_tracker_tmac = None if T_tracker_tmac is None else check_transform(T_tracker_tmac).copy()

    def tmac_pose(self, cell_time: float) -> NDArray[np.float64] | None:
        """The fixed pose, whatever the time."""
        return self.T_tracker_tmac
