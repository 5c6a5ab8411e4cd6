"""The request path every PLC-link server shares: screen, decode, serve one after the other.

Both the Modbus TCP server (`gateway.plc.modbus_guard`, MBAP frames) and the RTU slave
(`gateway.plc.rtu`, serial-line frames) cut their byte stream into requests themselves and hand
each request PDU to `ScreenedRequestHandler.screen_and_queue`:

1. `modbus_conformance.screen_request` decides per the specification (exception 1, 3 or 2 and a
   ``modbus_refused`` event), so a refused request never reaches pymodbus or the register map;
2. an accepted one is decoded by pymodbus's decoder and queued;
3. the queue is served in arrival order against the front end's action hook
   (``datastore_update`` -> `ModbusFrontEnd.on_access`), so a pulse written 1 then 0 in two
   pipelined frames is two events in that order;
4. the answer is framed with the server's framer (MBAP or RTU) and sent, unless the request
   needs none (an RTU broadcast).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass
from typing import Any

from pymodbus.constants import ExcCodes
from pymodbus.pdu import ExceptionResponse, ModbusPDU
from pymodbus.server.requesthandler import ServerRequestHandler

from gateway.plc.modbus_conformance import ILLEGAL_DATA_VALUE, Screened, screen_request
from gateway.plc.register_map import Table, table_span

#: The extent of each table of the register map (addresses 0..span-1), for the screening.
SPANS = {t: table_span(t) for t in Table}


@dataclass(frozen=True)
class Pending:
    """One queued item: a request to execute, or a ready exception response."""

    pdu: ModbusPDU
    execute: bool
    #: False: executed without an answer (RTU broadcast).
    answer: bool = True
    #: The unit id the answer carries (the request's; the executing device may differ).
    reply_unit: int = 0


class ScreenedRequestHandler(ServerRequestHandler):
    """A pymodbus request handler that frames requests itself (subclasses) and serves them screened."""

    def __init__(self, owner: Any) -> None:
        super().__init__(owner, owner.trace_packet, owner.trace_pdu, owner.trace_connect)
        self.owner = owner
        self.peer = "?"
        self.may_write = False
        self._pending: deque[Pending] = deque()
        self._worker = None
        self._closed = False

    def record(self, kind: str, message: str, level: int = logging.WARNING, **fields: Any) -> None:
        """Record an event (and a rate-limited log line): the server's business."""
        raise NotImplementedError

    # -- screening ---------------------------------------------------------------------------------------------

    def screen_and_queue(self, tid: int, unit: int, pdu: bytes, *, answer: bool = True,
                         device_id: int | None = None) -> bool:
        """Screen one request PDU; queue it (True) or refuse it with its exception (False).

        `device_id`: the device of the front end that executes it (default: `unit`).
        """
        screened = screen_request(pdu, SPANS, self.may_write)
        if screened.refusal is not None:
            self.refuse(tid, unit, screened, screened.refusal.exception, screened.refusal.reason, answer=answer)
            return False
        request = self.owner.decoder.decode(pdu)
        if request is None:  # screened, so pymodbus should decode it; never let it guess
            self.refuse(tid, unit, screened, ILLEGAL_DATA_VALUE, "request could not be decoded", answer=answer)
            return False
        request.dev_id = unit if device_id is None else device_id
        request.transaction_id = tid
        self._queue(Pending(request, True, answer, unit))
        return True

    def refuse(self, tid: int, unit: int, screened: Screened, code: int, reason: str, *, answer: bool = True) -> None:
        """A `modbus_refused` event, and the exception response unless no answer is due."""
        fields: dict[str, Any] = {"peer": self.peer, "function_code": screened.function_code, "exception": code}
        if screened.address is not None:
            fields.update(address=screened.address, count=screened.count)
        if not answer:
            fields["answered"] = False
        self.record("modbus_refused", reason, **fields)
        if answer:
            response = ExceptionResponse(screened.function_code & 0x7F, code, device_id=unit, transaction=tid)
            self._queue(Pending(response, False, True, unit))

    # -- serving -----------------------------------------------------------------------------------------------

    @property
    def queued(self) -> int:
        """Requests and answers waiting to be served."""
        return len(self._pending)

    def _queue(self, item: Pending) -> None:
        self._pending.append(item)
        if self._worker is None:
            self._worker = self.loop.create_task(self._serve(), name=f"modbus {self.peer}")

    def _dequeued(self) -> None:
        """Called after each item leaves the queue (the TCP handler resumes reading here)."""

    async def _serve(self) -> None:
        try:
            while self._pending and not self._closed:
                item = self._pending.popleft()
                self._dequeued()
                if not item.execute:
                    self.send(self.framer.buildFrame(item.pdu))
                    continue
                response = await self._execute(item.pdu)
                response.dev_id = item.reply_unit
                # traced also when it is not sent (a broadcast): the front end pairs the hook's refusals
                # with the exception responses they produce
                response = self.trace_pdu(True, response)
                if item.answer:
                    self.send(self.framer.buildFrame(response))
        finally:
            self._worker = None

    async def _execute(self, request: ModbusPDU) -> ModbusPDU:
        try:
            response = await request.datastore_update(self.server.context, request.dev_id)
        except Exception as exc:  # a fault behind the hook answers exception 4, it never ends the server
            self.record("modbus_internal_error", f"{type(exc).__name__}: {exc} while serving function "
                        f"{request.function_code} for {self.peer}", level=logging.ERROR, peer=self.peer,
                        function_code=request.function_code, exception=int(ExcCodes.DEVICE_FAILURE))
            response = ExceptionResponse(request.function_code, ExcCodes.DEVICE_FAILURE)
        response.transaction_id = request.transaction_id
        response.dev_id = request.dev_id
        return response
