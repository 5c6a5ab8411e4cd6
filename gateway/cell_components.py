"""Components of the cell beyond the PLC link: Zenoh sessions, the simulated devices, the robot
side, storage, the plant bus and the measurement service. `gateway/cell.py` composes them."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from gateway.storage import Store
from runtime.clock import Clock
from runtime.zenoh_session import ZenohEndpoints, open_session

log = logging.getLogger(__name__)


class ZenohSessions:
    """The gateway's Zenoh session (connects) and, for simulated devices, theirs (listens).

    The simulated side's session runs in router mode and the gateway's in client mode, so a plant
    system that connects to the same endpoint (as a client) reaches the gateway's plant bus through
    the router; peers without listen endpoints would not reach each other. In production the
    endpoint is the plant's Zenoh router.
    """

    def __init__(self, endpoint: str, simulated: bool) -> None:
        self.endpoint = endpoint
        self.simulated = simulated
        self.sim: Any = None
        self.gateway: Any = None

    async def start(self) -> None:
        """Open the sessions (the simulated side first: it listens)."""
        if self.simulated:
            self.sim = open_session(ZenohEndpoints(mode="router", listen=(self.endpoint,)))
        self.gateway = open_session(ZenohEndpoints(mode="client", connect=(self.endpoint,)))

    async def stop(self) -> None:
        """Close both sessions."""
        for session in (self.gateway, self.sim):
            if session is not None:
                session.close()
        self.gateway = self.sim = None


class SimulatedCellDevices:
    """The simulated world, Automation Interface (as a Modbus/CANopen I/O module) and robot."""

    def __init__(self, world: str, clock: Clock, sessions: ZenohSessions, io: Any, prefix: str, seed: int) -> None:
        from sim_devices.world import load_world

        self.world_config = load_world(world)
        self.clock, self.sessions, self.io, self.prefix, self.seed = clock, sessions, io, prefix, seed
        self.sim: Any = None

    @property
    def world(self) -> Any:
        """The simulated world (ground truth), once started."""
        return None if self.sim is None else self.sim.world

    def tmac_pose(self, cell_time: float) -> Any:
        """Target source of the simulated tracker: the world's true T-Mac pose (None before start)."""
        return None if self.sim is None else self.sim.world.tmac_pose(cell_time)

    async def start(self) -> None:
        """Build and start the simulated devices on the simulated side's session."""
        from sim_devices.world.cell import build_sim_cell

        kwargs: dict[str, Any] = {}
        if self.io.backend == "modbus":
            kwargs["modbus"] = (self.io.host, self.io.port)
        elif self.io.backend == "canopen":
            kwargs["canopen"] = (self.io.channel, self.io.node_id)
            kwargs["canopen_interface"] = self.io.interface
        self.sim = build_sim_cell(self.world_config, self.clock, session=self.sessions.sim, prefix=self.prefix,
                                  seed=self.seed, **kwargs)
        await self.sim.start()

    async def stop(self) -> None:
        """Stop the simulated devices."""
        if self.sim is not None:
            await self.sim.stop()
            self.sim = None


class RobotSideComponent:
    """The gateway's digital I/O, Automation Interface supervisor and robot link."""

    def __init__(self, io_config: Any, clock: Clock, sessions: ZenohSessions, prefix: str,
                 devices: SimulatedCellDevices | None) -> None:
        self.io_config, self.clock, self.sessions = io_config, clock, sessions
        self.prefix, self.devices = prefix, devices
        self.side: Any = None
        self._fault_observers: list[Any] = []
        self._bindings: list[Any] = []

    def on_fault(self, callback: Any) -> None:
        """Call `callback(reason)` on every supervisor fault (registered at start)."""
        self._fault_observers.append(callback)

    def bind(self, binder: Any) -> None:
        """Call `binder(supervisor)` once the supervisor exists (e.g. to hold RobotReady)."""
        self._bindings.append(binder)

    async def start(self) -> None:
        """Build and start the robot side."""
        from gateway.robot.factory import build_robot_side

        device = self.devices.sim.interface if self.devices and self.io_config.backend == "virtual" else None
        self.side = build_robot_side(self.io_config, self.clock, self.sessions.gateway, self.prefix, device=device)
        for callback in self._fault_observers:
            self.side.supervisor.on_fault(callback)
        for binder in self._bindings:
            binder(self.side.supervisor)
        await self.side.start()

    async def stop(self) -> None:
        """Stop the robot side."""
        if self.side is not None:
            await self.side.stop()
            self.side = None

    async def reset(self) -> bool:
        """Reset the supervisor after a fault (False while the condition lasts)."""
        return bool(self.side is not None and await self.side.supervisor.reset())


class LazyRobotPort:
    """The orchestrator's RobotPort over the robot link that exists once the cell started."""

    def __init__(self, component: RobotSideComponent) -> None:
        self.component = component
        self._port: Any = None

    async def move(self, pose: Any, approach: Any, probing: bool, via: tuple[Any, ...] = ()) -> Any:
        """Delegate to gateway.robot.port.RobotLinkPort (one per started robot link)."""
        from gateway.robot.port import RobotLinkPort
        from runtime.errors import GatewayError

        if self.component.side is None:
            raise GatewayError("robot side not started")
        if self._port is None or self._port.link is not self.component.side.link:
            self._port = RobotLinkPort(self.component.side.link)
        self._port.results.clear()  # the port's move history is for benchmarks; a cell runs for months
        return await self._port.move(pose, approach, probing, via)


class StoreComponent:
    """The result store; on start, runs interrupted by a dead gateway are marked aborted."""

    def __init__(self, path: str) -> None:
        self.path = Path(path)
        self.store = Store(self.path)

    async def start(self) -> None:
        """Recover interrupted runs."""
        for run_id in self.store.recover_interrupted():
            log.warning("run %d was interrupted by a restart; marked aborted, its points kept", run_id)

    async def stop(self) -> None:
        """Nothing to do: every write is already committed (the file stays open for late readers)."""


class PlantBusComponent:
    """Publishes finished runs and answers status queries on the gateway's Zenoh session."""

    def __init__(self, sessions: ZenohSessions, prefix: str, cell_id: str) -> None:
        self.sessions, self.prefix, self.cell_id = sessions, prefix, cell_id
        self.bus: Any = None
        self.service: Any = None

    async def start(self) -> None:
        """Declare the queryables; hand the bus to the measurement service."""
        from gateway.plant_bus import PlantBus

        self.bus = PlantBus(self.sessions.gateway, self.prefix, self.cell_id)
        self.bus.set_state(state="idle")
        if self.service is not None:
            self.service.plant_bus = self.bus

    async def stop(self) -> None:
        """Undeclare the queryables."""
        if self.service is not None:
            self.service.plant_bus = None
        if self.bus is not None:
            self.bus.close()
            self.bus = None
