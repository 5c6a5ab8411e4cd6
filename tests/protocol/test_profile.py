"""Tracker profile: source values, unknown codes, bad profile files."""

from __future__ import annotations

import pytest

from protocol.errors import ProfileError
from protocol.profile import DEFAULT_PROFILE, load_profile, profile_from_dict
from protocol.spherical import AngleConvention


def test_source_values_are_the_defaults() -> None:
    p = DEFAULT_PROFILE
    status = p.CommandStatus
    assert [status.ENTRY, status.INITIALIZED, status.START, status.PROCESSING, status.COMPLETED, status.ERROR] == [
        0x00, 0x01, 0x03, 0x07, 0x0F, 0x13]
    assert (p.CommandControl.STOP, p.CommandControl.START) == (0, 1)
    assert p.CommandId.GO_TO_POSITION == 0x03 and p.command("GO_TO_POSITION").confirmed
    assert p.version == 0x11
    assert p.valid_bit == 0b10
    assert p.angle_convention is AngleConvention.ZENITH_CCW
    assert len(p.TrackerError) == 10
    assert len([c for c in p.commands.values() if c.name != "NONE"]) >= 6


def test_unconfirmed_entries_are_marked() -> None:
    assert "commands.STATIONARY_MEASUREMENT" in DEFAULT_PROFILE.unconfirmed
    assert "commands.GO_TO_POSITION" not in DEFAULT_PROFILE.unconfirmed
    assert "profile.angle_convention" in DEFAULT_PROFILE.unconfirmed


@pytest.mark.parametrize("value", [0x02, 0x42, 0xFF])
def test_unknown_codes_decode_to_named_unknown(value: int) -> None:
    member = DEFAULT_PROFILE.CommandStatus(value)
    assert member.name == f"UNKNOWN_{value:#04x}" and not member.known and int(member) == value
    assert DEFAULT_PROFILE.TrackerError(200).name == "UNKNOWN_0xc8"
    assert DEFAULT_PROFILE.error_description(200) == "unknown tracker error code 200"


def test_known_error_description() -> None:
    assert DEFAULT_PROFILE.error_description(2).startswith("PREVIOUS_COMMAND_PENDING")


def test_status_bit_names() -> None:
    assert DEFAULT_PROFILE.status_bit_names(0b1010) == ["MEASUREMENT_VALID", "UNKNOWN_BIT_3"]


def test_command_lookup_and_argument_typing() -> None:
    cmd = DEFAULT_PROFILE.command(0x03)
    assert cmd.name == "GO_TO_POSITION"
    assert cmd.encode_arguments([1.0])[0] == 0x3F800000
    with pytest.raises(ProfileError):
        cmd.encode_arguments([0] * 7)
    with pytest.raises(ProfileError):
        DEFAULT_PROFILE.command("FLY")
    with pytest.raises(ProfileError):
        DEFAULT_PROFILE.command(0x99)


def test_bad_profile_files(tmp_path) -> None:
    with pytest.raises(ProfileError, match="cannot read"):
        load_profile(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[profile\n")
    with pytest.raises(ProfileError):
        load_profile(bad)
    with pytest.raises(ProfileError, match="lacks section"):
        profile_from_dict({"profile": {}})


def test_profile_with_other_numbering(tmp_path) -> None:
    from importlib import resources

    text = resources.files("protocol").joinpath("profiles/at960.toml").read_text()
    text = text.replace('angle_convention = "zenith_ccw"', 'angle_convention = "elevation"')
    text = text.replace("code = 0x04\nconfirmed = false", "code = 0x0A\nconfirmed = true")
    path = tmp_path / "other.toml"
    path.write_text(text)
    p = load_profile(path)
    assert p.CommandId.STATIONARY_MEASUREMENT == 0x0A
    assert p.angle_convention is AngleConvention.ELEVATION

