"""The root of every deliberate error in the cell, and the protocol package's errors.

`CellError` is the one root: `ProtocolError` (codecs, here) and `runtime.errors.GatewayError`
(the gateway, the shared runtime, the simulators) derive from it, so a caller that reports any
deliberate failure (the CLI) catches `CellError` once. It lives here because `protocol/` imports
nothing else. Every decoder raises only `ProtocolError`s.
"""

from __future__ import annotations


class CellError(Exception):
    """Root of every error the cell's code raises on purpose; messages say what happened and what to do."""


class ProtocolError(CellError, ValueError):
    """Base of every error raised by `protocol/` codecs and conversions (also a ValueError)."""


class FrameLengthError(ProtocolError):
    """A frame has the wrong number of bytes for its type."""


class FrameValueError(ProtocolError):
    """A field of a frame is out of its range (e.g. a byte field above 255)."""


class InvalidQuaternionError(ProtocolError):
    """A quaternion is not finite or its norm is too far from 1 to be a rotation."""


class InvalidRotationError(ProtocolError):
    """A matrix is not a proper rotation (orthonormal, determinant +1)."""


class ProfileError(ProtocolError):
    """A tracker profile file is missing, malformed or inconsistent."""


class RegisterCodecError(ProtocolError):
    """A Modbus register block has the wrong size or a value does not fit its type."""
