"""A pymodbus client whose requests the cell clock waits for.

A request travels through the kernel where the event loop cannot see it; on a virtual-time loop
(runtime.clock) each connect and each request therefore holds the cell time until its answer (or
its error) is back, so a cell-time timeout can only
fire because the device really did not answer, never because the loop jumped ahead. In wall
time the hold is a no-op.
"""

from __future__ import annotations

from collections.abc import Awaitable
from typing import Any, TypeVar

from pymodbus.client import AsyncModbusTcpClient

from runtime.clock import current_gate

T = TypeVar("T")


async def _held(awaitable: Awaitable[T], what: str) -> T:
    gate = current_gate()
    if gate is None:
        return await awaitable
    token = gate.acquire(what)
    try:
        return await awaitable
    finally:
        gate.release(token)


class CellModbusTcpClient(AsyncModbusTcpClient):
    """AsyncModbusTcpClient that holds the cell time while a connect or request is under way."""

    def _what(self) -> str:
        params = self.ctx.comm_params
        return f"Modbus request to {params.host}:{params.port}"

    async def connect(self) -> bool:
        """Connect (cell time held)."""
        return await _held(super().connect(), f"connect: {self._what()}")

    def execute(self, no_response_expected: bool, request: Any) -> Any:
        """One request (cell time held until the answer)."""
        return _held(super().execute(no_response_expected, request), self._what())


__all__ = ["CellModbusTcpClient"]
