"""The line logic of the simulated Automation Interface.

    robot $OUT[2] -> DIG IN 1 (program active)      gateway DIG OUT 1 -> robot $IN[1] (confirmed go)
    robot $OUT[3] -> DIG IN 2 (position reached)    world contact      -> HALT (low = touching)
    gateway HEARTBEAT toggles -> WATCHDOG (falls after `watchdog_silence` without a toggle)

While WATCHDOG is low the robot's $IN[1] reads low whatever the gateway wrote (safe state).
Image bit layout (the wire contract, see docs/automation-interface.md): inputs to the gateway
bit 0..4 = DIG IN 1, DIG IN 2, DIG IN 3, HALT, WATCHDOG; outputs from the gateway bit 0..3 =
DIG OUT 1, DIG OUT 2, DIG OUT 3, HEARTBEAT.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable

from runtime.clock import Clock

DIG_IN_BITS = {1: 0, 2: 1, 3: 2}
HALT_BIT = 3
WATCHDOG_BIT = 4
DIG_OUT_BITS = {1: 0, 2: 1, 3: 2}
HEARTBEAT_BIT = 3

#: Robot output number -> DIG IN line it is wired to.
ROBOT_OUT_TO_DIG_IN = {2: 1, 3: 2}
#: Robot input number -> DIG OUT line it is wired to.
ROBOT_IN_FROM_DIG_OUT = {1: 1}


class AutomationInterface:
    """Digital lines of the simulated Automation Interface (device side of every I/O backend)."""

    #: Cell seconds without a HEARTBEAT toggle after which WATCHDOG falls.
    watchdog_silence = 2.0

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self._dig_in = {1: False, 2: False, 3: False}
        self._dig_out = {1: False, 2: False, 3: False}
        self._heartbeat_level = False
        self._last_toggle: float | None = None
        self._watchdog = False
        self._touching = False
        self._listeners: list[Callable[[int], None]] = []
        self._task: asyncio.Task[None] | None = None
        self._forced_low = False
        #: (cell_time, touching) of every HALT change, for tests.
        self.halt_log: list[tuple[float, bool]] = []

    # -- lifecycle -----------------------------------------------------------------------------
    async def start(self) -> None:
        """Start the watchdog timer."""
        self._task = asyncio.create_task(self._watchdog_loop(), name="sim-ai-watchdog")

    async def stop(self) -> None:
        """Stop the watchdog timer."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    @property
    def watchdog_forced_low(self) -> bool:
        """Fault injection: hold WATCHDOG low whatever the heartbeat does."""
        return self._forced_low

    @watchdog_forced_low.setter
    def watchdog_forced_low(self, forced: bool) -> None:
        self._forced_low = forced
        self._check_watchdog()

    async def _watchdog_loop(self) -> None:
        # Wakes when the heartbeat would be silent for `watchdog_silence` (a toggle moves that on).
        while True:
            self._check_watchdog()
            if self._last_toggle is None:
                await self.clock.sleep(self.watchdog_silence)
            else:
                await self.clock.sleep_until(self._last_toggle + self.watchdog_silence + 1e-6)

    def _check_watchdog(self) -> None:
        silent = self._last_toggle is None or self.clock.now() - self._last_toggle > self.watchdog_silence
        alive = not silent and not self.watchdog_forced_low
        if alive != self._watchdog:
            self._watchdog = alive
            self._changed()

    # -- gateway side (I/O image) ----------------------------------------------------------------
    def input_image(self) -> int:
        """Input image byte the gateway reads."""
        image = sum(1 << bit for n, bit in DIG_IN_BITS.items() if self._dig_in[n])
        if not self._touching:
            image |= 1 << HALT_BIT
        if self._watchdog:
            image |= 1 << WATCHDOG_BIT
        return image

    def apply_output_image(self, image: int) -> None:
        """Output image byte the gateway wrote."""
        for n, bit in DIG_OUT_BITS.items():
            self._dig_out[n] = bool(image >> bit & 1)
        heartbeat = bool(image >> HEARTBEAT_BIT & 1)
        if heartbeat != self._heartbeat_level:
            self._heartbeat_level = heartbeat
            self._last_toggle = self.clock.now()
            self._check_watchdog()

    def add_input_listener(self, listener: Callable[[int], None]) -> None:
        """Call `listener(image)` whenever the input image changes."""
        self._listeners.append(listener)

    def _changed(self) -> None:
        image = self.input_image()
        for listener in list(self._listeners):
            listener(image)

    # -- robot side ----------------------------------------------------------------------------
    def set_robot_output(self, number: int, level: bool) -> None:
        """The robot sets its $OUT[number] (2 and 3 are wired to DIG IN 1 and 2)."""
        dig_in = ROBOT_OUT_TO_DIG_IN.get(number)
        if dig_in is None or self._dig_in[dig_in] == level:
            return
        self._dig_in[dig_in] = level
        self._changed()

    def robot_input(self, number: int) -> bool:
        """The robot reads its $IN[number] ($IN[1] = confirmed go, low while WATCHDOG is low)."""
        dig_out = ROBOT_IN_FROM_DIG_OUT.get(number)
        return dig_out is not None and self._dig_out[dig_out] and self._watchdog

    @property
    def watchdog(self) -> bool:
        """WATCHDOG line level."""
        return self._watchdog

    @property
    def halt(self) -> bool:
        """HALT line level (False while the probe touches)."""
        return not self._touching

    def dig_out(self, number: int) -> bool:
        """Level of DIG OUT `number` as last written by the gateway."""
        return self._dig_out[number]

    # -- world side ----------------------------------------------------------------------------
    def set_contact(self, touching: bool) -> None:
        """The world's contact test: HALT falls while the probe ball touches a surface."""
        if touching == self._touching:
            return
        self._touching = touching
        self.halt_log.append((self.clock.now(), touching))
        self._changed()
