"""Tracker profile: the numbering of command IDs, status values, error codes and status bits.

The numbers live in a TOML file (`protocol/profiles/at960.toml` by default) because the source
gives only some of them; the enums here are built from that file, so commissioning a tracker
whose numbering differs is an edit to the profile, not to the code.

Unknown codes never raise: ``profile.CommandStatus(0x42)`` is a pseudo-member named
``UNKNOWN_0x42`` whose ``known`` property is False.
"""

from __future__ import annotations

import enum
import struct
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from protocol.errors import ProfileError
from protocol.spherical import AngleConvention

_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")


class ProfileCode(enum.IntEnum):
    """An IntEnum whose unknown values decode to a named ``UNKNOWN_0x..`` pseudo-member."""

    @classmethod
    def _missing_(cls, value: object) -> ProfileCode | None:
        if not isinstance(value, int) or isinstance(value, bool):
            return None
        pseudo = int.__new__(cls, value)
        pseudo._name_ = f"UNKNOWN_{value:#04x}"
        pseudo._value_ = value
        return pseudo

    @property
    def known(self) -> bool:
        """True when the value is defined by the profile."""
        return self._name_ in type(self).__members__


@dataclass(frozen=True, slots=True)
class ArgumentSpec:
    """One typed request argument: ``f32`` (float32 bit pattern) or ``u32``."""

    kind: str
    name: str

    def encode(self, value: float | int) -> int:
        """Return the argument as the raw 32-bit word of the frame."""
        if self.kind == "f32":
            return _U32.unpack(_F32.pack(float(value)))[0]
        ivalue = int(value)
        if not 0 <= ivalue <= 0xFFFFFFFF:
            raise ProfileError(f"argument {self.name}={value} does not fit u32")
        return ivalue

    def decode(self, word: int) -> float | int:
        """Return the typed value of a raw 32-bit word."""
        if self.kind == "f32":
            return _F32.unpack(_U32.pack(word & 0xFFFFFFFF))[0]
        return word & 0xFFFFFFFF


@dataclass(frozen=True, slots=True)
class CommandSpec:
    """A tracker command: its ID, typed arguments and whether the ID is confirmed."""

    name: str
    code: int
    arguments: tuple[ArgumentSpec, ...]
    confirmed: bool
    description: str

    def encode_arguments(self, values: Sequence[float | int]) -> tuple[int, ...]:
        """Encode typed values into the six raw argument words (missing ones are zero)."""
        if len(values) > len(self.arguments):
            raise ProfileError(
                f"{self.name} takes {len(self.arguments)} arguments, {len(values)} given"
            )
        words = [spec.encode(v) for spec, v in zip(self.arguments, values, strict=False)]
        return tuple(words + [0] * (6 - len(words)))

    def decode_arguments(self, words: Sequence[int]) -> dict[str, float | int]:
        """Decode raw argument words into a name -> typed value mapping."""
        return {spec.name: spec.decode(w) for spec, w in zip(self.arguments, words, strict=False)}


@dataclass(frozen=True)
class TrackerProfile:
    """Everything a codec or state machine needs to know about one tracker's numbering."""

    name: str
    version: int
    angle_convention: AngleConvention
    quaternion_norm_tolerance: float
    CommandStatus: type[ProfileCode]
    CommandControl: type[ProfileCode]
    CommandId: type[ProfileCode]
    TrackerError: type[ProfileCode]
    commands: dict[str, CommandSpec]
    status_bits: dict[str, int]
    unconfirmed: tuple[str, ...] = field(default=())
    descriptions: dict[str, str] = field(default_factory=dict)

    @property
    def valid_bit(self) -> int:
        """Mask of the TrackerStatus bit that says the measurement is valid."""
        return 1 << self.status_bits["MEASUREMENT_VALID"]

    def command(self, name_or_code: str | int) -> CommandSpec:
        """Look a command up by name (``GO_TO_POSITION``) or by ID."""
        if isinstance(name_or_code, str):
            try:
                return self.commands[name_or_code]
            except KeyError:
                raise ProfileError(f"profile {self.name!r} has no command {name_or_code!r}") from None
        for spec in self.commands.values():
            if spec.code == name_or_code:
                return spec
        raise ProfileError(f"profile {self.name!r} has no command with ID {name_or_code:#04x}")

    def status_bit_names(self, status: int) -> list[str]:
        """Names of the set bits of a TrackerStatus word; unknown bits are ``UNKNOWN_BIT_n``."""
        by_bit = {bit: name for name, bit in self.status_bits.items()}
        return [by_bit.get(b, f"UNKNOWN_BIT_{b}") for b in range(32) if status >> b & 1]

    def error_description(self, code: int) -> str:
        """A one-line operator text for an error code, known or not."""
        err = self.TrackerError(code)
        if not err.known:
            return f"unknown tracker error code {code}"
        return f"{err.name}: {self.descriptions.get('errors.' + err.name, '')}".rstrip(": ")


def _codes(section: dict[str, Any], where: str, key: str = "code") -> dict[str, int]:
    codes: dict[str, int] = {}
    for name, entry in section.items():
        if not isinstance(entry, dict) or not isinstance(entry.get(key), int):
            raise ProfileError(f"profile [{where}] entry {name!r} needs an integer {key!r}")
        if entry[key] in codes.values():
            raise ProfileError(f"profile [{where}] uses {key} {entry[key]} twice")
        codes[name] = entry[key]
    return codes


def _unconfirmed(section: dict[str, Any], where: str) -> list[str]:
    return [f"{where}.{n}" for n, e in section.items() if not e.get("confirmed", False)]


def profile_from_dict(data: dict[str, Any]) -> TrackerProfile:
    """Build a profile from parsed TOML; raises ProfileError on any inconsistency."""
    try:
        head = data["profile"]
        sections = {k: data[k] for k in ("command_status", "command_control", "commands", "errors")}
        bits_section = data["status_bits"]
    except KeyError as exc:
        raise ProfileError(f"profile lacks section [{exc.args[0]}]") from None
    try:
        convention = AngleConvention(head.get("angle_convention", "zenith_ccw"))
    except ValueError:
        names = ", ".join(c.value for c in AngleConvention)
        raise ProfileError(f"unknown angle_convention {head.get('angle_convention')!r}; use {names}") from None
    bits = _codes(bits_section, "status_bits", key="bit")
    if "MEASUREMENT_VALID" not in bits:
        raise ProfileError("profile [status_bits] must name MEASUREMENT_VALID")
    commands: dict[str, CommandSpec] = {}
    for name, entry in sections["commands"].items():
        args = []
        for a in entry.get("arguments", []):
            kind, _, arg_name = a.partition(":")
            if kind not in ("f32", "u32") or not arg_name:
                raise ProfileError(f"command {name}: argument {a!r} must be 'f32:name' or 'u32:name'")
            args.append(ArgumentSpec(kind, arg_name))
        if len(args) > 6:
            raise ProfileError(f"command {name}: at most 6 arguments")
        commands[name] = CommandSpec(
            name, entry["code"], tuple(args), bool(entry.get("confirmed")), entry.get("description", "")
        )
    descriptions = {
        f"{where}.{n}": e.get("description", "")
        for where in ("commands", "errors")
        for n, e in sections[where].items()
    }
    unconfirmed = [
        *(_unconfirmed(sections[w], w) for w in sections),
        _unconfirmed(bits_section, "status_bits"),
    ]
    if not head.get("angle_convention_confirmed", False):
        unconfirmed.append(["profile.angle_convention"])
    return TrackerProfile(
        name=head.get("name", "unnamed"),
        version=int(head.get("version", 0x11)),
        angle_convention=convention,
        quaternion_norm_tolerance=float(head.get("quaternion_norm_tolerance", 1e-6)),
        CommandStatus=ProfileCode("CommandStatus", _codes(sections["command_status"], "command_status")),
        CommandControl=ProfileCode("CommandControl", _codes(sections["command_control"], "command_control")),
        CommandId=ProfileCode("CommandId", _codes(sections["commands"], "commands")),
        TrackerError=ProfileCode("TrackerError", _codes(sections["errors"], "errors")),
        commands=commands,
        status_bits=bits,
        unconfirmed=tuple(x for group in unconfirmed for x in group),
        descriptions=descriptions,
    )


def load_profile(path: str | Path | None = None) -> TrackerProfile:
    """Load a tracker profile TOML file; ``None`` loads the shipped AT960 profile."""
    try:
        if path is None:
            text = resources.files("protocol").joinpath("profiles/at960.toml").read_text("utf-8")
        else:
            text = Path(path).read_text("utf-8")
        return profile_from_dict(tomllib.loads(text))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ProfileError(f"cannot read tracker profile {path or 'at960.toml'}: {exc}") from None


#: The shipped default profile, loaded once.
DEFAULT_PROFILE = load_profile()
