"""Optional Modbus RTU slave on a serial line (pyserial), serving the same map and handshake, screened.

pymodbus's `ModbusSerialServer` opens the port (its `SerialTransport`, pyserial underneath) and
makes one request handler for it (`callback_new_connection`). `GuardedSerialServer` hands out an
`RtuRequestHandler` instead, which frames the requests itself (`gateway.plc.rtu_framing`) and
serves them through the same screening and request path as the Modbus TCP server
(`gateway.plc.modbus_requests`: `screen_request`, the map's spans, the front end's action hook),
so the RTU slave answers every request exactly as the TCP server does. What the serial line
changes (MODBUS over Serial Line V1.02):

- **unit id**: a request for another slave address gets no answer (other slaves share the
  line; counted, no event). Address 0 is broadcast: a write that passes the screening is
  executed and never answered; a read, or a refused write, is not executed and not answered
  (a ``modbus_refused`` event with ``answered: false``). With ``plc.unit_id = 0`` the slave
  answers every address 1..247 (a point-to-point line). The TCP server's exception 11 for
  another unit id is a gateway's answer and does not exist on a serial line.
- **bad frames**: a frame whose CRC is wrong, an incomplete one and garbage are discarded
  without an answer (spec 2.5.1.2) and recorded (``modbus_undecodable`` with ``bytes`` and
  ``reason``; the log line at most once per 10 s with a count); the next good frame is answered.
- **no access control**: whoever is on the line may write (there is no client address).

Frame ends are found by length where the function code defines it, else by the line's silence
of 3.5 character times (`silence_s`; the spec fixes 1.75 ms above 19200 baud), measured in
wall time by `SilenceTimer`. A frame of a defined length whose last bytes are missing is given
up after the silence plus `REST_ALLOWANCE_S`.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymodbus.framer import FramerType
from pymodbus.server import ModbusSerialServer

from gateway.plc.log_limit import RateLimitedEvents
from gateway.plc.modbus_conformance import ILLEGAL_FUNCTION, RULES, Screened
from gateway.plc.modbus_requests import ScreenedRequestHandler
from gateway.plc.modbus_server import ModbusFrontEnd
from gateway.plc.rtu_framing import BROADCAST, FIRST_UNIT, LAST_UNIT, Discarded, RtuDeframer, RtuFrame
from runtime.clock import VirtualTimeLoop
from runtime.errors import TransportError


@dataclass(frozen=True)
class SerialSettings:
    """Serial line parameters of the RTU slave."""

    port: str
    baudrate: int = 19200
    parity: str = "E"  # Modbus RTU default: 8E1
    stopbits: int = 1
    bytesize: int = 8


def silence_s(baudrate: int) -> float:
    """The inter-frame silence t3.5: 3.5 characters of 11 bits, fixed at 1.75 ms above 19200 baud (spec 2.5.1.1)."""
    return 1.75e-3 if baudrate > 19200 else 3.5 * 11 / baudrate


#: How much longer than the silence a frame of a defined length waits for its last bytes. The host
#: does not see the wire: a USB serial adapter hands bytes over in packets (an FTDI chip when its
#: 16 ms latency timer runs out), so a gap between two pieces of one frame says nothing about a
#: gap on the wire. Frames without a defined length (and garbage) end at the silence itself.
REST_ALLOWANCE_S = 0.05


class SilenceTimer:
    """Calls `silent()` once no byte has arrived for `silence` (+ the restart's `extra`) of wall time.

    The silence is a property of the wire, so it is measured in wall time on either loop:

    - on an ordinary loop, loop time is wall time: a `call_later` re-armed by every chunk;
    - on a `VirtualTimeLoop`, a `call_later` of `silence_s` would be a timer in cell time, and
      the loop jumps straight to the next timer whenever it sees nothing to do. The rest of a
      frame still inside the pty, socat or the UART driver is invisible to it, so the jump would
      end the frame early and discard it. So while a frame is incomplete the timer holds the
      cell time (a `CellGate` hold: the loop then waits in wall time, for the bytes as I/O) and
      measures the silence with a wall-time thread timer, which wakes the loop through
      ``call_soon_threadsafe`` (an I/O event the loop sees). The hold ends when the frame is
      resolved; its lease (2 s of wall time) bounds it if the thread timer were ever lost.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, silence: float, silent: Callable[[], None], what: str) -> None:
        self.loop = loop
        self.silence = silence
        self._silent = silent
        self._what = what
        self._gate = loop.gate if isinstance(loop, VirtualTimeLoop) else None
        self._handle: asyncio.TimerHandle | None = None
        self._thread: threading.Timer | None = None
        self._hold: int | None = None
        self._last = 0.0
        self._wait = silence

    @property
    def armed(self) -> bool:
        """True while a silence is awaited."""
        return self._handle is not None or self._thread is not None

    def restart(self, extra: float = 0.0) -> None:
        """Bytes arrived: the silence (plus `extra` seconds) starts again now."""
        self._wait = self.silence + extra
        if self._gate is None:
            if self._handle is not None:
                self._handle.cancel()
            self._handle = self.loop.call_later(self._wait, self._fire)
            return
        self._last = time.monotonic()
        if self._hold is None:
            self._hold = self._gate.acquire(self._what)
        if self._thread is None:
            self._start_thread(self._wait)

    def cancel(self) -> None:
        """Nothing is awaited any more (the buffer is empty, or the slave stops)."""
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None
        if self._thread is not None:
            self._thread.cancel()
            self._thread = None
        if self._hold is not None and self._gate is not None:
            self._gate.release(self._hold)
        self._hold = None

    def _fire(self) -> None:
        self._handle = None
        self._silent()

    def _start_thread(self, delay: float) -> None:
        self._thread = threading.Timer(delay, self._wake)
        self._thread.daemon = True
        self._thread.start()

    def _wake(self) -> None:  # on the timer's thread
        try:
            self.loop.call_soon_threadsafe(self._check)
        except RuntimeError:  # the loop is closed: nothing to wake
            pass

    def _check(self) -> None:
        if self._thread is None:  # cancelled meanwhile
            return
        remaining = self._last + self._wait - time.monotonic()
        if remaining > 0:  # bytes came in while the thread slept
            self._start_thread(remaining)
            return
        self._thread = None
        self._silent()


class RtuRequestHandler(ScreenedRequestHandler):
    """The serial line: RTU frames in, screened requests served, answers out (see the module docstring)."""

    #: Requests waiting to be served; beyond this a frame is dropped (recorded) until the queue drains.
    max_pending = 8

    def __init__(self, owner: GuardedSerialServer) -> None:
        super().__init__(owner)
        self.peer = owner.port
        self.may_write = True
        self._deframer = RtuDeframer(self._addressed)
        self._timer = SilenceTimer(self.loop, owner.silence, self._line_silent, f"Modbus RTU frame on {owner.port}")

    def record(self, kind: str, message: str, level: int = logging.WARNING, **fields: Any) -> None:
        """An event, its log line at most once per kind and 10 s of cell time."""
        self.owner.record(kind, message, level=level, **fields)

    @property
    def pending_bytes(self) -> int:
        """Bytes received that are not a frame yet (waiting for the rest or for the line's silence)."""
        return self._deframer.pending

    def _addressed(self, unit: int) -> bool:
        own = self.owner.front_end.unit_id
        return unit == BROADCAST or unit == own or (own == 0 and FIRST_UNIT <= unit <= LAST_UNIT)

    # -- the line ------------------------------------------------------------------------------------------------

    def data_received(self, data: bytes) -> None:
        """Frames complete by their length are served at once; the rest waits for the line's silence."""
        if self._closed:
            return
        for item in self._deframer.feed(data):
            self._item(item)
        if self._deframer.pending:
            self._timer.restart(REST_ALLOWANCE_S if self._deframer.awaiting_rest else 0.0)
        else:
            self._timer.cancel()

    def _line_silent(self) -> None:
        for item in self._deframer.end_of_frame():
            self._item(item)
        self._timer.cancel()

    def _item(self, item: RtuFrame | Discarded) -> None:
        if isinstance(item, Discarded):
            self.owner.discarded += 1
            self.record("modbus_undecodable", f"Modbus RTU on {self.peer}: {item.size} bytes discarded "
                        f"({item.reason}); no answer", peer=self.peer, bytes=item.size, reason=item.reason)
            return
        self.owner.frames += 1
        if not self._addressed(item.unit):
            self.owner.other_units += 1  # another slave's traffic on a shared line
            return
        if len(self._pending) >= self.max_pending:
            self.record("modbus_refused", f"Modbus RTU on {self.peer}: {len(self._pending)} requests waiting; "
                        "request dropped, no answer", peer=self.peer, function_code=item.pdu[0], answered=False)
            return
        if item.unit == BROADCAST:
            self._broadcast(item.pdu)
            return
        own = self.owner.front_end.unit_id
        self.screen_and_queue(0, item.unit, item.pdu, device_id=own)

    def _broadcast(self, pdu: bytes) -> None:
        rule = RULES.get(pdu[0])
        if rule is not None and not rule.writes:
            self.refuse(0, BROADCAST, Screened(pdu[0], False), ILLEGAL_FUNCTION,
                        f"{rule.name} sent to the broadcast address 0 (only writes may be broadcast); "
                        "not executed", answer=False)
            return
        self.screen_and_queue(0, BROADCAST, pdu, answer=False, device_id=self.owner.front_end.unit_id)

    def send(self, data: bytes, addr: tuple | None = None) -> None:
        """Write an answer if the port is open (pymodbus's own send would log the frame)."""
        if self.transport and not self._closed:
            self.transport.write(data)  # type: ignore[attr-defined]

    def _stop(self) -> None:
        self._closed = True
        self._timer.cancel()
        self._pending.clear()

    def close(self, reconnect: bool = False) -> None:
        """The server closes the port."""
        self._stop()
        super().close(reconnect=reconnect)

    def connection_lost(self, exc: Exception | None) -> None:
        """The port went away (closed, or the adapter unplugged)."""
        self._stop()
        super().connection_lost(exc)


class GuardedSerialServer(ModbusSerialServer):
    """pymodbus ModbusSerialServer whose port is served by an RtuRequestHandler."""

    def __init__(self, front_end: ModbusFrontEnd, settings: SerialSettings) -> None:
        s = settings
        super().__init__(front_end.sim_devices(), framer=FramerType.RTU, port=s.port, baudrate=s.baudrate,
                         parity=s.parity, stopbits=s.stopbits, bytesize=s.bytesize, trace_pdu=front_end.trace_pdu)
        self.front_end = front_end
        self.port = s.port
        self.silence = silence_s(s.baudrate)
        self._recorder = RateLimitedEvents(front_end.events, logging.getLogger("gateway.plc"))
        #: Frames with a right CRC, those for other slaves among them, and discarded runs of bytes.
        self.frames = self.other_units = self.discarded = 0
        self.handler: RtuRequestHandler | None = None

    def callback_new_connection(self) -> RtuRequestHandler:
        """pymodbus asks for the protocol of the opened port."""
        self.handler = RtuRequestHandler(self)
        return self.handler

    def record(self, kind: str, message: str, level: int = logging.WARNING, **fields: Any) -> None:
        """Record an event; its log line at most once per kind and 10 s (cell time), with a count."""
        self._recorder.record(kind, message, level, **fields)


class PlcRtuSlave:
    """Modbus RTU slave over a serial port, sharing the TCP server's front end (same image)."""

    def __init__(self, front_end: ModbusFrontEnd, settings: SerialSettings) -> None:
        self.front_end = front_end
        self.settings = settings
        self.server: GuardedSerialServer | None = None

    async def start(self) -> None:
        """Open the serial port and serve; raises TransportError when it cannot be opened."""
        s = self.settings
        self.server = GuardedSerialServer(self.front_end, s)
        try:
            await self.server.serve_forever(background=True)
        except (RuntimeError, OSError) as exc:
            self.server = None
            raise TransportError(f"cannot open the RTU serial port {s.port} ({exc}); check plc.rtu.port") from exc
        self.front_end.events.record("modbus_rtu_listening", f"Modbus RTU on {s.port}", port=s.port)

    async def stop(self) -> None:
        """Close the serial port."""
        if self.server is not None:
            await self.server.shutdown()
            self.server = None
