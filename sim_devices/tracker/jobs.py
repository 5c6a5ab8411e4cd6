"""Semantics of the simulated tracker's commands: argument checks, durations, beam geometry.

Stationary durations are the mode table of protocol/stationary.py (source 3.2.2). A
go-to slews both axes at `slew_speed_rad_s` (AT960: 180 deg/s) and then settles; with "find
target" the tracker searches a cone of `search_half_angle_rad` around the commanded direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.errors import CellError
from protocol.profile import TrackerProfile
from protocol.spherical import AngleConvention, cartesian_to_spherical, spherical_to_cartesian


@dataclass(frozen=True)
class JobTiming:
    """Tunable times of the simulated device (cell seconds / rad per s)."""

    #: Time from bus start (all-zero frames) to Status 0x01 / JobID 0x01.
    boot_s: float = 0.05
    #: Beam slew speed of both axes (rad/s) and settling time after a slew (s).
    slew_speed_rad_s: float = math.pi
    settle_s: float = 0.1
    #: Set-target and shutdown durations (s).
    set_target_s: float = 0.2
    shutdown_s: float = 0.5
    #: How long the tracker still publishes after a completed shutdown (s).
    shutdown_linger_s: float = 0.1
    #: Half angle of the search cone of "find nearest target" (rad).
    search_half_angle_rad: float = 0.1
    #: Lateral beam-to-reflector offset (mm) within which the beam locks without a search.
    lock_radius_mm: float = 5.0
    #: Largest go-to distance accepted (m).
    max_distance_m: float = 160.0
    #: Multiplies the stationary durations (0: the result comes on the next cycle, for the cycle
    #: benchmark's zero-measurement-time run); the noise still averages over the nominal duration.
    stationary_time_scale: float = 1.0


class JobFailed(CellError):
    """A command ends in ERROR with this profile error code."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


def error_code(profile: TrackerProfile, name: str) -> int:
    """The numeric code of a named profile error."""
    return int(profile.TrackerError[name])


def validate_go_to(
    profile: TrackerProfile, timing: JobTiming, args: dict[str, float | int]
) -> tuple[float, float, float, bool]:
    """Check go-to arguments; raises JobFailed(INVALID_ARGUMENTS) for any bad one."""
    hz, v, dist, find = (args["hz_rad"], args["v_rad"], args["distance_m"], args["find_target"])
    bad = not all(math.isfinite(float(x)) for x in (hz, v, dist)) or find not in (0, 1)
    bad = bad or not 0.0 < float(dist) <= timing.max_distance_m
    if profile.angle_convention is AngleConvention.ELEVATION:
        bad = bad or not -math.pi / 2 <= float(v) <= math.pi / 2
    elif profile.angle_convention is not AngleConvention.THESIS:
        bad = bad or not 0.0 <= float(v) <= math.pi
    if bad:
        raise JobFailed(error_code(profile, "INVALID_ARGUMENTS"))
    return float(hz), float(v), float(dist), bool(find)


def angle_between(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Angle between two 3-vectors (rad)."""
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0.0 or nb == 0.0:
        return math.pi
    return math.acos(max(-1.0, min(1.0, float(a @ b) / (na * nb))))


def slew_time(timing: JobTiming, from_hz: float, from_v: float, to_hz: float, to_v: float) -> float:
    """Seconds a go-to takes: the slower axis at slew speed (Hz the short way round) + settling."""
    d_hz = abs((to_hz - from_hz + math.pi) % (2 * math.pi) - math.pi)
    return max(d_hz, abs(to_v - from_v)) / timing.slew_speed_rad_s + timing.settle_s


def beam_unit(profile: TrackerProfile, hz: float, v: float) -> NDArray[np.float64]:
    """Unit vector of the beam direction for angles in the profile convention."""
    return np.array(spherical_to_cartesian(hz, v, 1.0, profile.angle_convention))


def angles_of(profile: TrackerProfile, point_mm: NDArray[np.float64]) -> tuple[float, float, float]:
    """(Hz rad, V rad, distance mm) of a point in the profile convention."""
    return cartesian_to_spherical(float(point_mm[0]), float(point_mm[1]), float(point_mm[2]), profile.angle_convention)
