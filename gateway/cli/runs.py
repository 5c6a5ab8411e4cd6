"""`gateway runs list|show|export` and `gateway report ID`: the stored record of runs."""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path

from gateway.cli.common import CliFailure, print_json
from gateway.jsonable import to_jsonable

#: Default result store, the same path as the built-in cell configuration's.
DEFAULT_DB = "var/gateway.sqlite3"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `runs` and `report` subcommands."""
    runs = subparsers.add_parser("runs", help="list, show or export stored measurement runs")
    runs.add_argument("--db", default=DEFAULT_DB, help=f"result store (default {DEFAULT_DB})")
    sub = runs.add_subparsers(dest="runs_command", required=True, metavar="ACTION")
    lst = sub.add_parser("list", help="the latest runs, newest first")
    lst.add_argument("--limit", type=int, default=50)
    lst.set_defaults(func=_list)
    show = sub.add_parser("show", help="one run with its features and results")
    show.add_argument("run_id", type=int)
    show.set_defaults(func=_show)
    export = sub.add_parser("export", help="everything recorded about a run")
    export.add_argument("run_id", type=int)
    export.add_argument("--format", choices=["json", "csv"], default="json")
    export.add_argument("--output", "-o", help="file to write (default stdout)")
    export.set_defaults(func=_export)

    report = subparsers.add_parser("report", help="write a self-contained HTML report of a run")
    report.add_argument("run_id", type=int)
    report.add_argument("--db", default=DEFAULT_DB, help=f"result store (default {DEFAULT_DB})")
    report.add_argument("--output", "-o", help="HTML file (default reports/run-ID.html)")
    report.set_defaults(func=_report)


def _open(args: argparse.Namespace):
    from gateway.storage import Store

    if not Path(args.db).exists():
        raise CliFailure(f"no result store at {args.db}; run the demo or `gateway up` first, or pass --db")
    return Store(args.db)


def _list(args: argparse.Namespace) -> int:
    with _open(args) as store:
        print_json([
            {k: v for k, v in r.as_dict().items() if k not in ("params",)} for r in store.runs(args.limit)
        ])
    return 0


def _show(args: argparse.Namespace) -> int:
    with _open(args) as store:
        export = store.export_run(args.run_id)
        export["points"] = len(export["points"])
        print_json(export)
    return 0


def _export(args: argparse.Namespace) -> int:
    with _open(args) as store:
        export = store.export_run(args.run_id)
    if args.format == "json":
        text = json.dumps(to_jsonable(export), indent=2) + "\n"
    else:
        text = points_csv(export)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        print(f"wrote {args.output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def points_csv(export: dict) -> str:
    """One CSV row per recorded point (tip centre, T-Mac position, robot pose, status)."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["run_id", "feature", "seq", "attempt", "tip_x", "tip_y", "tip_z", "tmac_x", "tmac_y", "tmac_z",
                     "robot_x", "robot_y", "robot_z", "robot_a", "robot_b", "robot_c", "tracker_status", "touched"])
    for p in export["points"]:
        tip = p["tip_tracker"] or [None] * 3
        tmac = [row[3] for row in p["tmac_tracker"][:3]] if p["tmac_tracker"] else [None] * 3
        robot = p["robot_tcp"] or [None] * 6
        writer.writerow([p["run_id"], p["feature"], p["seq"], p["attempt"], *tip, *tmac, *robot,
                         p["tracker_status"], p["touched"]])
    return out.getvalue()


def _report(args: argparse.Namespace) -> int:
    from gateway.report import write_report

    with _open(args) as store:
        store.run(args.run_id)
        path = write_report(store, args.run_id, args.output)
    print_json({"run_id": args.run_id, "report": str(path)})
    return 0
