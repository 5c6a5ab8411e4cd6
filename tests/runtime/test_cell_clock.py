"""The cell clock: virtual time that advances only when the cell is quiescent, and never races."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import time

import pytest

from runtime.clock import Clock, VirtualTimeLoop, current_gate, run


def test_sleeps_take_cell_time_not_wall_time():
    async def main() -> tuple[float, float]:
        clock = Clock()
        wall = time.monotonic()
        await clock.sleep(3600.0)
        return clock.now(), time.monotonic() - wall

    cell, wall = run(main(), virtual=True)
    assert cell == 3600.0  # exactly: the loop jumps to the due timer
    assert wall < 60.0  # an hour of cell time is no hour of wall time (generous bound, not a benchmark)


def test_timers_fire_in_due_order_at_exact_times():
    async def main() -> list[tuple[str, float]]:
        clock = Clock()
        seen: list[tuple[str, float]] = []

        async def at(name: str, delay: float) -> None:
            await clock.sleep(delay)
            seen.append((name, clock.now()))

        await asyncio.gather(at("c", 0.3), at("a", 0.1), at("b", 0.2))
        return seen

    assert run(main(), virtual=True) == [("a", 0.1), ("b", 0.2), ("c", 0.3)]


def test_a_timeout_is_in_cell_time():
    async def main() -> float:
        clock = Clock()
        with pytest.raises(TimeoutError):
            async with clock.timeout(2.5):
                await asyncio.Event().wait()
        return clock.now()

    assert run(main(), virtual=True) == 2.5


def test_a_hold_keeps_the_time_still_while_wall_time_passes():
    async def main() -> tuple[float, float]:
        clock = Clock()
        sleeper = asyncio.ensure_future(clock.sleep(1.0))
        with clock.hold("a slow outside tool"):
            await asyncio.to_thread(time.sleep, 0.2)  # wall time passes, a timer is due at 1.0
            during = clock.now()
        await sleeper
        return during, clock.now()

    during, after = run(main(), virtual=True)
    assert during == 0.0 and after == 1.0


def test_an_expired_hold_is_dropped_and_the_time_goes_on(caplog):
    async def main() -> tuple[float, int]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        loop.gate.lease_s = 0.05
        clock = Clock()
        loop.gate.acquire("a message that never arrives")
        await clock.sleep(1.0)
        return clock.now(), loop.gate.expired

    now, expired = run(main(), virtual=True)
    assert now == 1.0 and expired == 1
    assert "a message that never arrives did not complete" in caplog.text


def test_arrived_messages_are_handed_over_in_send_order():
    async def main() -> list[str]:
        gate = current_gate()
        assert gate is not None
        got: list[str] = []
        first, second, third = (gate.acquire(f"message {i}") for i in range(3))
        # they arrive in another order than they were sent
        for token, text in ((third, "third"), (first, "first"), (second, "second")):
            gate.release(token)
            gate.post(token, got.append, text)
        await Clock().sleep(0.001)  # the cell settles, then the mailbox is delivered
        return got

    assert run(main(), virtual=True) == ["first", "second", "third"]


def test_pace_limits_cell_time_to_a_multiple_of_wall_time():
    async def main() -> float:
        clock = Clock()
        wall = time.monotonic()
        await clock.sleep(0.5)
        return time.monotonic() - wall

    assert run(main(), virtual=True, pace=2.0) >= 0.24  # 0.5 cell s at x2: at least 0.25 wall s


def test_wall_clock_loop_reads_wall_time():
    async def main() -> float:
        clock = Clock()
        assert not clock.virtual
        start = clock.now()
        await clock.sleep(0.05)
        return clock.now() - start

    assert run(main(), virtual=False) >= 0.05


def _calibrate(workdir, seed: int) -> list[tuple]:
    """Action 10 on the demo cell: every stored point (tip, T-Mac pose, raw frame, cell time)."""
    from gateway.demo import demo_cell
    from sim_devices.line_plc import SimLinePlc

    async def main() -> list[tuple]:
        cell = demo_cell(workdir, seed)
        async with cell:
            plc = SimLinePlc("127.0.0.1", cell.config.plc.port, clock=cell.clock)
            plc.ready_timeout_s = 120.0
            async with plc:
                assert (await plc.run_cycle(10)).done
            return [(p["feature"], p["seq"], p["tip_tracker"], p["tmac_tracker"], p["raw_frame"], p["extra"])
                    for p in cell.store.points(1)]

    return run(main(), virtual=True)


def test_the_same_seed_gives_the_same_run_on_a_busy_machine(tmp_path):
    idle = _calibrate(tmp_path / "idle", seed=3)
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        busy = _calibrate(tmp_path / "busy", seed=3)
    finally:
        for b in burners:
            b.kill()
            b.wait()
    assert len(idle) == 66  # 30 registration poses, then the table plane and the two circles
    assert busy == idle  # every number, every frame byte, every cell time


def _zenoh_pair():
    from runtime.zenoh_session import ZenohEndpoints, loopback, open_session
    from tests.conftest import free_tcp_port

    port = free_tcp_port()
    router = open_session(ZenohEndpoints(mode="router", listen=(loopback(port),)))
    client = open_session(ZenohEndpoints(mode="client", connect=(loopback(port),)))
    return router, client


def test_samples_from_two_publishers_are_handed_over_in_send_order():
    from runtime.zenoh_pubsub import CellPublisher, CellSubscriber, wait_for_routes

    async def main() -> list[list[bytes]]:
        router, client = _zenoh_pair()
        got: list[bytes] = []
        sub = CellSubscriber(client, "order/**", got.append)
        far, near = CellPublisher(router, "order/far"), CellPublisher(client, "order/near")
        await wait_for_routes()
        rounds = []
        try:
            for k in range(10):
                got.clear()
                far.put(b"far %d" % k)  # sent first, but over TCP through the router
                near.put(b"near %d" % k)  # sent second, delivered locally at once
                await Clock().sleep(0.01)
                rounds.append(list(got))
        finally:
            for entity in (far, near, sub):
                entity.close()
            client.close()
            router.close()
        return rounds

    rounds = run(main(), virtual=True)
    assert rounds == [[b"far %d" % k, b"near %d" % k] for k in range(10)]


def test_a_count_whose_sample_never_comes_does_not_slow_the_next_ones():
    from runtime.zenoh_pubsub import CellPublisher, CellSubscriber, wait_for_routes

    async def main() -> tuple[list[tuple[float, bytes]], float, int]:
        router, client = _zenoh_pair()
        gate = current_gate()
        assert gate is not None
        clock = Clock()
        got: list[tuple[float, bytes]] = []
        sub = CellSubscriber(client, "lost/x", lambda p: got.append((clock.now(), p)))
        pub = CellPublisher(router, "lost/x")
        await wait_for_routes()
        try:
            gate.lease_s = 0.2
            sub.expect(gate, gate.next_put_id())  # a sample counted in flight that never arrives
            wall = time.monotonic()
            for k in range(5):
                pub.put(b"%d" % k)
                await clock.sleep(0.01)
            return got, time.monotonic() - wall, gate.expired
        finally:
            pub.close()
            sub.close()
            client.close()
            router.close()

    got, wall, expired = run(main(), virtual=True)
    assert [p for _, p in got] == [b"0", b"1", b"2", b"3", b"4"]
    assert expired == 1  # the lost one, once
    assert wall < 5 * 0.2  # the others were not held up by it, each time (generous bound)
