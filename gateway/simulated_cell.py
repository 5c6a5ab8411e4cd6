"""The simulated cell: the gateway composed with its simulated devices in one process.

The one gateway module (besides the demo) that builds simulators from `sim_devices`. `build_cell`
adds `SimulatedDevices` when the configuration has a simulated tracker or robot side; the CLI's
`gateway sim tracker` and `gateway robot probe` build their simulators here too. The devices and
the gateway still meet only on the wire (Zenoh, Modbus TCP, CANopen), except for the virtual I/O
backend, which reaches the in-process Automation Interface through `SimulatedDevices.interface`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import zenoh
from numpy.typing import NDArray

from gateway.io.factory import IOConfig
from gateway.tracker.config import TrackerLinkConfig
from protocol.profile import DEFAULT_PROFILE, load_profile
from runtime.clock import Clock
from runtime.zenoh_session import ZenohEndpoints
from sim_devices.automation_interface import AutomationInterface
from sim_devices.tracker import SimTracker, TargetSource
from sim_devices.tracker.settings import sim_tracker_from_settings
from sim_devices.tracker.zenoh_link import sim_tracker_transport
from sim_devices.world import World, WorldConfig, load_world
from sim_devices.world.cell import SimCell, build_sim_cell

if TYPE_CHECKING:
    from gateway.cell_components import ZenohSessions
    from gateway.cell_config import CellConfig


def sim_tracker(session: zenoh.Session, clock: Clock, link: TrackerLinkConfig, settings: dict[str, Any],
                target: TargetSource | None = None) -> SimTracker:
    """The simulated AT960 (not started) on `session` under the link's keys, set up by [sim.tracker].

    `target` is what it sees (the simulated world); None = the fixed pose of the settings.
    """
    profile = load_profile(link.profile_path) if link.profile_path else DEFAULT_PROFILE
    transport = sim_tracker_transport(session, link.key_prefix, link.tracker_id)
    return sim_tracker_from_settings(transport, clock, settings, target, profile)


def world_tracker(session: zenoh.Session, clock: Clock, link: TrackerLinkConfig, world: World,
                  seed: int | None) -> SimTracker:
    """The simulated AT960 (not started, device defaults) watching the world's T-Mac."""
    return SimTracker(sim_tracker_transport(session, link.key_prefix, link.tracker_id), clock, world, seed=seed)


def sim_robot_side(world: WorldConfig | str, clock: Clock, io: IOConfig, *, endpoints: ZenohEndpoints | None = None,
                   session: zenoh.Session | None = None, eki: tuple[str, int] = ("127.0.0.1", 54600),
                   seed: int | None = 0) -> SimCell:
    """The simulated world, Automation Interface (exposed the way `io` reaches it) and KR C4, not started.

    The KR C4 connects to the gateway's EKI server at `eki`. Give the simulated side's open Zenoh
    `session`, or the `endpoints` to open one, when a simulated tracker shares it.
    """
    return build_sim_cell(world, clock, endpoints, session=session, eki=eki, seed=seed, **_io_exposure(io))


def _io_exposure(io: IOConfig) -> dict[str, Any]:
    """build_sim_cell arguments that serve the Automation Interface on the gateway's I/O backend."""
    if io.backend == "modbus":
        return {"modbus": (io.host, io.port)}
    if io.backend == "canopen":
        return {"canopen": (io.channel, io.node_id), "canopen_interface": io.interface}
    return {}  # virtual: in process, through SimulatedDevices.interface


class SimulatedDevices:
    """The simulated devices a cell configuration asks for, on the simulated side's Zenoh session.

    [robot] kind = "simulated": the world, the Automation Interface (served on the configured
    [io] backend) and the robot; [tracker] kind = "simulated": the AT960, watching the world's
    T-Mac when there is a world, else the fixed pose of [sim.tracker]. One cell component,
    started before the gateway side (which connects to it) and stopped after it.
    """

    def __init__(self, config: CellConfig, clock: Clock, sessions: ZenohSessions) -> None:
        self.clock, self.sessions = clock, sessions
        robot = config.robot
        #: The simulated world's configuration (loaded now: a bad world file fails at build time).
        self.world_config = load_world(robot.world) if robot.kind == "simulated" else None
        self.io, self.eki, self.seed = IOConfig.from_dict(robot.io), (robot.eki.host, robot.eki.port), robot.seed
        self.tracker_settings = dict(config.tracker.sim) if config.tracker.kind == "simulated" else None
        self.link = TrackerLinkConfig.from_mapping(config.tracker.link)
        #: The simulated robot side (world, Automation Interface, KR C4 with its EKI channel), once started.
        self.sim: SimCell | None = None
        #: The simulated AT960, once started.
        self.tracker: SimTracker | None = None

    @property
    def world(self) -> World | None:
        """The simulated world (ground truth), once started."""
        return None if self.sim is None else self.sim.world

    @property
    def interface(self) -> AutomationInterface | None:
        """The in-process Automation Interface (the virtual I/O backend's device), once started."""
        return None if self.sim is None else self.sim.interface

    def seat_part(self, world: str) -> WorldConfig:
        """The line seats the part of world `world` (a name or a TOML file) on the table, with a new placement
        draw; returns the part's configuration it replaced (give it back to `seat_part_of` to restore it)."""
        if self.sim is None:
            raise RuntimeError("no simulated world is running")
        replaced = self.sim.world.config
        self.sim.world.replace_part(load_world(world))
        return replaced

    def seat_part_of(self, config: WorldConfig) -> None:
        """The line seats the part of a world configuration (one `seat_part` returned)."""
        if self.sim is None:
            raise RuntimeError("no simulated world is running")
        self.sim.world.replace_part(config)

    def tmac_pose(self, cell_time: float) -> NDArray[np.float64] | None:
        """Target source of the simulated tracker: the world's true T-Mac pose (None before start)."""
        return None if self.sim is None else self.sim.world.tmac_pose(cell_time)

    async def start(self) -> None:
        """Start the robot side's devices, then the tracker (stops what started when one fails)."""
        session = self.sessions.sim_session()
        if self.world_config is not None:
            sim = sim_robot_side(self.world_config, self.clock, self.io, session=session, eki=self.eki,
                                 seed=self.seed)
            await sim.start()
            self.sim = sim
        if self.tracker_settings is not None:
            try:
                target = self if self.sim is not None else None
                self.tracker = sim_tracker(session, self.clock, self.link, self.tracker_settings, target)
                self.tracker.start()
            except BaseException:
                await self.stop()
                raise

    async def stop(self) -> None:
        """Stop the tracker, then the robot side's devices."""
        if self.tracker is not None:
            await self.tracker.stop()
            self.tracker = None
        if self.sim is not None:
            await self.sim.stop()
            self.sim = None
