"""`gateway tracker ACTION`: a one-shot master for a running tracker (real or `gateway sim tracker`).

    gateway tracker stationary --mode fast|standard|precise
    gateway tracker go-to --hz RAD --v RAD --distance M [--find-target]
    gateway tracker set-target ID
    gateway tracker shutdown
    gateway tracker sample            # the next valid cyclic sample

Prints JSON; a tracker error or timeout exits non-zero with the decoded reason on stderr.
Settings come from ``--config FILE`` (TOML, see docs/tracker-link.md) and the options.
Only one master may drive a tracker at a time: do not use this while a gateway holds the link.
"""

from __future__ import annotations

import argparse
import asyncio
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gateway.cli.common import print_json
from protocol.stationary import MODE_NAMES, MODES_TEXT
from runtime.errors import ConfigError

#: Endpoint the simulated tracker listens on and one-shot masters connect to by default.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class LinkFile:
    """The parts of a tracker-link TOML file: endpoint, [tracker] link settings, [sim.tracker]."""

    endpoint: str = DEFAULT_ENDPOINT
    tracker: dict[str, Any] = field(default_factory=dict)
    sim: dict[str, Any] = field(default_factory=dict)


def read_link_file(path: str | None) -> LinkFile:
    """Parse a tracker-link TOML file (None: all defaults); raises ConfigError."""
    if path is None:
        return LinkFile()
    try:
        data = tomllib.loads(Path(path).read_text("utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read tracker config {path}: {exc}") from None
    unknown = set(data) - {"zenoh", "tracker", "sim"}
    if unknown:
        raise ConfigError(f"{path}: unknown section(s) {sorted(unknown)}; use [zenoh], [tracker], [sim.tracker]")
    zenoh_section = data.get("zenoh", {})
    endpoint = zenoh_section.get("endpoint", DEFAULT_ENDPOINT)
    if not isinstance(endpoint, str) or "/" not in endpoint:
        raise ConfigError(f"{path}: [zenoh] endpoint must look like 'tcp/127.0.0.1:7447', got {endpoint!r}")
    return LinkFile(endpoint, dict(data.get("tracker", {})), dict(data.get("sim", {}).get("tracker", {})))


def add_link_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by `tracker` and `sim tracker`."""
    parser.add_argument("--config", help="tracker-link TOML file ([zenoh] endpoint, [tracker], [sim.tracker])")
    parser.add_argument("--endpoint", help=f"Zenoh endpoint (default {DEFAULT_ENDPOINT})")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `tracker` subcommand group."""
    tracker = subparsers.add_parser("tracker", help="send one command to a running tracker and print JSON")
    common = argparse.ArgumentParser(add_help=False)
    add_link_options(common)
    common.add_argument("--ready-timeout", type=float, default=None, metavar="S",
                        help="cell seconds to wait for the tracker to be ready (default from config: 5)")
    sub = tracker.add_subparsers(dest="tracker_command", required=True, metavar="ACTION")
    st = sub.add_parser("stationary", parents=[common], help="stationary measurement; prints the measurement")
    st.add_argument("--mode", choices=MODE_NAMES, default="standard", help=MODES_TEXT)
    go = sub.add_parser("go-to", parents=[common], help="laser go-to position")
    go.add_argument("--hz", type=float, required=True, metavar="RAD", help="horizontal angle (rad)")
    go.add_argument("--v", type=float, required=True, metavar="RAD", help="vertical angle (rad)")
    go.add_argument("--distance", type=float, required=True, metavar="M", help="approximate distance (m)")
    go.add_argument("--find-target", action="store_true", help="search the nearest target at the end")
    tg = sub.add_parser("set-target", parents=[common], help="preselect a target defined on the tracker")
    tg.add_argument("target_id", type=int, metavar="ID")
    sub.add_parser("shutdown", parents=[common], help="shut the tracker down")
    sub.add_parser("sample", parents=[common], help="print the next valid cyclic sample")
    tracker.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    return asyncio.run(_one_shot(args))


async def _one_shot(args: argparse.Namespace) -> int:
    from gateway.tracker import TrackerLinkConfig, open_tracker_client
    from runtime.clock import Clock
    from runtime.zenoh_session import ZenohEndpoints, open_session

    link = read_link_file(args.config)
    config = TrackerLinkConfig.from_mapping(link.tracker)
    endpoint = args.endpoint or link.endpoint
    clock = Clock()  # another process: wall time
    session = open_session(ZenohEndpoints(connect=(endpoint,)))
    try:
        async with open_tracker_client(config, clock, session) as client:
            await client.wait_ready(args.ready_timeout)
            result = await _command(client, args)
    finally:
        session.close()
    print_json(result)
    return 0


async def _command(client: Any, args: argparse.Namespace) -> dict[str, Any]:
    action = args.tracker_command
    if action == "stationary":
        m = await client.stationary(args.mode)
        return {"command": "STATIONARY_MEASUREMENT", "mode": args.mode, **m.as_json(),
                "status_bits": client.profile.status_bit_names(m.status)}
    if action == "sample":
        m = await client.next_valid(client.config.ready_timeout_s)
        return {"command": "sample", **m.as_json(), "status_bits": client.profile.status_bit_names(m.status)}
    if action == "go-to":
        await client.go_to(args.hz, args.v, args.distance, find_target=args.find_target)
        return {"command": "GO_TO_POSITION", "completed": True, "hz_rad": args.hz, "v_rad": args.v,
                "distance_m": args.distance, "find_target": args.find_target}
    if action == "set-target":
        await client.set_target(args.target_id)
        return {"command": "SET_TARGET", "completed": True, "target_id": args.target_id}
    await client.shutdown()
    return {"command": "SHUTDOWN", "completed": True}
