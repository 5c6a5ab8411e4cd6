"""The stationary-measurement mode table: golden numbers and durations, lookups, unknown modes."""

from __future__ import annotations

import pytest

from protocol.errors import ProtocolError
from protocol.stationary import (
    MODE_NAMES,
    MODES_TEXT,
    STATIONARY_MODES,
    StationaryMode,
    StationaryModeError,
    stationary_mode,
)


def test_golden_table():
    assert STATIONARY_MODES == (StationaryMode("standard", 0, 2.0), StationaryMode("fast", 1, 0.5),
                                StationaryMode("precise", 2, 5.0))
    assert MODE_NAMES == ("standard", "fast", "precise")
    assert MODES_TEXT == "0 standard (2 s), 1 fast (0.5 s), 2 precise (5 s)"


@pytest.mark.parametrize(("mode", "number", "seconds"), [
    ("standard", 0, 2.0), ("fast", 1, 0.5), ("precise", 2, 5.0), ("PRECISE", 2, 5.0), (0, 0, 2.0), (1, 1, 0.5),
    (2, 2, 5.0),
])
def test_lookup_by_name_or_number(mode, number, seconds):
    found = stationary_mode(mode)
    assert (found.number, found.duration_s) == (number, seconds)
    assert stationary_mode(found.number) is found and stationary_mode(found.name) is found


@pytest.mark.parametrize("mode", ["slow", "", "1", 3, -1, True, 1.0, None])
def test_unknown_modes_raise_protocol_error(mode):
    with pytest.raises(StationaryModeError, match=r"unknown stationary mode .*; use 0 standard \(2 s\)") as info:
        stationary_mode(mode)
    assert isinstance(info.value, ProtocolError)
