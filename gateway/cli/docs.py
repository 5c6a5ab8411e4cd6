"""`gateway docs generate|check`: the documentation generated from the code."""

from __future__ import annotations

import argparse
from pathlib import Path

from gateway.cli.common import CliFailure


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `docs` subcommand group."""
    docs = subparsers.add_parser("docs", help="generate or check the docs generated from the code")
    docs.add_argument("--root", default=".", help="repository root (default: current directory)")
    sub = docs.add_subparsers(dest="docs_command", required=True, metavar="ACTION")
    sub.add_parser("generate", help="write the generated docs").set_defaults(func=_generate)
    sub.add_parser("check", help="fail when a generated doc is stale").set_defaults(func=_check)


def _generate(args: argparse.Namespace) -> int:
    from gateway.docs_gen import generate

    for path in generate(Path(args.root)):
        print(f"wrote {path}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from gateway.docs_gen import stale

    bad = stale(Path(args.root))
    if bad:
        raise CliFailure(f"stale generated docs: {', '.join(bad)}; run `gateway docs generate`", 1)
    print("generated docs are up to date")
    return 0
