"""The Automation Interface I/O image: golden bit positions, Modbus map, round trips, malformed input."""

from __future__ import annotations

import pytest

from protocol.errors import ProtocolError
from protocol.io_lines import (
    COIL_BASE,
    CONFIRMED_GO,
    DISCRETE_INPUT_BASE,
    INPUT_COUNT,
    INPUT_LINES,
    OUTPUT_COUNT,
    OUTPUT_LINES,
    POSITION_REACHED,
    PROGRAM_ACTIVE,
    IOImageError,
    Line,
    coils_from_outputs,
    input_bit,
    inputs_from_discrete,
    output_bit,
    pack_inputs,
    pack_outputs,
    unpack_inputs,
    unpack_outputs,
    write_coils,
)


def test_bit_positions_are_the_documented_layout():
    assert {line: input_bit(line) for line in INPUT_LINES} == {
        Line.DIG_IN_1: 0, Line.DIG_IN_2: 1, Line.DIG_IN_3: 2, Line.HALT: 3, Line.WATCHDOG: 4}
    assert {line: output_bit(line) for line in OUTPUT_LINES} == {
        Line.DIG_OUT_1: 0, Line.DIG_OUT_2: 1, Line.DIG_OUT_3: 2, Line.HEARTBEAT: 3}
    assert (PROGRAM_ACTIVE, POSITION_REACHED, CONFIRMED_GO) == (Line.DIG_IN_1, Line.DIG_IN_2, Line.DIG_OUT_1)
    assert (DISCRETE_INPUT_BASE, INPUT_COUNT, COIL_BASE, OUTPUT_COUNT) == (0, 5, 0, 4)


def test_golden_images():
    assert pack_outputs({Line.DIG_OUT_1: True, Line.HEARTBEAT: True}) == 0b1001
    assert pack_inputs({Line.HALT: True, Line.WATCHDOG: True}) == 0b11000
    assert pack_inputs({Line.DIG_IN_1: True, Line.DIG_IN_2: True, Line.HALT: False}) == 0b00011
    assert unpack_inputs(0b11000) == {Line.DIG_IN_1: False, Line.DIG_IN_2: False, Line.DIG_IN_3: False,
                                      Line.HALT: True, Line.WATCHDOG: True}
    assert unpack_outputs(0b1001) == {Line.DIG_OUT_1: True, Line.DIG_OUT_2: False, Line.DIG_OUT_3: False,
                                      Line.HEARTBEAT: True}
    assert unpack_inputs(0xE0) == dict.fromkeys(INPUT_LINES, False)  # spare bits 5..7 are ignored


@pytest.mark.parametrize("image", range(32))
def test_input_image_round_trip(image):
    assert pack_inputs(unpack_inputs(image)) == image


@pytest.mark.parametrize("image", range(16))
def test_output_image_round_trip_and_coils(image):
    assert pack_outputs(unpack_outputs(image)) == image
    coils = coils_from_outputs(image)
    assert len(coils) == OUTPUT_COUNT and write_coils(0, COIL_BASE, coils) == image


def test_discrete_inputs_and_coil_writes():
    # pymodbus pads a read of 5 discrete inputs to 8 bits
    assert inputs_from_discrete([True, False, False, True, True, False, False, False]) == 0b11001
    assert coils_from_outputs(0b1001) == [True, False, False, True]
    assert write_coils(0b1001, 3, [False]) == 0b0001  # FC 5 on HEARTBEAT
    assert write_coils(0b0000, 1, [True, True]) == 0b0110


@pytest.mark.parametrize(("call", "message"), [
    (lambda: unpack_inputs(256), "one byte"),
    (lambda: unpack_inputs(-1), "one byte"),
    (lambda: unpack_outputs(True), "one byte"),
    (lambda: unpack_outputs("3"), "one byte"),
    (lambda: coils_from_outputs(0x100), "one byte"),
    (lambda: inputs_from_discrete([True, False]), "5 discrete inputs, got 2"),
    (lambda: write_coils(0, 3, [True, True]), "coils 3..4 outside the output image"),
    (lambda: write_coils(0, -1, [True]), "outside the output image"),
    (lambda: pack_outputs({Line.HALT: True}), "halt not in the output image"),
    (lambda: pack_inputs({Line.HEARTBEAT: True}), "heartbeat not in the input image"),
    (lambda: input_bit(Line.DIG_OUT_1), "dig_out_1 is not an input line"),
    (lambda: output_bit(Line.WATCHDOG), "watchdog is not an output line"),
])
def test_malformed_input_raises_protocol_error(call, message):
    with pytest.raises(IOImageError, match=message) as info:
        call()
    assert isinstance(info.value, ProtocolError)
