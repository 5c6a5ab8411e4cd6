"""In-process digital I/O: the gateway side talks to any object with the I/O-image methods.

`VirtualIOModule` is a stand-alone module for unit tests (set inputs by hand); the simulated
Automation Interface offers the same three methods, so the composition root can wire it in
without a transport.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from gateway.io.base import DigitalIO, IOLinkError
from protocol.io_lines import INPUT_LINES, Line, input_bit, output_bit
from runtime.clock import Clock


class ImageDevice(Protocol):
    """The device side of an in-process I/O link."""

    def input_image(self) -> int:
        """Current input image byte (DIG IN 1-3, HALT, WATCHDOG)."""

    def apply_output_image(self, image: int) -> None:
        """Receive the gateway's output image byte (DIG OUT 1-3, HEARTBEAT)."""

    def add_input_listener(self, listener: Callable[[int], None]) -> None:
        """Call `listener(image)` whenever the input image changes."""


class VirtualIOModule:
    """A hand-driven I/O module for unit tests; `connected = False` simulates a cut cable."""

    def __init__(self) -> None:
        self._image = 0
        self.output_image = 0
        self.output_history: list[int] = []
        self._listeners: list[Callable[[int], None]] = []
        self.connected = True

    def input_image(self) -> int:
        """Current input image byte."""
        return self._image

    def apply_output_image(self, image: int) -> None:
        """Store the gateway's output image."""
        self.output_image = image
        self.output_history.append(image)

    def add_input_listener(self, listener: Callable[[int], None]) -> None:
        """Register a change listener."""
        self._listeners.append(listener)

    def set_input(self, line: Line, level: bool) -> None:
        """Drive one input line (as the robot or the Automation Interface would)."""
        bit = 1 << input_bit(line)
        self._image = (self._image | bit) if level else (self._image & ~bit)
        for listener in list(self._listeners):
            listener(self._image)

    def set_inputs(self, **levels: bool) -> None:
        """Drive several input lines by name, e.g. set_inputs(halt=True, watchdog=True)."""
        for name, level in levels.items():
            self.set_input(Line(name), level)

    def output(self, line: Line) -> bool:
        """Level of an output line as last written by the gateway."""
        return bool(self.output_image >> output_bit(line) & 1)


class VirtualDigitalIO(DigitalIO):
    """Digital I/O wired straight to an in-process device (no transport, no thread)."""

    backend_name = "virtual"

    def __init__(self, clock: Clock, device: ImageDevice | None = None) -> None:
        super().__init__(clock)
        self.device: ImageDevice = device if device is not None else VirtualIOModule()
        self._listening = False

    async def _open(self) -> None:
        if not self._listening:
            self.device.add_input_listener(self._on_device_image)
            self._listening = True
        if self._device_connected():
            self._publish_inputs(self.device.input_image())

    async def _close(self) -> None:
        pass

    def _device_connected(self) -> bool:
        return bool(getattr(self.device, "connected", True))

    def _on_device_image(self, image: int) -> None:
        if self._started and self._device_connected():
            self._publish_inputs(image)

    async def _write_image(self, image: int) -> None:
        if not self._device_connected():
            self._set_link(False, "virtual module disconnected")
            raise IOLinkError("virtual I/O module is disconnected")
        self.device.apply_output_image(image)
        if not self._link_up:
            self._publish_inputs(self.device.input_image())

    def check_link(self) -> None:
        """Poll the virtual cable (tests call this after setting `connected`)."""
        if self._device_connected():
            self._publish_inputs(self.device.input_image())
        else:
            self._set_link(False, "virtual module disconnected")


__all__ = ["INPUT_LINES", "ImageDevice", "VirtualDigitalIO", "VirtualIOModule"]
