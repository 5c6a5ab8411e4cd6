"""TrackerLinkConfig and TrackerCommandError."""

from __future__ import annotations

import pytest

from gateway.tracker import FailureReason, TrackerCommandError, TrackerLinkConfig
from protocol.profile import DEFAULT_PROFILE
from runtime.errors import ConfigError, GatewayError


def test_defaults_and_derived_keys():
    c = TrackerLinkConfig()
    assert (c.keys.pdo_in, c.keys.pdo_out) == ("cell/tracker/1/pdo/in", "cell/tracker/1/pdo/out")
    assert c.state_timeout("requested") == 1.0
    assert c.state_timeout("processing", "STATIONARY_MEASUREMENT") == 10.0
    assert c.state_timeout("processing", "NONE") == 30.0
    assert c.state_timeout("idle") is None


def test_from_mapping_merges_timeouts_and_stringifies_the_id():
    c = TrackerLinkConfig.from_mapping({"key_prefix": "plant/c2", "tracker_id": 3,
                                        "state_timeouts": {"requested": 0.5},
                                        "processing_timeouts": {"GO_TO_POSITION": 60}})
    assert c.keys.pdo_in == "plant/c2/tracker/3/pdo/in"
    assert c.state_timeout("requested") == 0.5 and c.state_timeout("started") == 1.0
    assert c.state_timeout("processing", "GO_TO_POSITION") == 60


@pytest.mark.parametrize("data", [
    {"bogus": 1},
    {"offline_timeout_s": 0},
    {"offline_timeout_s": "fast"},
    {"state_timeouts": {"requested": -1}},
    {"state_timeouts": {"dreaming": 1}},
    {"state_timeouts": 5},
    {"key_prefix": "cell/*"},
])
def test_bad_settings_raise_config_error(data):
    with pytest.raises(ConfigError):
        TrackerLinkConfig.from_mapping(data)


def test_error_carries_reason_state_and_decoded_tracker_error():
    err = TrackerCommandError("SET_TARGET", FailureReason.TRACKER_ERROR, "error",
                              DEFAULT_PROFILE.TrackerError(2), "The previous command is still pending")
    assert isinstance(err, GatewayError)
    assert (err.command, err.reason, err.state, err.tracker_error.name) == (
        "SET_TARGET", FailureReason.TRACKER_ERROR, "error", "PREVIOUS_COMMAND_PENDING")
    text = str(err)
    assert "SET_TARGET" in text and "PREVIOUS_COMMAND_PENDING (code 2)" in text and "in state error" in text


def test_unknown_tracker_error_is_named_not_raised():
    err = TrackerCommandError("SHUTDOWN", FailureReason.TRACKER_ERROR, "error", DEFAULT_PROFILE.TrackerError(0x63))
    assert "UNKNOWN_0x63" in str(err) and "not defined by the tracker profile" in str(err)


@pytest.mark.parametrize("reason", list(FailureReason))
def test_every_reason_has_operator_advice(reason):
    text = str(TrackerCommandError("X", reason, "idle"))
    assert reason.value in text and ";" in text
