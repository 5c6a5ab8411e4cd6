"""The PLC link's Modbus TCP (and Modbus/TCP Security) server: pymodbus with a guarded connection handler.

pymodbus's `ModbusTcpServer` makes one `ServerRequestHandler` per accepted connection
(`callback_new_connection`). `GuardedModbusServer` hands out a `GuardedRequestHandler` instead,
which takes over the three places where a hostile network reaches the stack:

- **connection_made**: the client's address (asyncio's ``peername``) is checked against
  ``plc.allow`` and the connection limit (`ConnectionGuard`); a refused client is closed at once.
  With TLS the accepted TCP connection is upgraded here (``loop.start_tls``), so the allow-list is
  checked before any TLS work, a failed handshake (no certificate, unknown CA, timeout) is
  recorded, and the client certificate (``ssl_object.getpeercert(binary_form=True)``) gives the
  role that decides write access. (pymodbus's ModbusTlsServer wraps sockets before any handler
  runs and never shows the certificate to one; a failed handshake there leaves no trace.)
- **data_received**: the handler cuts the TCP stream into MBAP frames itself and screens each
  request (`modbus_conformance.screen_request`) before pymodbus decodes it, so unsupported
  function codes, bad quantities and addresses outside the map get the specification's exception
  (1, 3, 2) and an event, and pymodbus never logs (or dumps other clients' frames for) a frame it
  cannot decode. A frame with a bad MBAP header ends the connection (the stream cannot be
  re-synchronised) with one rate-limited warning.
- **idle clients**: a connection with no request for ``plc.idle_timeout_s`` (cell time) is closed.

Accepted requests run through pymodbus (`datastore_update` against the SimDevice action hook of
`ModbusFrontEnd`) one after the other in arrival order, so a pulse written 1 then 0 in two
pipelined frames is two events in that order (`gateway.plc.modbus_requests`, shared with the
RTU slave).
"""

from __future__ import annotations

import asyncio
import logging
import ssl
import struct
from typing import Any

from pymodbus.server import ModbusTcpServer
from pymodbus.server.requesthandler import ServerRequestHandler

from gateway.plc.modbus_access import Address, ConnectionGuard, peer_address
from gateway.plc.modbus_conformance import Screened
from gateway.plc.modbus_requests import SPANS, ScreenedRequestHandler
from gateway.plc.modbus_tls import certificate_role, certificate_subject

_MBAP = struct.Struct(">HHH")
#: MBAP length field: unit id + PDU of 1..253 bytes.
_MIN_LENGTH, _MAX_LENGTH = 2, 254
_GATEWAY_TARGET_FAILED = 11

__all__ = ["SPANS", "GuardedModbusServer", "GuardedRequestHandler"]


class GuardedRequestHandler(ScreenedRequestHandler):
    """One client connection (see the module docstring)."""

    #: Requests of one connection waiting to be served; beyond this the socket is not read until they are.
    max_pending = 8

    def __init__(self, owner: GuardedModbusServer) -> None:
        super().__init__(owner)
        self.guard: ConnectionGuard = owner.guard
        self.host = ""
        self.role: str | None = None
        #: True once the client sent one request that passed the screening.
        self.established = False
        self.opened_at = 0.0
        self.last_request_at = 0.0
        self._raw: asyncio.BaseTransport | None = None
        self._stream = bytearray()
        self._handshake: asyncio.Task | None = None
        self._idle: asyncio.TimerHandle | None = None
        self._paused = False
        #: False until the client is admitted (and, with TLS, its certificate read): data waits meanwhile.
        self._ready = False

    def record(self, kind: str, message: str, level: int = logging.WARNING, **fields: Any) -> None:
        """An event of this server (its log line rate-limited by the connection guard)."""
        self.guard.record(kind, message, level=level, **fields)

    # -- connection --------------------------------------------------------------------------------------------

    def connection_made(self, transport: asyncio.BaseTransport) -> None:  # type: ignore[override]
        """Admit or refuse the client; upgrade to TLS when the server is a Modbus/TCP Security one."""
        peername = transport.get_extra_info("peername") or ("", 0)
        self.peer = f"{peername[0]}:{peername[1]}" if len(peername) >= 2 else str(peername)
        self.host = str(peername[0])
        address = peer_address(self.host)
        self.opened_at = self.last_request_at = self.loop.time()
        self._raw = transport
        if not self.guard.admit(self, address):
            self._closed = True
            self._abort_raw()
            return
        if self.owner.tls_context is None:
            self.may_write = self.guard.policy.may_write(address)
            self._open(transport)
            return
        transport.pause_reading()  # nothing reaches data_received before the handshake
        self._arm_idle()
        self._handshake = self.loop.create_task(self._start_tls(transport, address), name=f"modbus tls {self.peer}")

    async def _start_tls(self, transport: asyncio.BaseTransport, address: Address | None) -> None:
        try:
            tls = await self.loop.start_tls(transport, self, self.owner.tls_context, server_side=True,  # type: ignore[arg-type]
                                            ssl_handshake_timeout=self.owner.handshake_timeout_s)
        except (OSError, TimeoutError, ssl.SSLError, ConnectionError, RuntimeError) as exc:
            if not self._closed:
                reason = getattr(exc, "reason", None) or type(exc).__name__
                self.guard.record("modbus_tls_refused", f"{self.owner.server_name}: TLS handshake with {self.peer} "
                                  f"failed ({reason}); connection closed", peer=self.peer, reason=str(reason))
                self._shutdown()
                self._abort_raw()
            return
        if self._closed or tls is None:
            if tls is not None:
                tls.abort()
            return
        ssl_object = tls.get_extra_info("ssl_object")
        der = ssl_object.getpeercert(binary_form=True) if ssl_object is not None else None
        self.role = certificate_role(der)
        self.may_write = self.guard.policy.may_write(address, self.role)
        self._open(tls, subject=certificate_subject(der))

    def _open(self, transport: asyncio.BaseTransport, subject: str = "") -> None:
        ServerRequestHandler.connection_made(self, transport)
        self._ready = True
        self._arm_idle()
        fields = {"peer": self.peer, "may_write": self.may_write}
        if self.owner.tls_context is not None:
            fields.update(role=self.role, subject=subject)
        self.guard.record("modbus_connected", f"{self.owner.server_name}: client {self.peer} connected "
                          f"({'read/write' if self.may_write else 'read only'})", level=logging.INFO, **fields)
        if self._stream:  # sent together with the end of the TLS handshake
            self.data_received(b"")

    def _abort_raw(self) -> None:
        """Close at once a connection pymodbus never saw as open."""
        if self.listener is not None:
            self.listener.active_connections.pop(self.unique_id, None)
            self.listener = None
        if self._raw is not None:
            self._raw.abort()

    def drop(self, reason: str) -> None:
        """Close the connection now (connection limit, idle timeout, bad frame)."""
        if self._closed:
            return
        self._shutdown()
        if self.transport:
            self.transport.abort()  # connection_lost follows and lets pymodbus forget the handler
        else:
            self._abort_raw()

    def _shutdown(self) -> None:
        self._closed = True
        self.guard.forget(self)
        if self._idle is not None:
            self._idle.cancel()
            self._idle = None
        self._pending.clear()  # a request already being served finishes (its hook is never cancelled)

    def close(self, reconnect: bool = False) -> None:
        """pymodbus closes every connection when the server shuts down (also one still in its TLS handshake)."""
        was_open = self.transport is not None
        self._shutdown()
        if not was_open and self._raw is not None:
            self._raw.abort()
        super().close(reconnect=reconnect)

    def connection_lost(self, exc: Exception | None) -> None:
        """The client went away or was closed."""
        self._shutdown()
        super().connection_lost(exc)

    def send(self, data: bytes, addr: tuple | None = None) -> None:
        """Write a frame if still connected (pymodbus's own send logs an error with other clients' frames)."""
        if self.transport and not self.transport.is_closing():
            self.transport.write(data)  # type: ignore[attr-defined]

    # -- idle timeout --------------------------------------------------------------------------------------------

    def _arm_idle(self, at: float | None = None) -> None:
        timeout = self.guard.policy.idle_timeout_s
        if timeout > 0 and not self._closed:
            if self._idle is not None:
                self._idle.cancel()
            self._idle = self.loop.call_at(self.last_request_at + timeout if at is None else at, self._check_idle)

    def _check_idle(self) -> None:
        self._idle = None
        if self._closed:
            return
        timeout = self.guard.policy.idle_timeout_s
        if self._worker is not None:  # a request is being served (it may take long): not idle
            self._arm_idle(self.loop.time() + timeout)
            return
        if self.loop.time() < self.last_request_at + timeout:
            self._arm_idle()
            return
        self.guard.record("modbus_connection_closed", f"{self.owner.server_name}: client {self.peer} sent no request "
                          f"for {timeout:g} s (plc.idle_timeout_s); connection closed", level=logging.INFO,
                          peer=self.peer, reason="idle")
        self.drop("idle")

    # -- requests ------------------------------------------------------------------------------------------------

    def data_received(self, data: bytes) -> None:
        """Cut the stream into MBAP frames, screen each, queue the accepted ones in order."""
        if self._closed:
            return
        self._stream += data
        if not self._ready:
            if len(self._stream) > self.max_pending * (_MBAP.size + _MAX_LENGTH):
                self.drop("flood before the handshake ended")
            return
        while len(self._stream) >= _MBAP.size + 1:
            tid, protocol_id, length = _MBAP.unpack_from(self._stream)
            if protocol_id != 0 or not _MIN_LENGTH <= length <= _MAX_LENGTH:
                self.guard.record("modbus_undecodable", f"{self.owner.server_name}: client {self.peer} sent a frame "
                                  f"with protocol id {protocol_id} and length {length} (Modbus/TCP: protocol id 0, "
                                  f"length {_MIN_LENGTH}..{_MAX_LENGTH}); connection closed", peer=self.peer)
                self.drop("undecodable")
                return
            size = _MBAP.size + length
            if len(self._stream) < size:
                break
            frame = bytes(self._stream[:size])
            del self._stream[:size]
            self._frame(tid, frame[6], frame[7:])
        if len(self._pending) >= self.max_pending and not self._paused and self.transport:
            self._paused = True
            self.transport.pause_reading()  # type: ignore[attr-defined]

    def _frame(self, tid: int, unit: int, pdu: bytes) -> None:
        self.last_request_at = self.loop.time()
        front_end = self.owner.front_end
        if front_end.unit_id != 0 and unit != front_end.unit_id:
            self.refuse(tid, unit, Screened(pdu[0] if pdu else 0, False), _GATEWAY_TARGET_FAILED,
                        f"request for unit id {unit}; this gateway answers unit id {front_end.unit_id}")
            return
        if self.screen_and_queue(tid, unit, pdu):
            self.established = True

    def _dequeued(self) -> None:
        if self._paused and len(self._pending) <= self.max_pending // 2 and self.transport:
            self._paused = False
            self.transport.resume_reading()  # type: ignore[attr-defined]


class GuardedModbusServer(ModbusTcpServer):
    """pymodbus ModbusTcpServer whose connections are GuardedRequestHandlers."""

    def __init__(self, front_end, guard: ConnectionGuard, address: tuple[str, int],
                 tls_context: ssl.SSLContext | None = None, handshake_timeout_s: float = 10.0) -> None:
        super().__init__(front_end.sim_devices(), address=address, trace_pdu=front_end.trace_pdu)
        self.front_end = front_end
        self.guard = guard
        self.server_name = guard.server_name
        self.tls_context = tls_context
        self.handshake_timeout_s = handshake_timeout_s

    def callback_new_connection(self) -> GuardedRequestHandler:
        """pymodbus asks for the protocol of a newly accepted connection."""
        return GuardedRequestHandler(self)

    @property
    def sockets(self) -> tuple:
        """The listening sockets (asyncio.Server) once listening."""
        server = self.transport
        return tuple(getattr(server, "sockets", ()) or ())
