"""The simulated world, robot and Automation Interface meet the gateway only on the wire."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import sim_devices

#: Shared infrastructure that counts as the wire (or the clock / error plumbing).
ALLOWED = ("runtime.clock", "runtime.zenoh_session", "runtime.errors")


def gateway_imports(path: Path) -> set[str]:
    """The gateway and shared-runtime modules a file imports (the shared runtime moved out of gateway/)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in ("gateway", "runtime"):
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.split(".")[0] in ("gateway", "runtime"))
    return names


@pytest.mark.parametrize("package", ["automation_interface", "robot", "world"])
def test_only_shared_infrastructure_is_imported(package):
    folder = Path(sim_devices.__file__).parent / package
    used = {name for path in folder.glob("*.py") for name in gateway_imports(path)}
    assert "runtime.clock" in used
    forbidden = {name for name in used if not name.startswith(ALLOWED)}
    assert forbidden == set(), f"sim_devices.{package} imports gateway internals: {sorted(forbidden)}"
