"""`gateway demo`: the README's first command. For now it decodes a sample tracker frame."""

from __future__ import annotations

import argparse

from gateway.cli.common import print_json
from gateway.cli.frame import decoded_frame_json
from protocol.profile import DEFAULT_PROFILE
from protocol.tracker_frames import CommandResponse, InputFrame


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `demo` subcommand."""
    demo = subparsers.add_parser("demo", help="run the demonstration")
    demo.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    # A completed stationary measurement of a T-Mac 2.5 m away, as the tracker would send it.
    sample = InputFrame(
        status=0b10, angle_hz=0.5, angle_vt=1.2, distance=2.5,
        quaternion=(0.9238795325112867, 0.0, 0.0, 0.3826834323650898), timestamp=123456,
        response=CommandResponse(0x11, 0x04, 0x0F, 0x02, (0, 0, 0, 0)),
    )
    raw = sample.encode()
    print(f"sample tracker input frame ({len(raw)} bytes): {raw.hex()}")
    print_json(decoded_frame_json(InputFrame.decode(raw), DEFAULT_PROFILE))
    return 0
