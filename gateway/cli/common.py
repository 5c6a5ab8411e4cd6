"""Helpers shared by the CLI modules: JSON output and one-line failures."""

from __future__ import annotations

import json
import sys
from typing import Any

from gateway.jsonable import to_jsonable
from runtime.errors import GatewayError


def print_json(value: Any) -> None:
    """Print one JSON document on stdout."""
    json.dump(to_jsonable(value), sys.stdout, indent=2)
    sys.stdout.write("\n")


class CliFailure(GatewayError):
    """A failure reported as one line on stderr with a chosen exit code."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code
