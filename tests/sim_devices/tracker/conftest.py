"""A hand-stepped bench: the simulated tracker on a virtual bus, a raw frame-level master."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from protocol.profile import DEFAULT_PROFILE
from protocol.rotation import kuka_abc_to_matrix
from protocol.tracker_frames import InputFrame, OutputFrame
from protocol.transforms import make_transform
from runtime.clock import Clock
from runtime.transport import VirtualBus, tracker_pdo_keys
from sim_devices.tracker import FixedTarget, NoiseModel, SimTracker

P = DEFAULT_PROFILE
CMD = {name: spec.code for name, spec in P.commands.items()}
STATUS = {m.name: int(m) for m in P.CommandStatus}
ERR = {m.name: int(m) for m in P.TrackerError}

#: Ground truth of the bench: a T-Mac 2.5 m away, slightly turned.
T_TRACKER_TMAC = make_transform(kuka_abc_to_matrix(30.0, -10.0, 170.0), [1500.0, 1800.0, 700.0])


class Bench:
    """Steps the slave by hand at explicit cell times; the test plays a raw master."""

    def __init__(self, sim: SimTracker, bus: VirtualBus, keys) -> None:
        self.sim = sim
        self.bus = bus
        self.keys = keys
        self.frames: list[InputFrame] = []
        self.master = bus.transport(*keys.master())
        self.master.open(lambda payload: self.frames.append(InputFrame.decode(payload)))
        sim.attach()
        self.t = sim._boot_at - sim.timing.boot_s
        self.period = sim.period_s

    async def settle(self) -> None:
        """Let the virtual bus deliver (two loop passes)."""
        for _ in range(2):
            await asyncio.sleep(0)

    async def write(self, command: str | int = 0, control: int = 0, job_id: int = 0, arguments=(), version=0x11):
        code = CMD[command] if isinstance(command, str) else command
        spec_args = P.command(command).encode_arguments(arguments) if isinstance(command, str) else (0,) * 6
        self.master.send(OutputFrame(version, code, control, job_id, tuple(spec_args)).encode())
        await self.settle()

    async def cycle(self, dt: float | None = None) -> InputFrame:
        """Advance cell time by dt (one period by default), step the slave, return its frame."""
        self.t += self.period if dt is None else dt
        before = len(self.frames)
        self.sim.step(self.t)
        await self.settle()
        return self.frames[-1] if len(self.frames) > before else None

    async def until(self, status: str, limit_s: float = 30.0) -> InputFrame:
        """Cycle until the slave reports a status; fails after limit_s of cell time."""
        end = self.t + limit_s
        while self.t < end:
            f = await self.cycle()
            if f is not None and f.response.status == STATUS[status]:
                return f
        raise AssertionError(f"slave never reached {status}; last state {self.sim.state}")

    async def booted(self) -> InputFrame:
        return await self.until("INITIALIZED", 1.0)


def make_sim(bus: VirtualBus, keys, target=None, noise=None, **kwargs) -> SimTracker:
    clock = Clock()
    return SimTracker(bus.transport(*keys.slave()), clock, FixedTarget(T_TRACKER_TMAC) if target is None else target,
                      noise=noise or NoiseModel.off(), **kwargs)


@pytest.fixture
async def bench() -> Bench:
    bus = VirtualBus()
    keys = tracker_pdo_keys("test", "sim")
    return Bench(make_sim(bus, keys), bus, keys)


@pytest.fixture
def make_bench():
    def _make(**kwargs) -> Bench:
        bus = VirtualBus()
        keys = tracker_pdo_keys("test", "sim")
        return Bench(make_sim(bus, keys, **kwargs), bus, keys)
    return _make


def position_of(frame: InputFrame) -> np.ndarray:
    """Cartesian mm of a frame's spherical fields (zenith_ccw)."""
    s = math.sin(frame.angle_vt)
    d = frame.distance * 1000.0
    return np.array([d * s * math.cos(frame.angle_hz), d * s * math.sin(frame.angle_hz), d * math.cos(frame.angle_vt)])
