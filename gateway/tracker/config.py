"""Configuration of one tracker link (gateway side)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from runtime.errors import ConfigError
from runtime.transport.keys import PdoKeys, tracker_pdo_keys

#: Default cell-time timeout (s) of every waiting state of the master machine.
DEFAULT_STATE_TIMEOUTS: dict[str, float] = {
    "waiting_init": 5.0,   # bus up, slave must report Status 0x01
    "requested": 1.0,      # request written, slave must echo the JobID
    "started": 1.0,        # slave in START, must go PROCESSING
    "processing": 30.0,    # fallback when the command has no entry in processing_timeouts
    "releasing": 1.0,      # control 0 written, slave must return to INITIALIZED
    "aborting": 1.0,       # abort written, slave must return to INITIALIZED
}

#: Default cell-time timeout (s) of `processing` per command (its duration + margin).
DEFAULT_PROCESSING_TIMEOUTS: dict[str, float] = {
    "GO_TO_POSITION": 20.0,
    "STATIONARY_MEASUREMENT": 10.0,  # precise mode takes 5 s
    "SET_TARGET": 2.0,
    "SHUTDOWN": 5.0,
}


@dataclass(frozen=True)
class TrackerLinkConfig:
    """Where the tracker's frames travel and how long the master waits for each step."""

    #: Key prefix of the cell on the plant bus; keys are {prefix}/tracker/{id}/pdo/in|out.
    key_prefix: str = "cell"
    #: Tracker id in the key.
    tracker_id: str = "1"
    #: The link is offline when no frame arrived for this long (cell s).
    offline_timeout_s: float = 1.0
    #: How long a command waits for the master to be idle (link up, slave initialized) (cell s).
    ready_timeout_s: float = 5.0
    #: Timeout of each waiting state of the master machine (cell s); see DEFAULT_STATE_TIMEOUTS.
    state_timeouts: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_STATE_TIMEOUTS))
    #: Timeout of `processing` per command name (cell s).
    processing_timeouts: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_PROCESSING_TIMEOUTS))
    #: Tracker profile TOML (None: the shipped AT960 profile).
    profile_path: str | None = None

    def __post_init__(self) -> None:
        tracker_pdo_keys(self.key_prefix, self.tracker_id)  # raises ConfigError on a bad key
        for name, value in (("offline_timeout_s", self.offline_timeout_s), ("ready_timeout_s", self.ready_timeout_s),
                            *self.state_timeouts.items(), *self.processing_timeouts.items()):
            if not isinstance(value, (int, float)) or not value > 0:
                raise ConfigError(f"tracker timeout {name} must be a positive number of seconds, got {value!r}")
        unknown = set(self.state_timeouts) - set(DEFAULT_STATE_TIMEOUTS)
        if unknown:
            raise ConfigError(f"unknown tracker state timeout(s) {sorted(unknown)}; "
                              f"known: {sorted(DEFAULT_STATE_TIMEOUTS)}")

    @property
    def keys(self) -> PdoKeys:
        """The derived key expressions."""
        return tracker_pdo_keys(self.key_prefix, self.tracker_id)

    def state_timeout(self, state: str, command: str | None = None) -> float | None:
        """Cell-time timeout of a master state (per command for `processing`); None = no timeout."""
        if state == "processing" and command in self.processing_timeouts:
            return float(self.processing_timeouts[command])
        value = self.state_timeouts.get(state, DEFAULT_STATE_TIMEOUTS.get(state))
        return None if value is None else float(value)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> TrackerLinkConfig:
        """Build from a parsed TOML table; unknown keys raise ConfigError."""
        known = {f.name for f in fields(cls)}
        extra = set(data) - known
        if extra:
            raise ConfigError(f"unknown tracker link setting(s) {sorted(extra)}; known: {sorted(known)}")
        kwargs = dict(data)
        if "tracker_id" in kwargs:
            kwargs["tracker_id"] = str(kwargs["tracker_id"])
        for key, defaults in (("state_timeouts", DEFAULT_STATE_TIMEOUTS),
                              ("processing_timeouts", DEFAULT_PROCESSING_TIMEOUTS)):
            if key in kwargs:
                if not isinstance(kwargs[key], Mapping):
                    raise ConfigError(f"tracker {key} must be a table of name = seconds")
                kwargs[key] = {**defaults, **kwargs[key]}
        return cls(**kwargs)
