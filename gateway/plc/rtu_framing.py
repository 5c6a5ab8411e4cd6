"""Modbus RTU framing of requests (MODBUS over Serial Line V1.02, 2.5), as a pure byte-stream splitter.

An RTU frame is ``[unit][function code][data][CRC-16/MODBUS, low byte first]``, 4..256 bytes.
The serial line marks frame ends by silence only (3.5 character times), which a host behind a
UART driver, a USB adapter or a pty sees only roughly. So `RtuDeframer` ends a frame

- by its length, where the function code defines it (`request_length`: every function the
  register map serves, and the fixed-length ones it does not serve): such a frame is taken as
  soon as its last byte is in and its CRC is right, without waiting for the silence;
- otherwise at the silence (`end_of_frame`, called by the slave's silence timer): the bytes
  since the last frame are one frame if their CRC is right (also when their length is not the
  one their function code defines: the screening then answers exception 3, as on TCP).

A frame whose CRC is wrong is discarded without an answer (spec 2.5.1.2). At the silence the
slave resynchronises: it searches the bytes left for a frame (known length, right CRC,
addressed to it) at every offset, so garbage on the line before a good frame costs only the
garbage; whatever is left is discarded (reported as one `Discarded` item). The buffer never
holds more than two maximal frames: beyond that it is resolved as if the line had gone silent,
so a line that never goes quiet cannot wedge the slave.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pymodbus.framer.rtu import FramerRTU

#: Shortest and longest RTU frame (serial line spec 2.5.1: a 253-byte PDU + unit + CRC).
MIN_FRAME, MAX_FRAME = 4, 256
#: Broadcast address: every slave executes the (write) request and none answers (spec 2.2).
BROADCAST = 0
#: Slave addresses; 248..255 are reserved.
FIRST_UNIT, LAST_UNIT = 1, 247


def crc_ok(frame: bytes | bytearray | memoryview) -> bool:
    """True when the last two bytes of `frame` are the CRC-16/MODBUS of the others (low byte first)."""
    return FramerRTU.compute_CRC(bytes(frame[:-2])) == (frame[-2] << 8 | frame[-1])


def with_crc(frame: bytes) -> bytes:
    """`frame` followed by its CRC (low byte first)."""
    return frame + FramerRTU.compute_CRC(frame).to_bytes(2, "big")


def _fixed(size: int) -> Callable[[bytes | bytearray], int | None]:
    return lambda _head: size


def _counted(size: int, at: int) -> Callable[[bytes | bytearray], int | None]:
    """A frame of `size` bytes plus the byte count found at offset `at` (None until that byte is in)."""
    return lambda head: size + head[at] if len(head) > at else None


#: Request frame length by function code (unit + PDU + CRC), Modbus Application Protocol V1.1b3.
_LENGTHS: dict[int, Callable[[bytes | bytearray], int | None]] = {
    **{fc: _fixed(8) for fc in (1, 2, 3, 4, 5, 6)},  # address, quantity or value
    15: _counted(9, 6), 16: _counted(9, 6),  # address, quantity, byte count, values
    22: _fixed(10),  # address, and mask, or mask
    23: _counted(13, 10),  # read address, quantity, write address, quantity, byte count, values
    # not served (answered with exception 1), but of a defined length:
    7: _fixed(4), 11: _fixed(4), 12: _fixed(4), 17: _fixed(4),  # no data
    20: _counted(5, 2), 21: _counted(5, 2),  # byte count, sub-requests
    24: _fixed(6),  # FIFO pointer address
}


def request_length(head: bytes | bytearray) -> int | None:
    """The length of the request frame starting with `head`, or None when its function does not define it
    (FC 8 diagnostics and FC 43 encapsulated transport carry data of any length) or `head` is too short to tell."""
    if len(head) < 2:
        return None
    rule = _LENGTHS.get(head[1])
    return None if rule is None else rule(head)


@dataclass(frozen=True)
class RtuFrame:
    """One request frame with a right CRC."""

    unit: int
    pdu: bytes


@dataclass(frozen=True)
class Discarded:
    """Bytes dropped from the line: a bad CRC, an incomplete frame or garbage."""

    size: int
    reason: str


Item = RtuFrame | Discarded


class RtuDeframer:
    """Splits the received byte stream into `RtuFrame`s and `Discarded` runs (see the module docstring).

    `addressed(unit)`: whether a frame for `unit` concerns this slave; while resynchronising only
    such frames are looked for (a frame for another slave inside garbage is not worth finding).
    """

    def __init__(self, addressed: Callable[[int], bool]) -> None:
        self._addressed = addressed
        self._buffer = bytearray()

    @property
    def pending(self) -> int:
        """Bytes received that are not yet a frame (the slave waits for more or for the silence)."""
        return len(self._buffer)

    @property
    def awaiting_rest(self) -> bool:
        """True when the bytes received start a frame of a defined length whose last bytes are not in yet."""
        head = self._buffer
        if len(head) < 2 or head[1] not in _LENGTHS:
            return False
        size = request_length(head)
        return size is None or len(head) < size <= MAX_FRAME

    def feed(self, data: bytes) -> list[Item]:
        """Add received bytes; return the frames complete by their length (in order)."""
        self._buffer += data
        items: list[Item] = []
        while True:
            size = self._complete()
            if size is None:
                break
            items.append(RtuFrame(self._buffer[0], bytes(self._buffer[1:size - 2])))
            del self._buffer[:size]
        if len(self._buffer) > 2 * MAX_FRAME:  # a line that never goes quiet
            items += self.end_of_frame()
        return items

    def end_of_frame(self) -> list[Item]:
        """The line went silent: resolve every byte received (frames found, the rest discarded)."""
        buffer, self._buffer = self._buffer, bytearray()
        items: list[Item] = []
        start = i = 0  # start: the first byte not yet in a frame or a discarded run
        while len(buffer) - i >= MIN_FRAME:
            size = self._frame_at(buffer, i, start == i == 0 or self._addressed(buffer[i]))
            if size is None:
                i += 1
                continue
            if i > start:
                items.append(self._discard(buffer, start, i))
            items.append(RtuFrame(buffer[i], bytes(buffer[i + 1:i + size - 2])))
            i = start = i + size
        if len(buffer) > start:
            items.append(self._discard(buffer, start, len(buffer)))
        return items

    def _complete(self) -> int | None:
        """Length of a complete, CRC-right frame of known length at the start of the buffer."""
        size = request_length(self._buffer)
        if size is None or not MIN_FRAME <= size <= MAX_FRAME or len(self._buffer) < size:
            return None
        return size if crc_ok(memoryview(self._buffer)[:size]) else None

    @staticmethod
    def _frame_at(buffer: bytearray, i: int, candidate: bool) -> int | None:
        """Length of a CRC-right frame at offset `i` at the silence.

        Its function's length first; else the silence delimits it (the specification's own rule):
        the whole rest is the frame, whatever its function defines, so a PDU shorter or longer
        than its function code's gets the TCP server's answer (exception 3), not silence.
        """
        if not candidate:
            return None
        view = memoryview(buffer)[i:]
        size = request_length(view)
        if size is not None and MIN_FRAME <= size <= min(MAX_FRAME, len(view)) and crc_ok(view[:size]):
            return size
        if MIN_FRAME <= len(view) <= MAX_FRAME and crc_ok(view):
            return len(view)
        return None

    @staticmethod
    def _discard(buffer: bytearray, start: int, end: int) -> Discarded:
        run = buffer[start:end]
        size = request_length(run)
        complete = MIN_FRAME <= size <= len(run) if size is not None else len(run) >= MIN_FRAME
        if complete:
            reason = "CRC check failed"
        else:
            reason = "incomplete frame or noise when the line went silent"
        return Discarded(end - start, reason)
