"""`gateway demo`: the README's first command — a simulated line calibrates, accepts and rejects."""

from __future__ import annotations

import argparse
import asyncio
import logging
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `demo` subcommand."""
    demo = subparsers.add_parser("demo", help="run the whole simulated cell: calibrate, inspect a good and a bad part")
    demo.add_argument("--time-scale", type=float, default=50.0,
                      help="cell time runs this many times faster than the wall clock (default 50)")
    demo.add_argument("--realtime", action="store_true", help="run at real speed (same as --time-scale 1)")
    demo.add_argument("--workdir", default="var/demo", help="result store and reports go here (default var/demo)")
    demo.add_argument("--seed", type=int, default=0, help="seed of the simulated noise")
    demo.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from gateway.demo import run_demo

    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(name)s: %(message)s")
    scale = 1.0 if args.realtime else args.time_scale
    result = asyncio.run(run_demo(scale, Path(args.workdir), seed=args.seed))
    verdicts = ", ".join(f"{i['label']}: {'PASS' if i['passed'] else 'FAIL'}" for i in result.inspections)
    print(f"\nDone. {verdicts}.")
    return 0
