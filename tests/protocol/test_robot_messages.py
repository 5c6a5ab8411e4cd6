"""Robot stream messages: golden bytes, round trips, sequence numbers, malformed input."""

from __future__ import annotations

import itertools

import pytest

from protocol.errors import ProtocolError
from protocol.robot_messages import (
    DEFAULT_PREFIX,
    REPORT_STATUSES,
    ReportStatus,
    RobotMessageError,
    RobotReport,
    RobotTarget,
    decode_report,
    decode_target,
    encode_report,
    encode_target,
    sequence_numbers,
    state_key,
    target_key,
)

TARGET = RobotTarget(5, (700.0, -12.5, 1000.0, 180.0, 0.0, 0.0), (0.0, 0.0, -1.0), True,
                     ((650.0, 0.0, 1100.0, 180.0, 0.0, 0.0),))
TARGET_BYTES = (b'{"seq": 5, "pose": [700.0, -12.5, 1000.0, 180.0, 0.0, 0.0], "approach": [0.0, 0.0, -1.0], '
                b'"probing": true, "via": [[650.0, 0.0, 1100.0, 180.0, 0.0, 0.0]]}')
REPORT = RobotReport(5, "touched", (700.0, -12.5, 990.25, 180.0, 0.0, 0.0), 9.5, 9.4, "",
                     (700.0, -12.5, 990.2, 180.0, 0.0, 0.0))
REPORT_BYTES = (b'{"seq": 5, "status": "touched", "pose_act_mes": [700.0, -12.5, 990.25, 180.0, 0.0, 0.0], '
                b'"cell_time": 9.5, "touch_cell_time": 9.4, "message": "", '
                b'"pose_at_touch": [700.0, -12.5, 990.2, 180.0, 0.0, 0.0]}')


def test_golden_target():
    assert encode_target(TARGET) == TARGET_BYTES
    assert decode_target(TARGET_BYTES) == TARGET
    assert encode_target(RobotTarget(1, (1, 2, 3, 4, 5, 6))) == (
        b'{"seq": 1, "pose": [1, 2, 3, 4, 5, 6], "approach": null, "probing": false, "via": []}')


def test_golden_report():
    assert encode_report(REPORT) == REPORT_BYTES
    assert decode_report(REPORT_BYTES) == REPORT
    rejected = RobotReport(6, ReportStatus.REJECTED, (1, 2, 3, 4, 5, 6), 10.0, message="target out of reach")
    assert encode_report(rejected) == (
        b'{"seq": 6, "status": "rejected", "pose_act_mes": [1, 2, 3, 4, 5, 6], "cell_time": 10.0, '
        b'"touch_cell_time": null, "message": "target out of reach", "pose_at_touch": null}')


def test_optional_fields_take_their_defaults():
    assert decode_target(b'{"seq": 2, "pose": [1, 2, 3, 4, 5, 6]}') == RobotTarget(2, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    report = decode_report(b'{"seq": 3, "status": "reached", "pose_act_mes": [1, 2, 3, 4, 5, 6], "cell_time": 2}')
    assert report == RobotReport(3, "reached", (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), 2.0)


@pytest.mark.parametrize("status", REPORT_STATUSES)
def test_report_round_trip_for_every_status(status):
    report = RobotReport(7, status, (1.5, 2.0, 3.0, 180.0, -0.5, 0.25), 12.3)
    assert decode_report(encode_report(report)) == report


def test_sequence_numbers_and_keys():
    assert list(itertools.islice(sequence_numbers(), 3)) == [1, 2, 3]
    assert (target_key(), state_key()) == ("cell/robot/target", "cell/robot/state")
    assert DEFAULT_PREFIX == "cell/robot" and target_key("line2/robot") == "line2/robot/target"
    assert REPORT_STATUSES == ("reached", "touched", "probe_timeout", "collision", "aborted", "rejected")


@pytest.mark.parametrize(("payload", "message"), [
    (b"\xff\xfe", "not JSON"),
    (b"{", "not JSON"),
    (b"[1, 2]", "JSON object is expected, got list"),
    (b'{"pose": [1, 2, 3, 4, 5, 6]}', "no 'seq'"),
    (b'{"seq": "1", "pose": [1, 2, 3, 4, 5, 6]}', "seq must be a non-negative integer"),
    (b'{"seq": true, "pose": [1, 2, 3, 4, 5, 6]}', "seq must be a non-negative integer"),
    (b'{"seq": -1, "pose": [1, 2, 3, 4, 5, 6]}', "seq must be a non-negative integer"),
    (b'{"seq": 1, "pose": [1, 2]}', "pose needs 6 numbers"),
    (b'{"seq": 1, "pose": {"x": 1}}', "pose needs 6 numbers"),
    (b'{"seq": 1, "pose": [1, 2, 3, 4, 5, "6"]}', "pose must be a finite number"),
    (b'{"seq": 1, "pose": [1, 2, 3, 4, 5, NaN]}', "pose must be a finite number"),
    (b'{"seq": 1, "pose": [1, 2, 3, 4, 5, 1e999]}', "pose must be a finite number"),
    (b'{"seq": 1, "pose": [1, 2, 3, 4, 5, 6], "approach": [0, 0]}', "approach needs 3 numbers"),
    (b'{"seq": 1, "pose": [1, 2, 3, 4, 5, 6], "probing": "yes"}', "probing must be true or false"),
    (b'{"seq": 1, "pose": [1, 2, 3, 4, 5, 6], "via": [[1, 2, 3]]}', "every via pose needs 6 numbers"),
    (b'{"seq": 1, "pose": [1, 2, 3, 4, 5, 6], "via": 3}', "via must be a list of poses"),
])
def test_malformed_target_raises_protocol_error(payload, message):
    with pytest.raises(RobotMessageError, match=message) as info:
        decode_target(payload)
    assert isinstance(info.value, ProtocolError) and "malformed robot target" in str(info.value)


GOOD_REPORT = '"seq": 1, "status": "reached", "pose_act_mes": [1, 2, 3, 4, 5, 6], "cell_time": 1.0'


@pytest.mark.parametrize(("payload", "message"), [
    (b"", "not JSON"),
    (b'"reached"', "JSON object is expected, got str"),
    (b'{"seq": 1, "pose_act_mes": [1, 2, 3, 4, 5, 6], "cell_time": 1.0}', "no 'status'"),
    (b'{"seq": 1, "status": "flying", "pose_act_mes": [1, 2, 3, 4, 5, 6], "cell_time": 1.0}', "status 'flying'"),
    (b'{"seq": 1, "status": ["reached"], "pose_act_mes": [1, 2, 3, 4, 5, 6], "cell_time": 1.0}', "status"),
    (b'{"seq": 1, "status": "reached", "cell_time": 1.0}', "no 'pose_act_mes'"),
    (b'{"seq": 1, "status": "reached", "pose_act_mes": [1, 2, 3], "cell_time": 1.0}', "pose_act_mes needs 6"),
    (b'{"seq": 1, "status": "reached", "pose_act_mes": [1, 2, 3, 4, 5, 6]}', "no 'cell_time'"),
    (b'{"seq": 1, "status": "reached", "pose_act_mes": [1, 2, 3, 4, 5, 6], "cell_time": null}', "cell_time must"),
    (("{" + GOOD_REPORT + ', "touch_cell_time": "soon"}').encode(), "touch_cell_time must be a finite number"),
    (("{" + GOOD_REPORT + ', "message": 3}').encode(), "message must be a string"),
    (("{" + GOOD_REPORT + ', "pose_at_touch": [1, 2, 3, 4, 5, Infinity]}').encode(), "pose_at_touch must be a finite"),
    (("{" + GOOD_REPORT + ', "pose_at_touch": [1, 2]}').encode(), "pose_at_touch needs 6 numbers"),
])
def test_malformed_report_raises_protocol_error(payload, message):
    with pytest.raises(RobotMessageError, match=message) as info:
        decode_report(payload)
    assert isinstance(info.value, ProtocolError) and "malformed robot report" in str(info.value)


def test_encoding_an_unknown_status_is_refused():
    with pytest.raises(RobotMessageError, match="unknown robot report status 'flying'"):
        encode_report(RobotReport(1, "flying", (0, 0, 0, 0, 0, 0), 0.0))
