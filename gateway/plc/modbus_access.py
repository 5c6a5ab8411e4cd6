"""Who may connect to the PLC link and who may write: client networks, connection limit, idle timeout.

`AccessPolicy` is data (built from `[plc]` by the composition root); `ConnectionGuard` applies it
to the connections of one Modbus server: it admits or refuses each new connection, keeps the
connection limit, and records every refusal as an event (log lines rate-limited).

Connection limit: when `max_connections` are open and another allowed client connects, a
connection that has not yet sent one valid request is closed to make room: the oldest such
connection of the client address holding the most connections (a flood of silent connections
from one host only ever displaces itself, never a working PLC or another host's newcomer). When
every open connection has done real work, the newcomer is refused.
"""

from __future__ import annotations

import ipaddress
import logging
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

from gateway.plc.events import EventLog
from gateway.plc.log_limit import RateLimitedEvents
from runtime.errors import ConfigError

Network = ipaddress.IPv4Network | ipaddress.IPv6Network
Address = ipaddress.IPv4Address | ipaddress.IPv6Address

#: The loopback networks: the default allow-list (a cell that names no network serves this host only).
LOOPBACK = ("127.0.0.0/8", "::1/128")

_log = logging.getLogger("gateway.plc")


def parse_networks(values: Iterable[str], what: str) -> tuple[Network, ...]:
    """CIDR networks (a bare address is a /32 or /128); raises ConfigError naming the bad entry."""
    networks = []
    for value in values:
        if not isinstance(value, str):
            raise ConfigError(f"{what}: {value!r} is not a string; write networks as \"192.168.10.0/24\"")
        try:
            networks.append(ipaddress.ip_network(value.strip(), strict=True))
        except ValueError as exc:
            raise ConfigError(f"{what}: {value!r} is not a CIDR network ({exc}); e.g. \"192.168.10.20/32\" "
                              "for one host, \"192.168.10.0/24\" for a subnet") from None
    return tuple(networks)


def peer_address(host: str) -> Address | None:
    """The client's address from asyncio's peername (IPv4-mapped IPv6 as IPv4); None if not an IP."""
    try:
        address = ipaddress.ip_address(host.split("%", 1)[0])
    except ValueError:
        return None
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        return address.ipv4_mapped
    return address


@dataclass(frozen=True)
class AccessPolicy:
    """Access control of one Modbus server (see the module docstring)."""

    allow: tuple[Network, ...] = field(default_factory=lambda: parse_networks(LOOPBACK, "allow"))
    write_allow: tuple[Network, ...] = field(default_factory=lambda: parse_networks(LOOPBACK, "write_allow"))
    max_connections: int = 16
    #: Seconds (cell time) without a request after which a client is disconnected; 0 = never.
    idle_timeout_s: float = 60.0
    #: Modbus/TCP Security: roles (from the client certificate) that may write; None = plain TCP.
    write_roles: frozenset[str] | None = None

    @staticmethod
    def _member(address: Address | None, networks: tuple[Network, ...]) -> bool:
        return address is not None and any(address.version == n.version and address in n for n in networks)

    def admits(self, address: Address | None) -> bool:
        """May this client connect?"""
        return self._member(address, self.allow)

    def may_write(self, address: Address | None, role: str | None = None) -> bool:
        """May this client write? Its network must be in write_allow and, with TLS, its role in write_roles."""
        if not self._member(address, self.write_allow):
            return False
        return self.write_roles is None or (role is not None and role in self.write_roles)


class GuardedConnection(Protocol):
    """What the guard needs of a connection."""

    peer: str
    host: str
    established: bool
    opened_at: float

    def drop(self, reason: str) -> None:
        """Close the connection at once."""
        ...


class ConnectionGuard:
    """Applies an AccessPolicy to the connections of one server; records refusals as events."""

    def __init__(self, policy: AccessPolicy, events: EventLog, server_name: str = "Modbus TCP") -> None:
        self.policy = policy
        self.events = events
        self.server_name = server_name
        self._recorder = RateLimitedEvents(events, _log)
        self.connections: list[GuardedConnection] = []
        #: Counters for diagnostics and the benchmark.
        self.refused = 0
        self.evicted = 0

    def record(self, kind: str, message: str, level: int = logging.WARNING, **fields: Any) -> None:
        """Record an event; its log line at most once per kind and interval."""
        self._recorder.record(kind, message, level, **fields)

    def admit(self, connection: GuardedConnection, address: Address | None) -> bool:
        """Admit a new connection (True) or refuse it (False: the caller closes it at once)."""
        if not self.policy.admits(address):
            self.refused += 1
            self.record("modbus_connection_refused", f"{self.server_name}: client {connection.peer} is not in "
                        "plc.allow; connection closed", peer=connection.peer)
            return False
        if len(self.connections) >= self.policy.max_connections:
            silent = [c for c in self.connections if not c.established]
            if not silent:
                self.refused += 1
                self.record("modbus_connection_refused", f"{self.server_name}: {len(self.connections)} connections "
                            f"open (plc.max_connections); client {connection.peer} refused", peer=connection.peer)
                return False
            per_host = Counter(c.host for c in self.connections)
            oldest = min(silent, key=lambda c: (-per_host[c.host], c.opened_at))
            self.evicted += 1
            self.record("modbus_connection_closed", f"{self.server_name}: connection limit reached; closed "
                        f"{oldest.peer}, which had not sent a request yet, for {connection.peer}",
                        peer=oldest.peer, reason="limit")
            self.forget(oldest)
            oldest.drop("connection limit")
        self.connections.append(connection)
        return True

    def forget(self, connection: GuardedConnection) -> None:
        """The connection is closed (idempotent)."""
        if connection in self.connections:
            self.connections.remove(connection)
