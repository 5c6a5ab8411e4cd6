"""The register image: typed values through the map under every word order."""

from __future__ import annotations

import pytest

from gateway.plc.image import RegisterImage
from gateway.plc.register_map import Table
from protocol.registers import WordOrder, decode_value, encode_value


@pytest.mark.parametrize("order", list(WordOrder))
def test_values_are_stored_in_the_configured_word_order(order):
    image = RegisterImage(order)
    image.set("MeasX", 1234.5678)
    image.set("MeasX64", 1234.5678)
    image.set("RunId", 0x12345678)
    assert image.words[Table.INPUT][20:22] == encode_value("f32", 1234.5678, order)
    assert image.words[Table.INPUT][40:44] == encode_value("f64", 1234.5678, order)
    assert decode_value("u32", image.words[Table.INPUT][8:10], order) == 0x12345678
    assert image.get("MeasX64") == 1234.5678
    assert image.get("MeasX") == pytest.approx(1234.5678, abs=1e-4)


def test_bits_and_status_word_and_holding_copies():
    image = RegisterImage()
    image.set("StatusDone", True)
    image.set("StatusError", True)
    image.set("StatusDone", False)
    assert image.words[Table.INPUT][1] == 0b1000
    assert image.words[Table.HOLDING][1] == 0b1000
    image.set("Heartbeat", 513)
    assert image.words[Table.HOLDING][3] == 513
    image.set("Busy", True)
    assert image.bits[Table.DISCRETE][1] is True
    assert image.packed_words(Table.DISCRETE, 0, 1) == [0b10]
