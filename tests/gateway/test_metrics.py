"""GET /metrics of a running cell: the gateway's own numbers, changing while a calibration cycle runs."""

from __future__ import annotations

import asyncio

import pytest
from prometheus_client.parser import text_string_to_metric_families

from gateway.cell import build_cell, default_config_text, parse_config
from runtime.clock import Clock
from sim_devices.line_plc import SimLinePlc
from tests.conftest import free_tcp_port


def metrics_cell_text(metrics_port: int, store) -> str:
    return (default_config_text()
            .replace('path = "gateway.sqlite3"', f'path = "{store}"')
            .replace("rate_hz = 250.0", "rate_hz = 20.0")  # every frame costs CPU; the points are stationary
            # the Automation Interface lines in-process: the Modbus I/O module's 2 ms polls are most of a
            # calibration's CPU (the metrics, not the I/O module, are under test here)
            .replace('backend = "modbus"', 'backend = "virtual"')
            .replace("port = 5020", f"port = {free_tcp_port()}")
            .replace("port = 5021", f"port = {free_tcp_port()}")
            .replace("port = 54600", f"port = {free_tcp_port()}")
            .replace("port = 8080", f"port = {free_tcp_port()}")
            .replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{free_tcp_port()}")
            .replace("enabled = false\nhost = \"127.0.0.1\"\nport = 9108",
                     f"enabled = true\nhost = \"127.0.0.1\"\nport = {metrics_port}"))


async def scrape(clock: Clock, port: int, path: str = "/metrics") -> tuple[str, dict[tuple[str, tuple], float]]:
    """One HTTP GET; the status line and every sample as (name, labels) -> value."""
    with clock.hold("metrics scrape"):  # the request travels through the kernel: keep the cell time still
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(f"GET {path} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
        await writer.drain()
        response = await reader.read()
        writer.close()
    head, _, body = response.decode().partition("\r\n\r\n")
    if " 200 " not in head.splitlines()[0]:
        return head.splitlines()[0], {}
    samples = {(s.name, tuple(sorted(s.labels.items()))): s.value
               for family in text_string_to_metric_families(body) for s in family.samples}
    return head.splitlines()[0], samples


async def test_metrics_follow_a_calibration_cycle(tmp_path):
    port = free_tcp_port()
    config = parse_config(metrics_cell_text(port, tmp_path / "gateway.sqlite3"), "metrics.toml")
    assert config.metrics.enabled and config.metrics.port == port
    clock = Clock()
    async with build_cell(config, clock) as cell:
        status, before = await scrape(clock, port)
        assert status == "HTTP/1.0 200 OK"
        assert before[("gateway_handshake_state", (("state", "idle"),))] == 1.0
        assert ("gateway_plc_requests_total", (("action", "10"),)) not in before
        assert before[("gateway_modbus_connections", ())] == 0.0
        plc = SimLinePlc(port=config.plc.port, clock=clock)
        plc.ready_timeout_s = 60.0
        await plc.connect()
        try:
            cycle = asyncio.create_task(plc.run_cycle(10))
            while True:  # scrape while the cycle runs
                await clock.sleep(0.5)
                _, during = await scrape(clock, port)
                if during.get(("gateway_runs_running", (("kind", "calibration"),)), 0.0) == 1.0 or cycle.done():
                    break
            outcome = await cycle
            _, after = await scrape(clock, port)
        finally:
            plc.close()
        frames_seen = cell.tracker.client.frames
    assert outcome.done
    assert during[("gateway_handshake_state", (("state", "busy"),))] == 1.0
    assert during[("gateway_runs_running", (("kind", "calibration"),))] == 1.0
    assert during[("gateway_plc_requests_total", (("action", "10"),))] == 1.0
    assert during[("gateway_modbus_connections", ())] == 1.0  # the simulated line PLC
    assert during[("gateway_io_link_up", ())] == 1.0 and during[("gateway_tracker_online", ())] == 1.0
    assert after[("gateway_handshake_state", (("state", "done"),))] == 1.0
    assert after[("gateway_runs_total", (("kind", "calibration"), ("status", "done")))] == 1.0
    assert after[("gateway_run_duration_seconds_count", (("kind", "calibration"),))] == 1.0
    assert after[("gateway_run_duration_seconds_sum", (("kind", "calibration"),))] > 0.0
    frames = [s[("gateway_tracker_frames_total", ())] for s in (before, during, after)]
    assert frames[0] < frames[1] < frames[2] <= frames_seen
    assert after[("gateway_tracker_malformed_frames_total", ())] == 0.0
    assert before[("gateway_tracker_frame_rate_hz", ())] == 0.0  # no previous scrape
    assert after[("gateway_tracker_frame_rate_hz", ())] == pytest.approx(20.0, rel=0.2)  # [sim.tracker] rate_hz


async def test_other_paths_are_404_and_a_taken_port_is_a_clear_error():
    from runtime.errors import TransportError

    port = free_tcp_port()

    def text() -> str:
        return f"[plc]\nport = {free_tcp_port()}\n[tracker]\nkind = 'none'\n[metrics]\nenabled = true\nport = {port}\n"

    clock = Clock()
    async with build_cell(parse_config(text()), clock):
        status, _ = await scrape(clock, port, "/")
        assert status == "HTTP/1.0 404 Not Found"
        _, samples = await scrape(clock, port)
        assert samples[("gateway_tracker_online", ())] == 0.0
        second = build_cell(parse_config(text()), clock)
        try:
            await second.start()
            raise AssertionError("a second cell served the same metrics port")
        except TransportError as exc:
            assert f"cannot serve /metrics on 127.0.0.1:{port}" in str(exc)
        assert not second._started
