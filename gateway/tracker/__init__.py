"""Gateway side of the laser-tracker link: cyclic consumer, command master, client API."""

from gateway.tracker.client import TrackerClient, master_transport, open_tracker_client
from gateway.tracker.config import TrackerLinkConfig
from gateway.tracker.errors import FailureReason, TrackerCommandError
from gateway.tracker.measurement import TimedMeasurement

__all__ = [
    "FailureReason",
    "TimedMeasurement",
    "TrackerClient",
    "TrackerCommandError",
    "TrackerLinkConfig",
    "master_transport",
    "open_tracker_client",
]
