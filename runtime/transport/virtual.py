"""In-process frame transport for unit tests: a bus of keys, delivery through the event loop."""

from __future__ import annotations

import asyncio
from collections import defaultdict

from runtime.transport.base import FrameTransport


class VirtualBus:
    """A set of keys; a frame sent on a key reaches every open transport receiving that key.

    Delivery goes through ``loop.call_soon`` so a receiver never runs inside the sender's call,
    as on a real wire. Frames sent while nobody listens are lost, as on a real wire.
    """

    def __init__(self) -> None:
        self._listeners: dict[str, list[VirtualTransport]] = defaultdict(list)
        #: Every frame sent, per key (for tests that inspect the wire).
        self.frames_sent: dict[str, int] = defaultdict(int)

    def transport(self, tx_key: str, rx_key: str) -> VirtualTransport:
        """A new transport end on this bus."""
        return VirtualTransport(self, tx_key, rx_key)

    def publish(self, key: str, payload: bytes) -> None:
        """Put one frame on a key (tests use it to inject raw bytes, e.g. malformed frames)."""
        self.frames_sent[key] += 1
        data = bytes(payload)
        for end in list(self._listeners.get(key, ())):
            end._loop.call_soon(end._deliver, data)

    def _attach(self, end: VirtualTransport) -> None:
        self._listeners[end.rx_key].append(end)

    def _detach(self, end: VirtualTransport) -> None:
        if end in self._listeners.get(end.rx_key, ()):
            self._listeners[end.rx_key].remove(end)


class VirtualTransport(FrameTransport):
    """One end on a `VirtualBus`."""

    def __init__(self, bus: VirtualBus, tx_key: str, rx_key: str) -> None:
        super().__init__(tx_key, rx_key)
        self._bus = bus
        self._loop: asyncio.AbstractEventLoop

    def _open(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._bus._attach(self)

    def _send(self, payload: bytes) -> None:
        self._bus.publish(self.tx_key, payload)

    def _close(self) -> None:
        self._bus._detach(self)
