"""The composition root: builds the measurement cell from its configuration.

The configuration schema and parser are in `gateway.cell_config` (re-exported here). A `Cell`
is a list of components, each with ``async start()`` and ``async stop()``, started in order and
stopped in reverse; later subsystems (Automation Interface supervisor, robot, world) are added in `build_cell` the
same way and reach the PLC handshake through ``cell.handshake.set_blocker(...)``.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass, field
from typing import Any, Protocol

from gateway.cell_config import (
    CellConfig,
    CyclesConfig,
    PlcConfig,
    RobotCellConfig,
    RtuConfig,
    TrackerConfig,
    default_config_text,
    load_config,
    parse_config,
)
from gateway.plc.actions import ActionRegistry
from gateway.plc.events import EventLog
from gateway.plc.handshake import Handshake
from gateway.plc.image import RegisterImage
from gateway.plc.modbus_server import ModbusFrontEnd, PlcModbusServer
from gateway.plc.rtu import PlcRtuSlave, SerialSettings
from runtime.clock import Clock, make_clock

__all__ = [
    "Cell",
    "CellConfig",
    "Component",
    "CyclesConfig",
    "PlcConfig",
    "RobotCellConfig",
    "RtuConfig",
    "TrackerConfig",
    "TrackerLink",
    "build_cell",
    "default_config_text",
    "load_config",
    "parse_config",
]

log = logging.getLogger(__name__)


class Component(Protocol):
    """Anything the cell starts and stops."""

    async def start(self) -> None:
        """Start serving."""
        ...

    async def stop(self) -> None:
        """Stop and release resources."""
        ...


@dataclass
class Cell:
    """A built cell: its components and the handles other subsystems and tests need."""

    config: CellConfig
    clock: Clock
    image: RegisterImage
    events: EventLog
    registry: ActionRegistry
    handshake: Handshake
    front_end: ModbusFrontEnd
    modbus: PlcModbusServer
    components: list[Component] = field(default_factory=list)
    #: The tracker link (TrackerLink) when the configuration has one.
    tracker: Any = None
    #: Simulated devices (world, Automation Interface, robot) when [robot] kind = "simulated".
    devices: Any = None
    #: The robot side (I/O, supervisor, robot link) when the configuration has one.
    robot: Any = None
    #: The measurement service (calibration / inspection cycles) when there is a robot side.
    service: Any = None
    #: The result store.
    store: Any = None
    _started: list[Component] = field(default_factory=list)

    async def start(self) -> None:
        """Start every component in order (stops the started ones when one fails)."""
        try:
            for component in self.components:
                await component.start()
                self._started.append(component)
        except BaseException:
            await self.stop()
            raise

    #: Wall seconds one component may take to stop before the cell gives up on it and goes on:
    #: a shutdown must never hang the gateway (everything recorded is already committed).
    stop_timeout_s = 10.0

    async def stop(self) -> None:
        """Stop the started components in reverse order (each within `stop_timeout_s`)."""
        while self._started:
            component = self._started.pop()
            try:
                await asyncio.wait_for(component.stop(), self.stop_timeout_s)
            except TimeoutError:
                log.error(
                    "%s did not stop within %.0f s; going on with the shutdown", type(component).__name__,
                    self.stop_timeout_s)

    async def __aenter__(self) -> Cell:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()


def build_cell(config: CellConfig, clock: Clock | None = None) -> Cell:
    """Build (not start) the cell described by `config`."""
    clock = clock or make_clock(config.time_scale)
    image = RegisterImage(config.plc.word_order)
    events = EventLog(clock.now)
    registry = ActionRegistry()
    handshake = Handshake(image, registry, clock, events)
    front_end = ModbusFrontEnd(image, handshake, events, config.plc.unit_id)
    modbus = PlcModbusServer(front_end, config.plc.host, config.plc.port)
    cell = Cell(config, clock, image, events, registry, handshake, front_end, modbus)
    sessions = None
    if config.tracker.kind != "none":
        from gateway.cell_components import ZenohSessions

        simulated = config.tracker.kind == "simulated" or config.robot.kind == "simulated"
        sessions = ZenohSessions(config.tracker.endpoint, simulated)
        cell.components.append(sessions)
    cell.components += _robot_components(config, cell, sessions)
    cell.components += _tracker_components(config, cell, sessions)
    cell.components += _cycle_components(config, cell, sessions)
    cell.components += [handshake, modbus]
    if config.plc.rtu.enabled:
        r = config.plc.rtu
        cell.components.append(PlcRtuSlave(front_end, SerialSettings(r.port, r.baudrate, r.parity, r.stopbits)))
    return cell


def _robot_components(config: CellConfig, cell: Cell, sessions: Any) -> list[Component]:
    """Simulated devices (when asked) and the gateway's robot side."""
    if config.robot.kind == "none" or sessions is None:
        return []
    from gateway.cell_components import RobotSideComponent, SimulatedCellDevices
    from gateway.io.factory import IOConfig
    from gateway.io.plc_binding import bind_supervisor_to_handshake

    io_config = IOConfig.from_dict(config.robot.io)
    out: list[Component] = []
    if config.robot.kind == "simulated":
        cell.devices = SimulatedCellDevices(config.robot.world, cell.clock, sessions, io_config, config.robot.prefix,
                                            config.robot.seed)
        out.append(cell.devices)
    cell.robot = RobotSideComponent(io_config, cell.clock, sessions, config.robot.prefix, cell.devices)
    cell.robot.bind(lambda supervisor: bind_supervisor_to_handshake(supervisor, cell.handshake))
    out.append(cell.robot)
    return out


def _cycle_components(config: CellConfig, cell: Cell, sessions: Any) -> list[Component]:
    """Store, plant bus, measurement service and PLC actions 10, 11 and 90."""
    from gateway.cell_components import PlantBusComponent, StoreComponent

    storage = StoreComponent(config.cycles.storage_path)
    cell.store = storage.store
    out: list[Component] = [storage]
    if cell.robot is None or cell.tracker is None:
        return out
    import numpy as np

    from gateway.cell_components import LazyRobotPort
    from gateway.cycles.calibration import CalibrationSettings
    from gateway.cycles.plan import shipped_plans
    from gateway.cycles.service import MeasurementService
    from gateway.cycles.tracker_port import ClientTrackerPort
    from gateway.plc.cycle_actions import CalibrationAction, CellFaultResetAction, InspectionAction

    cell.service = MeasurementService(
        LazyRobotPort(cell.robot), ClientTrackerPort(cell.tracker), cell.store, cell.clock, shipped_plans(),
        CalibrationSettings(**config.cycles.calibration), tip_in_tmac=np.array(config.cycles.tip_in_tmac_mm),
        retries=config.cycles.retries)
    cell.robot.on_fault(lambda reason: cell.service.abort(f"Automation Interface: {reason}"))
    for action in (CalibrationAction(cell.service), InspectionAction(cell.service),
                   CellFaultResetAction(cell.handshake.clear_fault, cell.robot.reset)):
        cell.registry.register(action)
    bus = PlantBusComponent(sessions, config.cycles.plant_prefix, config.cycles.cell_id)
    bus.service = cell.service
    out.append(bus)
    return out


def _tracker_components(config: CellConfig, cell: Cell, sessions: Any) -> list[Component]:
    """The tracker link (and its simulated twin), actions 1-4 and the link blocker."""
    if config.tracker.kind == "none":
        return []
    from gateway.plc.tracker_actions import tracker_actions
    from gateway.plc.tracker_watch import TrackerLinkWatch
    from gateway.tracker.errors import TrackerCommandError

    link = TrackerLink(config.tracker, cell.clock, simulate=config.tracker.kind == "simulated", sessions=sessions,
                       target_source=cell.devices)
    cell.tracker = link
    for action in tracker_actions(link, TrackerCommandError):
        cell.registry.register(action)
    return [link, TrackerLinkWatch(link, cell.handshake, cell.clock)]


class TrackerLink:
    """The gateway's tracker client on Zenoh, with the simulated AT960 embedded when asked.

    It is the tracker API the PLC actions use (online, go_to, stationary, set_target, shutdown,
    abort), delegating to `gateway.tracker.client.TrackerClient` once started.
    """

    def __init__(self, config: TrackerConfig, clock: Clock, simulate: bool, sessions: Any = None,
                 target_source: Any = None) -> None:
        from gateway.tracker.config import TrackerLinkConfig

        #: Shared Zenoh sessions (gateway_components.ZenohSessions); None = open our own.
        self.sessions = sessions
        #: What the simulated tracker sees (the simulated world); None = the fixed [sim.tracker] target.
        self.target_source = target_source
        self.config = config
        self.link_config = TrackerLinkConfig.from_mapping(config.link)
        self.clock = clock
        self.simulate = simulate
        self.client: Any = None
        self.sim: Any = None
        self._sessions: list[Any] = []

    async def start(self) -> None:
        """Open the Zenoh sessions, start the simulated tracker (if embedded) and the client."""
        from gateway.tracker.client import TrackerClient, master_transport
        from runtime.zenoh_session import ZenohEndpoints, open_session

        endpoint = self.config.endpoint
        try:
            if self.simulate:
                sim_session = self.sessions.sim if self.sessions else None
                if sim_session is None:
                    sim_session = open_session(ZenohEndpoints(listen=(endpoint,)))
                    self._sessions.append(sim_session)
                self.sim = self._build_sim(sim_session)
                self.sim.start()
            session = self.sessions.gateway if self.sessions else None
            if session is None:
                session = open_session(ZenohEndpoints(connect=(endpoint,)))
                self._sessions.append(session)
            self.client = TrackerClient(master_transport(session, self.link_config), self.clock, self.link_config)
            self.client.start()
        except BaseException:
            await self.stop()
            raise

    def _build_sim(self, session: Any) -> Any:
        from protocol.profile import DEFAULT_PROFILE, load_profile
        from sim_devices.tracker.settings import sim_tracker_from_settings
        from sim_devices.tracker.zenoh_link import sim_tracker_transport

        cfg = self.link_config
        profile = load_profile(cfg.profile_path) if cfg.profile_path else DEFAULT_PROFILE
        return sim_tracker_from_settings(sim_tracker_transport(session, cfg.key_prefix, cfg.tracker_id), self.clock,
                                         self.config.sim, self.target_source, profile)

    async def stop(self) -> None:
        """Stop the client and the simulated tracker, close the sessions."""
        if self.client is not None:
            await self.client.stop()
            self.client = None
        if self.sim is not None:
            await self.sim.stop()
            self.sim = None
        while self._sessions:
            self._sessions.pop().close()

    @property
    def online(self) -> bool:
        """True while tracker frames arrive."""
        return self.client is not None and self.client.online

    def _started(self) -> Any:
        if self.client is None:
            from gateway.tracker.errors import FailureReason, TrackerCommandError

            raise TrackerCommandError("-", FailureReason.LINK_OFFLINE, "offline", detail="tracker link not started")
        return self.client

    async def go_to(self, hz_rad: float, v_rad: float, distance_m: float, find_target: bool) -> None:
        """Laser go-to position."""
        await self._started().go_to(hz_rad, v_rad, distance_m, find_target)

    async def stationary(self, mode: int | str) -> Any:
        """Stationary measurement (a TrackerMeasurement)."""
        return await self._started().stationary(mode)

    async def next_valid(self, timeout: float) -> Any:
        """The next valid cyclic sample (the sample at a probe touch)."""
        return await self._started().next_valid(timeout)

    async def set_target(self, target_id: int) -> None:
        """Preselect a target."""
        await self._started().set_target(target_id)

    async def shutdown(self) -> None:
        """Shut the tracker down."""
        await self._started().shutdown()

    async def abort(self) -> None:
        """Abort the running command."""
        if self.client is not None:
            await self.client.abort()
