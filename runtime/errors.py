"""The gateway's error hierarchy. Messages tell an operator what happened and what to do.

Codec errors from `protocol/` (ProtocolError) are a separate root; the CLI reports both as a
one-line message.
"""

from __future__ import annotations


class GatewayError(Exception):
    """Base of every error the gateway raises on purpose."""


class ConfigError(GatewayError):
    """A configuration file or value is missing or wrong."""


class InputDataError(GatewayError):
    """User-supplied data (a CSV, a JSON document, a plan) is malformed or insufficient."""


class TransportError(GatewayError):
    """A link to a device or the plant bus failed."""


class DeviceTimeout(GatewayError):
    """A device did not answer within its timeout."""
