"""Simulated Leica AT960 with RTFP-EC process data: the slave side of the tracker link.

Meets the gateway only on the wire: a `runtime.transport.FrameTransport` (virtual or Zenoh).
"""

from sim_devices.tracker.faults import TrackerFaults
from sim_devices.tracker.jobs import JobTiming
from sim_devices.tracker.noise import NoiseModel
from sim_devices.tracker.slave import SIM_TRACKER_TABLE, SimTracker
from sim_devices.tracker.targets import FixedTarget, TargetSource

__all__ = [
    "SIM_TRACKER_TABLE",
    "FixedTarget",
    "JobTiming",
    "NoiseModel",
    "SimTracker",
    "TargetSource",
    "TrackerFaults",
]
