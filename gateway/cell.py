"""The composition root: builds the measurement cell from one configuration file.

This is the only module that reads configuration files. A `Cell` is a list of components,
each with ``async start()`` and ``async stop()``, started in order and stopped in reverse;
later subsystems (Automation Interface supervisor, robot, world) are added in `build_cell` the
same way and reach the PLC handshake through ``cell.handshake.set_blocker(...)``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

from gateway.clock import Clock, make_clock
from gateway.errors import ConfigError
from gateway.plc.actions import ActionRegistry
from gateway.plc.events import EventLog
from gateway.plc.handshake import Handshake
from gateway.plc.image import RegisterImage
from gateway.plc.modbus_server import ModbusFrontEnd, PlcModbusServer
from gateway.plc.rtu import PlcRtuSlave, SerialSettings
from protocol.registers import WordOrder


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
    """[tracker]"""

    kind: str = "simulated"


@dataclass(frozen=True)
class CellConfig:
    """The whole cell configuration."""

    time_scale: float = 1.0
    plc: PlcConfig = field(default_factory=PlcConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    source: str = "<built-in>"


TRACKER_KINDS = ("simulated", "none")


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
    return CellConfig(
        time_scale=time_scale,
        plc=PlcConfig(host=_typed(plc, "host", str, "127.0.0.1", f"{source} [plc]"), port=port, unit_id=unit_id,
                      word_order=word_order, rtu=rtu_cfg),
        tracker=TrackerConfig(kind=kind),
        source=source,
    )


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

    async def stop(self) -> None:
        """Stop the started components in reverse order."""
        while self._started:
            await self._started.pop().stop()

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
    cell.components += _tracker_components(config, cell)
    cell.components += [handshake, modbus]
    if config.plc.rtu.enabled:
        r = config.plc.rtu
        cell.components.append(PlcRtuSlave(front_end, SerialSettings(r.port, r.baudrate, r.parity, r.stopbits)))
    return cell


def _tracker_components(config: CellConfig, cell: Cell) -> list[Component]:
    """The tracker (simulated twin + client), actions 1-4 and the link blocker."""
    if config.tracker.kind == "none":
        return []
    # kind == "simulated": the tracker link (gateway.tracker) is integrated from the tracker branch.
    try:
        import gateway.tracker.client  # noqa: F401
    except ImportError:
        raise ConfigError(
            f"{config.source} [tracker]: kind 'simulated' needs the tracker link (gateway.tracker), which this "
            "build does not contain; set [tracker] kind = \"none\" to run the PLC link alone"
        ) from None
    raise ConfigError("tracker wiring not integrated yet")  # replaced when the tracker branch lands
