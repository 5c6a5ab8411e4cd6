"""Random requests on the wire never crash the simulated tracker: counted, obeyed or refused."""

from __future__ import annotations

import asyncio

from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.tracker_frames import OUTPUT_FRAME_SIZE, OutputFrame
from runtime.clock import Clock
from runtime.transport import VirtualBus, tracker_pdo_keys
from sim_devices.tracker import FixedTarget, NoiseModel, SimTracker

#: Mostly plausible requests (so the machine moves), some raw bytes of any length.
plausible = st.builds(
    lambda v, c, ctl, j, a: OutputFrame(v, c, ctl, j, a).encode(),
    st.sampled_from([0x11, 0x00, 0xFF]), st.integers(0, 8), st.sampled_from([0, 1, 1, 2]), st.integers(0, 4),
    st.tuples(*[st.integers(0, 0xFFFFFFFF)] * 6),
)
requests = st.lists(st.one_of(plausible, plausible, st.binary(min_size=OUTPUT_FRAME_SIZE, max_size=OUTPUT_FRAME_SIZE),
                              st.binary(max_size=40)), min_size=1, max_size=60)


@settings(max_examples=150, deadline=None)
@given(frames=requests)
def test_simulated_tracker_survives_random_requests(frames):
    async def run() -> None:
        bus = VirtualBus()
        keys = tracker_pdo_keys("fuzz", "s")
        import numpy as np

        from protocol.transforms import make_transform
        target = FixedTarget(make_transform(np.eye(3), [1000.0, 0.0, 0.0]))
        sim = SimTracker(bus.transport(*keys.slave()), Clock(), target, noise=NoiseModel.off())
        sim.attach()
        t = sim._boot_at
        for f in frames:
            bus.publish(keys.pdo_out, f)
            await asyncio.sleep(0)
            t += 0.3
            sim.step(t)
        good = sum(len(f) == OUTPUT_FRAME_SIZE for f in frames)
        assert sim.requests_received == good and sim.malformed_requests == len(frames) - good
        assert sim.frames_published == len(frames) or sim.state == "off"
        sim.transport.close()

    asyncio.run(run())
