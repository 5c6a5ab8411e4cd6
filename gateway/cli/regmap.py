"""`gateway regmap --format md|csv|json`: the line-PLC register map."""

from __future__ import annotations

import argparse
import sys

from gateway.cli.common import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `regmap` subcommand."""
    p = subparsers.add_parser("regmap", help="print the line-PLC register map (Markdown, CSV or JSON)")
    p.add_argument("--format", choices=("md", "csv", "json"), default="md", help="output format (default md)")
    p.add_argument("--word-order", choices=("ABCD", "CDAB", "BADC", "DCBA"), default="ABCD",
                   help="word order printed for multi-register values (default ABCD; the cell's plc.word_order)")
    p.set_defaults(func=_regmap)


def _regmap(args: argparse.Namespace) -> int:
    from gateway.plc.register_map import as_csv, as_markdown, as_records
    from protocol.registers import WordOrder

    order = WordOrder(args.word_order)
    if args.format == "json":
        print_json(as_records(order))
    elif args.format == "csv":
        sys.stdout.write(as_csv(order))
    else:
        sys.stdout.write(as_markdown(order))
    return 0
