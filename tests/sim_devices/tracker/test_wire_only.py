"""The simulated tracker meets the gateway only on the wire: it imports no gateway internals."""

from __future__ import annotations

import ast
from pathlib import Path

import sim_devices.tracker

#: Shared infrastructure that counts as the wire (or as the clock/state-table plumbing).
ALLOWED = ("runtime.clock", "runtime.statetable", "runtime.transport", "runtime.zenoh_session", "runtime.errors")


def gateway_imports(path: Path) -> set[str]:
    """The gateway and shared-runtime modules a file imports (the shared runtime moved out of gateway/)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in ("gateway", "runtime"):
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.split(".")[0] in ("gateway", "runtime"))
    return names


def test_only_shared_infrastructure_is_imported():
    folder = Path(sim_devices.tracker.__file__).parent
    used = {name for path in folder.glob("*.py") for name in gateway_imports(path)}
    assert used, "the simulator uses at least the clock and the transport"
    forbidden = {name for name in used if not name.startswith(ALLOWED)}
    assert forbidden == set(), f"sim_devices.tracker imports gateway internals: {sorted(forbidden)}"
