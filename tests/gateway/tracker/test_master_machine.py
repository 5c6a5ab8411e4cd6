"""Every transition of the command master, driven by crafted slave frames."""

from __future__ import annotations

import asyncio

import pytest

from gateway.tracker import FailureReason, TrackerCommandError
from tests.gateway.tracker.conftest import CMD, ERR, P, bring_up, settle


async def test_offline_until_first_frame_then_waiting_init_then_idle(crafted):
    client, slave = crafted
    assert client.state == "offline" and not client.online
    out = await slave.send("ENTRY", 0, version=0)
    assert client.state == "waiting_init" and client.online
    assert out.encode() == bytes(28)  # the master starts with all zeros
    await slave.send("INITIALIZED", 1, version=0)
    assert client.state == "idle"
    assert client.master.slave_job_id == 1


async def test_waiting_init_accepts_an_already_initialized_slave(crafted):
    client, slave = crafted
    await slave.send("INITIALIZED", 17, version=0)
    assert client.state == "idle" and client.master.slave_job_id == 17


async def test_waiting_init_timeout_rearms_and_records(crafted, clock):
    client, slave = crafted
    await slave.send("ENTRY", 0)
    await clock.sleep(5.5)
    assert client.state == "waiting_init"
    assert any("timeout" in what and "waiting_init" in what for _, what in client.master.events)


async def test_request_sets_job_id_version_control_arguments(crafted):
    client, slave = crafted
    await bring_up(client, slave, job_id=41)
    task = asyncio.create_task(client.go_to(0.5, 1.25, 3.0, find_target=True))
    await settle()
    assert client.state == "requested"
    out = await slave.send("INITIALIZED", 41)  # slave has not picked it up yet
    assert (out.version, out.command_id, out.control, out.job_id) == (0x11, CMD["GO_TO_POSITION"], 1, 42)
    spec = P.command("GO_TO_POSITION")
    assert spec.decode_arguments(out.arguments) == {"hz_rad": 0.5, "v_rad": 1.25, "distance_m": 3.0, "find_target": 1}
    assert client.state == "requested"
    await slave.send("START", 42, command="GO_TO_POSITION")
    assert client.state == "started"
    await slave.send("PROCESSING", 42, command="GO_TO_POSITION")
    assert client.state == "processing"
    out = await slave.send("COMPLETED", 42, command="GO_TO_POSITION")
    assert client.state == "releasing"
    assert (out.control, out.command_id, out.job_id) == (0, CMD["NONE"], 42)
    assert await task is None
    await slave.send("INITIALIZED", 42, command="NONE")
    assert client.state == "idle" and client.master.slave_job_id == 42


async def test_skipped_start_and_processing_still_complete(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    await slave.send("PROCESSING", 2, command="SET_TARGET")
    assert client.state == "processing"
    await slave.send("COMPLETED", 2, command="SET_TARGET")
    assert await task is None


async def test_completed_straight_from_requested(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    await slave.send("COMPLETED", 2, command="SET_TARGET")
    assert await task is None and client.state == "releasing"


async def test_stationary_returns_the_held_measurement(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.stationary("precise"))
    await settle()
    out = await slave.send("START", 2, command="STATIONARY_MEASUREMENT")
    assert P.command("STATIONARY_MEASUREMENT").decode_arguments(out.arguments) == {"mode": 2}
    held = {"status": 2, "angle_hz": 0.0, "angle_vt": 0.0, "distance": 1.234, "quaternion": (1.0, 0.0, 0.0, 0.0)}
    await slave.send("COMPLETED", 2, command="STATIONARY_MEASUREMENT", measurement=held)
    m = await task
    assert m.source == "stationary" and m.valid
    assert m.position_mm == pytest.approx((0.0, 0.0, 1234.0))
    assert m.cell_time == client.clock.now()  # stamped with the cell time the result frame arrived
    # a held result is not a live cyclic sample
    assert client.latest_valid() is None or client.latest_valid().position_mm != m.position_mm


async def test_stationary_result_without_valid_bit_fails(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.stationary("fast"))
    await settle()
    bad = {"status": 0, "angle_hz": 0.0, "angle_vt": 0.0, "distance": 0.0, "quaternion": (0.0, 0.0, 0.0, 0.0)}
    await slave.send("COMPLETED", 2, command="STATIONARY_MEASUREMENT", measurement=bad)
    with pytest.raises(TrackerCommandError) as info:
        await task
    assert info.value.reason is FailureReason.INVALID_MEASUREMENT


@pytest.mark.parametrize("code", [ERR["INVALID_ARGUMENTS"], ERR["JOB_ID_WRONG_INCREMENT"], 0x2A])
async def test_slave_error_is_decoded_by_the_profile(crafted, code):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    await slave.send("START", 2, command="SET_TARGET")
    out = await slave.send("ERROR", 2, command="SET_TARGET", error=code)
    assert client.state == "releasing" and out.control == 0
    with pytest.raises(TrackerCommandError) as info:
        await task
    err = info.value
    assert err.reason is FailureReason.TRACKER_ERROR and err.state == "error"
    assert int(err.tracker_error) == code
    assert err.tracker_error.known == (code != 0x2A)
    assert err.tracker_error.name in str(err)
    await slave.send("INITIALIZED", 2, command="NONE")
    assert client.state == "idle"


@pytest.mark.parametrize("state", ["requested", "started", "processing"])
async def test_timeout_in_each_waiting_state(crafted, clock, state):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    if state in ("started", "processing"):
        await slave.send("START", 2, command="SET_TARGET")
    if state == "processing":
        await slave.send("PROCESSING", 2, command="SET_TARGET")
    assert client.state == state
    with pytest.raises(TrackerCommandError) as info:
        await task
    assert (info.value.reason, info.value.state) == (FailureReason.TIMEOUT, state)
    assert client.state == "releasing"
    out = await slave.send("PROCESSING", 2, command="SET_TARGET")
    assert out.control == 0


async def test_processing_timeout_is_per_command(crafted, clock):
    client, slave = crafted
    client.master.config = client.master.config.__class__(
        offline_timeout_s=1000.0, processing_timeouts={"SET_TARGET": 1.0})
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    await slave.send("PROCESSING", 2, command="SET_TARGET")
    t0 = clock.now()
    with pytest.raises(TrackerCommandError) as info:
        await task
    assert 1.0 <= clock.now() - t0 < 5.0  # its own 1 s, not the 30 s fallback
    assert info.value.reason is FailureReason.TIMEOUT


@pytest.mark.parametrize("state", ["releasing", "aborting"])
async def test_release_and_abort_time_out_to_waiting_init(crafted, clock, state):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    await slave.send("PROCESSING", 2, command="SET_TARGET")
    if state == "releasing":
        await slave.send("COMPLETED", 2, command="SET_TARGET")
        await task
        # the slave keeps sending the same frame: no change, no reaction, until the timeout
        for _ in range(3):
            await slave.send("COMPLETED", 2, command="SET_TARGET")
        assert client.state == "releasing"
        await clock.sleep(1.5)
    else:
        abort = asyncio.create_task(client.abort())
        with pytest.raises(TrackerCommandError) as info:
            await task
        assert info.value.reason is FailureReason.ABORTED
        with pytest.raises(TrackerCommandError) as info:
            await abort
        assert info.value.reason is FailureReason.TIMEOUT
    assert client.state == "waiting_init"
    await slave.send("INITIALIZED", 2)
    assert client.state == "idle"


async def test_abort_while_processing(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.stationary("precise"))
    await settle()
    await slave.send("PROCESSING", 2, command="STATIONARY_MEASUREMENT")
    abort = asyncio.create_task(client.abort())
    await settle()
    assert client.state == "aborting"
    out = await slave.send("PROCESSING", 2, command="STATIONARY_MEASUREMENT")
    assert (out.control, out.job_id) == (0, 2)
    await slave.send("ERROR", 2, command="STATIONARY_MEASUREMENT", error=ERR["COMMAND_ABORTED"])
    assert client.master.last_tracker_error.name == "COMMAND_ABORTED"
    await slave.send("INITIALIZED", 2, command="STATIONARY_MEASUREMENT")
    await abort
    assert client.state == "idle"
    with pytest.raises(TrackerCommandError) as info:
        await task
    assert (info.value.reason, info.value.state) == (FailureReason.ABORTED, "processing")


async def test_abort_when_idle_is_a_no_op(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    await client.abort()
    assert client.state == "idle"


@pytest.mark.parametrize(("field", "value"), [("version", 0x12), ("command", "SHUTDOWN")])
async def test_echo_mismatch_fails_and_releases(crafted, field, value):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    kwargs = {"command": "SET_TARGET", field: value}
    await slave.send("START", 2, **kwargs)
    with pytest.raises(TrackerCommandError) as info:
        await task
    assert info.value.reason is FailureReason.ECHO_MISMATCH
    assert client.state == "releasing"


async def test_foreign_job_id_while_processing_is_a_mismatch(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    await slave.send("PROCESSING", 2, command="SET_TARGET")
    await slave.send("PROCESSING", 9, command="SET_TARGET")
    with pytest.raises(TrackerCommandError) as info:
        await task
    assert info.value.reason is FailureReason.ECHO_MISMATCH


async def test_slave_back_to_initialized_unreleased_is_a_mismatch(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(3))
    await settle()
    await slave.send("PROCESSING", 2, command="SET_TARGET")
    await slave.send("INITIALIZED", 2, command="SET_TARGET")
    with pytest.raises(TrackerCommandError) as info:
        await task
    assert info.value.reason is FailureReason.ECHO_MISMATCH


@pytest.mark.parametrize("during", ["idle", "processing", "releasing"])
async def test_slave_reset_goes_back_to_waiting_init(crafted, during):
    client, slave = crafted
    await bring_up(client, slave)
    task = None
    if during != "idle":
        task = asyncio.create_task(client.set_target(3))
        await settle()
        await slave.send("PROCESSING", 2, command="SET_TARGET")
        if during == "releasing":
            await slave.send("COMPLETED", 2, command="SET_TARGET")
            await task
            task = None
    await slave.send("ENTRY", 0, version=0)
    assert client.state == "waiting_init"
    if task is not None:
        with pytest.raises(TrackerCommandError) as info:
            await task
        assert info.value.reason is FailureReason.NOT_READY
    await slave.send("INITIALIZED", 1, version=0)
    assert client.state == "idle"


async def test_idle_slave_leaving_initialized_unasked(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    await slave.send("PROCESSING", 5, command="SET_TARGET")
    assert client.state == "waiting_init"


@pytest.mark.parametrize(("slave_job", "next_job"), [(254, 255), (255, 0), (0, 1)])
async def test_job_id_wraps_at_8_bits(crafted, slave_job, next_job):
    client, slave = crafted
    await bring_up(client, slave, job_id=slave_job)
    task = asyncio.create_task(client.set_target(1))
    await settle()
    out = await slave.send("INITIALIZED", slave_job)
    assert out.job_id == next_job
    await slave.send("COMPLETED", next_job, command="SET_TARGET")
    await task


async def test_second_command_while_busy_is_refused(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.set_target(1))
    await settle()
    with pytest.raises(TrackerCommandError) as info:
        await client.set_target(2)
    assert info.value.reason is FailureReason.BUSY
    await slave.send("COMPLETED", 2, command="SET_TARGET")
    await task


async def test_command_without_tracker_fails_link_offline(crafted):
    client, _ = crafted
    with pytest.raises(TrackerCommandError) as info:
        await client.shutdown()
    assert info.value.reason is FailureReason.LINK_OFFLINE


async def test_command_with_uninitialized_slave_fails_not_ready(crafted):
    client, slave = crafted
    await slave.send("ENTRY", 0, version=0)
    with pytest.raises(TrackerCommandError) as info:
        await client.shutdown()
    assert info.value.reason is FailureReason.NOT_READY


@pytest.mark.parametrize("mode", ["slow", 7, True])
async def test_bad_stationary_mode_is_refused_before_the_wire(crafted, mode):
    client, slave = crafted
    await bring_up(client, slave)
    with pytest.raises(TrackerCommandError) as info:
        await client.stationary(mode)
    assert info.value.reason is FailureReason.INVALID_ARGUMENT
    assert client.state == "idle"


async def test_non_finite_go_to_is_refused(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    with pytest.raises(TrackerCommandError):
        await client.go_to(float("inf"), 1.0, 2.0)


@pytest.mark.parametrize("state", ["waiting_init", "idle", "requested", "started", "processing", "releasing",
                                   "aborting"])
async def test_link_down_from_every_waiting_state(clock, state):
    from gateway.tracker import TrackerClient
    from runtime.transport import VirtualBus, tracker_pdo_keys
    from tests.gateway.tracker.conftest import CraftedSlave, quick_config

    bus = VirtualBus()
    keys = tracker_pdo_keys("test", "down")
    slave = CraftedSlave(bus, keys)
    timeouts = {"waiting_init": 50.0, "requested": 50.0, "started": 50.0, "processing": 50.0,
                "releasing": 50.0, "aborting": 50.0}
    client = TrackerClient(bus.transport(*keys.master()), clock,
                           quick_config(offline_timeout_s=1.0, state_timeouts=timeouts))
    client.start()
    try:
        await slave.send("ENTRY", 0, version=0)
        task = abort = None
        if state != "waiting_init":
            await slave.send("INITIALIZED", 1, version=0)
        if state in ("requested", "started", "processing", "releasing", "aborting"):
            task = asyncio.create_task(client.set_target(1))
            await settle()
        if state in ("started", "processing", "aborting"):
            await slave.send("START", 2, command="SET_TARGET")
        if state == "processing":
            await slave.send("PROCESSING", 2, command="SET_TARGET")
        if state == "releasing":
            await slave.send("COMPLETED", 2, command="SET_TARGET")
            await task
            task = None
        if state == "aborting":
            abort = asyncio.create_task(client.abort())
            await settle()
        assert client.state == state
        while client.online:
            await clock.sleep(0.1)
        assert client.state == "offline"
        if task is not None:
            with pytest.raises(TrackerCommandError) as info:
                await task
            assert info.value.reason in (FailureReason.LINK_OFFLINE, FailureReason.ABORTED)
        if abort is not None:
            with pytest.raises(TrackerCommandError) as info:
                await abort
            assert info.value.reason is FailureReason.LINK_OFFLINE
        out = await slave.send("INITIALIZED", 2)  # link back: master starts over from all-zero requests
        assert client.state == "idle" and out.encode() == bytes(28)
    finally:
        await client.stop()


async def test_cancelled_caller_aborts_the_job(crafted):
    client, slave = crafted
    await bring_up(client, slave)
    task = asyncio.create_task(client.stationary("precise"))
    await settle()
    await slave.send("PROCESSING", 2, command="STATIONARY_MEASUREMENT")
    task.cancel()
    await settle()
    assert task.cancelled() and client.state == "aborting"
    out = await slave.send("ERROR", 2, command="STATIONARY_MEASUREMENT", error=ERR["COMMAND_ABORTED"])
    assert out.control == 0
    await slave.send("INITIALIZED", 2)
    assert client.state == "idle" and not client.master.busy
