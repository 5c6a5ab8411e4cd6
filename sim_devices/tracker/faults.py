"""Faults the simulated tracker can be told to show (SPEC 7): lost beam, silence, errors, power."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class TrackerFaults:
    """Switches read by the simulated tracker every bus cycle.

    Tests and the demo set them through `SimTracker`'s methods (``lose_beam``, ``silence``,
    ``fail_next_command``, ``power_off``); they are plain data so a test can also read them back.
    """

    #: The beam is interrupted: cyclic samples have the valid bit off, measurements fail.
    beam_lost: bool = False
    #: Cell time until which no frame is published (None = not silent; inf = until resumed).
    silent_until: float | None = None
    #: Profile error code that the next command ends with (None = no injected error).
    next_error: int | None = None

    def silent(self, now: float) -> bool:
        """True when the link is silenced at cell time `now`."""
        if self.silent_until is None:
            return False
        if now >= self.silent_until:
            self.silent_until = None
            return False
        return True
