"""The protocol package's error hierarchy: every decoder raises only these."""

from __future__ import annotations


class ProtocolError(ValueError):
    """Base of every error raised by `protocol/` codecs and conversions."""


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
