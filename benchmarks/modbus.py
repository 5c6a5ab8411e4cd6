"""Benchmark: what the gateway's Modbus server adds to a round trip, and the handshake latency.

In one run, with the same pymodbus client and the same request (read 10 holding registers, FC 3):
- baseline: a bare pymodbus 3.16 ModbusTcpServer on a SimDevice without an action hook;
- gateway: the PLC link as `gateway up` builds it (map validation, register image, handshake).
Both servers run in a child process each (so the client's timing is not mixed with the
server's work in one event loop) on 127.0.0.1. Reported: median and p99 round trip, and the
ratio gateway / baseline.

Handshake latency: the time from sending the PlcActionRequest 1-write to reading Busy = 1
(write round trip + one read), next to the same two requests (FC 5 + FC 2) on the bare server.

Run: .venv/bin/python benchmarks/modbus.py [--requests 2000] [--handshakes 200]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import statistics
import sys
import time

from pymodbus.client import AsyncModbusTcpClient


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bare_server(port: int, ready) -> None:
    from pymodbus.server import ModbusTcpServer
    from pymodbus.simulator import DataType, SimData, SimDevice

    async def main() -> None:
        device = SimDevice(id=1, simdata=(
            [SimData(0, values=[False] * 16, datatype=DataType.BITS)],
            [SimData(0, values=[False] * 16, datatype=DataType.BITS)],
            [SimData(0, values=[0] * 100, datatype=DataType.REGISTERS)],
            [SimData(0, values=[0] * 100, datatype=DataType.REGISTERS)]))
        server = ModbusTcpServer(device, address=("127.0.0.1", port))
        await server.serve_forever(background=True)
        ready.set()
        await asyncio.Event().wait()

    asyncio.run(main())


class _HoldAction:
    """Benchmark-only action: stays Busy for 50 ms of cell time so Busy can be read."""

    number = 3
    timeout_s = 10.0

    def __init__(self, clock) -> None:
        self.clock = clock

    async def run(self, args, progress):
        from gateway.plc.actions import ActionResult

        await self.clock.sleep(0.05)
        return ActionResult()


def _gateway_server(port: int, ready) -> None:
    from gateway.cell import build_cell, parse_config
    from runtime.clock import Clock

    async def main() -> None:
        cell = build_cell(parse_config(f"[plc]\nport = {port}\n[tracker]\nkind = 'none'\n"), Clock())
        cell.registry.register(_HoldAction(cell.clock))
        async with cell:
            ready.set()
            await asyncio.Event().wait()

    asyncio.run(main())


def _stats(samples: list[float]) -> dict[str, float]:
    s = sorted(samples)
    return {"median_us": statistics.median(s) * 1e6, "p99_us": s[min(len(s) - 1, int(0.99 * len(s)))] * 1e6,
            "n": len(s)}


async def _round_trips(port: int, n: int) -> list[float]:
    c = AsyncModbusTcpClient("127.0.0.1", port=port, timeout=2, retries=0)
    await c.connect()
    for _ in range(50):  # warm-up
        await c.read_holding_registers(0, count=10, device_id=1)
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        rr = await c.read_holding_registers(0, count=10, device_id=1)
        out.append(time.perf_counter() - t0)
        assert not rr.isError()
    c.close()
    return out


async def _handshakes(port: int, n: int, gateway: bool) -> list[float]:
    c = AsyncModbusTcpClient("127.0.0.1", port=port, timeout=2, retries=0)
    await c.connect()
    if gateway:
        await c.write_register(0, 3, device_id=1)
    out = []
    for _ in range(n):
        if gateway:  # wait RobotReady
            while not (await c.read_discrete_inputs(0, count=4, device_id=1)).bits[0]:
                await asyncio.sleep(0.005)
        t0 = time.perf_counter()
        await c.write_coil(0, True, device_id=1)
        rr = await c.read_discrete_inputs(0, count=4, device_id=1)
        out.append(time.perf_counter() - t0)
        if gateway:
            assert rr.bits[1], "Busy not readable right after the request write"
        await c.write_coil(0, False, device_id=1)
    c.close()
    return out


def main() -> int:
    """Run the benchmark and print JSON plus a summary line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=2000)
    parser.add_argument("--handshakes", type=int, default=200)
    args = parser.parse_args()
    ctx = mp.get_context("spawn")
    procs, ports = [], {}
    for name, target in (("bare", _bare_server), ("gateway", _gateway_server)):
        port, ready = _free_port(), ctx.Event()
        p = ctx.Process(target=target, args=(port, ready), daemon=True)
        p.start()
        if not ready.wait(30):
            print(f"{name} server did not start", file=sys.stderr)
            return 1
        procs.append(p)
        ports[name] = port
    try:
        result: dict[str, object] = {"request": "read 10 holding registers (FC 3)", "requests": args.requests}
        samples: dict[str, list[float]] = {"bare": [], "gateway": []}
        for _ in range(5):  # interleaved batches, so load from other processes hits both alike
            for name in ("bare", "gateway"):
                samples[name] += asyncio.run(_round_trips(ports[name], args.requests // 5))
        for name in ("bare", "gateway"):
            result[name] = _stats(samples[name])
        result["ratio_median"] = result["gateway"]["median_us"] / result["bare"]["median_us"]
        result["added_median_us"] = result["gateway"]["median_us"] - result["bare"]["median_us"]
        result["handshake_request_to_busy"] = _stats(asyncio.run(_handshakes(ports["gateway"], args.handshakes, True)))
        result["handshake_baseline_fc5_fc2_bare"] = _stats(asyncio.run(_handshakes(ports["bare"], args.handshakes,
                                                                                    False)))
    finally:
        for p in procs:
            p.terminate()
            p.join(5)
    print(json.dumps(result, indent=2))
    b, g = result["bare"], result["gateway"]
    h, hb = result["handshake_request_to_busy"], result["handshake_baseline_fc5_fc2_bare"]
    print(f"read 10 regs: bare pymodbus median {b['median_us']:.0f} us p99 {b['p99_us']:.0f} us | gateway median "
          f"{g['median_us']:.0f} us p99 {g['p99_us']:.0f} us | ratio {result['ratio_median']:.2f} "
          f"(+{result['added_median_us']:.0f} us); request -> Busy readable median {h['median_us']:.0f} us "
          f"p99 {h['p99_us']:.0f} us (bare FC5+FC2 {hb['median_us']:.0f} us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
