"""The digital I/O interface every backend implements, with timestamped edge events.

A backend fills in three coroutines (`_open`, `_close`, `_write_image`) and reports what it reads
with `_publish_inputs(image)` (on the event loop) or `_publish_inputs_threadsafe(image)` (from a
transport thread, e.g. python-can's notifier). Edge detection, listeners, waits with cell-time
timeouts and the link state live here, once.
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

from protocol.io_lines import INPUT_LINES, OUTPUT_LINES, Line, pack_outputs, unpack_inputs
from runtime.clock import Clock
from runtime.errors import DeviceTimeout, TransportError


class IOLinkError(TransportError):
    """The link to the digital I/O module is down or a write did not go through."""


class IOTimeout(DeviceTimeout):
    """A digital line did not reach the awaited level in time."""


@dataclass(frozen=True)
class EdgeEvent:
    """A digital line changed level at `cell_time` (as seen by the gateway)."""

    line: Line
    level: bool
    cell_time: float

    @property
    def rising(self) -> bool:
        """True for a low -> high edge."""
        return self.level

    @property
    def falling(self) -> bool:
        """True for a high -> low edge."""
        return not self.level


@dataclass(frozen=True)
class LinkEvent:
    """The I/O link went up or down at `cell_time`, with the reason."""

    up: bool
    cell_time: float
    reason: str


EdgeListener = Callable[[EdgeEvent], None]
LinkListener = Callable[[LinkEvent], None]


class DigitalIO(ABC):
    """Inputs DIG IN 1-3, HALT, WATCHDOG and outputs DIG OUT 1-3, HEARTBEAT of one I/O module."""

    #: Name used in configuration files (`[io] backend = ...`).
    backend_name = "abstract"

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self._inputs: dict[Line, bool] = dict.fromkeys(INPUT_LINES, False)
        self._outputs: dict[Line, bool] = dict.fromkeys(OUTPUT_LINES, False)
        self._edge_listeners: list[EdgeListener] = []
        self._link_listeners: list[LinkListener] = []
        self._link_up = False
        self._link_reason = "not started"
        self._loop: asyncio.AbstractEventLoop | None = None
        self._started = False
        #: How many `wait_for_edge` calls are waiting now (a polling backend may poll faster then).
        self._edge_waiters = 0

    # -- lifecycle ---------------------------------------------------------------------------
    async def start(self) -> None:
        """Open the transport; the link goes up once the first input image arrives."""
        self._loop = asyncio.get_running_loop()
        self._started = True
        await self._open()

    async def stop(self) -> None:
        """Drive the outputs low (best effort) and close the transport."""
        if not self._started:
            return
        self._started = False
        if self._link_up:
            try:
                self._outputs = dict.fromkeys(OUTPUT_LINES, False)
                await self._write_image(0)
            except (IOLinkError, OSError):
                pass  # the link is going away anyway
        await self._close()
        self._set_link(False, "stopped")

    async def __aenter__(self) -> DigitalIO:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    # -- backend hooks -----------------------------------------------------------------------
    @abstractmethod
    async def _open(self) -> None:
        """Connect to the module and start reading inputs."""

    @abstractmethod
    async def _close(self) -> None:
        """Stop reading and disconnect."""

    @abstractmethod
    async def _write_image(self, image: int) -> None:
        """Send the output image byte to the module; raise IOLinkError when it cannot."""

    # -- outputs -----------------------------------------------------------------------------
    async def write(self, line: Line, level: bool) -> None:
        """Set one output line."""
        await self.write_many({line: level})

    def stage(self, levels: dict[Line, bool]) -> None:
        """Set output levels in the local image now (sent by the next write or `flush`)."""
        for line in levels:
            if line not in self._outputs:
                raise ValueError(f"{line} is not an output line; outputs are {[str(x) for x in OUTPUT_LINES]}")
        self._outputs.update({line: bool(v) for line, v in levels.items()})

    async def flush(self) -> None:
        """Send the local output image to the module."""
        await self._write_image(pack_outputs(self._outputs))

    async def write_many(self, levels: dict[Line, bool]) -> None:
        """Set several output lines in one write."""
        self.stage(levels)
        await self.flush()

    def stage_outputs_low(self) -> None:
        """DIG OUT 1-3 low in the local image at once (a fault must not wait for the bus)."""
        self.stage({Line.DIG_OUT_1: False, Line.DIG_OUT_2: False, Line.DIG_OUT_3: False})

    async def all_outputs_low(self) -> None:
        """Drive DIG OUT 1-3 low (the heartbeat keeps its level)."""
        self.stage_outputs_low()
        await self.flush()

    def output(self, line: Line) -> bool:
        """Last level written to an output line."""
        return self._outputs[line]

    # -- inputs ------------------------------------------------------------------------------
    def level(self, line: Line) -> bool:
        """Current level of an input line (False while the link is down)."""
        return self._inputs[line]

    @property
    def link_up(self) -> bool:
        """True while input images arrive from the module."""
        return self._link_up

    @property
    def link_reason(self) -> str:
        """Why the link is in its current state."""
        return self._link_reason

    def add_edge_listener(self, listener: EdgeListener) -> Callable[[], None]:
        """Call `listener(EdgeEvent)` on every input edge; returns a function that removes it."""
        self._edge_listeners.append(listener)
        return lambda: self._edge_listeners.remove(listener) if listener in self._edge_listeners else None

    def add_link_listener(self, listener: LinkListener) -> Callable[[], None]:
        """Call `listener(LinkEvent)` when the link goes up or down; returns a remover."""
        self._link_listeners.append(listener)
        return lambda: self._link_listeners.remove(listener) if listener in self._link_listeners else None

    async def wait_for_level(self, line: Line, level: bool, timeout: float | None) -> float:
        """Wait until an input line is at `level`; returns the cell time it got there.

        Returns at once if the line is already there. Raises IOTimeout after `timeout` cell seconds.
        """
        if self._inputs[line] == level:
            return self.clock.now()
        event = await self.wait_for_edge(line, level, timeout)
        return event.cell_time

    async def wait_for_edge(self, line: Line, level: bool, timeout: float | None) -> EdgeEvent:
        """Wait for the next edge of an input line towards `level`."""
        loop = asyncio.get_running_loop()
        future: asyncio.Future[EdgeEvent] = loop.create_future()

        def on_edge(event: EdgeEvent) -> None:
            if event.line == line and event.level == level and not future.done():
                future.set_result(event)

        remove = self.add_edge_listener(on_edge)
        self._edge_waiters += 1
        self._edge_awaited()
        try:
            return await self.clock.wait_for(future, timeout)
        except TimeoutError:
            state = "high" if level else "low"
            raise IOTimeout(
                f"{line} did not go {state} within {timeout:g} s (cell time); check the wiring and the robot program"
            ) from None
        finally:
            self._edge_waiters -= 1
            remove()

    def _edge_awaited(self) -> None:  # noqa: B027 - an optional hook, not abstract
        """Hook: somebody started waiting for an input edge (a polling backend reads at once)."""

    # -- for backends ------------------------------------------------------------------------
    def _publish_inputs(self, image: int, cell_time: float | None = None) -> None:
        """Record a fresh input image; emits one EdgeEvent per changed line. Call on the loop."""
        now = self.clock.now() if cell_time is None else cell_time
        if not self._link_up:
            self._set_link(True, "input image received")
        new = unpack_inputs(image)
        changed = [line for line in INPUT_LINES if new[line] != self._inputs[line]]
        self._inputs = new
        for line in changed:
            event = EdgeEvent(line, new[line], now)
            for listener in list(self._edge_listeners):
                listener(event)

    def _publish_inputs_threadsafe(self, image: int) -> None:
        """`_publish_inputs` from a transport thread (timestamped on arrival)."""
        if self._loop is None or self._loop.is_closed():
            return
        now = self.clock.now()
        self._loop.call_soon_threadsafe(self._publish_inputs, image, now)

    def _set_link(self, up: bool, reason: str) -> None:
        """Record a link change; inputs read as low while the link is down."""
        self._link_reason = reason
        if up == self._link_up:
            return
        self._link_up = up
        now = self.clock.now()
        link_event = LinkEvent(up, now, reason)
        for listener in list(self._link_listeners):
            listener(link_event)
        if not up:
            # A dead link reads as all lines low: WATCHDOG low, HALT low, nothing reached.
            changed = [line for line in INPUT_LINES if self._inputs[line]]
            self._inputs = dict.fromkeys(INPUT_LINES, False)
            for line in changed:
                event = EdgeEvent(line, False, now)
                for listener in list(self._edge_listeners):
                    listener(event)

    def _set_link_threadsafe(self, up: bool, reason: str) -> None:
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._set_link, up, reason)
