"""Modbus register codecs: golden word orders, round trips, and the float32 rounding at 2500 mm."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.errors import RegisterCodecError
from protocol.registers import WordOrder, decode_value, encode_value, float32_spacing

GOLDEN = [
    # 1.0f = 0x3F800000
    ("f32", 1.0, WordOrder.ABCD, [0x3F80, 0x0000]),
    ("f32", 1.0, WordOrder.CDAB, [0x0000, 0x3F80]),
    ("f32", 1.0, WordOrder.BADC, [0x803F, 0x0000]),
    ("f32", 1.0, WordOrder.DCBA, [0x0000, 0x803F]),
    # 1.0 = 0x3FF0000000000000
    ("f64", 1.0, WordOrder.ABCD, [0x3FF0, 0, 0, 0]),
    ("f64", 1.0, WordOrder.CDAB, [0, 0, 0, 0x3FF0]),
    ("f64", 1.0, WordOrder.BADC, [0xF03F, 0, 0, 0]),
    ("f64", 1.0, WordOrder.DCBA, [0, 0, 0, 0xF03F]),
    # 0x0102030405060708 as f64 bit pattern exercises every word
    ("u32", 0x01020304, WordOrder.ABCD, [0x0102, 0x0304]),
    ("u32", 0x01020304, WordOrder.CDAB, [0x0304, 0x0102]),
    ("u32", 0x01020304, WordOrder.BADC, [0x0201, 0x0403]),
    ("u32", 0x01020304, WordOrder.DCBA, [0x0403, 0x0201]),
    ("i32", -2, WordOrder.ABCD, [0xFFFF, 0xFFFE]),
    ("i32", -2, WordOrder.CDAB, [0xFFFE, 0xFFFF]),
    ("u16", 513, WordOrder.ABCD, [513]),
    ("i16", -1, WordOrder.ABCD, [0xFFFF]),
]


@pytest.mark.parametrize(("kind", "value", "order", "registers"), GOLDEN)
def test_golden_word_orders(kind, value, order, registers) -> None:
    assert encode_value(kind, value, order) == registers
    assert decode_value(kind, registers, order) == value


def test_f64_word_order_moves_every_word() -> None:
    value = struct.unpack(">d", bytes.fromhex("0102030405060708"))[0]
    assert encode_value("f64", value, WordOrder.ABCD) == [0x0102, 0x0304, 0x0506, 0x0708]
    assert encode_value("f64", value, WordOrder.CDAB) == [0x0708, 0x0506, 0x0304, 0x0102]
    assert encode_value("f64", value, WordOrder.BADC) == [0x0201, 0x0403, 0x0605, 0x0807]
    assert encode_value("f64", value, WordOrder.DCBA) == [0x0807, 0x0605, 0x0403, 0x0201]


@pytest.mark.parametrize("order", list(WordOrder))
@given(st.floats(allow_nan=False, width=64))
def test_f64_round_trip(order, value) -> None:
    assert decode_value("f64", encode_value("f64", value, order), order) == value


@pytest.mark.parametrize("order", list(WordOrder))
@given(st.floats(allow_nan=False, width=32))
def test_f32_round_trip(order, value) -> None:
    assert decode_value("f32", encode_value("f32", value, order), order) == value


@pytest.mark.parametrize("order", list(WordOrder))
@given(st.integers(-(2**31), 2**31 - 1))
def test_i32_round_trip(order, value) -> None:
    assert decode_value("i32", encode_value("i32", value, order), order) == value


@pytest.mark.parametrize(("kind", "value"), [("u16", 70000), ("u16", -1), ("i16", 40000), ("u32", -1),
                                             ("u32", 2**32), ("i32", 2**31), ("f32", 1e39)])
def test_out_of_range_values_are_refused(kind, value) -> None:
    with pytest.raises(RegisterCodecError):
        encode_value(kind, value)


def test_wrong_register_counts_and_values_are_refused() -> None:
    with pytest.raises(RegisterCodecError):
        decode_value("f32", [0])
    with pytest.raises(RegisterCodecError):
        decode_value("u32", [0, 70000])
    with pytest.raises(RegisterCodecError):
        encode_value("f16", 1.0)


def test_float32_rounding_at_2500_mm_is_a_quarter_micrometre() -> None:
    # Between 2048 and 4096 mm float32 has exponent 11: spacing 2**(11-23) mm = 0.244 um.
    assert float32_spacing(2500.0) == 2.0**-12
    rng = np.random.default_rng(3)
    values = rng.uniform(2048.0, 4096.0, 10_000)
    rounded = np.array([decode_value("f32", encode_value("f32", v)) for v in values])
    worst_um = float(np.max(np.abs(rounded - values))) * 1000.0
    assert worst_um <= 2.0**-13 * 1000.0  # half a spacing: 0.122 um
    assert worst_um > 0.1  # and the bound is actually reached, not a loose one
