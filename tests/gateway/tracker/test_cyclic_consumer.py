"""The cyclic consumer: decode, count, keep the latest valid sample, report the link offline."""

from __future__ import annotations

import asyncio

import pytest

from gateway.tracker import FailureReason, TrackerCommandError
from gateway.tracker.cyclic import CYCLIC_LINK_TABLE, CyclicConsumer
from protocol.tracker_frames import CommandResponse, InputFrame
from runtime.clock import Clock
from tests.gateway.tracker.conftest import CMD, STATUS, VALID


def frame(valid: bool = True, distance: float = 2.0, response: CommandResponse | None = None) -> bytes:
    fields = dict(VALID, distance=distance)
    if not valid:
        fields["status"] = 0
    return InputFrame(**fields, timestamp=7, response=response or CommandResponse()).encode()


def test_counts_valid_invalid_malformed():
    c = CyclicConsumer(Clock())
    c.on_payload(frame())
    c.on_payload(frame(valid=False))
    c.on_payload(b"\x00" * 87)
    c.on_payload(b"")
    c.on_payload(frame(distance=3.0))
    assert (c.frames, c.valid, c.invalid, c.malformed) == (5, 2, 1, 2)
    assert c.latest_valid().position_mm == pytest.approx((3000.0, 0.0, 0.0), abs=1e-9)
    malformed = [e for e in c.events if e.kind == "malformed_frame"]
    assert len(malformed) == 2
    assert all("88 bytes" in e.detail for e in malformed)


def test_invalid_sample_does_not_replace_latest_valid():
    c = CyclicConsumer(Clock())
    c.on_payload(frame(distance=2.5))
    c.on_payload(frame(valid=False, distance=9.0))
    assert c.latest_valid().position_mm[0] == pytest.approx(2500.0)
    assert not c.latest.valid


def test_bad_quaternion_makes_the_sample_invalid():
    c = CyclicConsumer(Clock())
    bad = InputFrame(**dict(VALID, quaternion=(0.9, 0.0, 0.0, 0.0)), timestamp=1).encode()
    c.on_payload(bad)
    assert (c.valid, c.invalid) == (0, 1) and c.latest_valid() is None


def test_held_stationary_result_is_not_a_cyclic_sample():
    c = CyclicConsumer(Clock())
    c.on_payload(frame(distance=2.0))
    held = CommandResponse(0x11, CMD["STATIONARY_MEASUREMENT"], STATUS["COMPLETED"], 2)
    c.on_payload(frame(distance=5.0, response=held))
    assert c.latest.source == "stationary"
    assert c.latest_valid().position_mm[0] == pytest.approx(2000.0)


def test_samples_carry_receive_cell_time():
    clock = Clock()
    c = CyclicConsumer(clock)
    before = clock.now()
    c.on_payload(frame())
    assert before <= c.latest_valid().cell_time <= clock.now()


async def test_next_valid_waits_for_the_next_valid_sample():
    c = CyclicConsumer(Clock())
    c.on_payload(frame(distance=1.0))
    waiter = asyncio.create_task(c.next_valid(10.0))
    await asyncio.sleep(0)
    c.on_payload(frame(valid=False, distance=2.0))
    await asyncio.sleep(0)
    assert not waiter.done()
    c.on_payload(frame(distance=3.0))
    m = await waiter
    assert m.position_mm[0] == pytest.approx(3000.0)


async def test_next_valid_times_out():
    c = CyclicConsumer(Clock())
    with pytest.raises(TrackerCommandError) as info:
        await c.next_valid(0.5)
    assert info.value.reason is FailureReason.LINK_OFFLINE


async def test_offline_after_silence_and_back_online():
    clock = Clock()
    c = CyclicConsumer(clock, offline_timeout_s=0.5)
    changes: list[bool] = []
    c.link_listeners.append(changes.append)
    c.start()
    try:
        assert c.state == "offline"
        c.on_payload(frame())
        assert c.online
        t0 = clock.now()
        while c.online:
            await clock.sleep(0.05)
        assert clock.now() - t0 >= 0.5  # never earlier than the timeout
        c.on_payload(frame())
        assert c.online and changes == [True, False, True]
        assert [e.kind for e in c.events] == ["link_up", "link_down", "link_up"]
    finally:
        await c.stop()


async def test_steady_frames_keep_the_link_online():
    clock = Clock()
    c = CyclicConsumer(clock, offline_timeout_s=0.5)
    c.start()
    try:
        for _ in range(30):
            c.on_payload(frame())
            await clock.sleep(0.05)
        assert c.online
    finally:
        await c.stop()


def test_link_table_states():
    assert CYCLIC_LINK_TABLE.state_names == ["offline", "online"]
