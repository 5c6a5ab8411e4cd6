"""`gateway sim DEVICE`: run a simulated device alone until interrupted.

    gateway sim tracker [--config FILE] [--endpoint E] [--cert FILE --key FILE] [--seed N]
    gateway sim fault KIND [--duration S] [--config FILE] [--endpoint E]   (gateway/cli/sim_fault.py)

The simulated tracker takes the cell's configuration (`--config FILE`, the schema of `gateway up`;
without it the built-in cell): endpoint, keys and profile from [tracker], noise, rate and target
from [sim.tracker]. On plain TCP it listens on the endpoint (default tcp/127.0.0.1:7447); on a
secure cell ([zenoh.tls]) it connects to the cell's router with the tracker's certificate
([zenoh.tls] tracker_certificate, or --cert/--key), as a real tracker would
(gateway/cli/tracker_link.py). It prints one JSON line with its keys when it is up, and runs until
SIGINT/SIGTERM, or until it is shut down by a Shutdown command (then it exits 0, as the device
ends all communication). A device in its own process runs in wall time: cell time is shared only
inside one process (runtime.clock).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import sys

from gateway.cli.tracker_link import add_link_options


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `sim` subcommand group."""
    sim = subparsers.add_parser("sim", help="run a simulated device alone until interrupted")
    sub = sim.add_subparsers(dest="sim_device", required=True, metavar="DEVICE")
    tracker = sub.add_parser("tracker", help="simulated Leica AT960 on Zenoh (RTFP-EC frames)")
    add_link_options(tracker)
    tracker.add_argument("--seed", type=int, help="noise seed (overrides [sim.tracker] seed)")
    tracker.set_defaults(func=_run_tracker)
    from gateway.cli.sim_fault import add_fault_parser

    add_fault_parser(sub)  # gateway sim fault KIND: rehearse a fault on a running simulated cell


def _run_tracker(args: argparse.Namespace) -> int:
    return asyncio.run(_serve_tracker(args))


async def _serve_tracker(args: argparse.Namespace) -> int:
    from gateway.cli.tracker_link import load_link_config, open_tool_session, tool_session
    from gateway.simulated_cell import sim_tracker
    from gateway.tracker.config import TrackerLinkConfig
    from runtime.clock import Clock

    cell = load_link_config(args)
    keys_config = TrackerLinkConfig.from_mapping(cell.tracker.link)
    settings = dict(cell.tracker.sim) if args.seed is None else {**cell.tracker.sim, "seed": args.seed}
    endpoint = cell.tracker.endpoint
    tool = tool_session(cell, "tracker", args, listen_plain=True)
    clock = Clock()
    session = open_tool_session(cell, tool)
    try:
        sim = sim_tracker(session, clock, keys_config, settings)
    except BaseException:
        session.close()
        raise
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        async with sim:
            keys = keys_config.keys
            print(json.dumps({"sim": "tracker", "endpoint": endpoint,
                              "role": "listens" if tool.endpoints.listen else "connects", "security": tool.security,
                              "pdo_in": keys.pdo_in, "pdo_out": keys.pdo_out, "rate_hz": sim.rate_hz,
                              "cycle_s": sim.period_s}),
                  flush=True)
            while not stop.is_set() and not sim.shut_down:
                with contextlib.suppress(TimeoutError):
                    await clock.wait_for(stop.wait(), 0.1)
    finally:
        session.close()
    print("simulated tracker shut down" if sim.shut_down else "simulated tracker stopped", file=sys.stderr)
    return 0
