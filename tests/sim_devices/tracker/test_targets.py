"""Target sources."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.errors import ProtocolError
from protocol.transforms import make_transform
from sim_devices.tracker import FixedTarget


def test_fixed_target_returns_its_pose_at_any_time():
    T = make_transform(np.eye(3), [1.0, 2.0, 3.0])
    target = FixedTarget(T)
    assert np.array_equal(target.tmac_pose(0.0), T)
    assert np.array_equal(target.tmac_pose(1e6), T)


def test_no_target():
    assert FixedTarget(None).tmac_pose(1.0) is None


def test_rejects_a_non_transform():
    with pytest.raises(ProtocolError):
        FixedTarget(np.ones((4, 4)))
