"""The simulated tracker's command interface, stepped cycle by cycle by a raw master."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.tracker_frames import OutputFrame
from tests.sim_devices.tracker.conftest import CMD, ERR, STATUS, T_TRACKER_TMAC, P, position_of

START, STOP = 1, 0


async def test_bus_start_all_zero_then_initialized_job_1(bench):
    first = await bench.cycle(0.0)
    assert first.encode() == bytes(88)
    f = await bench.booted()
    assert (f.response.status, f.response.job_id) == (STATUS["INITIALIZED"], 1)
    assert bench.sim.state == "initialized"


async def run_job(bench, command, arguments=(), job_id=None):
    """Request a job with the right JobID and cycle until Completed or Error."""
    job = (bench.sim.job_id + 1) & 0xFF if job_id is None else job_id
    await bench.write(command, START, job, arguments)
    seen = []
    for _ in range(100000):
        f = await bench.cycle()
        seen.append(f.response.status)
        if f.response.status in (STATUS["COMPLETED"], STATUS["ERROR"]):
            return f, seen
    raise AssertionError("job never ended")


async def test_set_target_goes_start_processing_completed_and_echoes(bench):
    await bench.booted()
    f, seen = await run_job(bench, "SET_TARGET", (2,))
    assert seen[:2] == [STATUS["START"], STATUS["PROCESSING"]]
    r = f.response
    assert (r.status, r.job_id, r.version, r.command_id) == (STATUS["COMPLETED"], 2, 0x11, CMD["SET_TARGET"])
    assert bench.sim.selected_target_id == 2
    # release: control 0 -> back to Status 0x01 with the same JobID
    await bench.write("NONE", STOP, 2)
    f = await bench.cycle()
    assert (f.response.status, f.response.job_id) == (STATUS["INITIALIZED"], 2)


@pytest.mark.parametrize(("mode", "seconds"), [(1, 0.5), (0, 2.0), (2, 5.0)])
async def test_stationary_duration_and_held_result(bench, mode, seconds):
    await bench.booted()
    t0 = bench.t
    f, _ = await run_job(bench, "STATIONARY_MEASUREMENT", (mode,))
    assert f.response.status == STATUS["COMPLETED"]
    # Completed within one cycle after the mode's duration (plus the START cycle).
    assert seconds <= bench.t - t0 <= seconds + 3 * bench.period
    np.testing.assert_allclose(position_of(f), T_TRACKER_TMAC[:3, 3], atol=1e-9)
    # The result stays in the cyclic fields while Completed and the master holds 0x01 (SPEC 4.2.6).
    for _ in range(5):
        again = await bench.cycle()
        assert again.response.status == STATUS["COMPLETED"]
        assert (again.angle_hz, again.angle_vt, again.distance, again.timestamp) == (
            f.angle_hz, f.angle_vt, f.distance, f.timestamp)


async def test_quaternion_is_the_target_rotation(bench):
    from protocol.rotation import quaternion_to_matrix
    await bench.booted()
    f = await bench.cycle()
    assert f.status & P.valid_bit
    np.testing.assert_allclose(quaternion_to_matrix(f.quaternion), T_TRACKER_TMAC[:3, :3], atol=1e-12)
    assert f.quaternion[0] >= 0


async def test_wrong_job_id_increment_is_an_error(bench):
    await bench.booted()
    await bench.write("SET_TARGET", START, 5, (1,))
    f = await bench.cycle()
    assert f.response.status == STATUS["ERROR"]
    assert f.response.arguments[0] == ERR["JOB_ID_WRONG_INCREMENT"]
    assert f.response.job_id == 5  # echoes the master's JobID
    await bench.write("NONE", STOP, 5)
    f = await bench.cycle()
    assert (f.response.status, f.response.job_id) == (STATUS["INITIALIZED"], 5)


async def test_same_job_id_without_increment_is_an_error(bench):
    await bench.booted()
    await bench.write("SET_TARGET", START, 1, (1,))
    f = await bench.cycle()
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR["JOB_ID_WRONG_INCREMENT"])


async def test_new_job_while_pending_is_previous_command_pending(bench):
    await bench.booted()
    await bench.write("STATIONARY_MEASUREMENT", START, 2, (0,))
    await bench.until("PROCESSING", 1.0)
    await bench.write("SET_TARGET", START, 3, (1,))
    f = await bench.cycle()
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR["PREVIOUS_COMMAND_PENDING"])


async def test_new_job_before_release_is_previous_command_pending(bench):
    await bench.booted()
    await run_job(bench, "SET_TARGET", (1,))
    await bench.write("SET_TARGET", START, 3, (1,))
    f = await bench.cycle()
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR["PREVIOUS_COMMAND_PENDING"])


async def test_abort_by_dropping_control(bench):
    await bench.booted()
    await bench.write("STATIONARY_MEASUREMENT", START, 2, (2,))
    await bench.until("PROCESSING", 1.0)
    await bench.cycle()
    await bench.write("STATIONARY_MEASUREMENT", STOP, 2, (2,))
    f = await bench.cycle()
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR["COMMAND_ABORTED"])
    f = await bench.cycle()  # the error was on the wire once; control is 0 -> released
    assert (f.response.status, f.response.job_id) == (STATUS["INITIALIZED"], 2)


async def test_abort_during_start(bench):
    await bench.booted()
    await bench.write("SET_TARGET", START, 2, (1,))
    f = await bench.cycle()
    assert f.response.status == STATUS["START"]
    await bench.write("SET_TARGET", STOP, 2, (1,))
    f = await bench.cycle()
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR["COMMAND_ABORTED"])


@pytest.mark.parametrize(
    ("command", "arguments"),
    [
        ("STATIONARY_MEASUREMENT", (3,)),
        ("SET_TARGET", (99,)),
        ("GO_TO_POSITION", (0.5, 1.0, -1.0, 1)),
        ("GO_TO_POSITION", (0.5, 4.0, 2.0, 1)),
        ("GO_TO_POSITION", (float("nan"), 1.0, 2.0, 1)),
        ("GO_TO_POSITION", (0.5, 1.0, 2.0, 7)),
        ("GO_TO_POSITION", (0.5, 1.0, 500.0, 0)),
        ("RESERVED_02", ()),
        ("NONE", ()),
    ],
)
async def test_invalid_arguments(bench, command, arguments):
    await bench.booted()
    f, _ = await run_job(bench, command, arguments)
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR["INVALID_ARGUMENTS"])


async def test_unknown_command_id_is_invalid(bench):
    await bench.booted()
    bench.master.send(OutputFrame(0x11, 0x42, START, 2).encode())
    await bench.settle()
    f = await bench.until("ERROR", 1.0)
    assert f.response.arguments[0] == ERR["INVALID_ARGUMENTS"]


async def test_injected_error_on_next_command_only(bench):
    await bench.booted()
    bench.sim.fail_next_command("ERROR_08")
    f, seen = await run_job(bench, "SET_TARGET", (1,))
    assert STATUS["PROCESSING"] in seen
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR["ERROR_08"])
    await bench.write("NONE", STOP, f.response.job_id)
    await bench.until("INITIALIZED", 1.0)
    f, _ = await run_job(bench, "SET_TARGET", (1,))
    assert f.response.status == STATUS["COMPLETED"]


async def test_go_to_slews_at_finite_speed_and_finds_target(bench):
    from protocol.spherical import cartesian_to_spherical
    await bench.booted()
    hz_t, v_t, d_t = cartesian_to_spherical(*T_TRACKER_TMAC[:3, 3])
    # Point 0.05 rad off the target: with find_target the tracker locks on.
    t0 = bench.t
    f, seen = await run_job(bench, "GO_TO_POSITION", (hz_t + 0.05, v_t, d_t / 1000.0, 1))
    assert f.response.status == STATUS["COMPLETED"]
    assert bench.t - t0 >= bench.sim.timing.settle_s
    f = await bench.cycle()
    assert f.status & P.valid_bit
    np.testing.assert_allclose(position_of(f), T_TRACKER_TMAC[:3, 3], atol=1e-9)
    # A large slew takes the slower axis' angle / slew speed.
    await bench.write("NONE", STOP, f.response.job_id)
    await bench.until("INITIALIZED", 1.0)
    t0 = bench.t
    f, seen = await run_job(bench, "GO_TO_POSITION", ((hz_t + math.pi) % (2 * math.pi), v_t, 2.0, 0))
    expected = math.pi / bench.sim.timing.slew_speed_rad_s + bench.sim.timing.settle_s
    assert expected <= bench.t - t0 <= expected + 3 * bench.period
    assert seen.count(STATUS["PROCESSING"]) > 3
    f = await bench.cycle()
    assert not f.status & P.valid_bit  # pointing away from the target: no lock, measurement invalid


async def test_go_to_find_target_fails_when_nothing_in_search_cone(bench):
    from protocol.spherical import cartesian_to_spherical
    await bench.booted()
    hz_t, v_t, _ = cartesian_to_spherical(*T_TRACKER_TMAC[:3, 3])
    f, _ = await run_job(bench, "GO_TO_POSITION", (hz_t + 1.0, v_t, 2.0, 1))
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR[bench.sim.no_target_error])


async def test_beam_lost_clears_valid_bit_and_fails_stationary(bench):
    await bench.booted()
    bench.sim.lose_beam()
    f = await bench.cycle()
    assert not f.status & P.valid_bit
    f, _ = await run_job(bench, "STATIONARY_MEASUREMENT", (1,))
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR[bench.sim.no_target_error])
    bench.sim.restore_beam()
    f = await bench.cycle()
    assert f.status & P.valid_bit


async def test_beam_lost_during_stationary_fails_it(bench):
    await bench.booted()
    await bench.write("STATIONARY_MEASUREMENT", START, 2, (0,))
    await bench.until("PROCESSING", 1.0)
    bench.sim.lose_beam()
    f = await bench.cycle()
    assert (f.response.status, f.response.arguments[0]) == (STATUS["ERROR"], ERR[bench.sim.no_target_error])


async def test_no_target_means_invalid_samples(make_bench):
    from sim_devices.tracker import FixedTarget
    b = make_bench(target=FixedTarget(None))
    await b.booted()
    f = await b.cycle()
    assert not f.status & P.valid_bit
    assert f.quaternion == (0.0, 0.0, 0.0, 0.0)


async def test_silence_publishes_nothing_then_resumes(bench):
    await bench.booted()
    bench.t = bench.sim.clock.now()
    bench.sim.silence(0.5)
    assert await bench.cycle(0.1) is None
    assert await bench.cycle(0.1) is None
    assert await bench.cycle(0.5) is not None


async def test_shutdown_completes_then_goes_silent_and_power_on_reboots(bench):
    await bench.booted()
    f, _ = await run_job(bench, "SHUTDOWN")
    assert f.response.status == STATUS["COMPLETED"]
    frames = [await bench.cycle() for _ in range(int(1.0 / bench.period) + 2)]
    assert frames[-1] is None and bench.sim.shut_down
    bench.sim.power_on()
    bench.t = bench.sim._boot_at - bench.sim.timing.boot_s
    f = await bench.cycle(0.0)
    assert f.encode() == bytes(88)
    f = await bench.booted()
    assert f.response.job_id == 1


async def test_initial_job_id_and_wrap(make_bench):
    b = make_bench(initial_job_id=255)
    f = await b.booted()
    assert f.response.job_id == 255
    f, _ = await run_job(b, "SET_TARGET", (1,), job_id=0)
    assert (f.response.status, f.response.job_id) == (STATUS["COMPLETED"], 0)


async def test_malformed_request_is_counted_and_ignored(bench):
    await bench.booted()
    bench.bus.publish(bench.keys.pdo_out, b"\x01\x02\x03")
    await bench.settle()
    f = await bench.cycle()
    assert bench.sim.malformed_requests == 1
    assert f.response.status == STATUS["INITIALIZED"]


def test_rate_limits():
    from runtime.clock import Clock
    from runtime.transport import VirtualBus
    from sim_devices.tracker import FixedTarget, SimTracker
    bus = VirtualBus()
    with pytest.raises(ValueError, match="1000"):
        SimTracker(bus.transport("a", "b"), Clock(), FixedTarget(None), rate_hz=2000)
    sim = SimTracker(bus.transport("a", "b"), Clock(), FixedTarget(None), rate_hz=250)
    assert sim.period_s == pytest.approx(0.004)


async def test_new_job_during_start_is_previous_command_pending(bench):
    await bench.booted()
    await bench.write("SET_TARGET", START, 2, (1,))
    f = await bench.cycle()
    assert f.response.status == STATUS["START"]
    await bench.write("SET_TARGET", START, 3, (1,))
    f = await bench.cycle()
    assert (f.response.status, f.response.arguments[0], f.response.job_id) == (
        STATUS["ERROR"], ERR["PREVIOUS_COMMAND_PENDING"], 3)


@pytest.mark.parametrize("state", ["entry", "initialized", "start", "processing", "completed", "error"])
async def test_power_off_from_every_state(bench, state):
    await bench.cycle(0.0)
    if state != "entry":
        await bench.booted()
    if state in ("start", "processing", "completed"):
        await bench.write("STATIONARY_MEASUREMENT", START, 2, (1,))
        await bench.until(state.upper(), 2.0)
    if state == "error":
        await bench.write("SET_TARGET", START, 9, (1,))
        await bench.until("ERROR", 1.0)
    assert bench.sim.state == state
    bench.sim.power_off()
    assert bench.sim.state == "off"
    assert await bench.cycle() is None


async def test_a_bad_pose_from_the_target_source_is_an_invalid_sample(make_bench):
    class Broken:
        def tmac_pose(self, cell_time):
            T = np.eye(4)
            T[:3, :3] *= 2.0  # not a rotation
            return T

    b = make_bench(target=Broken())
    await b.booted()
    f = await b.cycle()
    assert not f.status & P.valid_bit and b.sim.bad_target_poses >= 1


async def test_stationary_time_scale_zero_completes_on_the_next_cycle(make_bench):
    from sim_devices.tracker import JobTiming

    bench = make_bench(timing=JobTiming(stationary_time_scale=0.0))
    await bench.booted()
    f, seen = await run_job(bench, "STATIONARY_MEASUREMENT", (2,))  # precise: 5 s = 250 cycles at scale 1
    assert f.response.status == STATUS["COMPLETED"]
    assert len(seen) <= 3  # START, PROCESSING, COMPLETED
    np.testing.assert_allclose(position_of(f), T_TRACKER_TMAC[:3, 3], atol=1e-9)
