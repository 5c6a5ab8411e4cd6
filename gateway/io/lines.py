"""The Automation Interface lines (SPEC 4.3) and their bit positions in the I/O image.

Every backend moves one input byte (module -> gateway) and one output byte (gateway -> module):

    input image   bit 0 DIG IN 1   robot program active      (robot $OUT[2])
                  bit 1 DIG IN 2   position reached / done   (robot $OUT[3])
                  bit 2 DIG IN 3   spare
                  bit 3 HALT       1 at rest, 0 when the probe tip touches
                  bit 4 WATCHDOG   1 while the Automation Interface <-> gateway link is alive
    output image  bit 0 DIG OUT 1  confirmed go              (robot $IN[1])
                  bit 1 DIG OUT 2  spare
                  bit 2 DIG OUT 3  spare
                  bit 3 HEARTBEAT  toggled by the gateway; WATCHDOG falls when it stops toggling

On Modbus the input image is discrete inputs 0..4 and the output image coils 0..3; on CANopen
(CiA 401) they are 0x6000:01 (TPDO1) and 0x6200:01 (RPDO1).
"""

from __future__ import annotations

from enum import StrEnum


class Line(StrEnum):
    """One digital line of the Automation Interface, named as in the tracker manual."""

    DIG_IN_1 = "dig_in_1"
    DIG_IN_2 = "dig_in_2"
    DIG_IN_3 = "dig_in_3"
    HALT = "halt"
    WATCHDOG = "watchdog"
    DIG_OUT_1 = "dig_out_1"
    DIG_OUT_2 = "dig_out_2"
    DIG_OUT_3 = "dig_out_3"
    HEARTBEAT = "heartbeat"


#: Lines read by the gateway, by bit position in the input image.
INPUT_LINES: tuple[Line, ...] = (Line.DIG_IN_1, Line.DIG_IN_2, Line.DIG_IN_3, Line.HALT, Line.WATCHDOG)
#: Lines written by the gateway, by bit position in the output image.
OUTPUT_LINES: tuple[Line, ...] = (Line.DIG_OUT_1, Line.DIG_OUT_2, Line.DIG_OUT_3, Line.HEARTBEAT)

#: Domain aliases used by the robot handshake.
PROGRAM_ACTIVE = Line.DIG_IN_1
POSITION_REACHED = Line.DIG_IN_2
CONFIRMED_GO = Line.DIG_OUT_1


def input_bit(line: Line) -> int:
    """Bit position of an input line in the input image."""
    return INPUT_LINES.index(line)


def output_bit(line: Line) -> int:
    """Bit position of an output line in the output image."""
    return OUTPUT_LINES.index(line)


def unpack_inputs(image: int) -> dict[Line, bool]:
    """Input image byte -> level of every input line."""
    return {line: bool(image >> i & 1) for i, line in enumerate(INPUT_LINES)}


def pack_outputs(levels: dict[Line, bool]) -> int:
    """Level of every output line -> output image byte."""
    return sum(1 << i for i, line in enumerate(OUTPUT_LINES) if levels.get(line, False))
