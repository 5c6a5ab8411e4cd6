"""Benchmark: the simulated tracker streams to the gateway's cyclic consumer over Zenoh, two processes.

For each rate the publisher runs in a child process (the simulated AT960, or for the baseline a
bare Zenoh publisher of 88-byte payloads paced by the same loop) and the consumer in this
process (the gateway's ZenohFrameTransport + CyclicConsumer: thread hand-over, decode, convert,
link machine; for the baseline a bare subscriber callback). Both sides share one monotonic clock
origin, so each frame's TimeStamp (cell ns at publish) gives the publish-to-decoded latency.

Rates above the device's 1 kHz are reached as the product allows: cell time scaled by
K = rate / 1000 with the wall cap off, so the simulator still runs its 1 kHz cell-time cycle.

"Highest rate sustained without loss" is the highest publish rate actually achieved (wall
frames per second) by a run of the sweep that lost no frame. Prints one JSON document, then one
human-readable line per mode.

    python benchmarks/tracker_stream.py [--frames 5000] [--rates 1000,500,250]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh

from gateway.tracker.cyclic import CyclicConsumer
from runtime.clock import Clock
from runtime.transport.keys import tracker_pdo_keys
from runtime.transport.zenoh_link import ZenohFrameTransport
from runtime.zenoh_session import ZenohEndpoints, loopback, open_session

_STAMP = struct.Struct("<Q")
STAMP_OFFSET = 60  # the TimeStamp field of the 88-byte input frame
DEVICE_MAX_HZ = 1000.0


def scale_for(rate_hz: float) -> tuple[float, float]:
    """(1, wall rate): the processes share wall time (cell time does not span processes)."""
    if rate_hz > DEVICE_MAX_HZ:
        raise SystemExit(f"--rate {rate_hz:g}: the simulated AT960 streams at most {DEVICE_MAX_HZ:g} Hz")
    return 1.0, rate_hz


# ---- child: publishers ---------------------------------------------------------------------------


def _congestion(args: argparse.Namespace) -> zenoh.CongestionControl:
    return zenoh.CongestionControl.BLOCK if args.congestion == "block" else zenoh.CongestionControl.DROP


async def _wait_matching(session: zenoh.Session, key: str, clock: Clock) -> None:
    probe = session.declare_publisher(key)
    end = clock.now() + 10.0
    while not probe.matching_status.matching:
        if clock.now() > end:
            raise SystemExit("no subscriber matched within 10 s")
        await clock.sleep(0.01)
    probe.undeclare()
    await clock.sleep(0.2)  # let the route settle before the first counted frame


async def publish_tracker(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from protocol.transforms import make_transform
    from sim_devices.tracker import FixedTarget, SimTracker
    from sim_devices.tracker.zenoh_link import sim_tracker_transport

    _, cell_rate = scale_for(args.rate)
    clock = Clock(args.origin)
    session = open_session(ZenohEndpoints(connect=(loopback(args.port),)))
    try:
        keys = tracker_pdo_keys(args.prefix, "1")
        await _wait_matching(session, keys.pdo_in, clock)
        target = FixedTarget(make_transform(np.eye(3), [1500.0, 1800.0, 700.0]))
        transport = sim_tracker_transport(session, args.prefix, "1", congestion_control=_congestion(args))
        sim = SimTracker(transport, clock, target, rate_hz=cell_rate,
                         seed=1)
        t0 = time.monotonic()
        sim.start()
        while sim.frames_published < args.frames:
            await clock.sleep(0.002)
        t1 = time.monotonic()
        await sim.stop()
        await clock.sleep(0.2)  # let the last samples leave before closing
        return {"published": sim.frames_published, "wall_s": t1 - t0}
    finally:
        session.close()


async def publish_bare(args: argparse.Namespace) -> dict[str, Any]:
    _, cell_rate = scale_for(args.rate)
    clock = Clock(args.origin)
    session = open_session(ZenohEndpoints(connect=(loopback(args.port),)))
    try:
        key = f"{args.prefix}/bare"
        await _wait_matching(session, key, clock)
        pub = session.declare_publisher(key, congestion_control=_congestion(args), express=True)
        frame = bytearray(88)
        period = 1.0 / cell_rate
        t0 = time.monotonic()
        next_tick = clock.now()
        for seq in range(args.frames):
            now = clock.now()
            _STAMP.pack_into(frame, STAMP_OFFSET, max(1, round(now * 1e9)))
            struct.pack_into("<I", frame, 0, seq)
            pub.put(bytes(frame))
            next_tick += period
            if next_tick < now - 20 * period:  # same pacing policy as the simulated tracker
                next_tick = now
            await clock.sleep_until(next_tick)
        t1 = time.monotonic()
        await clock.sleep(0.2)  # let the last samples leave before closing
        pub.undeclare()
        return {"published": args.frames, "wall_s": t1 - t0}
    finally:
        session.close()


# ---- parent: consumers ---------------------------------------------------------------------------


def _stats(latencies_s: list[float]) -> dict[str, float | None]:
    if not latencies_s:
        return {"median_us": None, "p99_us": None}
    ordered = sorted(latencies_s)
    p99 = ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]
    return {"median_us": round(statistics.median(ordered) * 1e6, 1), "p99_us": round(p99 * 1e6, 1)}


async def run_one(session: zenoh.Session, port: int, mode: str, rate: float, frames: int, origin: float,
                  run_id: int, congestion: str) -> dict[str, Any]:
    scale_for(rate)
    clock = Clock(origin)
    prefix = f"bench/r{run_id}"
    latencies: list[float] = []
    handover: list[float] = []
    received = 0
    seqs: list[int] = []
    transport = consumer = subscriber = None
    if mode == "tracker":
        keys = tracker_pdo_keys(prefix, "1")
        consumer = CyclicConsumer(clock, offline_timeout_s=1e9)

        def on_frame(frame, m) -> None:
            if frame.timestamp:
                latencies.append(clock.now() - frame.timestamp * 1e-9)

        consumer.frame_listeners.append(on_frame)
        transport = ZenohFrameTransport(session, keys.pdo_out, keys.pdo_in)
        transport.open(consumer.on_payload)
    else:
        loop = asyncio.get_running_loop()

        def on_loop(stamp: int) -> None:
            handover.append(clock.now() - stamp * 1e-9)

        def on_sample(sample: zenoh.Sample) -> None:
            nonlocal received
            stamp = _STAMP.unpack_from(sample.payload.to_bytes(), STAMP_OFFSET)[0]
            latencies.append(clock.now() - stamp * 1e-9)
            received += 1
            seqs.append(struct.unpack_from("<I", sample.payload.to_bytes(), 0)[0])
            loop.call_soon_threadsafe(on_loop, stamp)

        subscriber = session.declare_subscriber(f"{prefix}/bare", on_sample)
    proc = await asyncio.create_subprocess_exec(
        sys.executable, __file__, "--role", mode, "--rate", str(rate), "--frames", str(frames),
        "--port", str(port), "--origin", repr(origin), "--prefix", prefix, "--congestion", congestion,
        stdout=subprocess.PIPE)
    out, _ = await proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"publisher ({mode} at {rate:g} Hz) failed with exit code {proc.returncode}")
    report = json.loads(out.decode().strip().splitlines()[-1])
    await Clock().sleep(0.3)  # drain what is still in flight
    if transport is not None:
        transport.close()
        received = consumer.frames
    if subscriber is not None:
        subscriber.undeclare()
    published = report["published"]
    result = {
        "mode": mode, "rate_hz": rate, "published": published, "received": received,
        "lost": published - received,
        "achieved_hz": round((published - 1) / report["wall_s"], 1) if report["wall_s"] > 0 else None,
        "latency": _stats(latencies),
    }
    if handover:
        result["latency_after_asyncio_handover"] = _stats(handover)
    if seqs and len(seqs) < published:
        missing = sorted(set(range(published)) - set(seqs))
        result["missing_sequence_numbers"] = missing[:20]
    return result


def sustained_without_loss(runs: list[dict[str, Any]]) -> float | None:
    """The highest rate actually achieved (wall frames/s) by a run that lost no frame."""
    rates = [r["achieved_hz"] for r in runs if r["lost"] == 0 and r["achieved_hz"] is not None]
    return max(rates) if rates else None


def free_tcp_port() -> int:
    """A loopback TCP port the OS just found free."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def main(args: argparse.Namespace) -> dict[str, Any]:
    port = free_tcp_port()
    session = open_session(ZenohEndpoints(listen=(loopback(port),)))
    origin = time.monotonic()
    rates = [float(r) for r in args.rates.split(",")]
    results: dict[str, list[dict[str, Any]]] = {"baseline": [], "tracker": []}
    run_id = 0
    try:
        for rate in rates:
            for mode in ("baseline", "tracker"):
                run_id += 1
                results[mode].append(
                    await run_one(session, port, mode, rate, args.frames, origin, run_id, args.congestion))
    finally:
        session.close()
    main_rate = rates[0]
    doc: dict[str, Any] = {"benchmark": "tracker_stream", "frames_per_run": args.frames, "rate_hz": main_rate,
                           "congestion_control": args.congestion}
    for mode in ("tracker", "baseline"):
        at_main = next(r for r in results[mode] if r["rate_hz"] == main_rate)
        doc[mode] = {**at_main, "max_rate_without_loss_hz": sustained_without_loss(results[mode]),
                     "sweep": results[mode]}
    return doc


def _human(doc: dict[str, Any]) -> str:
    lines = []
    for mode, label in (("tracker", "sim tracker -> gateway consumer"), ("baseline", "bare Zenoh 88-byte pub/sub")):
        r = doc[mode]
        lines.append(
            f"{label}: {r['published']} frames at {r['rate_hz']:g} Hz (achieved {r['achieved_hz']} Hz), "
            f"lost {r['lost']}, latency median "
            f"{r['latency']['median_us']} us, p99 {r['latency']['p99_us']} us; highest rate sustained without "
            f"loss {r['max_rate_without_loss_hz']} Hz")
    return "\n".join(lines)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--rates", default="1000,500,250",
                        help="comma-separated wall rates (Hz); the first is the headline rate")
    parser.add_argument("--congestion", choices=["drop", "block"], default="block",
                        help="congestion control of the cyclic stream, for both publishers (default: block)")
    parser.add_argument("--role", choices=["tracker", "baseline"], help=argparse.SUPPRESS)
    parser.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--origin", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--prefix", help=argparse.SUPPRESS)
    cli = parser.parse_args()
    if cli.role:
        publisher = publish_tracker if cli.role == "tracker" else publish_bare
        print(json.dumps(asyncio.run(publisher(cli))), flush=True)
    else:
        document = asyncio.run(main(cli))
        print(json.dumps(document, indent=2))
        print(_human(document))
