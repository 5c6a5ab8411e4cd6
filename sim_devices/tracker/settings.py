"""The simulated tracker's `[sim.tracker]` settings: their schema, defaults, and the tracker they build.

The same table configures the tracker embedded in a simulated cell (`gateway up`) and the one
`gateway sim tracker` runs alone.
"""

from __future__ import annotations

from typing import Any

from protocol.profile import DEFAULT_PROFILE, TrackerProfile
from protocol.transforms import from_kuka
from runtime.clock import Clock
from runtime.errors import ConfigError
from runtime.transport.base import FrameTransport
from sim_devices.tracker.noise import NoiseModel
from sim_devices.tracker.slave import SimTracker
from sim_devices.tracker.targets import FixedTarget, TargetSource

#: [sim.tracker] settings and their defaults.
SIM_TRACKER_DEFAULTS: dict[str, Any] = {
    "rate_hz": 250.0,
    "seed": None,
    "noise": True,
    "target_position_mm": [1500.0, 1800.0, 700.0],
    "target_abc_deg": [30.0, -10.0, 170.0],
    "initial_job_id": 1,
}


def sim_tracker_settings(values: dict[str, Any]) -> dict[str, Any]:
    """[sim.tracker] merged over the defaults; unknown keys raise ConfigError."""
    unknown = set(values) - set(SIM_TRACKER_DEFAULTS)
    if unknown:
        raise ConfigError(f"unknown [sim.tracker] setting(s) {sorted(unknown)}; known: {sorted(SIM_TRACKER_DEFAULTS)}")
    return {**SIM_TRACKER_DEFAULTS, **values}


def sim_tracker_from_settings(transport: FrameTransport, clock: Clock, values: dict[str, Any],
                              target: TargetSource | None = None,
                              profile: TrackerProfile = DEFAULT_PROFILE) -> SimTracker:
    """A SimTracker (not started) set up by [sim.tracker] `values`; raises ConfigError on a bad value.

    `target` is what the tracker sees (e.g. a simulated world); None = the fixed target pose of
    the settings.
    """
    s = sim_tracker_settings(values)
    try:
        if target is None:
            target = FixedTarget(from_kuka(*s["target_position_mm"], *s["target_abc_deg"]))
        noise = NoiseModel(seed=s["seed"]) if s["noise"] else NoiseModel.off()
        return SimTracker(transport, clock, target, profile=profile, rate_hz=float(s["rate_hz"]), noise=noise,
                          initial_job_id=int(s["initial_job_id"]))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"bad [sim.tracker] setting: {exc}") from None
