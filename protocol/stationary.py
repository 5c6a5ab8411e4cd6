"""The tracker's stationary-measurement modes (source 3.2.2): Argument1 of STATIONARY_MEASUREMENT.

    0 standard  averages 2 s
    1 fast      averages 0.5 s
    2 precise   averages 5 s

The gateway's tracker client turns a mode name into its number with this table, the simulated
tracker turns the number back into an averaging time, and the PLC register map documents
`StationaryMode` from it.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.errors import ProtocolError


class StationaryModeError(ProtocolError):
    """A stationary-measurement mode is neither a known name nor a known number."""


@dataclass(frozen=True)
class StationaryMode:
    """One stationary-measurement mode."""

    name: str
    number: int  #: Argument1 of the STATIONARY_MEASUREMENT request
    duration_s: float  #: how long the tracker averages the target position

    def describe(self) -> str:
        """E.g. '1 fast (0.5 s)'."""
        return f"{self.number} {self.name} ({self.duration_s:g} s)"


STANDARD = StationaryMode("standard", 0, 2.0)
FAST = StationaryMode("fast", 1, 0.5)
PRECISE = StationaryMode("precise", 2, 5.0)
#: Every mode, by number.
STATIONARY_MODES: tuple[StationaryMode, ...] = (STANDARD, FAST, PRECISE)
#: Mode names, in the order of their numbers.
MODE_NAMES: tuple[str, ...] = tuple(m.name for m in STATIONARY_MODES)
#: 'mode 0 standard (2 s), 1 fast (0.5 s), 2 precise (5 s)' without the 'mode'.
MODES_TEXT = ", ".join(m.describe() for m in STATIONARY_MODES)


def stationary_mode(mode: str | int) -> StationaryMode:
    """The mode of a name (any case) or an Argument1 number; StationaryModeError when unknown."""
    if isinstance(mode, str):
        for m in STATIONARY_MODES:
            if m.name == mode.lower():
                return m
    elif isinstance(mode, int) and not isinstance(mode, bool):
        for m in STATIONARY_MODES:
            if m.number == mode:
                return m
    raise StationaryModeError(f"unknown stationary mode {mode!r}; use {MODES_TEXT}")
