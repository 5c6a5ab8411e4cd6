"""How fast `gateway up` can be paced for `gateway plc run`: wall time of a calibration and an
inspection per pace and I/O backend, in the same run.

    python benchmarks/plc_gateway_up_pace.py [--runs modbus:50,modbus:100,virtual:100,virtual:0]

For each BACKEND:PACE: starts `gateway up` (the built-in cell, free loopback ports, the tracker at
20 Hz as in the end-to-end tests, `[io] backend` BACKEND, `[clock] time_scale` PACE, 0 = unpaced,
`plc.idle_timeout_s = 0`), runs `gateway plc run --action 10` and `--action 11 --plan 1` as
processes against it and prints the wall time of each, the cell seconds per wall second that
means (against the cycles' cell time in the virtual-time loop: 372 s and 406 s, docs/plc-runtime.md),
the verdict and the part's values. A pace the cell cannot keep shows as the same wall time as a
faster one.

Nothing here asserts; the figures are for docs/plc-runtime.md.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from gateway.cell import default_config_text
from gateway.demo import free_ports

#: cell seconds of a calibration and of an inspection (plan 1) through the ST in the virtual-time loop
CYCLE_CELL_S = {"10": 372.0, "11": 406.0}


def _config(folder: Path, backend: str, pace: float) -> tuple[Path, int]:
    plc, io, hmi, eki, zenoh = free_ports(5)
    text = default_config_text()
    for old, new in (("time_scale = 1.0", f"time_scale = {pace}"), ("rate_hz = 250.0", "rate_hz = 20.0"),
                     ("port = 5020", f"port = {plc}"), ("port = 5021", f"port = {io}"),
                     ("port = 8080", f"port = {hmi}"), ("port = 54600", f"port = {eki}"),
                     ("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{zenoh}"), ('backend = "modbus"', f'backend = "{backend}"'),
                     ("idle_timeout_s = 60.0", "idle_timeout_s = 0.0"),
                     ('path = "gateway.sqlite3"', f'path = "{folder / "gateway.sqlite3"}"')):
        assert old in text, old
        text = text.replace(old, new)
    path = folder / "cell.toml"
    path.write_text(text)
    return path, plc


def _start(config: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "up", "--config", str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ready = threading.Event()

    def drain() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            if "gateway up: Modbus TCP" in line:
                ready.set()

    threading.Thread(target=drain, daemon=True).start()
    if not ready.wait(60):
        proc.kill()
        raise SystemExit("gateway up did not start")
    return proc


def _measure(backend: str, pace: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        config, port = _config(folder, backend, pace)
        t = time.perf_counter()
        gateway = _start(config)
        line = f"{backend:8s} x{pace:<5g} start {time.perf_counter() - t:5.2f} s"
        try:
            for args in (["--action", "10"], ["--action", "11", "--plan", "1"]):
                t = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "gateway", "plc", "run", "--port", str(port), *args],
                                      capture_output=True, text=True, timeout=1800)
                wall = time.perf_counter() - t
                result = json.loads(done.stdout)
                o = result["outputs"]
                line += (f" | action {args[1]}: {wall:5.2f} s wall (about x{CYCLE_CELL_S[args[1]] / wall:4.1f}),"
                         f" done {result['done']}, verdict {o['nVerdict']}")
                if args[1] == "11":
                    line += (f", diameter {o['rDiameter']:.4f} axis {o['rAxisAngle']:.3f}"
                             f" thickness min {o['rThicknessMin']:.4f}")
        finally:
            gateway.kill()
            gateway.wait(30)
    print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", default="modbus:50,modbus:100,virtual:50,virtual:100,virtual:0",
                        help="comma-separated BACKEND:PACE (backend modbus or virtual; pace 0 = unpaced)")
    args = parser.parse_args()
    for item in args.runs.split(","):
        backend, pace = item.split(":")
        _measure(backend, float(pace))


if __name__ == "__main__":
    main()
