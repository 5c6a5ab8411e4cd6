"""`gateway up` never sends an unconfirmed tracker command to a real (external) tracker.

The cell's tracker is "external": a simulated AT960 started separately on its own Zenoh
session, as `gateway sim tracker` would be. Its command log shows what reached it.
"""

from __future__ import annotations

import pytest

from gateway.cell import build_cell, parse_config
from gateway.cell_components import TrackerLink
from gateway.plc.register_map import ErrorID
from gateway.simulated_cell import sim_tracker
from gateway.tracker.config import TrackerLinkConfig
from protocol.profile import DEFAULT_PROFILE
from protocol.spherical import cartesian_to_spherical
from runtime.clock import Clock
from runtime.zenoh_session import ZenohEndpoints, open_session
from sim_devices.line_plc import SimLinePlc
from tests.conftest import free_tcp_port

TARGET_MM = (1500.0, 1800.0, 700.0)


def external_cell_text(endpoint: str, prefix: str, commissioned: str = "") -> str:
    return f"""
[plc]
port = {free_tcp_port()}
[tracker]
kind = "external"
endpoint = "{endpoint}"
key_prefix = "{prefix}"
offline_timeout_s = 5.0
ready_timeout_s = 10.0
{commissioned}
"""


async def run_actions(text: str, endpoint: str, prefix: str):
    clock = Clock()
    session = open_session(ZenohEndpoints(mode="router", listen=(endpoint,)))
    tracker = sim_tracker(session, clock, TrackerLinkConfig(key_prefix=prefix), {"noise": False})
    tracker.start()
    try:
        cell = build_cell(parse_config(text, "cell.toml"), clock)
        async with cell:
            plc = SimLinePlc(port=cell.config.plc.port, clock=clock)
            plc.ready_timeout_s = 30.0
            await plc.connect()
            try:
                measured = await plc.run_action(2, {"StationaryMode": 1}, ("measurement",))
                hz, v, d_mm = cartesian_to_spherical(*TARGET_MM)
                go_to = await plc.run_action(1, {"GoToHz": hz, "GoToV": v, "GoToDistance": d_mm / 1000.0,
                                                 "GoToFindTarget": 1})
            finally:
                plc.close()
            refused = cell.events.of_kind("tracker_command_refused")
            announced = [e.fields["commands"] for e in cell.events.of_kind("tracker_commands_unconfirmed")]
        return measured, go_to, refused, [entry[2] for entry in tracker.command_log], announced
    finally:
        await tracker.stop()
        session.close()


@pytest.mark.parametrize("commissioned", [False, True])
async def test_an_unconfirmed_command_waits_for_commissioning(commissioned):
    assert not DEFAULT_PROFILE.command("STATIONARY_MEASUREMENT").confirmed
    assert DEFAULT_PROFILE.command("GO_TO_POSITION").confirmed
    endpoint, prefix = f"tcp/127.0.0.1:{free_tcp_port()}", f"commissioning{int(commissioned)}"
    extra = "[tracker.commissioned]\nSTATIONARY_MEASUREMENT = true" if commissioned else ""
    text = external_cell_text(endpoint, prefix, extra)
    measured, go_to, refused, received, announced = await run_actions(text, endpoint, prefix)
    assert go_to.done  # a confirmed id goes out either way
    if commissioned:
        assert measured.done and measured.results["valid"] == 1
        assert received == ["STATIONARY_MEASUREMENT", "GO_TO_POSITION"] and refused == []
        assert announced == [["SET_TARGET", "SHUTDOWN"]]  # said once at start
    else:
        assert measured.error and measured.error_id == ErrorID.TRACKER_COMMAND_FAILED
        assert received == ["GO_TO_POSITION"]  # the guess never reached the tracker
        assert [e.fields["command"] for e in refused] == ["STATIONARY_MEASUREMENT"]
        assert "0x04 unconfirmed" in refused[0].message
        assert announced == [["STATIONARY_MEASUREMENT", "SET_TARGET", "SHUTDOWN"]]


async def test_a_simulated_tracker_takes_every_command_and_config_names_are_checked():

    config = parse_config("[tracker]\nkind = 'simulated'\n")
    link = TrackerLink(config.tracker, Clock())
    assert all(link.commissioned(name) for name in DEFAULT_PROFILE.commands)
    external = parse_config("[tracker]\nkind = 'external'\n[tracker.commissioned]\nSHUTDOWN = true\n"
                            "SET_TARGET = false\n")
    link = TrackerLink(external.tracker, Clock())
    assert [n for n in DEFAULT_PROFILE.commands if link.commissioned(n)] == [
        n for n in DEFAULT_PROFILE.commands if DEFAULT_PROFILE.commands[n].confirmed or n == "SHUTDOWN"]


def test_the_release_command_id_is_unconfirmed_but_never_started() -> None:
    """The source writes CommandID 0x01 on release without naming it: the profile marks it unconfirmed, and the
    gateway never starts it (it is not among the commands the tracker link sends with CommandControl 0x01)."""
    assert "commands.NONE" in DEFAULT_PROFILE.unconfirmed
    assert DEFAULT_PROFILE.command("NONE").code == 0x01
    assert "NONE" not in TrackerLink.SENT_COMMANDS
