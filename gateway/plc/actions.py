"""The action registry: PlcAction number -> an async handler the handshake machine runs.

A handler is any object with::

    number: int                # the PlcAction value it serves
    timeout_s: float | None    # cell seconds; None = no timeout (then it must end by itself)
    async def run(self, args: LatchedArguments, progress: ProgressReporter) -> ActionResult

`args` holds the action's argument registers (ACTIONS[...].arguments in the register map),
latched and range-checked at the rising edge of PlcActionRequest, so the PLC may overwrite
the argument registers while the action runs. `progress` writes the progress registers
(point k of n, feature index, run id) at once. The returned ActionResult carries result
register values (by map name) and an ErrorID (0 = Done). A handler may also raise
`ActionFailed(error_id, message)`; any other exception is an internal error that latches a fault.
Calibration (10) and inspection (11) are reserved: until a handler is registered for them they
answer ErrorID 101 "action not available".
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from gateway.plc.image import RegisterImage
from gateway.plc.register_map import ACTIONS, ActionNumber, ErrorID, action_spec, entry
from runtime.errors import GatewayError


@dataclass(frozen=True)
class LatchedArguments:
    """Argument values of one request, captured at its rising edge."""

    action: int
    values: Mapping[str, float | int | bool] = field(default_factory=dict)

    def __getitem__(self, name: str) -> float | int | bool:
        return self.values[name]


@dataclass(frozen=True)
class ActionResult:
    """Outcome of an action: result register values by map name, and an ErrorID (0 = success)."""

    registers: Mapping[str, float | int | bool] = field(default_factory=dict)
    error_id: int = ErrorID.NONE
    message: str = ""

    @property
    def ok(self) -> bool:
        """True when the action succeeded (Done)."""
        return self.error_id == ErrorID.NONE


class ActionFailed(GatewayError):
    """Raised by a handler to end its action with Error and a given ErrorID."""

    def __init__(self, error_id: int, message: str, registers: Mapping[str, float | int | bool] | None = None):
        super().__init__(message)
        self.error_id = int(error_id)
        self.registers = dict(registers or {})


class ProgressReporter:
    """Writes the progress registers of the running action (visible to the PLC at once)."""

    def __init__(self, image: RegisterImage) -> None:
        self._image = image

    def report(self, point: int | None = None, points: int | None = None, feature: int | None = None,
               run_id: int | None = None) -> None:
        """Update any of: point k, number of points n, feature index, run id."""
        for name, value in (("ProgressPoint", point), ("ProgressPoints", points),
                            ("ProgressFeature", feature), ("RunId", run_id)):
            if value is not None:
                self._image.set(name, int(value))


@runtime_checkable
class ActionHandler(Protocol):
    """The interface every action handler implements (see the module docstring)."""

    number: int
    timeout_s: float | None

    async def run(self, args: LatchedArguments, progress: ProgressReporter) -> ActionResult:
        """Execute the action."""
        ...


class ActionRegistry:
    """Handlers by action number; known-but-unregistered numbers answer ErrorID 101."""

    def __init__(self) -> None:
        self._handlers: dict[int, ActionHandler] = {}

    def register(self, handler: ActionHandler) -> None:
        """Install a handler for its `number` (replaces an earlier one)."""
        if not isinstance(handler, ActionHandler):
            raise TypeError(f"{handler!r} does not implement ActionHandler (number, timeout_s, async run)")
        self._handlers[int(handler.number)] = handler

    def handler(self, number: int) -> ActionHandler | None:
        """The handler for `number`, or None."""
        return self._handlers.get(int(number))

    def numbers(self) -> list[int]:
        """Registered action numbers."""
        return sorted(self._handlers)

    @staticmethod
    def is_known(number: int) -> bool:
        """True when `number` is in the action table (registered or reserved)."""
        return action_spec(number) is not None

    @staticmethod
    def argument_names(number: int) -> tuple[str, ...]:
        """Argument registers latched for an action number."""
        spec = action_spec(number)
        return spec.arguments if spec else ()

    @staticmethod
    def result_names(number: int) -> tuple[str, ...]:
        """Result registers an action number fills (cleared when it starts)."""
        spec = action_spec(number)
        return spec.results if spec else ()


def check_arguments(values: Mapping[str, float | int | bool]) -> list[str]:
    """Names of latched arguments outside their documented range (or not finite)."""
    return [name for name, value in values.items() if not entry(name).in_range(value)]


class FaultResetAction:
    """Action 90: clears a latched fault (the handshake passes its clear function)."""

    number = ActionNumber.FAULT_RESET
    #: Cell seconds; resetting is immediate.
    timeout_s: float | None = 1.0

    def __init__(self, clear_fault) -> None:
        self._clear_fault = clear_fault

    async def run(self, args: LatchedArguments, progress: ProgressReporter) -> ActionResult:
        """Clear the latched fault."""
        self._clear_fault()
        return ActionResult(message="fault reset")


__all__ = ["ACTIONS", "ActionFailed", "ActionHandler", "ActionRegistry", "ActionResult", "FaultResetAction",
           "LatchedArguments", "ProgressReporter", "check_arguments"]
