"""Modbus register codecs: 32- and 64-bit values in 16-bit registers under four word orders.

A value's big-endian bytes are labelled A B C D (32 bit) or A..H (64 bit). The word order
names the byte order across the registers, as most PLC and HMI vendors name it:

=====  ============================  ================================
order  32-bit registers (hi, lo)     meaning
=====  ============================  ================================
ABCD   [AB] [CD]                     big-endian words, big-endian bytes (Modbus default)
CDAB   [CD] [AB]                     word swap (little-endian words)
BADC   [BA] [DC]                     byte swap inside each word
DCBA   [DC] [BA]                     fully little-endian
=====  ============================  ================================

64-bit values extend the same rule: CDAB reverses the word order, BADC swaps bytes in each
word, DCBA does both.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Sequence

from protocol.errors import RegisterCodecError


class WordOrder(enum.StrEnum):
    """Byte/word order of multi-register values."""

    ABCD = "ABCD"
    CDAB = "CDAB"
    BADC = "BADC"
    DCBA = "DCBA"


_FORMATS = {"f32": ">f", "f64": ">d", "u32": ">I", "i32": ">i"}


def _to_registers(raw: bytes, order: WordOrder) -> list[int]:
    words = [raw[i : i + 2] for i in range(0, len(raw), 2)]
    if order in (WordOrder.CDAB, WordOrder.DCBA):
        words.reverse()
    if order in (WordOrder.BADC, WordOrder.DCBA):
        words = [w[::-1] for w in words]
    return [int.from_bytes(w, "big") for w in words]


def _from_registers(registers: Sequence[int], order: WordOrder) -> bytes:
    if any(not 0 <= r <= 0xFFFF for r in registers):
        raise RegisterCodecError(f"register values must be 0..65535, got {list(registers)}")
    words = [r.to_bytes(2, "big") for r in registers]
    if order in (WordOrder.BADC, WordOrder.DCBA):
        words = [w[::-1] for w in words]
    if order in (WordOrder.CDAB, WordOrder.DCBA):
        words.reverse()
    return b"".join(words)


def register_count(kind: str) -> int:
    """Number of 16-bit registers a value of `kind` (f32, f64, u32, i32, u16, i16) occupies."""
    return {"f32": 2, "u32": 2, "i32": 2, "f64": 4, "u16": 1, "i16": 1, "bool": 1}[kind]


def encode_value(kind: str, value: float | int, order: WordOrder = WordOrder.ABCD) -> list[int]:
    """Encode a value as registers; raises RegisterCodecError when it does not fit its type."""
    if kind == "u16":
        if not 0 <= int(value) <= 0xFFFF:
            raise RegisterCodecError(f"{value} does not fit u16")
        return [int(value)]
    if kind == "i16":
        if not -0x8000 <= int(value) <= 0x7FFF:
            raise RegisterCodecError(f"{value} does not fit i16")
        return [int(value) & 0xFFFF]
    try:
        fmt = _FORMATS[kind]
    except KeyError:
        raise RegisterCodecError(f"unknown register type {kind!r}") from None
    if kind == "f32" and math.isfinite(value) and abs(value) > 3.4028234663852886e38:
        raise RegisterCodecError(f"{value} overflows float32")
    try:
        raw = struct.pack(fmt, value)
    except (struct.error, OverflowError) as exc:
        raise RegisterCodecError(f"{value} does not fit {kind}: {exc}") from None
    return _to_registers(raw, WordOrder(order))


def decode_value(kind: str, registers: Sequence[int], order: WordOrder = WordOrder.ABCD) -> float | int:
    """Decode registers into a value of `kind`."""
    if len(registers) != register_count(kind):
        raise RegisterCodecError(f"{kind} needs {register_count(kind)} registers, got {len(registers)}")
    if kind == "u16":
        return int(_from_registers(registers, WordOrder.ABCD).hex(), 16)
    if kind == "i16":
        return struct.unpack(">h", _from_registers(registers, WordOrder.ABCD))[0]
    if kind not in _FORMATS:
        raise RegisterCodecError(f"unknown register type {kind!r}")
    return struct.unpack(_FORMATS[kind], _from_registers(registers, WordOrder(order)))[0]


def encode_f32(value: float, order: WordOrder = WordOrder.ABCD) -> list[int]:
    """Two registers holding an IEEE 754 float32."""
    return encode_value("f32", value, order)


def decode_f32(registers: Sequence[int], order: WordOrder = WordOrder.ABCD) -> float:
    """Float32 from two registers."""
    return float(decode_value("f32", registers, order))


def encode_f64(value: float, order: WordOrder = WordOrder.ABCD) -> list[int]:
    """Four registers holding an IEEE 754 float64."""
    return encode_value("f64", value, order)


def decode_f64(registers: Sequence[int], order: WordOrder = WordOrder.ABCD) -> float:
    """Float64 from four registers."""
    return float(decode_value("f64", registers, order))


def float32_spacing(value: float) -> float:
    """Distance from |value| to the next float32 (its rounding step is half of it)."""
    a = abs(float(value))
    bits = struct.unpack(">I", struct.pack(">f", a))[0]
    next_up = struct.unpack(">f", struct.pack(">I", bits + 1))[0]
    return next_up - struct.unpack(">f", struct.pack(">f", a))[0]
