"""The CANopen CiA 401 object dictionary of the one-byte-in, one-byte-out Automation Interface I/O node.

Shared by the gateway (NMT master, `gateway/io/canopen_node.py`) and the simulated node
(`sim_devices/automation_interface/canopen_node.py`). Only the objects the gateway touches are
described (a vendor's EDS file can be given instead):

    0x1000      device type   0x00030191: CiA 401 (0x0191), digital input + digital output
    0x1017      producer heartbeat time (ms)
    0x1400/1600 RPDO1 (COB-ID 0x200 + node) carrying 0x6200:01 "write output 8-bit" = output image
    0x1800/1A00 TPDO1 (COB-ID 0x180 + node) carrying 0x6000:01 "read input 8-bit"  = input image,
                transmitted on change (type 255)

The bit layout of the two image bytes is `protocol.io_lines`. Heartbeats (CiA 301) are COB-ID
0x700 + node with one byte, the NMT state.
"""

from __future__ import annotations

from canopen.objectdictionary import (
    UNSIGNED8,
    UNSIGNED16,
    UNSIGNED32,
    ObjectDictionary,
    ODArray,
    ODRecord,
    ODVariable,
)

from protocol.errors import FrameLengthError, FrameValueError

DEVICE_TYPE_INDEX = 0x1000
PRODUCER_HEARTBEAT_TIME = 0x1017
RPDO1_COMM, RPDO1_MAP = 0x1400, 0x1600
TPDO1_COMM, TPDO1_MAP = 0x1800, 0x1A00
READ_INPUT_8BIT = 0x6000
WRITE_OUTPUT_8BIT = 0x6200
#: Sub-index of the first 8-bit block of 0x6000 / 0x6200 (inputs 1h-8h, outputs 1h-8h).
IMAGE_SUBINDEX = 1
#: PDO transmission type "event-driven, manufacturer specific" (sent on change of state).
TRANSMISSION_ON_CHANGE = 255

#: Device profile number of CiA 401 (generic I/O modules), the low word of the device type.
CIA401_PROFILE = 401
#: Additional-information bits of a CiA 401 device type (its high word).
DIGITAL_INPUT, DIGITAL_OUTPUT, ANALOG_INPUT, ANALOG_OUTPUT = 0x1, 0x2, 0x4, 0x8

#: Default COB-IDs (CiA 301 pre-defined connection set): add the node id.
RPDO1_COB_BASE, TPDO1_COB_BASE, HEARTBEAT_COB_BASE = 0x200, 0x180, 0x700

#: NMT states as a heartbeat carries them (CiA 301).
NMT_OPERATIONAL = 5
NMT_STATE_NAMES: dict[int, str] = {0: "INITIALISING", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}


def device_type(functions: int, profile: int = CIA401_PROFILE) -> int:
    """Object 0x1000: the function bits (DIGITAL_INPUT | ...) in the high word, the profile in the low word."""
    if not 0 <= functions <= 0xFFFF or not 0 <= profile <= 0xFFFF:
        raise FrameValueError(f"device type words are 16 bits, got functions {functions:#x}, profile {profile}")
    return functions << 16 | profile


#: The device type of the Automation Interface node: digital inputs and outputs, no analog I/O.
DEVICE_TYPE = device_type(DIGITAL_INPUT | DIGITAL_OUTPUT)


def check_node_id(node_id: int) -> int:
    """A CANopen node id (1..127), else FrameValueError."""
    if isinstance(node_id, bool) or not isinstance(node_id, int) or not 1 <= node_id <= 127:
        raise FrameValueError(f"a CANopen node id is 1..127, got {node_id!r}")
    return node_id


def heartbeat_cob_id(node_id: int) -> int:
    """COB-ID of the node's heartbeat messages."""
    return HEARTBEAT_COB_BASE + check_node_id(node_id)


def nmt_state_name(state: int) -> str:
    """Name of an NMT state byte (unknown states as their number)."""
    return NMT_STATE_NAMES.get(state, str(state))


def pdo_mapping_entry(index: int, subindex: int, bits: int) -> int:
    """A PDO mapping entry (0x1600 / 0x1A00 sub 1..): index << 16 | subindex << 8 | length in bits."""
    if not 0 <= index <= 0xFFFF or not 0 <= subindex <= 0xFF or not 1 <= bits <= 64:
        raise FrameValueError(f"PDO mapping of {index:#06x}:{subindex} with {bits} bits is out of range")
    return index << 16 | subindex << 8 | bits


def decode_pdo_mapping(entry: int) -> tuple[int, int, int]:
    """(index, subindex, length in bits) of a PDO mapping entry."""
    if not 0 <= entry <= 0xFFFFFFFF:
        raise FrameValueError(f"a PDO mapping entry is 32 bits, got {entry:#x}")
    index, subindex, bits = entry >> 16, entry >> 8 & 0xFF, entry & 0xFF
    if not 1 <= bits <= 64:
        raise FrameValueError(f"PDO mapping entry {entry:#010x} maps {bits} bits")
    return index, subindex, bits


#: RPDO1 and TPDO1 each map one 8-bit image.
RPDO1_MAPPING = pdo_mapping_entry(WRITE_OUTPUT_8BIT, IMAGE_SUBINDEX, 8)
TPDO1_MAPPING = pdo_mapping_entry(READ_INPUT_8BIT, IMAGE_SUBINDEX, 8)


def decode_image(data: bytes | bytearray) -> int:
    """The one data byte of an image PDO or an expedited SDO write -> image byte."""
    if len(data) != 1:
        raise FrameLengthError(f"an 8-bit I/O image is 1 data byte, got {len(data)}: {bytes(data).hex(' ')}")
    return data[0]


def _var(name: str, index: int, subindex: int, data_type: int, default: int, access: str = "rw") -> ODVariable:
    var = ODVariable(name, index, subindex)
    var.data_type = data_type
    var.default = default
    var.access_type = access
    var.pdo_mappable = index >= READ_INPUT_8BIT
    return var


def _record(name: str, index: int, members: list[tuple[str, int, int, int, str]]) -> ODRecord:
    record = ODRecord(name, index)
    for sub_name, subindex, data_type, default, access in members:
        record.add_member(_var(sub_name, index, subindex, data_type, default, access))
    return record


def _array8(name: str, index: int, entry_name: str, access: str) -> ODArray:
    array = ODArray(name, index)
    array.add_member(_var("Number of entries", index, 0, UNSIGNED8, 1, "ro"))
    array.add_member(_var(entry_name, index, IMAGE_SUBINDEX, UNSIGNED8, 0, access))
    return array


def io_node_object_dictionary(node_id: int, heartbeat_ms: int = 100) -> ObjectDictionary:
    """The CiA 401 objects of the Automation Interface I/O node with the given node id."""
    check_node_id(node_id)
    if not 0 <= heartbeat_ms <= 0xFFFF:
        raise FrameValueError(f"producer heartbeat time is 0..65535 ms, got {heartbeat_ms}")
    od = ObjectDictionary()
    od.node_id = node_id
    od.add_object(_var("Device type", DEVICE_TYPE_INDEX, 0, UNSIGNED32, DEVICE_TYPE, "ro"))
    od.add_object(_var("Producer heartbeat time", PRODUCER_HEARTBEAT_TIME, 0, UNSIGNED16, heartbeat_ms))
    od.add_object(_record("RPDO1 communication", RPDO1_COMM, [
        ("Highest sub-index", 0, UNSIGNED8, 2, "ro"),
        ("COB-ID", 1, UNSIGNED32, RPDO1_COB_BASE + node_id, "rw"),
        ("Transmission type", 2, UNSIGNED8, TRANSMISSION_ON_CHANGE, "rw"),
    ]))
    od.add_object(_record("RPDO1 mapping", RPDO1_MAP, [
        ("Number of entries", 0, UNSIGNED8, 1, "rw"),
        ("Mapping entry 1", 1, UNSIGNED32, RPDO1_MAPPING, "rw"),
    ]))
    od.add_object(_record("TPDO1 communication", TPDO1_COMM, [
        ("Highest sub-index", 0, UNSIGNED8, 5, "ro"),
        ("COB-ID", 1, UNSIGNED32, TPDO1_COB_BASE + node_id, "rw"),
        ("Transmission type", 2, UNSIGNED8, TRANSMISSION_ON_CHANGE, "rw"),
        ("Inhibit time", 3, UNSIGNED16, 0, "rw"),
        ("Event timer", 5, UNSIGNED16, 0, "rw"),
    ]))
    od.add_object(_record("TPDO1 mapping", TPDO1_MAP, [
        ("Number of entries", 0, UNSIGNED8, 1, "rw"),
        ("Mapping entry 1", 1, UNSIGNED32, TPDO1_MAPPING, "rw"),
    ]))
    od.add_object(_array8("Read input 8-bit", READ_INPUT_8BIT, "Read input 1h-8h", "ro"))
    od.add_object(_array8("Write output 8-bit", WRITE_OUTPUT_8BIT, "Write output 1h-8h", "rw"))
    return od
