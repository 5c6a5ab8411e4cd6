"""Benchmark: what the gateway's Modbus remote I/O backend adds to a Modbus round trip.

Same run, same loopback server (the simulated Automation Interface as a pymodbus 3.16 module):

- baseline: a bare pymodbus AsyncModbusTcpClient doing FC 15 (write 4 coils), one at a time,
  interleaved with the gateway's writes so both see the same load;
- gateway:  `ModbusRemoteIO.write(Line.DIG_OUT_1, level)` (line bookkeeping, image packing, the
  request lock and the same FC 15), one at a time, while its poll loop reads the inputs;
- edge latency: from `AutomationInterface.set_robot_output(2, ...)` to the gateway's EdgeEvent
  (dominated by the poll period, 10 ms by default).

Run: .venv/bin/python benchmarks/io_modbus_roundtrip.py [--n 500]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import statistics
import time

from pymodbus.client import AsyncModbusTcpClient

from gateway.io.modbus_remote import ModbusRemoteIO
from gateway.io.supervisor import AutomationInterfaceSupervisor
from protocol.io_lines import Line
from runtime.clock import Clock
from sim_devices.automation_interface import AutomationInterface
from sim_devices.automation_interface.modbus_module import ModbusIOModule


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _summary(samples_s: list[float]) -> dict[str, float]:
    us = sorted(x * 1e6 for x in samples_s)
    p95 = us[int(0.95 * (len(us) - 1))]
    return {"median_us": statistics.median(us), "p95_us": p95, "mean_us": statistics.fmean(us)}


async def main(n: int) -> dict:
    clock = Clock()
    ai = AutomationInterface(clock)
    port = _free_port()
    module = ModbusIOModule(ai, "127.0.0.1", port)
    await ai.start()
    await module.start()

    io = ModbusRemoteIO(clock, "127.0.0.1", port)
    supervisor = AutomationInterfaceSupervisor(io, clock)
    await io.start()
    await supervisor.start()
    await supervisor.wait_ready(timeout=5.0)
    client = AsyncModbusTcpClient("127.0.0.1", port=port)
    await client.connect()
    baseline, gateway = [], []
    for k in range(n + 50):  # interleaved, so both see the same machine load; 50 warm-up rounds
        t = time.perf_counter()
        await client.write_coils(0, [bool(k & 1), False, False, bool(k & 2)], device_id=1)
        t1 = time.perf_counter()
        await io.write(Line.DIG_OUT_1, bool(k & 1))
        t2 = time.perf_counter()
        if k >= 50:
            baseline.append(t1 - t)
            gateway.append(t2 - t1)
    client.close()

    edges = []
    for k in range(min(n, 100)):
        level = not bool(k & 1)
        t = time.perf_counter()
        ai.set_robot_output(2, level)
        await io.wait_for_level(Line.DIG_IN_1, level, timeout=1.0)
        edges.append(time.perf_counter() - t)

    await supervisor.stop()
    await io.stop()
    await module.stop()
    await ai.stop()
    b, g = _summary(baseline), _summary(gateway)
    return {
        "n": n,
        "baseline_pymodbus_fc15": b,
        "gateway_write": g,
        "added_median_us": g["median_us"] - b["median_us"],
        "edge_latency": _summary(edges),
        "poll_period_ms": ModbusRemoteIO.poll_period * 1000,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=500)
    result = asyncio.run(main(parser.parse_args().n))
    print(json.dumps(result, indent=2))
    print(
        f"Modbus write round trip: pymodbus alone {result['baseline_pymodbus_fc15']['median_us']:.0f} us, "
        f"through the gateway backend {result['gateway_write']['median_us']:.0f} us "
        f"(+{result['added_median_us']:.0f} us, with the poll loop sharing the link); "
        f"robot output -> gateway edge {result['edge_latency']['median_us'] / 1000:.1f} ms median "
        f"(poll period {result['poll_period_ms']:.0f} ms)"
    )
