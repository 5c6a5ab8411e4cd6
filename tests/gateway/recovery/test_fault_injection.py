"""The fault injector: durations in cell time, `clear`, refusals with a clear message."""

from __future__ import annotations

import pytest

from gateway.demo import demo_cell
from gateway.fault_injection import FAULT_KINDS, FaultError, parse_request


def test_requests_are_validated_with_clear_messages():
    assert parse_request(b'{"kind": "io-mute", "duration_s": 2}') == ("io-mute", 2.0)
    assert parse_request(b'{"kind": "clear"}') == ("clear", None)
    for payload, message in ((b"{", "not JSON"), (b"[1]", "JSON object"), (b'{"kind": "fire"}', "unknown fault kind"),
                             (b'{"kind": "io-mute", "duration_s": -1}', "duration_s must be"),
                             (b'{"kind": "io-mute", "duration_s": true}', "duration_s must be"),
                             (b'{"kind": "io-mute", "when": 3}', "unknown field")):
        with pytest.raises(FaultError, match=message):
            parse_request(payload)
    assert {"io-mute", "tracker-silent", "beam-lost", "watchdog-loss", "probe-no-touch",
            "plc-double-pulse"} <= set(FAULT_KINDS)


async def test_a_fault_lasts_its_duration_in_cell_time_and_clear_ends_the_others(tmp_path):
    cell = demo_cell(tmp_path)
    async with cell:
        injector, ai, tracker = cell.fault_injector, cell.devices.sim.interface, cell.devices.tracker
        answer = await injector.inject("watchdog-loss", 1.5)
        assert answer["until"] == answer["applied_at"] + 1.5 and ai.watchdog_forced_low
        await cell.clock.sleep(1.49)
        assert ai.watchdog_forced_low
        await cell.clock.sleep(0.02)
        assert not ai.watchdog_forced_low and injector.active == []
        await injector.inject("beam-lost", 0)
        await injector.inject("tracker-silent")  # default duration
        assert tracker.faults.beam_lost and tracker.faults.silent(cell.clock.now())
        assert injector.active == ["beam-lost", "tracker-silent"]
        cleared = await injector.inject("clear")
        assert cleared["effect"] == "ended: beam-lost, tracker-silent"
        assert not tracker.faults.beam_lost and not tracker.faults.silent(cell.clock.now())
        assert [kind for _, kind, _ in injector.history] == ["watchdog-loss", "beam-lost", "tracker-silent"]


async def test_io_mute_needs_the_modbus_backend(tmp_path):
    import dataclasses

    cell = demo_cell(tmp_path)
    config = dataclasses.replace(cell.config, robot=dataclasses.replace(
        cell.config.robot, io={**cell.config.robot.io, "backend": "virtual"}))
    from gateway.cell import build_cell

    virtual = build_cell(config)
    async with virtual:
        with pytest.raises(FaultError, match="io-mute needs"):
            await virtual.fault_injector.inject("io-mute")
        assert virtual.fault_injector.active == []


async def test_deviating_part_seats_the_deviating_part_between_cycles_and_clear_brings_the_configured_one_back(
        tmp_path):
    from sim_devices.world import load_world

    cell = demo_cell(tmp_path)
    async with cell:
        injector, world = cell.fault_injector, cell.devices.world
        seated_first = world.T_table_part.copy()
        answer = await injector.inject("deviating-part")
        assert answer["until"] is None and injector.active == ["deviating-part"]  # until clear: a part stays
        assert world.config.part == load_world("deviating").part
        assert not (world.T_table_part == seated_first).all()  # seated by the line with its own placement error
        await injector.inject("clear")
        assert world.config.part == load_world("default").part and injector.active == []
        cell.image.set("Busy", True)  # a cycle runs: the line does not change the part under the probe
        with pytest.raises(FaultError, match="between cycles; the gateway is Busy"):
            await injector.inject("deviating-part")
        cell.image.set("Busy", False)
        assert world.config.part == load_world("default").part and injector.active == []
