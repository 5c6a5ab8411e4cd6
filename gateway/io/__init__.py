"""Digital I/O to the Automation Interface: lines, backends (Modbus TCP remote I/O, CANopen CiA 401,
virtual) and the supervisor that watches WATCHDOG, link and HALT.

Backends are looked up by name in `BACKENDS` and imported lazily (as python-can does), so a
backend's transport library is only imported when that backend is configured.
"""

from gateway.io.base import DigitalIO, EdgeEvent, IOLinkError, LinkEvent
from protocol.io_lines import INPUT_LINES, OUTPUT_LINES, Line

__all__ = ["INPUT_LINES", "OUTPUT_LINES", "DigitalIO", "EdgeEvent", "IOLinkError", "Line", "LinkEvent"]
