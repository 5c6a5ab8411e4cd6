"""protocol/ is the shared wire: it builds on nothing of the gateway, the runtime or the simulators."""

from __future__ import annotations

from pathlib import Path

import protocol
from tests.imports import imported_modules


def test_protocol_imports_no_project_package_but_itself():
    folder = Path(protocol.__file__).parent
    assert imported_modules(folder, ("gateway", "runtime", "sim_devices")) == set()
    assert {"protocol.errors", "protocol.rotation"} <= imported_modules(folder, ("protocol",))
