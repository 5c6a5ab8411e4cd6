"""`gateway tracker ACTION`: a one-shot master for a running tracker (real or `gateway sim tracker`).

    gateway tracker stationary --mode fast|standard|precise
    gateway tracker go-to --hz RAD --v RAD --distance M [--find-target]
    gateway tracker set-target ID
    gateway tracker shutdown
    gateway tracker sample            # the next valid cyclic sample

Prints JSON; a tracker error or timeout exits non-zero with the decoded reason on stderr.
Settings come from ``--config FILE``, the cell's configuration (the schema of `gateway up`; without
it the built-in cell): the Zenoh endpoint, [tracker] keys and link settings, and on a secure cell
[zenoh.tls], whose gateway certificate it connects with (`--cert/--key` another; see
gateway/cli/tracker_link.py and docs/tracker-link.md). Only one master may drive a tracker at a
time: do not use this while a gateway holds the link.
"""

from __future__ import annotations

import argparse
import asyncio
from typing import Any

from gateway.cli.common import print_json
from gateway.cli.tracker_link import add_link_options
from protocol.stationary import MODE_NAMES, MODES_TEXT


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
    from gateway.cli.tracker_link import load_link_config, open_tool_session, tool_session
    from gateway.tracker import TrackerCommandError, TrackerLinkConfig, open_tracker_client
    from gateway.tracker.errors import FailureReason
    from runtime.clock import Clock

    cell = load_link_config(args)
    config = TrackerLinkConfig.from_mapping(cell.tracker.link)
    tool = tool_session(cell, "gateway", args, listen_plain=False)
    clock = Clock()  # another process: wall time
    session = open_tool_session(cell, tool)
    try:
        async with open_tracker_client(config, clock, session) as client:
            try:
                await client.wait_ready(args.ready_timeout)
            except TrackerCommandError as exc:
                if tool.certificate is None or exc.reason is not FailureReason.LINK_OFFLINE:
                    raise
                raise TrackerCommandError(exc.command, exc.reason, exc.state, exc.tracker_error,
                                          detail=f"connected to the router ({tool.security}) but no tracker frame "
                                                 f"arrived on {config.keys.pdo_in}: is the tracker connected, and "
                                                 "does the router's access-control list come from this cell's "
                                                 "config (`gateway zenoh router-config`)?") from None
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
