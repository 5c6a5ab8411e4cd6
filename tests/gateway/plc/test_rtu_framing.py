"""The RTU frame splitter on its own: frame ends by length, by silence, and resynchronisation."""

from __future__ import annotations

import struct

from gateway.plc.rtu_framing import Discarded, RtuDeframer, RtuFrame, request_length
from tests.gateway.plc.test_rtu import rtu


def ours(unit: int) -> bool:
    return unit in (0, 1)


def test_request_lengths_follow_the_function_codes():
    assert [request_length(rtu(struct.pack(">BHH", fc, 0, 1))) for fc in (1, 2, 3, 4, 5, 6)] == [8] * 6
    assert request_length(rtu(struct.pack(">BHHBHH", 16, 10, 2, 4, 1, 2))) == 13
    assert request_length(rtu(struct.pack(">BHHBB", 15, 0, 2, 1, 3))) == 10
    assert request_length(rtu(struct.pack(">BHHH", 22, 0, 0xFFFF, 0))) == 10
    assert request_length(rtu(struct.pack(">BHHHHBH", 23, 0, 1, 10, 1, 2, 7))) == 15
    assert request_length(b"\x01\x10\x00\x0a\x00") is None  # the byte count is not in yet
    assert request_length(rtu(b"\x08\x00\x00\x12\x34")) is None  # diagnostics: any length, ends at the silence


def test_frames_of_known_length_need_no_silence_and_unknown_ones_end_at_it():
    d = RtuDeframer(ours)
    read, diagnostics = rtu(struct.pack(">BHH", 3, 0, 1)), rtu(b"\x08\x00\x00\x12\x34")
    assert d.feed(read + read[:5]) == [RtuFrame(1, read[1:-2])]
    assert d.feed(read[5:] + diagnostics) == [RtuFrame(1, read[1:-2])]
    assert d.pending == len(diagnostics)
    assert d.end_of_frame() == [RtuFrame(1, diagnostics[1:-2])]
    assert d.pending == 0


def test_garbage_and_bad_crcs_are_discarded_and_the_next_frame_is_found():
    d = RtuDeframer(ours)
    good = rtu(struct.pack(">BHH", 6, 0, 3))
    bad = bytearray(good)
    bad[3] ^= 0x40
    assert d.feed(bytes(bad) + b"\x07\x01\x03" + good) == []
    assert d.end_of_frame() == [Discarded(11, "CRC check failed"), RtuFrame(1, good[1:-2])]
    # a frame for another slave inside garbage is not looked for; at offset 0 it is a frame
    other = rtu(struct.pack(">BHH", 3, 0, 1), unit=9)
    assert d.feed(b"\xff" + other) == [] and d.end_of_frame() == [Discarded(9, "CRC check failed")]
    assert d.feed(other) == [RtuFrame(9, other[1:-2])]


def test_a_line_that_never_goes_quiet_cannot_wedge_the_slave():
    d = RtuDeframer(ours)
    noise = bytes([0x02, 0x10, 0x00, 0x00, 0x00, 0x7B, 0xF6]) * 80  # a "frame" announcing 255 more bytes, forever
    items = d.feed(noise)
    assert items == [Discarded(len(noise), "CRC check failed")] and d.pending == 0
    good = rtu(struct.pack(">BHH", 3, 0, 1))
    assert d.feed(good) == [RtuFrame(1, good[1:-2])]
