"""Benches for the gateway side: a crafted-frame slave, and the simulated tracker on a virtual bus."""

from __future__ import annotations

import asyncio

import pytest

from gateway.tracker import TrackerClient, TrackerLinkConfig
from protocol.profile import DEFAULT_PROFILE
from protocol.tracker_frames import CommandResponse, InputFrame, OutputFrame
from runtime.clock import Clock
from runtime.transport import VirtualBus, tracker_pdo_keys

P = DEFAULT_PROFILE
CMD = {name: spec.code for name, spec in P.commands.items()}
STATUS = {m.name: int(m) for m in P.CommandStatus}
ERR = {m.name: int(m) for m in P.TrackerError}
#: A valid sample: 2 m straight along x, identity rotation.
VALID = {"status": 2, "angle_hz": 0.0, "angle_vt": 1.5707963267948966, "distance": 2.0,
         "quaternion": (1.0, 0.0, 0.0, 0.0)}


async def settle(passes: int = 3) -> None:
    """Let the virtual bus deliver frames and answers."""
    for _ in range(passes):
        await asyncio.sleep(0)


class CraftedSlave:
    """The test plays the tracker frame by frame; the master answers each frame with its request."""

    def __init__(self, bus: VirtualBus, keys) -> None:
        self.end = bus.transport(*keys.slave())
        self.requests: list[OutputFrame] = []
        self.end.open(lambda p: self.requests.append(OutputFrame.decode(p)))
        self.bus, self.keys = bus, keys

    async def send(self, status: str | int, job_id: int, *, version: int = 0x11, command: str | int = 0,
                   error: int = 0, measurement: dict | None = None) -> OutputFrame | None:
        code = CMD[command] if isinstance(command, str) else command
        st = STATUS[status] if isinstance(status, str) else status
        frame = InputFrame(**(measurement or VALID), timestamp=1,
                           response=CommandResponse(version, code, st, job_id, (error, 0, 0, 0)))
        before = len(self.requests)
        self.end.send(frame.encode())
        await settle()
        return self.requests[-1] if len(self.requests) > before else None


def quick_config(**overrides) -> TrackerLinkConfig:
    base = {"offline_timeout_s": 1000.0, "ready_timeout_s": 2.0,
            "state_timeouts": {"waiting_init": 5.0, "requested": 1.0, "started": 1.0, "processing": 30.0,
                               "releasing": 1.0, "aborting": 1.0}}
    base.update(overrides)
    return TrackerLinkConfig(**base)


def robust_config(**overrides) -> TrackerLinkConfig:
    """Cell timeouts generous enough that wall-clock jitter of a loaded 2-core machine (tens of
    ms) never looks like a dead tracker at 20x; the logic under test is the same."""
    base = {"offline_timeout_s": 5.0, "ready_timeout_s": 10.0,
            "state_timeouts": {"waiting_init": 10.0, "requested": 5.0, "started": 5.0, "processing": 30.0,
                               "releasing": 5.0, "aborting": 5.0}}
    base.update(overrides)
    return TrackerLinkConfig(**base)


@pytest.fixture
def clock() -> Clock:
    """10x: the shortest timeout used with crafted frames (1 s cell) is 100 ms of wall time, far
    above the setup steps between frames even on a loaded machine."""
    return Clock()


@pytest.fixture
async def crafted(clock):
    """(client, slave) with the client started; link watchdog effectively off."""
    bus = VirtualBus()
    keys = tracker_pdo_keys("test", "crafted")
    slave = CraftedSlave(bus, keys)
    client = TrackerClient(bus.transport(*keys.master()), clock, quick_config())
    client.start()
    yield client, slave
    await client.stop()


async def bring_up(client, slave, job_id: int = 1) -> None:
    """Link up and slave initialized: the master is idle."""
    await slave.send("ENTRY", 0, version=0)
    await slave.send("INITIALIZED", job_id, version=0)
    assert client.state == "idle"
