"""Actions 1-4: the laser tracker commands of the source, run through the tracker API.

They are written against the interface of `gateway.tracker.client.TrackerClient` (described by
the `TrackerApi` protocol below); the composition root passes the client and the tracker's
command error type, so this module does not import the tracker package.
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any, Protocol

from gateway.plc.actions import ActionFailed, ActionResult, LatchedArguments, ProgressReporter
from gateway.plc.register_map import ActionNumber, ErrorID


class TrackerApi(Protocol):
    """What the PLC actions need from the tracker client."""

    @property
    def online(self) -> bool:
        """True while process-data frames arrive."""
        ...

    async def go_to(self, hz_rad: float, v_rad: float, distance_m: float, find_target: bool) -> Any:
        """Laser go-to position."""
        ...

    async def stationary(self, mode: Any) -> Any:
        """Stationary measurement; returns a protocol.tracker_frames.TrackerMeasurement."""
        ...

    async def set_target(self, target_id: int) -> Any:
        """Preselect a target."""
        ...

    async def shutdown(self) -> Any:
        """Shut the tracker down."""
        ...

    async def abort(self) -> Any:
        """Abort the running command."""
        ...


#: TrackerCommandError.reason values (gateway.tracker.errors.FailureReason) with their own ErrorID;
#: every other reason (tracker error, timeout, busy, aborted, ...) is ErrorID 201.
REASON_ERROR_IDS: dict[str, ErrorID] = {
    "link offline": ErrorID.TRACKER_OFFLINE,
    "slave not initialized": ErrorID.TRACKER_OFFLINE,
    "invalid measurement": ErrorID.MEASUREMENT_INVALID,
}


class _TrackerAction:
    number: int
    #: Cell seconds before the handshake gives up (ErrorID 106, fault latched).
    timeout_s: float | None = 30.0

    def __init__(self, tracker: TrackerApi, command_error: type[BaseException]) -> None:
        self.tracker = tracker
        self.command_error = command_error

    async def run(self, args: LatchedArguments, progress: ProgressReporter) -> ActionResult:
        """Check the link, call the command, translate tracker errors into ErrorIDs."""
        if not self.tracker.online:
            raise ActionFailed(ErrorID.TRACKER_OFFLINE, "tracker link offline")
        try:
            return await self.command(args)
        except asyncio.CancelledError:
            with contextlib.suppress(Exception):
                await asyncio.shield(self.tracker.abort())
            raise
        except ActionFailed:
            raise
        except self.command_error as exc:
            error_id = REASON_ERROR_IDS.get(str(getattr(exc, "reason", "")), ErrorID.TRACKER_COMMAND_FAILED)
            raise ActionFailed(error_id, f"tracker: {exc}", {"TrackerErrorCode": tracker_error_code(exc)}) from exc

    async def command(self, args: LatchedArguments) -> ActionResult:
        raise NotImplementedError


def tracker_error_code(exc: BaseException) -> int:
    """The tracker's numeric error code carried by a command error (0 when it has none)."""
    code = getattr(exc, "tracker_error", None)
    if code is None:
        return 0
    try:
        return max(0, min(0xFFFF, int(code)))
    except (TypeError, ValueError):
        return 0


class LaserGoToAction(_TrackerAction):
    """Action 1: point the beam at GoToHz/GoToV (rad), GoToDistance (m), optional target search."""

    number = ActionNumber.LASER_GO_TO
    timeout_s = 60.0

    async def command(self, args: LatchedArguments) -> ActionResult:
        await self.tracker.go_to(float(args["GoToHz"]), float(args["GoToV"]), float(args["GoToDistance"]),
                                 bool(args["GoToFindTarget"]))
        return ActionResult()


class StationaryMeasurementAction(_TrackerAction):
    """Action 2: stationary measurement in StationaryMode; the result lands in Meas*."""

    number = ActionNumber.STATIONARY_MEASUREMENT
    timeout_s = 30.0

    async def command(self, args: LatchedArguments) -> ActionResult:
        m = await self.tracker.stationary(int(args["StationaryMode"]))
        regs = measurement_registers(m)
        if not m.valid:
            raise ActionFailed(ErrorID.MEASUREMENT_INVALID, "measurement not valid", regs)
        return ActionResult(regs)


def measurement_registers(m: Any) -> dict[str, float | int]:
    """Result register values of a TrackerMeasurement (mm, quaternion w first, status, valid)."""
    x, y, z = (float(v) for v in m.position_mm)
    q0, q1, q2, q3 = (float(v) for v in m.quaternion)
    return {
        "MeasX": x, "MeasY": y, "MeasZ": z, "MeasQ0": q0, "MeasQ1": q1, "MeasQ2": q2, "MeasQ3": q3,
        "MeasTrackerStatus": int(m.status) & 0xFFFFFFFF, "MeasValid": 1 if m.valid else 0,
        "MeasX64": x, "MeasY64": y, "MeasZ64": z,
    }


class SetTargetAction(_TrackerAction):
    """Action 3: preselect TargetId."""

    number = ActionNumber.SET_TARGET_ID
    timeout_s = 10.0

    async def command(self, args: LatchedArguments) -> ActionResult:
        await self.tracker.set_target(int(args["TargetId"]))
        return ActionResult()


class ShutdownTrackerAction(_TrackerAction):
    """Action 4: shut the tracker down (it then goes offline and blocks RobotReady)."""

    number = ActionNumber.SHUTDOWN_TRACKER
    timeout_s = 30.0

    async def command(self, args: LatchedArguments) -> ActionResult:
        await self.tracker.shutdown()
        return ActionResult()


def tracker_actions(tracker: TrackerApi, command_error: type[BaseException]) -> list[_TrackerAction]:
    """Handlers for actions 1-4 over one tracker client."""
    return [cls(tracker, command_error) for cls in
            (LaserGoToAction, StationaryMeasurementAction, SetTargetAction, ShutdownTrackerAction)]
