"""The composition root: builds the measurement cell from one configuration file.

This is the only module that reads configuration files. A `Cell` is a list of components,
each with ``async start()`` and ``async stop()``, started in order and stopped in reverse;
later subsystems (Automation Interface supervisor, robot, world) are added in `build_cell` the
same way and reach the PLC handshake through ``cell.handshake.set_blocker(...)``.
"""

from __future__ import annotations

import asyncio
import logging
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

from gateway.plc.actions import ActionRegistry
from gateway.plc.events import EventLog
from gateway.plc.handshake import Handshake
from gateway.plc.image import RegisterImage
from gateway.plc.modbus_server import ModbusFrontEnd, PlcModbusServer
from gateway.plc.rtu import PlcRtuSlave, SerialSettings
from protocol.registers import WordOrder
from runtime.clock import Clock, make_clock
from runtime.errors import ConfigError

log = logging.getLogger(__name__)


class Component(Protocol):
    """Anything the cell starts and stops."""

    async def start(self) -> None:
        """Start serving."""
        ...

    async def stop(self) -> None:
        """Stop and release resources."""
        ...


# --- configuration ------------------------------------------------------------------------


@dataclass(frozen=True)
class RtuConfig:
    """[plc.rtu]"""

    enabled: bool = False
    port: str = ""
    baudrate: int = 19200
    parity: str = "E"
    stopbits: int = 1


@dataclass(frozen=True)
class PlcConfig:
    """[plc]"""

    host: str = "127.0.0.1"
    port: int = 5020
    unit_id: int = 1
    word_order: WordOrder = WordOrder.ABCD
    rtu: RtuConfig = field(default_factory=RtuConfig)


@dataclass(frozen=True)
class TrackerConfig:
    """[tracker] (and [sim.tracker] for the embedded simulated tracker)."""

    #: "simulated": embedded simulated AT960; "external": a tracker already on Zenoh; "none".
    kind: str = "simulated"
    #: Zenoh endpoint: the embedded simulated tracker listens here, the gateway connects to it.
    endpoint: str = "tcp/127.0.0.1:7447"
    #: Further [tracker] keys: gateway.tracker.config.TrackerLinkConfig fields (key_prefix, timeouts, ...).
    link: dict[str, Any] = field(default_factory=dict)
    #: [sim.tracker] settings (see sim_devices.tracker.settings.SIM_TRACKER_DEFAULTS).
    sim: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RobotCellConfig:
    """[world], [io], [robot]: the Automation Interface lines and the robot (simulated or real)."""

    #: "simulated": the simulated world, Automation Interface and robot run in this process;
    #: "external": real (or separately started) devices; "none": no robot side (PLC actions 1-4 only).
    kind: str = "none"
    world: str = "default"
    seed: int = 0
    prefix: str = "cell/robot"
    io: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CyclesConfig:
    """[storage], [plant], [cycles]."""

    storage_path: str = "var/gateway.sqlite3"
    plant_prefix: str = "plant"
    cell_id: str = "cell1"
    retries: int = 1
    calibration: dict[str, Any] = field(default_factory=dict)
    tip_in_tmac_mm: tuple[float, float, float] = (0.0, 0.0, -130.0)


@dataclass(frozen=True)
class CellConfig:
    """The whole cell configuration."""

    time_scale: float = 1.0
    plc: PlcConfig = field(default_factory=PlcConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    robot: RobotCellConfig = field(default_factory=RobotCellConfig)
    cycles: CyclesConfig = field(default_factory=CyclesConfig)
    source: str = "<built-in>"


TRACKER_KINDS = ("simulated", "external", "none")


def _section(data: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: [{key}] must be a table")
    return value


def _typed(section: dict[str, Any], key: str, kind: type, default: Any, where: str) -> Any:
    value = section.get(key, default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise ConfigError(f"{where}: {key} must be {kind.__name__}, got {value!r}")
    return value


def parse_config(text: str, source: str = "<string>") -> CellConfig:
    """Parse and check a cell configuration (TOML); raises ConfigError saying what to fix."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None
    clock = _section(data, "clock", source)
    plc = _section(data, "plc", source)
    rtu = _section(plc, "rtu", source)
    tracker = _section(data, "tracker", source)
    time_scale = _typed(clock, "time_scale", float, 1.0, f"{source} [clock]")
    if not time_scale > 0:
        raise ConfigError(f"{source} [clock]: time_scale must be > 0, got {time_scale}")
    order = _typed(plc, "word_order", str, "ABCD", f"{source} [plc]")
    try:
        word_order = WordOrder(order.upper())
    except ValueError:
        raise ConfigError(f"{source} [plc]: word_order must be one of ABCD, CDAB, BADC, DCBA, got {order!r}") from None
    port = _typed(plc, "port", int, 5020, f"{source} [plc]")
    unit_id = _typed(plc, "unit_id", int, 1, f"{source} [plc]")
    if not 0 < port < 65536:
        raise ConfigError(f"{source} [plc]: port must be 1..65535, got {port}")
    if not 0 <= unit_id <= 247:
        raise ConfigError(f"{source} [plc]: unit_id must be 0..247, got {unit_id}")
    kind = _typed(tracker, "kind", str, "simulated", f"{source} [tracker]")
    if kind not in TRACKER_KINDS:
        raise ConfigError(f"{source} [tracker]: kind must be one of {', '.join(TRACKER_KINDS)}, got {kind!r}")
    endpoint = _typed(tracker, "endpoint", str, "tcp/127.0.0.1:7447", f"{source} [tracker]")
    if "/" not in endpoint:
        raise ConfigError(f"{source} [tracker]: endpoint must look like 'tcp/127.0.0.1:7447', got {endpoint!r}")
    link = {k: v for k, v in tracker.items() if k not in ("kind", "endpoint")}
    sim = _section(_section(data, "sim", source), "tracker", f"{source} [sim]")
    if kind != "none":
        _check_tracker_settings(link, sim, source)
    where = f"{source} [plc.rtu]"
    rtu_cfg = RtuConfig(
        enabled=_typed(rtu, "enabled", bool, False, where), port=_typed(rtu, "port", str, "", where),
        baudrate=_typed(rtu, "baudrate", int, 19200, where), parity=_typed(rtu, "parity", str, "E", where),
        stopbits=_typed(rtu, "stopbits", int, 1, where),
    )
    if rtu_cfg.enabled and not rtu_cfg.port:
        raise ConfigError(f"{where}: enabled but no port given")
    if rtu_cfg.parity not in ("N", "E", "O"):
        raise ConfigError(f"{where}: parity must be N, E or O, got {rtu_cfg.parity!r}")
    robot_cfg = _robot_config(data, source)
    cycles_cfg = _cycles_config(data, source)
    if robot_cfg.kind != "none" and kind == "none":
        raise ConfigError(f"{source}: a robot side needs a tracker; set [tracker] kind")
    return CellConfig(
        time_scale=time_scale,
        robot=robot_cfg,
        cycles=cycles_cfg,
        plc=PlcConfig(host=_typed(plc, "host", str, "127.0.0.1", f"{source} [plc]"), port=port, unit_id=unit_id,
                      word_order=word_order, rtu=rtu_cfg),
        tracker=TrackerConfig(kind=kind, endpoint=endpoint, link=link, sim=dict(sim)),
        source=source,
    )


ROBOT_KINDS = ("simulated", "external", "none")


def _robot_config(data: dict[str, Any], source: str) -> RobotCellConfig:
    from gateway.io.factory import IOConfig

    robot = _section(data, "robot", source)
    world = _section(data, "world", source)
    io = dict(_section(data, "io", source))
    where = f"{source} [robot]"
    kind = _typed(robot, "kind", str, "none", where)
    if kind not in ROBOT_KINDS:
        raise ConfigError(f"{where}: kind must be one of {', '.join(ROBOT_KINDS)}, got {kind!r}")
    try:
        IOConfig.from_dict(io)
    except (ConfigError, TypeError) as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return RobotCellConfig(kind=kind, world=_typed(world, "name", str, "default", f"{source} [world]"),
                           seed=_typed(world, "seed", int, 0, f"{source} [world]"),
                           prefix=_typed(robot, "prefix", str, "cell/robot", where), io=io)


def _cycles_config(data: dict[str, Any], source: str) -> CyclesConfig:
    from gateway.cycles.calibration import CalibrationSettings

    storage = _section(data, "storage", source)
    plant = _section(data, "plant", source)
    cycles = _section(data, "cycles", source)
    calibration = dict(_section(cycles, "calibration", f"{source} [cycles]"))
    unknown = set(calibration) - set(CalibrationSettings.__dataclass_fields__)
    if unknown:
        raise ConfigError(f"{source} [cycles.calibration]: unknown keys {sorted(unknown)}")
    tip = cycles.get("tip_in_tmac_mm", [0.0, 0.0, -130.0])
    if not (isinstance(tip, list) and len(tip) == 3 and all(isinstance(v, (int, float)) for v in tip)):
        raise ConfigError(f"{source} [cycles]: tip_in_tmac_mm must be three numbers (mm)")
    retries = _typed(cycles, "retries", int, 1, f"{source} [cycles]")
    if not 0 <= retries <= 10:
        raise ConfigError(f"{source} [cycles]: retries must be 0..10, got {retries}")
    return CyclesConfig(
        storage_path=_typed(storage, "path", str, "var/gateway.sqlite3", f"{source} [storage]"),
        plant_prefix=_typed(plant, "prefix", str, "plant", f"{source} [plant]"),
        cell_id=_typed(plant, "cell_id", str, "cell1", f"{source} [plant]"),
        retries=retries, calibration=calibration, tip_in_tmac_mm=tuple(float(v) for v in tip),  # type: ignore[arg-type]
    )


def _check_tracker_settings(link: dict[str, Any], sim: dict[str, Any], source: str) -> None:
    from gateway.tracker.config import TrackerLinkConfig
    from sim_devices.tracker.settings import sim_tracker_settings

    try:
        TrackerLinkConfig.from_mapping(link)
        sim_tracker_settings(sim)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    except TypeError as exc:
        raise ConfigError(f"{source} [tracker]: {exc}") from None


def default_config_text() -> str:
    """The built-in configuration (gateway/config/default_cell.toml)."""
    return resources.files("gateway").joinpath("config", "default_cell.toml").read_text(encoding="utf-8")


def load_config(path: str | Path | None = None) -> CellConfig:
    """The configuration from `path`, or the built-in one."""
    if path is None:
        return parse_config(default_config_text(), "<built-in default_cell.toml>")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read cell configuration {p}: {exc.strerror}") from None
    return parse_config(text, str(p))


# --- the cell -------------------------------------------------------------------------------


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
