"""Run the simulated line PLC against a gateway: `python -m sim_devices.line_plc --port 5020 --cycles 3`.

Prints one JSON object per action (done, error, error_id, results).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json

from runtime.clock import Clock
from sim_devices.line_plc.plc import SimLinePlc


def main() -> int:
    """Parse arguments and run the cycles."""
    p = argparse.ArgumentParser(prog="python -m sim_devices.line_plc", description=__doc__.splitlines()[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=5020)
    p.add_argument("--unit-id", type=int, default=1)
    p.add_argument("--action", type=int, default=2, help="PlcAction to run each cycle (default 2 stationary)")
    p.add_argument("--mode", type=int, default=1, help="StationaryMode for action 2 (default 1 fast)")
    p.add_argument("--cycles", type=int, default=1)
    args = p.parse_args()
    return asyncio.run(_run(args))


async def _run(args: argparse.Namespace) -> int:
    plc = SimLinePlc(args.host, args.port, args.unit_id, Clock())
    await plc.connect()
    failures = 0
    try:
        for _ in range(args.cycles):
            arguments = {"StationaryMode": args.mode} if args.action == 2 else {}
            out = await plc.run_action(args.action, arguments, ("measurement",) if args.action == 2 else ())
            failures += int(out.error)
            print(json.dumps(dataclasses.asdict(out)), flush=True)
    finally:
        plc.close()
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
