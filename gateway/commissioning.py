"""Commissioning: try every device a cell configuration names, without starting the cell.

`check_cell(config)` returns one `DeviceReport` per device (PLC server port, RTU serial port,
tracker link, I/O module, robot link) with ok/error, what was seen and a hint, plus the tracker
profile's unconfirmed entries. Devices of kind "simulated" are started in this process first (the
simulated side of the cell, as `gateway up` would start it) and then reached over the wire like
real ones. `gateway check --config FILE` prints the report.

Trying the I/O module means connecting to it as the gateway does: the gateway's outputs (DIG OUT
1-3, HEARTBEAT) are written low once on connect and again when the check ends.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from runtime.clock import Clock

if TYPE_CHECKING:
    from gateway.cell_components import ZenohSessions
    from gateway.cell_config import CellConfig
    from gateway.simulated_cell import SimulatedDevices
    from protocol.profile import TrackerProfile


@dataclass
class DeviceReport:
    """The outcome of trying one device."""

    device: str
    kind: str
    ok: bool
    detail: str
    hint: str = ""
    seen: dict[str, Any] = field(default_factory=dict)


@dataclass
class CommissioningReport:
    """Every device's report and the tracker profile entries still to confirm."""

    source: str
    devices: list[DeviceReport]
    profile: str
    unconfirmed: list[str]
    commissioned: list[str]

    @property
    def ok(self) -> bool:
        """True when every device answered."""
        return all(d.ok for d in self.devices)


def check_plc_port(host: str, port: int) -> DeviceReport:
    """The Modbus TCP server's address can be bound (nothing else listens there)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            hint = ("another process listens there (a running gateway?): stop it or choose another [plc] port"
                    if exc.errno == 98 else
                    "[plc] host must be an address of this machine (or 0.0.0.0); ports below 1024 need "
                    "CAP_NET_BIND_SERVICE")
            return DeviceReport("plc", "modbus-tcp", False, f"cannot bind {host}:{port}: {exc.strerror}", hint)
    return DeviceReport("plc", "modbus-tcp", True, f"{host}:{port} is free for the line PLC's Modbus TCP server")


def check_rtu_port(port: str, baudrate: int, parity: str, stopbits: int) -> DeviceReport:
    """The RTU serial port opens with its settings."""
    import serial

    try:
        serial.Serial(port, baudrate=baudrate, parity=parity, stopbits=stopbits, timeout=0).close()
    except (serial.SerialException, ValueError, OSError) as exc:
        return DeviceReport("plc.rtu", "modbus-rtu", False, f"cannot open {port}: {exc}",
                            "check [plc.rtu] port, the cable and that this user may open it (group dialout)")
    return DeviceReport("plc.rtu", "modbus-rtu", True, f"{port} opens at {baudrate} baud {parity} {stopbits}")


async def check_tracker(config: CellConfig, sessions: ZenohSessions, clock: Clock, timeout_s: float,
                        profile: TrackerProfile) -> DeviceReport:
    """A valid 88-byte input frame arrives on the tracker's pdo/in key within `timeout_s`."""
    from gateway.tracker.config import TrackerLinkConfig
    from protocol.tracker_frames import InputFrame
    from runtime.zenoh_pubsub import CellSubscriber

    kind = config.tracker.kind
    keys = TrackerLinkConfig.from_mapping(config.tracker.link).keys
    frames: asyncio.Queue[bytes] = asyncio.Queue()
    subscriber = CellSubscriber(sessions.gateway_session(), keys.pdo_in, frames.put_nowait)
    bad: list[str] = []
    try:
        async with clock.timeout(timeout_s):
            while True:
                payload = await frames.get()
                try:
                    frame = InputFrame.decode(payload)
                except Exception as exc:  # a FrameLengthError: count it and wait for a good one
                    bad.append(str(exc))
                    continue
                break
    except TimeoutError:
        what = f"{len(bad)} malformed frame(s) ({bad[0]})" if bad else "no frame"
        return DeviceReport(
            "tracker", kind, False, f"{what} on {keys.pdo_in} within {timeout_s:g} s (endpoint "
            f"{config.tracker.endpoint})",
            "check that the tracker (or `gateway sim tracker`) runs and publishes on this key: [tracker] "
            "endpoint, key_prefix and tracker_id must match its side")
    finally:
        subscriber.close()
    r = frame.response
    seen = {"status": frame.status, "valid": frame.is_valid(profile), "version": r.version,
            "command_status": profile.CommandStatus(r.status).name, "job_id": r.job_id}
    return DeviceReport("tracker", kind, True, f"input frame on {keys.pdo_in} (status {frame.status:#x}, command "
                        f"status {seen['command_status']})", seen=seen)


async def check_io(config: CellConfig, clock: Clock, timeout_s: float, devices: SimulatedDevices | None
                   ) -> DeviceReport:
    """The I/O backend reaches the module and reads its input lines."""
    from gateway.io.factory import IOConfig, build_digital_io
    from protocol.io_lines import INPUT_LINES

    io_config = IOConfig.from_dict(config.robot.io)
    where = {"modbus": f"Modbus I/O module at {io_config.host}:{io_config.port} (unit {io_config.device_id})",
             "canopen": f"CANopen node {io_config.node_id} on {io_config.interface} {io_config.channel}",
             "virtual": "the in-process Automation Interface"}[io_config.backend]
    hints = {"modbus": "check the module's power, address and cable, and [io] host, port and device_id",
             "canopen": "check the CAN interface is up (ip link set can0 up type can bitrate ...), the node id "
                        "and the bus termination",
             "virtual": "the virtual backend only exists with [robot] kind = \"simulated\""}
    device = devices.interface if devices is not None else None
    if io_config.backend == "virtual" and device is None:
        return DeviceReport("io", "virtual", False, "no in-process Automation Interface", hints["virtual"])
    try:
        io = build_digital_io(io_config, clock, device)
        await io.start()
    except Exception as exc:  # python-can, OS errors: the transport could not even open
        return DeviceReport("io", io_config.backend, False, f"cannot open {where}: {exc}", hints[io_config.backend])
    try:
        async with clock.timeout(timeout_s):
            while not io.link_up:
                await clock.sleep(0.05)
        lines = {str(line): io.level(line) for line in INPUT_LINES}
    except TimeoutError:
        return DeviceReport("io", io_config.backend, False, f"{where}: {io.link_reason} (within {timeout_s:g} s)",
                            hints[io_config.backend])
    finally:
        await io.stop()
    return DeviceReport("io", io_config.backend, True, f"{where} answers; input lines read", seen={"inputs": lines})


async def check_robot_link(config: CellConfig, clock: Clock, timeout_s: float) -> DeviceReport:
    """The robot controller connects to the gateway's EthernetKRL server within `timeout_s`."""
    from gateway.robot.eki_server import EkiLinkError, EkiRobotServer

    eki = config.robot.eki
    server = EkiRobotServer(clock, eki.host, eki.port)
    try:
        await server.start()
    except EkiLinkError as exc:
        return DeviceReport("robot", config.robot.kind, False, str(exc),
                            "another program holds [robot.eki] port (a running gateway?), or host is not an "
                            "address of this PC")
    try:
        async with clock.timeout(timeout_s):
            await server.wait_connected()
    except TimeoutError:
        return DeviceReport("robot", config.robot.kind, False,
                            f"no robot controller connected over EthernetKRL to {server.endpoint} within "
                            f"{timeout_s:g} s",
                            "check that cell_probe runs on the KR C4 and that GatewayTarget.xml (EXTERNAL IP/PORT) "
                            "names this address; [robot.eki] host/port")
    finally:
        await server.stop()
    return DeviceReport("robot", config.robot.kind, True, f"a robot controller connected to {server.endpoint}")


async def check_cell(config: CellConfig, timeout_s: float = 3.0, clock: Clock | None = None) -> CommissioningReport:
    """Try every configured device (simulated ones are started here first)."""
    from gateway.cell_components import ZenohSessions
    from gateway.tracker.config import TrackerLinkConfig
    from protocol.profile import DEFAULT_PROFILE, load_profile

    clock = clock or Clock()
    link = TrackerLinkConfig.from_mapping(config.tracker.link)
    profile = load_profile(link.profile_path) if link.profile_path else DEFAULT_PROFILE
    reports = [check_plc_port(config.plc.host, config.plc.port)]
    if config.plc.rtu.enabled:
        r = config.plc.rtu
        reports.append(check_rtu_port(r.port, r.baudrate, r.parity, r.stopbits))
    async with contextlib.AsyncExitStack() as stack:
        sessions, devices = None, None
        if config.tracker.kind != "none":
            simulated = config.tracker.kind == "simulated" or config.robot.kind == "simulated"
            try:
                from gateway.zenoh_security import gateway_endpoints, router_endpoints

                sessions = ZenohSessions(config.tracker.endpoint, simulated,  # TLS and the ACL as `gateway up`
                                         router_endpoints(config) if simulated else None, gateway_endpoints(config))
                await sessions.start()
                stack.push_async_callback(sessions.stop)
                if simulated:
                    from gateway.simulated_cell import SimulatedDevices

                    devices = SimulatedDevices(config, clock, sessions)
                    await devices.start()
                    stack.push_async_callback(devices.stop)
            except Exception as exc:  # TransportError from Zenoh, a simulator that cannot listen
                reports.append(DeviceReport(
                    "tracker", config.tracker.kind, False, str(exc),
                    "check [tracker] endpoint: the Zenoh router (or the tracker) must listen there"))
                sessions = None
        if sessions is not None:
            reports.append(await check_tracker(config, sessions, clock, timeout_s, profile))
        if config.robot.kind != "none":
            reports.append(await check_io(config, clock, timeout_s, devices))
            reports.append(await check_robot_link(config, clock, timeout_s))
    unconfirmed = list(profile.unconfirmed)
    return CommissioningReport(config.source, reports, profile.name, unconfirmed, sorted(config.tracker.commissioned))


def report_document(report: CommissioningReport, tracker_kind: str) -> dict[str, Any]:
    """The JSON document `gateway check` prints."""
    from gateway.cell_components import TrackerLink

    pending = [c for c in TrackerLink.SENT_COMMANDS
               if f"commands.{c}" in report.unconfirmed and c not in report.commissioned]
    note = ""
    if tracker_kind == "external" and pending:
        note = (f"gateway up refuses these unconfirmed commands to this tracker: {', '.join(pending)}; confirm each "
                "against the vendor's RTFP-EC guide, then mark it confirmed in the profile or set "
                "[tracker.commissioned] NAME = true")
    return {
        "config": report.source,
        "ok": report.ok,
        "devices": [
            {"device": d.device, "kind": d.kind, "ok": d.ok, "detail": d.detail,
             **({"hint": d.hint} if d.hint else {}), **({"seen": d.seen} if d.seen else {})}
            for d in report.devices
        ],
        "tracker_profile": {"name": report.profile, "unconfirmed": report.unconfirmed,
                            "commissioned": report.commissioned, "refused_commands": pending if note else [],
                            **({"note": note} if note else {})},
    }
