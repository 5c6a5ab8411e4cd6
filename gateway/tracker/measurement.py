"""A tracker measurement stamped with the cell time at which the gateway received it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from protocol.tracker_frames import TrackerMeasurement

#: `source` of a live sample of the cyclic stream.
CYCLIC = "cyclic"
#: `source` of a stationary result held in the cyclic fields while the slave is Completed.
STATIONARY = "stationary"


@dataclass(frozen=True, slots=True)
class TimedMeasurement(TrackerMeasurement):
    """A TrackerMeasurement (it is one, field for field) plus `cell_time` and `source`.

    ``cell_time`` is the gateway's cell time (s) when the frame was decoded; ``source`` is
    ``"cyclic"`` for a live sample and ``"stationary"`` for a held stationary result.
    """

    cell_time: float = 0.0
    source: str = CYCLIC
    #: The 88 wire bytes the measurement was decoded from (kept with every recorded point).
    raw: bytes | None = None

    @classmethod
    def stamp(cls, m: TrackerMeasurement, cell_time: float, source: str = CYCLIC,
              raw: bytes | None = None) -> TimedMeasurement:
        """Wrap a converted measurement."""
        raw = raw if raw is not None else getattr(m, "raw", None)
        return cls(m.position_mm, m.rotation, m.quaternion, m.status, m.timestamp, m.valid, cell_time, source, raw)

    @property
    def measurement(self) -> TrackerMeasurement:
        """The plain protocol measurement."""
        return TrackerMeasurement(self.position_mm, self.rotation, self.quaternion, self.status, self.timestamp,
                                  self.valid)

    def as_json(self) -> dict[str, Any]:
        """JSON view: position_mm, rotation, quaternion, status, valid, timestamp, cell_time, source."""
        return {
            "position_mm": list(self.position_mm),
            "rotation": [list(r) for r in self.rotation] if self.rotation else None,
            "quaternion": list(self.quaternion),
            "status": self.status,
            "valid": self.valid,
            "timestamp": self.timestamp,
            "cell_time": self.cell_time,
            "source": self.source,
        }
