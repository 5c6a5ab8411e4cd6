"""`gateway frame decode|encode`: tracker process-data frames <-> JSON."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from gateway.cli.common import CliFailure, print_json
from protocol.profile import DEFAULT_PROFILE, TrackerProfile, load_profile
from protocol.tracker_frames import InputFrame, OutputFrame, convert_measurement


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `frame` subcommand group."""
    frame = subparsers.add_parser("frame", help="decode or encode tracker process-data frames")
    frame.add_argument("--profile", help="tracker profile TOML (default: shipped AT960 profile)")
    sub = frame.add_subparsers(dest="frame_command", required=True, metavar="ACTION")
    decode = sub.add_parser("decode", help="decode an 88-byte input frame given as hex ('-' = stdin)")
    decode.add_argument("hex", help="the frame as hex digits, or '-' to read them from stdin")
    decode.set_defaults(func=_decode)
    encode = sub.add_parser("encode", help="encode a 28-byte request from a JSON object on stdin")
    encode.set_defaults(func=_encode)


def _profile(args: argparse.Namespace) -> TrackerProfile:
    return load_profile(args.profile) if args.profile else DEFAULT_PROFILE


def parse_hex(text: str) -> bytes:
    """Bytes from hex digits; spaces, newlines and an optional 0x prefix are ignored."""
    cleaned = "".join(text.split())
    if cleaned[:2].lower() == "0x":
        cleaned = cleaned[2:]
    try:
        return bytes.fromhex(cleaned)
    except ValueError:
        raise CliFailure("input is not hex: expected pairs of digits 0-9 a-f") from None


def decoded_frame_json(frame: InputFrame, profile: TrackerProfile) -> dict[str, Any]:
    """The JSON view of one decoded input frame."""
    m = convert_measurement(frame, profile)
    r = frame.response
    status = profile.CommandStatus(r.status)
    return {
        "status": frame.status,
        "status_bits": profile.status_bit_names(frame.status),
        "valid": m.valid,
        "angle_hz": frame.angle_hz,
        "angle_vt": frame.angle_vt,
        "distance": frame.distance,
        "quaternion": list(frame.quaternion),
        "timestamp": frame.timestamp,
        "position_mm": list(m.position_mm),
        "rotation": [list(row) for row in m.rotation] if m.rotation else None,
        "angle_convention": profile.angle_convention.value,
        "response": {
            "version": r.version,
            "command_id": r.command_id,
            "command_name": profile.CommandId(r.command_id).name,
            "status": r.status,
            "status_name": status.name,
            "job_id": r.job_id,
            "arguments": list(r.arguments),
            "error": profile.error_description(r.arguments[0]) if status.name == "ERROR" else None,
        },
    }


def _decode(args: argparse.Namespace) -> int:
    text = sys.stdin.read() if args.hex == "-" else args.hex
    frame = InputFrame.decode(parse_hex(text))
    print_json(decoded_frame_json(frame, _profile(args)))
    return 0


def _argument_word(item: Any, index: int) -> int:
    from protocol.profile import ArgumentSpec

    if isinstance(item, int) and not isinstance(item, bool):
        return ArgumentSpec("u32", f"argument{index}").encode(item)
    if isinstance(item, dict) and len(item) == 1:
        ((kind, value),) = item.items()
        if kind in ("f32", "u32") and isinstance(value, (int, float)) and not isinstance(value, bool):
            return ArgumentSpec(kind, f"argument{index}").encode(value)
    raise CliFailure(f"argument {index} must be {{\"f32\": number}}, {{\"u32\": integer}} or an integer")


def _encode(args: argparse.Namespace) -> int:
    try:
        doc = json.loads(sys.stdin.read())
    except json.JSONDecodeError as exc:
        raise CliFailure(f"stdin is not JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(doc, dict):
        raise CliFailure("expected one JSON object on stdin")
    fields = {}
    for key in ("version", "command_id", "control", "job_id"):
        value = doc.get(key, 0)
        if not isinstance(value, int) or isinstance(value, bool):
            raise CliFailure(f"{key} must be an integer 0..255")
        fields[key] = value
    raw_args = doc.get("arguments", [])
    if not isinstance(raw_args, list) or len(raw_args) > 6:
        raise CliFailure("arguments must be a list of at most 6 entries")
    words = [_argument_word(a, i + 1) for i, a in enumerate(raw_args)]
    frame = OutputFrame(arguments=tuple(words + [0] * (6 - len(words))), **fields)  # type: ignore[arg-type]
    print(frame.encode().hex())
    return 0
