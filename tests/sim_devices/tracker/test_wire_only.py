"""The simulated tracker meets the gateway only on the wire: it imports no gateway internals."""

from __future__ import annotations

from pathlib import Path

import sim_devices.tracker
from tests.imports import imported_modules

#: Shared infrastructure that counts as the wire (or as the clock/state-table plumbing).
ALLOWED = ("runtime.clock", "runtime.statetable", "runtime.transport", "runtime.zenoh_session", "runtime.errors",
           "runtime.zenoh_pubsub", "runtime.modbus_client")


def test_only_shared_infrastructure_is_imported():
    used = imported_modules(Path(sim_devices.tracker.__file__).parent, ("gateway", "runtime"))
    assert used, "the simulator uses at least the clock and the transport"
    forbidden = {name for name in used if not name.startswith(ALLOWED)}
    assert forbidden == set(), f"sim_devices.tracker imports gateway internals: {sorted(forbidden)}"
