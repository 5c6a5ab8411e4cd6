"""The CiA 401 object dictionary of the Automation Interface node: golden indices, values and codecs."""

from __future__ import annotations

import pytest
from canopen.objectdictionary import UNSIGNED8, UNSIGNED16, UNSIGNED32

from protocol.cia401 import (
    ANALOG_INPUT,
    ANALOG_OUTPUT,
    DEVICE_TYPE,
    DIGITAL_INPUT,
    DIGITAL_OUTPUT,
    NMT_OPERATIONAL,
    RPDO1_MAPPING,
    TPDO1_MAPPING,
    decode_image,
    decode_pdo_mapping,
    device_type,
    heartbeat_cob_id,
    io_node_object_dictionary,
    nmt_state_name,
    pdo_mapping_entry,
)
from protocol.errors import FrameLengthError, FrameValueError, ProtocolError

NODE_ID = 0x21


def _values(od, index):
    obj = od[index]
    members = [obj] if not hasattr(obj, "subindices") else list(obj.subindices.values())
    return [(v.subindex, v.data_type, v.default, v.access_type) for v in members]


def test_device_type_is_digital_input_and_output_only():
    assert DEVICE_TYPE == 0x00030191
    assert device_type(DIGITAL_INPUT | DIGITAL_OUTPUT | ANALOG_INPUT | ANALOG_OUTPUT) == 0x000F0191
    assert io_node_object_dictionary(NODE_ID)[0x1000].default == 0x00030191


def test_golden_object_dictionary():
    od = io_node_object_dictionary(NODE_ID, heartbeat_ms=250)
    assert sorted(od.indices) == [0x1000, 0x1017, 0x1400, 0x1600, 0x1800, 0x1A00, 0x6000, 0x6200]
    assert _values(od, 0x1000) == [(0, UNSIGNED32, 0x00030191, "ro")]
    assert _values(od, 0x1017) == [(0, UNSIGNED16, 250, "rw")]
    assert _values(od, 0x1400) == [(0, UNSIGNED8, 2, "ro"), (1, UNSIGNED32, 0x221, "rw"), (2, UNSIGNED8, 255, "rw")]
    assert _values(od, 0x1600) == [(0, UNSIGNED8, 1, "rw"), (1, UNSIGNED32, 0x62000108, "rw")]
    assert _values(od, 0x1800) == [(0, UNSIGNED8, 5, "ro"), (1, UNSIGNED32, 0x1A1, "rw"), (2, UNSIGNED8, 255, "rw"),
                                   (3, UNSIGNED16, 0, "rw"), (5, UNSIGNED16, 0, "rw")]
    assert _values(od, 0x1A00) == [(0, UNSIGNED8, 1, "rw"), (1, UNSIGNED32, 0x60000108, "rw")]
    assert _values(od, 0x6000) == [(0, UNSIGNED8, 1, "ro"), (1, UNSIGNED8, 0, "ro")]
    assert _values(od, 0x6200) == [(0, UNSIGNED8, 1, "ro"), (1, UNSIGNED8, 0, "rw")]
    assert od[0x6000][1].pdo_mappable and od[0x6200][1].pdo_mappable and not od[0x1017].pdo_mappable


def test_pdo_mapping_round_trip_and_cob_ids():
    assert (RPDO1_MAPPING, TPDO1_MAPPING) == (0x62000108, 0x60000108)
    assert decode_pdo_mapping(0x60000108) == (0x6000, 1, 8)
    assert pdo_mapping_entry(*decode_pdo_mapping(0x62000108)) == 0x62000108
    assert heartbeat_cob_id(NODE_ID) == 0x721
    assert nmt_state_name(NMT_OPERATIONAL) == "OPERATIONAL" and nmt_state_name(127) == "PRE-OPERATIONAL"
    assert nmt_state_name(99) == "99"
    assert decode_image(b"\x19") == 0x19


@pytest.mark.parametrize(("call", "error", "message"), [
    (lambda: decode_image(b""), FrameLengthError, "1 data byte, got 0"),
    (lambda: decode_image(b"\x01\x02"), FrameLengthError, "got 2: 01 02"),
    (lambda: decode_pdo_mapping(0x60000100), FrameValueError, "maps 0 bits"),
    (lambda: decode_pdo_mapping(-1), FrameValueError, "32 bits"),
    (lambda: pdo_mapping_entry(0x10000, 1, 8), FrameValueError, "out of range"),
    (lambda: heartbeat_cob_id(0), FrameValueError, "1..127, got 0"),
    (lambda: io_node_object_dictionary(128), FrameValueError, "1..127, got 128"),
    (lambda: io_node_object_dictionary(NODE_ID, heartbeat_ms=70000), FrameValueError, "0..65535 ms"),
    (lambda: device_type(0x10000), FrameValueError, "16 bits"),
])
def test_malformed_input_raises_protocol_error(call, error, message):
    with pytest.raises(error, match=message) as info:
        call()
    assert isinstance(info.value, ProtocolError)
