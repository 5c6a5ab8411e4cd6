"""One log line per kind and interval: a flood of refusals writes a count, not a line each.

The first occurrence of a key in an interval is logged at once; later ones in the same interval
are only counted, and the next line logged for that key (after the interval) says how many were
left out ("... 1234 more in the last 10 s"). Time is the cell clock's (`now`), never the wall
clock's.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gateway.plc.events import EventLog


@dataclass
class _Window:
    started: float
    suppressed: int = 0


class RateLimitedLog:
    """A logger wrapper that logs each key at most once per `interval_s`."""

    #: Keys remembered at most (oldest forgotten first): a flood of distinct keys cannot grow memory.
    max_keys = 256

    def __init__(self, logger: logging.Logger, now: Callable[[], float], interval_s: float = 10.0) -> None:
        self.logger = logger
        self.now = now
        self.interval_s = interval_s
        self._windows: dict[Hashable, _Window] = {}

    def log(self, key: Hashable, level: int, message: str) -> bool:
        """Log `message` unless `key` was logged less than `interval_s` ago; True when logged."""
        now = float(self.now())
        window = self._windows.get(key)
        if window is not None and now - window.started < self.interval_s:
            window.suppressed += 1
            return False
        if window is not None and window.suppressed:
            message = f"{message} ({window.suppressed} more in the last {now - window.started:.0f} s)"
        if window is None and len(self._windows) >= self.max_keys:
            self._windows.pop(next(iter(self._windows)))
        self._windows[key] = _Window(now)
        self.logger.log(level, "%s", message)
        return True

    def suppressed(self, key: Hashable) -> int:
        """Occurrences of `key` left out of the log since its last line."""
        window = self._windows.get(key)
        return 0 if window is None else window.suppressed


class RateLimitedEvents:
    """Every event recorded in the event log; its log line at most once per kind and interval."""

    def __init__(self, events: EventLog, logger: logging.Logger, interval_s: float = 10.0) -> None:
        self.events = events
        self.log = RateLimitedLog(logger, events.now, interval_s)

    def record(self, kind: str, message: str, level: int = logging.WARNING, **fields: Any) -> None:
        """Record an event (never logged by the event log itself); log "kind: message fields" rate-limited."""
        self.events.record(kind, message, level=level, log=False, **fields)
        self.log.log(kind, level, f"{kind}: {message} {fields or ''}".rstrip())
