"""The composition root: configuration parsing and building/starting the cell."""

from __future__ import annotations

import pytest
from pymodbus.client import AsyncModbusTcpClient

from gateway.cell import build_cell, default_config_text, load_config, parse_config
from protocol.registers import WordOrder
from runtime.clock import Clock
from runtime.errors import ConfigError
from tests.conftest import free_tcp_port


def test_built_in_config_is_the_documented_default():
    config = load_config()
    assert (config.plc.host, config.plc.port, config.plc.unit_id) == ("127.0.0.1", 5020, 1)
    assert config.plc.word_order is WordOrder.ABCD and config.time_scale == 1.0
    assert config.clock_mode == "virtual"  # the built-in cell is simulated: paced virtual cell time
    assert parse_config("").clock_mode == "wall"  # a minimal config is wall time
    assert config.tracker.kind == "simulated" and not config.plc.rtu.enabled
    assert config.tracker.endpoint == "tcp/127.0.0.1:7447" and config.tracker.link["key_prefix"] == "cell"
    assert config.tracker.sim["target_position_mm"] == [1500.0, 1800.0, 700.0]
    assert "port = 5020" in default_config_text()


@pytest.mark.parametrize(("text", "message"), [
    ("[plc]\nword_order = 'ABDC'", "word_order must be one of"),
    ("[plc]\nport = 0", "port must be 1..65535"),
    ("[plc]\nport = 'x'", "port must be int"),
    ("[plc]\nunit_id = 300", "unit_id must be 0..247"),
    ("[clock]\ntime_scale = 0", "time_scale must be >= 0 with mode"),
    ("[clock]\nmode = 'virtual'\ntime_scale = -1", "time_scale must be >= 0"),
    ("[clock]\nmode = 'fast'", "mode must be one of wall, virtual"),
    ("[clock]\ntime_scal = 2", "unknown key"),
    ("[clock]\nmode = 'virtual'\n[tracker]\nkind = 'external'", "needs every device simulated"),
    ("[tracker]\noffline_min_wall_s = 0.25", "unknown tracker link setting"),
    ("[tracker]\nkind = 'laser'", "kind must be one of"),
    ("[plc.rtu]\nenabled = true", "enabled but no port"),
    ("[plc.rtu]\nparity = 'X'", "parity must be"),
    ("plc = 3", "[plc] must be a table"),
    ("[plc\n", "not valid TOML"),
    ("[tracker]\nendpoint = '7447'", "endpoint must look like"),
    ("[tracker]\nkey_prefix = 'a b'", "key prefix"),
    ("[tracker]\nofline_timeout_s = 1.0", "unknown tracker link setting"),
    ("[sim.tracker]\nrate = 250", "unknown [sim.tracker] setting"),
])
def test_bad_configs_say_what_to_fix(text, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        parse_config(text, "cell.toml")


def test_config_file_and_missing_file(tmp_path):
    path = tmp_path / "cell.toml"
    path.write_text("[plc]\nport = 1502\nword_order = 'cdab'\n[tracker]\nkind = 'none'\n")
    config = load_config(path)
    assert config.plc.port == 1502 and config.plc.word_order is WordOrder.CDAB and config.source == str(path)
    with pytest.raises(ConfigError, match="cannot read cell configuration"):
        load_config(tmp_path / "missing.toml")


async def test_cell_starts_serves_and_stops():
    port = free_tcp_port()
    config = parse_config(f"[plc]\nport = {port}\n[tracker]\nkind = 'none'\n")
    cell = build_cell(config, Clock())
    async with cell:
        c = AsyncModbusTcpClient("127.0.0.1", port=port, timeout=2, retries=0)
        assert await c.connect()
        assert (await c.read_discrete_inputs(0, count=4, device_id=1)).bits[:4] == [True, False, False, False]
        c.close()
    assert not cell._started


async def test_a_busy_port_is_a_transport_error_and_nothing_stays_running():
    from runtime.errors import TransportError

    port = free_tcp_port()
    config = parse_config(f"[plc]\nport = {port}\n[tracker]\nkind = 'none'\n")
    async with build_cell(config, Clock()):
        second = build_cell(config, Clock())
        with pytest.raises(TransportError, match=f"127.0.0.1:{port}"):
            await second.start()
        assert not second._started
