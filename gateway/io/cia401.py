"""The object dictionary of a CiA 401 digital I/O node as the gateway uses it.

Only the objects the gateway touches are described (a vendor's EDS file can be given instead):
0x1017 producer heartbeat time, RPDO1 (0x1400/0x1600) carrying 0x6200:01 "write output 8-bit",
TPDO1 (0x1800/0x1A00) carrying 0x6000:01 "read input 8-bit", transmitted on change (type 255).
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

READ_INPUT_8BIT = 0x6000
WRITE_OUTPUT_8BIT = 0x6200
PRODUCER_HEARTBEAT_TIME = 0x1017
RPDO1_COMM, RPDO1_MAP = 0x1400, 0x1600
TPDO1_COMM, TPDO1_MAP = 0x1800, 0x1A00
#: PDO transmission type "event-driven, manufacturer specific" (sent on change of state).
TRANSMISSION_ON_CHANGE = 255


def _var(name: str, index: int, subindex: int, data_type: int, default: int, access: str = "rw") -> ODVariable:
    var = ODVariable(name, index, subindex)
    var.data_type = data_type
    var.default = default
    var.access_type = access
    var.pdo_mappable = index >= 0x6000
    return var


def _record(name: str, index: int, members: list[tuple[str, int, int, int, str]]) -> ODRecord:
    record = ODRecord(name, index)
    for sub_name, subindex, data_type, default, access in members:
        record.add_member(_var(sub_name, index, subindex, data_type, default, access))
    return record


def _array8(name: str, index: int, entry_name: str, access: str) -> ODArray:
    array = ODArray(name, index)
    array.add_member(_var("Number of entries", index, 0, UNSIGNED8, 1, "ro"))
    array.add_member(_var(entry_name, index, 1, UNSIGNED8, 0, access))
    return array


def io_node_object_dictionary(node_id: int, heartbeat_ms: int = 100) -> ObjectDictionary:
    """The CiA 401 objects of a one-byte-in, one-byte-out I/O node with the given node id."""
    od = ObjectDictionary()
    od.node_id = node_id
    od.add_object(_var("Device type", 0x1000, 0, UNSIGNED32, 0x000F0191, "ro"))  # CiA 401, DI + DO
    od.add_object(_var("Producer heartbeat time", PRODUCER_HEARTBEAT_TIME, 0, UNSIGNED16, heartbeat_ms))
    od.add_object(_record("RPDO1 communication", RPDO1_COMM, [
        ("Highest sub-index", 0, UNSIGNED8, 2, "ro"),
        ("COB-ID", 1, UNSIGNED32, 0x200 + node_id, "rw"),
        ("Transmission type", 2, UNSIGNED8, TRANSMISSION_ON_CHANGE, "rw"),
    ]))
    od.add_object(_record("RPDO1 mapping", RPDO1_MAP, [
        ("Number of entries", 0, UNSIGNED8, 1, "rw"),
        ("Mapping entry 1", 1, UNSIGNED32, (WRITE_OUTPUT_8BIT << 16) | (1 << 8) | 8, "rw"),
    ]))
    od.add_object(_record("TPDO1 communication", TPDO1_COMM, [
        ("Highest sub-index", 0, UNSIGNED8, 5, "ro"),
        ("COB-ID", 1, UNSIGNED32, 0x180 + node_id, "rw"),
        ("Transmission type", 2, UNSIGNED8, TRANSMISSION_ON_CHANGE, "rw"),
        ("Inhibit time", 3, UNSIGNED16, 0, "rw"),
        ("Event timer", 5, UNSIGNED16, 0, "rw"),
    ]))
    od.add_object(_record("TPDO1 mapping", TPDO1_MAP, [
        ("Number of entries", 0, UNSIGNED8, 1, "rw"),
        ("Mapping entry 1", 1, UNSIGNED32, (READ_INPUT_8BIT << 16) | (1 << 8) | 8, "rw"),
    ]))
    od.add_object(_array8("Read input 8-bit", READ_INPUT_8BIT, "Read input 1h-8h", "ro"))
    od.add_object(_array8("Write output 8-bit", WRITE_OUTPUT_8BIT, "Write output 1h-8h", "rw"))
    return od
