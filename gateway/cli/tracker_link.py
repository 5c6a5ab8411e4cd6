"""The cell configuration and Zenoh session of the tracker tools (`gateway tracker`, `gateway sim tracker`).

Both read the cell's own configuration file (`--config FILE`, the strict schema of `gateway up`,
gateway/cell_config.py; without one, the built-in cell) and take from it the Zenoh endpoint, the
key prefix and tracker id, the [tracker] link settings, [sim.tracker] and, on a secure cell,
[zenoh.tls] / [zenoh.acl] (docs/zenoh-security.md):

=====================  ==================================  =========================================
tool                   plain TCP (no [zenoh.tls])          mutual TLS
=====================  ==================================  =========================================
`gateway tracker`      connects to the endpoint            connects to the cell's router with the
                                                           gateway's certificate ([zenoh.tls]
                                                           certificate): only the gateway role may
                                                           command the tracker
`gateway sim tracker`  listens on the endpoint (it is the  connects to the cell's router with the
                       cell's router, as the simulated     tracker's certificate ([zenoh.tls]
                       side of `gateway up` is)            tracker_certificate)
=====================  ==================================  =========================================

`--cert FILE --key FILE` present another certificate (e.g. a commissioning engineer's own, whose
common name the cell's [zenoh.acl] lists under that role); `--endpoint` overrides the endpoint.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from typing import Literal

from gateway.cell_config import CellConfig
from gateway.cli.common import CliFailure
from runtime.errors import ConfigError, TransportError
from runtime.zenoh_session import ZenohEndpoints, open_session

Role = Literal["gateway", "tracker"]


@dataclasses.dataclass(frozen=True)
class ToolSession:
    """How a tracker tool meets the cell on Zenoh."""

    endpoints: ZenohEndpoints
    #: "plain TCP" or "mutual TLS as CN=..."
    security: str
    #: The certificate presented (None on plain TCP).
    certificate: str | None = None


def add_link_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by `tracker` and `sim tracker`."""
    parser.add_argument("--config", metavar="FILE",
                        help="the cell's configuration (the schema of `gateway up`; default: the built-in cell)")
    parser.add_argument("--endpoint", help="Zenoh endpoint (default: [tracker] endpoint of the config)")
    parser.add_argument("--cert", metavar="FILE", help="TLS certificate to present instead of the config's "
                                                       "(its common name must have this tool's role in [zenoh.acl])")
    parser.add_argument("--key", metavar="FILE", help="the private key of --cert")


def load_link_config(args: argparse.Namespace) -> CellConfig:
    """The cell configuration of `--config` (built-in without), with `--endpoint` applied; ConfigError."""
    from gateway.cell_config import load_config

    config = load_config(args.config)
    if config.tracker.kind == "none":
        raise ConfigError(f"{config.source}: [tracker] kind = \"none\": this cell has no tracker")
    if args.endpoint:
        tls = config.zenoh.tls is not None
        if "/" not in args.endpoint:
            raise ConfigError(f"--endpoint must look like 'tcp/127.0.0.1:7447', got {args.endpoint!r}")
        if tls != args.endpoint.startswith("tls/"):
            raise ConfigError(f"--endpoint {args.endpoint!r} does not match the cell's transport: "
                              + ("its [zenoh.tls] needs a tls/HOST:PORT endpoint" if tls else
                                 "it has no [zenoh.tls] (plain TCP); give --config with the cell's certificates"))
        config = dataclasses.replace(config, tracker=dataclasses.replace(config.tracker, endpoint=args.endpoint))
    if (args.cert is None) != (args.key is None):
        raise ConfigError("--cert and --key go together")
    if args.cert is not None and config.zenoh.tls is None:
        raise ConfigError("--cert/--key need a cell with [zenoh.tls] (a tls/ endpoint); this one is plain TCP")
    return config


def tool_session(config: CellConfig, role: Role, args: argparse.Namespace, *, listen_plain: bool) -> ToolSession:
    """The session of a tool acting as `role`: on plain TCP it listens (`listen_plain`) or connects; under
    TLS it connects to the cell's router with the role's certificate (checked against [zenoh.acl])."""
    from gateway.zenoh_security import check_role, client_endpoints, role_identity, router_endpoints

    if config.zenoh.tls is None:
        endpoints = router_endpoints(config) if listen_plain else client_endpoints(config)
        return ToolSession(endpoints, "plain TCP")
    identity = (args.cert, args.key) if args.cert is not None else role_identity(config, role)
    cn = check_role(config, role, identity[0])
    return ToolSession(client_endpoints(config, identity), f"mutual TLS as CN={cn}", identity[0])


def open_tool_session(config: CellConfig, tool: ToolSession):  # -> zenoh.Session
    """Open the session; a refused connection is a CliFailure saying what to check (no traceback)."""
    endpoint = config.tracker.endpoint
    try:
        return open_session(tool.endpoints)
    except TransportError as exc:
        reason = _zenoh_reason(exc)
        if tool.endpoints.listen:
            raise CliFailure(f"cannot listen on {endpoint}: {reason}; is another process (a tracker, a router, "
                             "`gateway up`) using it?") from None
        if tool.certificate is not None:
            tls = config.zenoh.tls
            assert tls is not None
            raise CliFailure(
                f"cannot connect to the cell's Zenoh router at {endpoint} over mutual TLS ({tool.security}, "
                f"certificate {tool.certificate}): {reason}. Check that the router runs (`gateway zenoh router "
                f"--config FILE`, or the plant's) and that the certificate is signed by the cell's CA "
                f"([zenoh.tls] root_ca_certificate {tls.root_ca_certificate})") from None
        raise CliFailure(f"cannot connect to {endpoint} over plain TCP: {reason}. Check that the tracker or the "
                         "cell's router runs there; a secured cell (tls/ endpoint) refuses plain TCP: give "
                         "--config with the cell's [zenoh.tls]") from None


def _zenoh_reason(exc: TransportError) -> str:
    """Zenoh's own message without its source location ("... at /root/.cargo/.../orchestrator.rs:447.")."""
    text = str(exc.__cause__ or exc).strip()
    return re.sub(r"\s+at \S+\.rs:\d+\.*", "", text).rstrip(". ")
