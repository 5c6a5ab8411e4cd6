"""Opening Zenoh sessions with explicit endpoints (the only place that builds a zenoh.Config).

Tests and the demo use explicit ``tcp/127.0.0.1:PORT`` endpoints with multicast scouting off,
so nothing leaves loopback and sessions find each other deterministically. One session listens
(usually the gateway, in router or peer mode); the others connect to it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import zenoh

from runtime.errors import TransportError


@dataclass(frozen=True)
class ZenohEndpoints:
    """Where a session listens and what it connects to."""

    mode: str = "peer"  # "peer", "client" or "router"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    extra: dict[str, str] = field(default_factory=dict)

    def config(self) -> zenoh.Config:
        """The zenoh.Config for these endpoints."""
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        for key, value in self.extra.items():
            conf.insert_json5(key, value)
        return conf


def loopback(port: int) -> str:
    """The TCP loopback endpoint string for a port."""
    return f"tcp/127.0.0.1:{port}"


def open_session(endpoints: ZenohEndpoints) -> zenoh.Session:
    """Open a Zenoh session; raises TransportError with the endpoints on failure."""
    try:
        return zenoh.open(endpoints.config())
    except Exception as exc:  # zenoh raises its own ZError for bad endpoints / busy ports
        raise TransportError(
            f"cannot open Zenoh session (mode {endpoints.mode}, listen {list(endpoints.listen)}, "
            f"connect {list(endpoints.connect)}): {exc}"
        ) from exc
