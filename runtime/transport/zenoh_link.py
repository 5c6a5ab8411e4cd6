"""Frame transport over Eclipse Zenoh: one sample per frame, one key per direction.

Zenoh calls subscriber callbacks on its own threads; the payload is copied there and handed to
the asyncio loop with ``loop.call_soon_threadsafe``, so receivers run on the loop like every
other piece of the gateway.
"""

from __future__ import annotations

import asyncio

import zenoh

from runtime.errors import TransportError
from runtime.transport.base import FrameTransport


class ZenohFrameTransport(FrameTransport):
    """Sends on `tx_key` and receives on `rx_key` through an open `zenoh.Session`.

    `congestion_control` BLOCK (the default) never drops a frame when a queue is full, which is
    what commands need; the simulated tracker's cyclic stream may choose DROP so a slow consumer
    cannot stall the bus cycle. `express` sends each sample at once instead of batching.
    """

    def __init__(
        self,
        session: zenoh.Session,
        tx_key: str,
        rx_key: str,
        *,
        congestion_control: zenoh.CongestionControl = zenoh.CongestionControl.BLOCK,
        express: bool = True,
        priority: zenoh.Priority | None = None,
    ) -> None:
        super().__init__(tx_key, rx_key)
        self._session = session
        self._congestion_control = congestion_control
        self._express = express
        self._priority = priority
        self._publisher: zenoh.Publisher | None = None
        self._subscriber: zenoh.Subscriber | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    def _open(self) -> None:
        self._loop = asyncio.get_running_loop()
        try:
            self._publisher = self._session.declare_publisher(
                self.tx_key, congestion_control=self._congestion_control, express=self._express,
                priority=self._priority,
            )
            self._subscriber = self._session.declare_subscriber(self.rx_key, self._on_sample)
        except zenoh.ZError as exc:
            raise TransportError(
                f"cannot declare Zenoh publisher {self.tx_key} / subscriber {self.rx_key}: {exc}"
            ) from exc

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # Runs on a Zenoh thread: copy the bytes here, process them on the loop.
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        payload = sample.payload.to_bytes()
        try:
            loop.call_soon_threadsafe(self._deliver, payload)
        except RuntimeError:  # the loop closed between the check and the call
            pass

    def _send(self, payload: bytes) -> None:
        assert self._publisher is not None
        try:
            self._publisher.put(payload)
        except zenoh.ZError as exc:
            raise TransportError(f"cannot publish on {self.tx_key}: {exc}") from exc

    def matching(self) -> bool:
        """True when some subscriber on the bus receives what this end sends."""
        if self._publisher is None:
            return False
        return bool(self._publisher.matching_status.matching)

    def _close(self) -> None:
        for entity in (self._subscriber, self._publisher):
            if entity is not None:
                try:
                    entity.undeclare()
                except zenoh.ZError:
                    pass  # the session closed first; nothing left to release
        self._subscriber = self._publisher = None
