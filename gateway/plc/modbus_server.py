"""The PLC link's Modbus servers: the register-map front end (pymodbus SimDevice action hook) and their start/stop.

pymodbus calls the hook for every read and every write *before* it stores anything, so each
write is an event: the front end validates it against the register map, decodes it into the
register image and, on a 0 -> 1 write of PlcActionRequest, calls the handshake from inside that
very request. A pulse written as 1 then 0 in two consecutive requests is two events; no polling
loop looks for edges. Reads are answered from the register image.

On Modbus TCP, Modbus/TCP Security and the RTU slave every request is screened first
(`gateway.plc.modbus_guard`, `gateway.plc.rtu`, both through `gateway.plc.modbus_requests` and
`gateway.plc.modbus_conformance`): unsupported function codes, bad quantities and values,
addresses outside the map and writes from read-only clients never reach pymodbus or the hook.
Every table is declared over addresses 0..SERVED_RANGE-1 so that every request there reaches
the hook: the map, not pymodbus, decides what is undefined or read-only. The server's
``trace_pdu`` hook sees every exception response sent, so a refusal of the stack would be
recorded too.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import ssl
from dataclasses import dataclass

from pymodbus.constants import ExcCodes
from pymodbus.pdu import ExceptionResponse, ModbusPDU
from pymodbus.simulator import DataType, SimData, SimDevice

from gateway.plc.accept_errors import AcceptErrorWatch
from gateway.plc.events import EventLog
from gateway.plc.handshake import Handshake
from gateway.plc.image import RegisterImage
from gateway.plc.log_limit import RateLimitedEvents
from gateway.plc.modbus_access import AccessPolicy, ConnectionGuard, parse_networks
from gateway.plc.modbus_guard import GuardedModbusServer
from gateway.plc.modbus_tls import TlsSettings, server_context
from gateway.plc.register_map import REGISTER_MAP, Table, entry, table_span, writable_owner
from runtime.errors import TransportError

_READ_TABLE = {1: Table.COIL, 2: Table.DISCRETE, 3: Table.HOLDING, 4: Table.INPUT,
               5: Table.COIL, 15: Table.COIL, 6: Table.HOLDING, 16: Table.HOLDING, 22: Table.HOLDING,
               23: Table.HOLDING}
_REQUEST = entry("PlcActionRequest")
_ABORT = entry("PlcAbortRequest")
_SPANS = {t: table_span(t) for t in Table}


#: Addresses 0..SERVED_RANGE-1 of every table reach the hook (a multiple of 16).
SERVED_RANGE = 4096


def _simdata(size: int) -> tuple[list[SimData], list[SimData], list[SimData], list[SimData]]:
    def bits() -> list[SimData]:
        return [SimData(0, values=[False] * size, datatype=DataType.BITS)]

    def regs() -> list[SimData]:
        return [SimData(0, values=[0] * size, datatype=DataType.REGISTERS)]

    return (bits(), bits(), regs(), regs())


class ModbusFrontEnd:
    """The SimDevice action hook: map validation, image reads/writes, request edges."""

    def __init__(self, image: RegisterImage, handshake: Handshake, events: EventLog, unit_id: int = 1) -> None:
        if not 0 <= unit_id <= 247:
            raise ValueError(f"Modbus unit id must be 0..247, got {unit_id}")
        self.image = image
        self.handshake = handshake
        self.events = events
        self._recorder = RateLimitedEvents(events, logging.getLogger("gateway.plc"))
        self.unit_id = unit_id
        #: Requests served (reads and writes), for diagnostics.
        self.requests = 0
        self._hook_refusals = 0

    def sim_devices(self) -> list[SimDevice]:
        """The devices to hand to a pymodbus server: the PLC's unit id, plus a catch-all refusing others."""
        devices = [SimDevice(id=self.unit_id, simdata=_simdata(SERVED_RANGE), action=self.on_access)]
        if self.unit_id != 0:
            devices.append(SimDevice(id=0, simdata=_simdata(16), action=self._wrong_unit))
        return devices

    def trace_pdu(self, sending: bool, pdu: ModbusPDU) -> ModbusPDU:
        """pymodbus trace hook: records exception responses the stack sent without asking the hook."""
        if sending and isinstance(pdu, ExceptionResponse):
            if self._hook_refusals:
                self._hook_refusals -= 1
            else:
                self._record_refusal("refused by the Modbus stack (address outside the served range, unsupported "
                                     "function or undecodable request)", function_code=pdu.function_code & 0x7F,
                                     exception=int(pdu.exception_code))
        return pdu

    async def _wrong_unit(self, function_code, start_address, address, count, registers, values):
        self._refuse(function_code, address, count, ExcCodes.GATEWAY_NO_RESPONSE,
                     f"request for another unit id; this gateway answers unit id {self.unit_id}")
        return ExcCodes.GATEWAY_NO_RESPONSE

    def _refuse(self, function_code: int, address: int, count: int, code: ExcCodes, reason: str) -> ExcCodes:
        self._hook_refusals += 1
        self._record_refusal(reason, function_code=function_code, address=address, count=count, exception=int(code))
        return code

    def _record_refusal(self, reason: str, **fields) -> None:
        """A `modbus_refused` event; its log line at most once per 10 s (cell time) with a count."""
        self._recorder.record("modbus_refused", reason, logging.WARNING, **fields)

    async def on_access(self, function_code: int, start_address: int, address: int, count: int,
                        registers: list[int], values: list[int] | list[bool] | None) -> ExcCodes | None:
        """The SimDevice action: see the module docstring."""
        self.requests += 1
        table = _READ_TABLE.get(function_code)
        if table is None:
            return self._refuse(function_code, address, count, ExcCodes.ILLEGAL_FUNCTION, "unsupported function")
        if values is not None:
            return await self._write(function_code, table, address, list(values))
        return self._read(function_code, table, start_address, address, count, registers)

    def _read(self, function_code: int, table: Table, start_address: int, address: int, count: int,
              registers: list[int]) -> ExcCodes | None:
        span = _SPANS[table]
        if table.is_bit_table:
            # pymodbus passes bit tables as packed 16-bit words: `count` words from address // 16.
            if address >= span:
                return self._refuse(function_code, address, count, ExcCodes.ILLEGAL_ADDRESS,
                                    f"read past the end of the {table} table (last address {span - 1})")
            first = address // 16
            registers[first - start_address : first - start_address + count] = self.image.packed_words(
                table, first, count)
            return None
        if address + count > span:
            return self._refuse(function_code, address, count, ExcCodes.ILLEGAL_ADDRESS,
                                f"read past the end of the {table} table (last address {span - 1})")
        offset = address - start_address
        registers[offset : offset + count] = self.image.words[table][address : address + count]
        return None

    async def _write(self, function_code: int, table: Table, address: int, values: list) -> ExcCodes | None:
        owners = []
        for i in range(len(values)):
            owner = writable_owner(table, address + i)
            if owner is None:
                what = "read-only" if self._defined(table, address + i) else "undefined"
                return self._refuse(function_code, address, len(values), ExcCodes.ILLEGAL_ADDRESS,
                                    f"write to {what} {table} address {address + i}")
            owners.append(owner)
        if table is Table.COIL:
            return await self._write_coils(address, values)
        for i, (owner, value) in enumerate(zip(owners, values, strict=True)):
            if owner.count == 1 and not owner.in_range(int(value)):
                return self._refuse(function_code, address + i, 1, ExcCodes.ILLEGAL_VALUE,
                                    f"{owner.name} = {value} is outside {owner.range_text()}")
        self.image.words[table][address : address + len(values)] = [int(v) for v in values]
        return None

    async def _write_coils(self, address: int, values: list) -> None:
        rising = abort = False
        for i, value in enumerate(values):
            old = self.image.bits[Table.COIL][address + i]
            self.image.bits[Table.COIL][address + i] = bool(value)
            if address + i == _REQUEST.address and bool(value) and not old:
                rising = True
            if address + i == _ABORT.address and bool(value) and not old:
                abort = True
        if abort:  # before a request edge in the same write: the abort is for the running action
            self.handshake.abort_edge()
        if rising:
            await self.handshake.request_edge()
        return None

    @staticmethod
    def _defined(table: Table, address: int) -> bool:
        return any(e.table == table and address in e.addresses for e in REGISTER_MAP)


@dataclass(frozen=True)
class TlsEndpoint:
    """The Modbus/TCP Security server: where it listens and its certificates."""

    host: str
    port: int
    settings: TlsSettings
    #: Client certificate roles that may write (the Modbus Role extension, else the subject's OU).
    write_roles: frozenset[str] = frozenset({"operator"})


class PlcModbusServer:
    """The Modbus servers of the PLC link (async start/stop): plain Modbus TCP and/or Modbus/TCP Security."""

    def __init__(self, front_end: ModbusFrontEnd, host: str = "127.0.0.1", port: int = 5020,
                 policy: AccessPolicy | None = None, tls: TlsEndpoint | None = None, plain_tcp: bool = True) -> None:
        self.front_end = front_end
        self.host = host
        self.port = port
        self.policy = policy or AccessPolicy()
        self.tls = tls
        self.plain_tcp = plain_tcp
        #: The guards of the running servers ("tcp", "tls"): connections, refusal counters.
        self.guards: dict[str, ConnectionGuard] = {}
        self._servers: list[GuardedModbusServer] = []
        self._watches: list[AcceptErrorWatch] = []

    def connection_count(self) -> int:
        """Open line-PLC connections over every running server (plain TCP and TLS)."""
        return sum(len(guard.connections) for guard in self.guards.values())

    @classmethod
    def from_config(cls, front_end: ModbusFrontEnd, plc) -> PlcModbusServer:
        """The servers `[plc]` describes (gateway.cell_config.PlcConfig)."""
        write_allow = plc.allow if plc.write_allow is None else plc.write_allow
        tls = None
        if plc.tls.enabled:
            t = plc.tls
            settings = TlsSettings(t.cert_file, t.key_file, t.ca_file, t.handshake_timeout_s)
            tls = TlsEndpoint(t.host or plc.host, t.port, settings, frozenset(t.write_roles))
        policy = AccessPolicy(parse_networks(plc.allow, "plc.allow"), parse_networks(write_allow, "plc.write_allow"),
                              plc.max_connections, plc.idle_timeout_s)
        return cls(front_end, plc.host, plc.port, policy, tls, plc.plain_tcp)

    async def start(self) -> None:
        """Listen; raises TransportError when a port cannot be bound, ConfigError for unreadable certificates."""
        try:
            if self.plain_tcp:
                await self._listen("tcp", "Modbus TCP", self.host, self.port, self.policy, None, 0.0)
            if self.tls is not None:
                policy = dataclasses.replace(self.policy, write_roles=self.tls.write_roles)
                await self._listen("tls", "Modbus/TCP Security", self.tls.host, self.tls.port, policy,
                                   server_context(self.tls.settings), self.tls.settings.handshake_timeout_s)
        except BaseException:
            await self.stop()
            raise

    async def _listen(self, key: str, name: str, host: str, port: int, policy: AccessPolicy,
                      context: ssl.SSLContext | None, handshake_timeout_s: float) -> None:
        guard = ConnectionGuard(policy, self.front_end.events, name)
        server = GuardedModbusServer(self.front_end, guard, (host, port), context, handshake_timeout_s)
        try:
            await server.serve_forever(background=True)
        except (RuntimeError, OSError) as exc:
            raise TransportError(f"cannot listen for the line PLC on {host}:{port} ({name}: {exc}); "
                                 "is another gateway running, or choose another port") from exc
        self._servers.append(server)
        self.guards[key] = guard
        self._watches.append(AcceptErrorWatch(asyncio.get_running_loop(), server.sockets, guard))
        self.front_end.events.record("modbus_listening", f"{name} on {host}:{port}", host=host, port=port,
                                     tls=context is not None)

    async def stop(self) -> None:
        """Close the servers and their connections."""
        while self._watches:
            self._watches.pop().uninstall()
        while self._servers:
            await self._servers.pop().shutdown()
