"""The in-process virtual transport."""

from __future__ import annotations

import asyncio

from runtime.transport import VirtualBus


async def test_delivery_goes_through_the_loop_not_the_senders_call():
    bus = VirtualBus()
    a, b = bus.transport("x", "y"), bus.transport("y", "x")
    got: list[bytes] = []
    a.open(lambda p: None)
    b.open(got.append)
    a.send(b"\x01\x02")
    assert got == []  # not inside send()
    await asyncio.sleep(0)
    assert got == [b"\x01\x02"]
    assert (a.sent, b.received) == (1, 1)


async def test_keys_route_and_closed_ends_receive_nothing():
    bus = VirtualBus()
    tx = bus.transport("k1", "none")
    r1, r2, other = bus.transport("-", "k1"), bus.transport("-", "k1"), bus.transport("-", "k2")
    got = {name: [] for name in ("r1", "r2", "other")}
    tx.open(lambda p: None)
    r1.open(got["r1"].append)
    r2.open(got["r2"].append)
    other.open(got["other"].append)
    tx.send(b"a")
    await asyncio.sleep(0)
    r2.close()
    tx.send(b"b")
    await asyncio.sleep(0)
    assert got == {"r1": [b"a", b"b"], "r2": [b"a"], "other": []}
    tx.close()
    tx.send(b"c")  # closed: ignored
    await asyncio.sleep(0)
    assert got["r1"] == [b"a", b"b"] and bus.frames_sent["k1"] == 2


async def test_publish_injects_raw_bytes():
    bus = VirtualBus()
    r = bus.transport("-", "k")
    got: list[bytes] = []
    r.open(got.append)
    bus.publish("k", bytearray(b"\xff"))
    await asyncio.sleep(0)
    assert got == [b"\xff"] and isinstance(got[0], bytes)
