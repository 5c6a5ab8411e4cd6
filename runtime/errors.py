"""The gateway's error hierarchy. Messages tell an operator what happened and what to do.

`GatewayError` and the codecs' `ProtocolError` both derive from `protocol.errors.CellError`, the
one root of every deliberate error; the CLI reports any of them as a one-line message.
"""

from __future__ import annotations

from protocol.errors import CellError


class GatewayError(CellError):
    """Base of every error the gateway (and the shared runtime and simulators) raises on purpose."""


class ConfigError(GatewayError):
    """A configuration file or value is missing or wrong."""


class InputDataError(GatewayError):
    """User-supplied data (a CSV, a JSON document, a plan) is malformed or insufficient."""


class TransportError(GatewayError):
    """A link to a device or the plant bus failed."""


class DeviceTimeout(GatewayError):
    """A device did not answer within its timeout."""
