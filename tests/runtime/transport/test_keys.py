"""Key expressions of the tracker link."""

from __future__ import annotations

import pytest

from runtime.errors import ConfigError
from runtime.transport import tracker_pdo_keys


def test_keys_are_derived_from_prefix_and_id():
    keys = tracker_pdo_keys("plant/cell7", 2)
    assert keys.pdo_in == "plant/cell7/tracker/2/pdo/in"
    assert keys.pdo_out == "plant/cell7/tracker/2/pdo/out"
    assert keys.master() == (keys.pdo_out, keys.pdo_in)
    assert keys.slave() == (keys.pdo_in, keys.pdo_out)


def test_slashes_at_the_ends_are_trimmed():
    assert tracker_pdo_keys("/cell/", "at960").pdo_in == "cell/tracker/at960/pdo/in"


@pytest.mark.parametrize(("prefix", "tracker_id"), [("", "1"), ("cell/*", "1"), ("cell", "a b"), ("c//d", "1"),
                                                    ("cell", "**"), ("cell", "$x"), ("cell", "")])
def test_bad_parts_are_refused(prefix, tracker_id):
    with pytest.raises(ConfigError, match="Zenoh key"):
        tracker_pdo_keys(prefix, tracker_id)
