"""The cell configuration: one schema for the whole file (typed sections) and its parser.

This is the only module that reads configuration files; `gateway.cell.build_cell` builds the cell
from the `CellConfig` it returns. The file's schema is `CellFile`: one frozen dataclass per TOML
table, decoded strictly by `gateway.config_schema.decode` (unknown keys refused with their path
and a did-you-mean, types and ranges checked, relative paths resolved). Every mistake is a
ConfigError saying what to fix. docs/configuration.md is generated from these classes.

Adding a section: write its frozen dataclass (type hints are the schema; `#:` comments above a
field are its documentation; `setting(..., range=, path=)` adds bounds or path resolution), add
one field of that type to `CellFile` and the same field to `CellConfig` (copied by name).
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from gateway.config_schema import PathBase, decode, setting, to_table
from gateway.cycles.calibration import CalibrationSettings
from gateway.io.factory import IOConfig
from gateway.metrology.point_noise import UncertaintySettings
from gateway.robot.latch import DEFAULT_LATCH_OFFSET_MM, DEFAULT_LATCH_UNCERTAINTY_MM
from protocol.registers import WordOrder
from runtime.errors import ConfigError

DeviceKind = Literal["simulated", "external", "none"]


# --- sections of the file -------------------------------------------------------------------------

@dataclass(frozen=True)
class ClockSection:
    """[clock]"""

    #: "wall": real time (production, any real device); "virtual": cell time on a VirtualTimeLoop, only for a
    #: cell whose every device is simulated in this process (docs/cell-clock.md).
    mode: Literal["wall", "virtual"] = "wall"
    #: Virtual mode: at most this many cell seconds per wall second (0 = as fast as the cell goes); 1 in wall mode.
    time_scale: float = setting(1.0, range=(0.0, None))


@dataclass(frozen=True)
class RtuConfig:
    """[plc.rtu]"""

    #: Serve the same map and handshake as a Modbus RTU slave on a serial port.
    enabled: bool = False
    #: Serial device, e.g. /dev/ttyUSB0.
    port: str = ""
    #: Serial speed (bit/s).
    baudrate: int = setting(19200, range=(1200, 921600))
    #: Parity: none, even or odd.
    parity: Literal["N", "E", "O"] = "E"
    #: Stop bits.
    stopbits: int = setting(1, range=(1, 2))


@dataclass(frozen=True)
class PlcTlsConfig:
    """[plc.tls]: Modbus/TCP Security (TLS with client certificates); docs/plc-interface.md."""

    #: Serve Modbus/TCP Security beside (or, with plain_tcp = false, instead of) plain Modbus TCP.
    enabled: bool = False
    #: Listening address ("" = the [plc] host).
    host: str = ""
    #: Its TCP port (802 is the Modbus/TCP Security port).
    port: int = setting(802, range=(1, 65535))
    #: The server's certificate (PEM).
    cert_file: str = setting("", path=True)
    #: Its private key (PEM).
    key_file: str = setting("", path=True)
    #: The CA that signed the client certificates (only its clients get in).
    ca_file: str = setting("", path=True)
    #: Roles (Modbus Role extension of the client certificate, else its OU) that may write.
    write_roles: tuple[str, ...] = ("operator",)
    #: Cell seconds a client has to finish the TLS handshake.
    handshake_timeout_s: float = setting(10.0, range=(0.001, 3600.0))


#: Default plc.allow: the loopback networks (a cell that names no network serves this host only).
PLC_LOOPBACK = ("127.0.0.0/8", "::1/128")


@dataclass(frozen=True)
class PlcConfig:
    """[plc]"""

    #: Address the Modbus TCP server for the line PLC listens on.
    host: str = "127.0.0.1"
    #: Its TCP port (502 in production).
    port: int = setting(5020, range=(1, 65535))
    #: Modbus unit id the gateway answers to (0 = any).
    unit_id: int = setting(1, range=(0, 247))
    #: Word order of u32/f32/f64 values.
    word_order: WordOrder = WordOrder.ABCD
    rtu: RtuConfig = field(default_factory=RtuConfig)
    #: Client networks (CIDR) allowed to connect; others are closed at once, with an event.
    allow: tuple[str, ...] = PLC_LOOPBACK
    #: Client networks that may write (none: the same as `allow`); the others may only read.
    write_allow: tuple[str, ...] | None = None
    #: Open connections at once; a newcomer beyond displaces one that never sent a request, or is refused.
    max_connections: int = setting(16, range=(1, 1024))
    #: Cell seconds without a request after which a client is disconnected (0 = never).
    idle_timeout_s: float = setting(60.0, range=(0.0, None))
    #: Serve plain Modbus TCP on host:port (false: Modbus/TCP Security only).
    plain_tcp: bool = True
    tls: PlcTlsConfig = field(default_factory=PlcTlsConfig)


@dataclass(frozen=True)
class TrackerSection:
    """[tracker]: the tracker and the gateway's link to it (gateway.tracker.config.TrackerLinkConfig)."""

    #: "simulated": the simulated AT960 in this process; "external": a tracker already on Zenoh at `endpoint`;
    #: "none": no tracker (actions 1-4 answer ErrorID 101). Required: no silent simulator.
    kind: DeviceKind
    #: Zenoh endpoint: the embedded simulated tracker listens here, the gateway connects to it.
    endpoint: str = "tcp/127.0.0.1:7447"
    #: Key prefix of the cell on Zenoh; keys are {key_prefix}/tracker/{tracker_id}/pdo/in|out.
    key_prefix: str = "cell"
    #: Tracker id in the key.
    tracker_id: str = "1"
    #: The link is offline when no frame arrived for this long (cell s).
    offline_timeout_s: float = setting(1.0, range=(0.001, 3600.0))
    #: How long a command waits for the master to be idle (cell s).
    ready_timeout_s: float = setting(5.0, range=(0.001, 3600.0))
    #: Timeout (cell s) of a waiting state of the master machine, by state name (waiting_init, requested,
    #: started, processing, releasing, aborting); unnamed states keep their defaults.
    state_timeouts: dict[str, float] = field(default_factory=dict)
    #: Timeout (cell s) of `processing` per command name (GO_TO_POSITION, STATIONARY_MEASUREMENT, ...).
    processing_timeouts: dict[str, float] = field(default_factory=dict)
    #: Tracker profile TOML (command ids, error codes); none = the shipped AT960 profile.
    profile_path: str | None = setting(None, path=True)
    #: Commands whose unconfirmed profile id was checked on this tracker at commissioning (name = true). An
    #: external tracker is sent no unconfirmed command otherwise (`gateway check` lists them).
    commissioned: dict[str, bool] = field(default_factory=dict)

    def link_settings(self) -> dict[str, Any]:
        """The TrackerLinkConfig keys of this section (those that differ from its defaults left out)."""
        out: dict[str, Any] = {"key_prefix": self.key_prefix, "tracker_id": self.tracker_id,
                               "offline_timeout_s": self.offline_timeout_s, "ready_timeout_s": self.ready_timeout_s}
        if self.state_timeouts:
            out["state_timeouts"] = dict(self.state_timeouts)
        if self.processing_timeouts:
            out["processing_timeouts"] = dict(self.processing_timeouts)
        if self.profile_path is not None:
            out["profile_path"] = self.profile_path
        return out


@dataclass(frozen=True)
class SimTrackerSection:
    """[sim.tracker]: the embedded simulated tracker (sim_devices.tracker.settings)."""

    #: Cyclic frame rate (cell Hz; 250 recommended, up to 1000): the frames the "stream" probing mode averages.
    rate_hz: float = setting(250.0, range=(1.0, 1000.0))
    #: Noise seed; none = a fresh seed per start.
    seed: int | None = None
    #: Measurement noise of an AT960 on or off.
    noise: bool = True
    #: Position of the fixed T-Mac it sees when there is no simulated world (mm, tracker frame).
    target_position_mm: tuple[float, float, float] = (1500.0, 1800.0, 700.0)
    #: Orientation of that T-Mac (KUKA A, B, C degrees).
    target_abc_deg: tuple[float, float, float] = (30.0, -10.0, 170.0)
    #: JobID of the first job the simulated slave expects.
    initial_job_id: int = setting(1, range=(0, 0xFFFF))


@dataclass(frozen=True)
class SimSection:
    """[sim]: settings of simulated devices."""

    tracker: SimTrackerSection = field(default_factory=SimTrackerSection)


@dataclass(frozen=True)
class RobotEkiConfig:
    """[robot.eki]: where the gateway listens for the KR C4's EthernetKRL connection."""

    #: Address of the gateway's EKI server (the KR C4 connects as client, as GatewayTarget.xml declares).
    host: str = "127.0.0.1"
    #: Its TCP port.
    port: int = setting(54600, range=(1, 65535))


@dataclass(frozen=True)
class RobotSection:
    """[robot]"""

    #: "simulated": the simulated world, Automation Interface and robot run in this process; "external": real
    #: devices (the Automation Interface reached through [io]); "none": only PLC actions 1-4. Required when
    #: the file has a [robot] table; without one there is no robot side.
    kind: DeviceKind
    eki: RobotEkiConfig = field(default_factory=RobotEkiConfig)
    #: Mean distance (mm) the KR C4's latched touch TCP lies past the true contact along the approach:
    #: probing speed x (half an interpolation cycle + the touch input's mean delay), 0.05 mm / 12 ms x
    #: (6 + 1.5) ms by default; taken off every latched TCP. A commissioning value (docs/robot-and-world.md).
    latch_offset_mm: float = setting(DEFAULT_LATCH_OFFSET_MM, range=(-1.0, 1.0))
    #: Standard uncertainty (mm) of a touch position along the approach from the latch, once the offset is
    #: taken off: probing speed x sqrt(cycle^2 / 12 + jitter^2), 0.05 mm / 12 ms x sqrt(12^2 / 12 + 0.5^2) ms
    #: by default. An input of the uncertainty budget.
    latch_uncertainty_mm: float = setting(DEFAULT_LATCH_UNCERTAINTY_MM, range=(0.0, 1.0))


@dataclass(frozen=True)
class WorldSection:
    """[world]: the simulated world (robot kind "simulated")."""

    #: "default", "deviating" or a world TOML file (relative: against the configuration file's folder).
    name: str = "default"
    #: Seed of the simulated world's noise.
    seed: int = 0


@dataclass(frozen=True)
class StorageSection:
    """[storage]"""

    #: SQLite result store (WAL); every point is committed before the next move.
    path: str = setting("gateway.sqlite3", path="state")


@dataclass(frozen=True)
class PlantSection:
    """[plant]"""

    #: Finished runs are published on {prefix}/cell/{cell_id}/runs/{run_id}; status at .../status.
    prefix: str = "plant"
    #: This cell's id on the plant bus.
    cell_id: str = "cell1"


@dataclass(frozen=True)
class CyclesSection:
    """[cycles]"""

    #: Retries of a point that failed (no touch, tracker error) before the run aborts.
    retries: int = setting(1, range=(0, 10))
    #: Probe-ball centre in the T-Mac frame (mm), from the probe's definition.
    tip_in_tmac_mm: tuple[float, float, float] = (0.0, 0.0, -130.0)
    calibration: CalibrationSettings = field(default_factory=CalibrationSettings)


@dataclass(frozen=True)
class MetricsConfig:
    """[metrics]: the Prometheus endpoint (GET /metrics) served from the cell's own event loop."""

    #: Serve /metrics while the cell runs (off unless turned on: a listening port is a deliberate choice).
    enabled: bool = False
    #: Address it listens on (keep it on loopback or a management network).
    host: str = "127.0.0.1"
    #: Its TCP port.
    port: int = setting(9108, range=(1, 65535))


@dataclass(frozen=True)
class HmiConfig:
    """[hmi]: the operator web HMI served by `gateway up` (gateway/hmi, docs/hmi.md)."""

    #: Serve the HMI while the cell runs.
    enabled: bool = False
    #: Address it listens on.
    host: str = "127.0.0.1"
    #: Its TCP port.
    port: int = setting(8080, range=(1, 65535))
    #: Operator actions (fault reset, abort, start a run) need this token; "" = read-only HMI.
    operator_token: str = ""


@dataclass(frozen=True)
class LoggingConfig:
    """[logging]: what `gateway up` writes to stderr (runtime.logs, docs/logging.md)."""

    #: Lowest level written.
    level: Literal["DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"] = "INFO"
    #: "text" (one line: timestamp level logger: message) or "json" (one object per line).
    format: Literal["text", "json"] = "text"
    #: Repeats of one message (logger, level, template) beyond `rate_limit_burst` per interval are
    #: counted and summarized once ("... 1,234 more in the last 10 s").
    rate_limit_interval_s: float = setting(10.0, range=(0.001, None))
    #: Repeats written per interval before they are only counted.
    rate_limit_burst: int = setting(5, range=(1, None))


@dataclass(frozen=True)
class ZenohTlsConfig:
    """[zenoh.tls]: certificates (PEM files) for mutual TLS on a ``tls/...`` endpoint."""

    #: The cell's certificate authority: a peer's certificate must be signed by it.
    root_ca_certificate: str = setting(path=True)
    #: The gateway's own certificate (its common name is its role in [zenoh.acl]).
    certificate: str = setting(path=True)
    #: Its private key.
    private_key: str = setting(path=True)
    #: The router's certificate: the simulated side's session or `gateway zenoh router`.
    router_certificate: str = setting("", path=True)
    #: The router's private key.
    router_private_key: str = setting("", path=True)
    #: The tracker's certificate (its common name is in [zenoh.acl] tracker): the one `gateway sim tracker` connects
    #: with to the cell's router ("" = none; `--cert`/`--key` give one on the command line).
    tracker_certificate: str = setting("", path=True)
    #: Its private key.
    tracker_private_key: str = setting("", path=True)
    #: A connecting session checks that the router's certificate names the endpoint's host.
    verify_name_on_connect: bool = True


@dataclass(frozen=True)
class ZenohAclConfig:
    """[zenoh.acl]: certificate common names of each role of the cell (docs/zenoh-security.md)."""

    #: Deny everything not granted to a role (the router's access_control).
    enabled: bool = True
    #: Common names of the gateway's certificates.
    gateway: tuple[str, ...] = ("gateway",)
    #: Common names of the tracker's.
    tracker: tuple[str, ...] = ("tracker",)
    #: Common names of the plant systems that read results.
    plant_readers: tuple[str, ...] = ("plant-reader",)


@dataclass(frozen=True)
class ZenohLimitsConfig:
    """[zenoh.limits]: the largest payload accepted, per message and per key (bytes); the simulated tracker
    drops requests over 28 bytes."""

    #: Zenoh itself drops a larger message while reassembling it (transport/link/rx/max_message_size).
    max_message_bytes: int = setting(1 << 20, range=(1, 1 << 30))
    #: Tracker input frames the gateway receives on pdo/in (88 bytes).
    tracker_frame_bytes: int = setting(88, range=(1, 1 << 30))


@dataclass(frozen=True)
class ZenohConfig:
    """[zenoh]: transport security and input limits of the cell's Zenoh sessions."""

    #: None: plain TCP (the loopback cell); set: mutual TLS (the endpoint must be ``tls/...``).
    tls: ZenohTlsConfig | None = None
    acl: ZenohAclConfig = field(default_factory=ZenohAclConfig)
    limits: ZenohLimitsConfig = field(default_factory=ZenohLimitsConfig)


@dataclass(frozen=True)
class PlansConfig:
    """[plans]: inspection plans of this cell beside the built-ins (gateway/plans/)."""

    #: Folder of plan files (*.toml), absolute or relative to the config file's folder; "" = built-ins only.
    #: Every file is validated when the cell is built (`gateway.cycles.plan.load_plans`).
    dir: str = setting("", path=True)


@dataclass(frozen=True, kw_only=True)
class CellFile:
    """The whole configuration file: one field per TOML table."""

    clock: ClockSection = field(default_factory=ClockSection)
    plc: PlcConfig = field(default_factory=PlcConfig)
    tracker: TrackerSection
    sim: SimSection = field(default_factory=SimSection)
    robot: RobotSection | None = None
    world: WorldSection = field(default_factory=WorldSection)
    io: IOConfig = field(default_factory=IOConfig)
    storage: StorageSection = field(default_factory=StorageSection)
    plant: PlantSection = field(default_factory=PlantSection)
    cycles: CyclesSection = field(default_factory=CyclesSection)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    hmi: HmiConfig = field(default_factory=HmiConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    plans: PlansConfig = field(default_factory=PlansConfig)
    uncertainty: UncertaintySettings = field(default_factory=UncertaintySettings)


# --- the configuration the cell is built from ----------------------------------------------------

@dataclass(frozen=True)
class TrackerConfig:
    """The tracker as the cell uses it ([tracker] and [sim.tracker])."""

    #: "simulated": embedded simulated AT960; "external": a tracker already on Zenoh; "none".
    kind: str = "simulated"
    #: Zenoh endpoint: the embedded simulated tracker listens here, the gateway connects to it.
    endpoint: str = "tcp/127.0.0.1:7447"
    #: gateway.tracker.config.TrackerLinkConfig fields (key_prefix, timeouts, ...).
    link: dict[str, Any] = field(default_factory=dict)
    #: [sim.tracker] settings (see sim_devices.tracker.settings.SIM_TRACKER_DEFAULTS).
    sim: dict[str, Any] = field(default_factory=dict)
    #: Profile command names confirmed for this tracker at commissioning ([tracker] commissioned).
    commissioned: frozenset[str] = frozenset()


@dataclass(frozen=True)
class RobotCellConfig:
    """[world], [io], [robot]: the Automation Interface lines and the robot (simulated or real)."""

    kind: str = "none"
    world: str = "default"
    seed: int = 0
    io: dict[str, Any] = field(default_factory=dict)
    eki: RobotEkiConfig = field(default_factory=RobotEkiConfig)
    #: [robot] latch_offset_mm: taken off every latched touch TCP (gateway.robot.latch).
    latch_offset_mm: float = DEFAULT_LATCH_OFFSET_MM
    #: [robot] latch_uncertainty_mm: standard uncertainty of a touch along its approach from the latch.
    latch_uncertainty_mm: float = DEFAULT_LATCH_UNCERTAINTY_MM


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

    #: "wall": real time (production, any real device); "virtual": cell time on a VirtualTimeLoop
    #: (runtime.clock), only for a cell whose every device is simulated in this process.
    clock_mode: str = "wall"
    #: Virtual mode: at most this many cell seconds per wall second (0 = as fast as the cell goes).
    time_scale: float = 1.0
    plc: PlcConfig = field(default_factory=PlcConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    robot: RobotCellConfig = field(default_factory=RobotCellConfig)
    cycles: CyclesConfig = field(default_factory=CyclesConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    hmi: HmiConfig = field(default_factory=HmiConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    plans: PlansConfig = field(default_factory=PlansConfig)
    uncertainty: UncertaintySettings = field(default_factory=UncertaintySettings)
    source: str = "<built-in>"
    #: Folder of the store and the run artefacts (absolute).
    state_dir: str = "var"
    #: The validated file with every default filled in (`gateway config show`); None when built in code.
    file: CellFile | None = None


TRACKER_KINDS = ("simulated", "external", "none")
ROBOT_KINDS = TRACKER_KINDS
CLOCK_MODES = ("wall", "virtual")


def _check_virtual_clock(f: CellFile) -> None:
    """Virtual cell time needs every participant in this process, on counted transports."""
    robot_kind = f.robot.kind if f.robot is not None else "none"
    if f.tracker.kind == "external" or robot_kind == "external":
        raise ConfigError("[clock] mode = \"virtual\" needs every device simulated in this process (tracker and "
                          "robot kind \"simulated\" or \"none\"); a real or separately started device runs in wall "
                          "time: set mode = \"wall\"")
    if robot_kind == "simulated" and f.io.backend == "canopen":
        raise ConfigError("[clock] mode = \"virtual\" does not count CANopen bus traffic (its threads run outside "
                          "the event loop); use [io] backend = \"modbus\" or \"virtual\", or mode = \"wall\"")


def _check(f: CellFile) -> None:
    """Checks across keys and sections (each key alone is checked by the schema)."""
    from gateway.tracker.config import TrackerLinkConfig
    from protocol.profile import DEFAULT_PROFILE, load_profile

    if f.clock.mode == "wall" and f.clock.time_scale != 1.0:
        raise ConfigError(f"[clock] time_scale must be >= 0 with mode = \"virtual\" (0: as fast as the cell goes) "
                          f"and 1 with mode = \"wall\", got {f.clock.time_scale}")
    if f.plc.rtu.enabled and not f.plc.rtu.port:
        raise ConfigError("[plc.rtu] enabled but no port given (e.g. port = \"/dev/ttyUSB0\")")
    if "/" not in f.tracker.endpoint:
        raise ConfigError(f"[tracker] endpoint must look like 'tcp/127.0.0.1:7447', got {f.tracker.endpoint!r}")
    try:
        IOConfig.from_dict(dataclasses.asdict(f.io))
        link = TrackerLinkConfig.from_mapping(f.tracker.link_settings())
        profile = load_profile(link.profile_path) if link.profile_path else DEFAULT_PROFILE
    except ConfigError as exc:
        raise ConfigError(str(exc)) from None
    except Exception as exc:  # ProfileError and friends: a bad profile file
        raise ConfigError(f"[tracker] profile_path: {exc}") from None
    unknown_timeouts = set(link.processing_timeouts) - set(profile.commands)
    if unknown_timeouts:
        raise ConfigError(f"[tracker.processing_timeouts] unknown command(s) {sorted(unknown_timeouts)}; the "
                          f"profile has {', '.join(sorted(profile.commands))}")
    unknown = set(f.tracker.commissioned) - set(profile.commands)
    if unknown:
        raise ConfigError(f"[tracker.commissioned] unknown command(s) {sorted(unknown)}; the profile has "
                          f"{', '.join(sorted(profile.commands))}")
    _check_calibration(f.cycles.calibration)
    _check_plc_access(f.plc)
    _check_zenoh(f)
    if f.robot is not None and f.robot.kind != "none" and f.tracker.kind == "none":
        raise ConfigError("a robot side needs a tracker; set [tracker] kind")
    if f.clock.mode == "virtual":
        _check_virtual_clock(f)


def _check_plc_access(plc: PlcConfig) -> None:
    """[plc] networks, the servers the PLC may reach, the Modbus/TCP Security files."""
    from gateway.plc.modbus_access import parse_networks

    parse_networks(plc.allow, "[plc] allow")
    if plc.write_allow is not None:
        parse_networks(plc.write_allow, "[plc] write_allow")
    if not plc.plain_tcp and not plc.tls.enabled:
        raise ConfigError("[plc] plain_tcp = false needs [plc.tls] enabled = true (the PLC needs one server)")
    if plc.tls.enabled:
        for key in ("cert_file", "key_file", "ca_file"):
            path = getattr(plc.tls, key)
            if not path or not Path(path).is_file():
                raise ConfigError(f"[plc.tls] enabled, but {key} {path!r} is not a readable file")


def _check_zenoh(f: CellFile) -> None:
    """TLS certificates go with a ``tls/`` endpoint, and the router's certificate with its key."""
    tls, endpoint = f.zenoh.tls, f.tracker.endpoint
    if tls is not None:
        if bool(tls.router_certificate) != bool(tls.router_private_key):
            raise ConfigError("[zenoh.tls] router_certificate and router_private_key go together")
        if bool(tls.tracker_certificate) != bool(tls.tracker_private_key):
            raise ConfigError("[zenoh.tls] tracker_certificate and tracker_private_key go together")
        if not endpoint.startswith("tls/"):
            raise ConfigError(f"[zenoh.tls] certificates are set but [tracker] endpoint {endpoint!r} is not TLS; "
                              "use endpoint = \"tls/HOST:PORT\"")
    elif endpoint.startswith("tls/"):
        raise ConfigError(f"[tracker] endpoint {endpoint!r} is TLS but there is no [zenoh.tls] table "
                          "(root_ca_certificate, certificate, private_key); see docs/zenoh-security.md")


def _check_calibration(c: CalibrationSettings) -> None:
    """Values of [cycles.calibration] a calibration cannot run with."""
    from protocol.stationary import MODE_NAMES

    for key in ("measurement", "touch_measurement"):
        if getattr(c, key) not in MODE_NAMES:
            raise ConfigError(f"[cycles.calibration] {key} must be one of {', '.join(MODE_NAMES)}, got "
                              f"{getattr(c, key)!r}")
    for key, low in (("n_poses", 3), ("circle_points", 3)):
        if getattr(c, key) < low:
            raise ConfigError(f"[cycles.calibration] {key} must be >= {low}, got {getattr(c, key)}")
    for key in ("table_points_radius", "c1_radius", "c2_radius", "bore_probe_depth", "tip_radius_mm",
                "target_translation_std_mm"):
        if not getattr(c, key) > 0:
            raise ConfigError(f"[cycles.calibration] {key} must be > 0, got {getattr(c, key)}")
    from gateway.positioner.settings import positioner_setting_problems

    for problem in positioner_setting_problems(c):
        raise ConfigError(f"[cycles.calibration] {problem}")


def _world_name(name: str, base: PathBase) -> str:
    """A world is a shipped name or a file; a relative file is resolved against the config folder."""
    if name.endswith(".toml") or "/" in name:
        return base.resolve(name, True)
    return name


def default_state_dir(config_dir: Path | None) -> Path:
    """$STATE_DIRECTORY (set by systemd's StateDirectory=), else var/ beside the file (built in: ./var)."""
    env = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
    if env:
        return Path(env)
    return (config_dir or Path.cwd()) / "var"


def parse_config(text: str, source: str = "<string>", *, config_dir: str | Path | None = None,
                 state_dir: str | Path | None = None) -> CellConfig:
    """Parse and check a cell configuration (TOML); raises ConfigError saying what to fix.

    Relative paths are resolved against `config_dir` (the file's folder); the store against
    `state_dir` (default: `default_state_dir`).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None
    cdir = Path(config_dir).resolve() if config_dir is not None else None
    sdir = Path(state_dir).expanduser() if state_dir is not None else default_state_dir(cdir)
    base = PathBase(cdir, sdir.resolve())  # a relative --state-dir: against the working folder
    try:
        f: CellFile = decode(CellFile, data, "", base)
        f = dataclasses.replace(f, world=dataclasses.replace(f.world, name=_world_name(f.world.name, base)))
        _check(f)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return cell_config_from_file(f, source, str(base.state_dir))


def cell_config_from_file(f: CellFile, source: str, state_dir: str) -> CellConfig:
    """The CellConfig the cell is built from; sections named alike in both are copied as they are."""
    robot = f.robot or RobotSection(kind="none")
    same = {x.name: getattr(f, x.name) for x in dataclasses.fields(CellFile)
            if x.name in CellConfig.__dataclass_fields__ and x.name not in ("plc", "tracker", "robot", "cycles",
                                                                             "uncertainty")}
    return CellConfig(
        clock_mode=f.clock.mode,
        time_scale=f.clock.time_scale,
        plc=f.plc,
        tracker=TrackerConfig(kind=f.tracker.kind, endpoint=f.tracker.endpoint, link=f.tracker.link_settings(),
                              sim=to_table(f.sim.tracker),
                              commissioned=frozenset(k for k, v in f.tracker.commissioned.items() if v)),
        robot=RobotCellConfig(kind=robot.kind, world=f.world.name, seed=f.world.seed,
                              io=dataclasses.asdict(f.io), eki=robot.eki, latch_offset_mm=robot.latch_offset_mm,
                              latch_uncertainty_mm=robot.latch_uncertainty_mm),
        cycles=CyclesConfig(storage_path=f.storage.path, plant_prefix=f.plant.prefix, cell_id=f.plant.cell_id,
                            retries=f.cycles.retries, calibration=dataclasses.asdict(f.cycles.calibration),
                            tip_in_tmac_mm=f.cycles.tip_in_tmac_mm),
        uncertainty=dataclasses.replace(f.uncertainty, latch_uncertainty_mm=robot.latch_uncertainty_mm),
        source=source, state_dir=state_dir, file=f, **same,
    )


def default_config_text() -> str:
    """The built-in configuration (gateway/config/default_cell.toml)."""
    return resources.files("gateway").joinpath("config", "default_cell.toml").read_text(encoding="utf-8")


def load_config(path: str | Path | None = None, state_dir: str | Path | None = None) -> CellConfig:
    """The configuration from `path`, or the built-in one (its relative paths against the working folder)."""
    if path is None:
        return parse_config(default_config_text(), "<built-in default_cell.toml>", state_dir=state_dir)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read cell configuration {p}: {exc.strerror}") from None
    return parse_config(text, str(p), config_dir=p.parent, state_dir=state_dir)
