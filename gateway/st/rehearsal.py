"""Runs the line programme against a gateway: `gateway plc run`.

The programme in a directory (default plc_programs/iec61131) is loaded, its FB_ModbusClient bound
to a real Modbus TCP client, and scanned cyclically on the cell clock (a scan every 10 ms of
cell time by default; on an ordinary loop that is wall time). The action is requested through
the programme's own inputs, as the line would: nAction, nPlanNumber, then xPartPresent TRUE;
the run ends when the programme reports xDone or xError, or after `timeout_s` of cell time.

The programme's contract with this runner: a PROGRAM with VAR_INPUT xPartPresent, nAction and
nPlanNumber and VAR_OUTPUT xDone, xError and nErrorID (ERR_PLC_* values from 16#F000 are the
programme's own errors). `abort_after_s` also needs VAR_INPUT xAbort: it is set TRUE that many
seconds of cell time after the request, at the earliest the scan after the request's Execute edge
(the shipped programme then pulses the gateway's
PlcAbortRequest and ends with ErrorID ERR_ABORTED_BY_PLC).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gateway.st.errors import StTypeError
from gateway.st.library import Library
from gateway.st.modbus_block import ModbusClientBinding
from gateway.st.program import ProgramInstance
from runtime.clock import Clock

#: The shipped line programme: plc_programs/ lies beside gateway/, in the checkout and in site-packages
#: (package data of the wheel, pyproject.toml).
DEFAULT_PROGRAM_DIR = Path(__file__).resolve().parents[2] / "plc_programs" / "iec61131"
#: ErrorID values from here up are the PLC programme's own (ERR_PLC_*), below are the gateway's.
PLC_ERROR_BASE = 0xF000
DEFAULT_SCAN_S = 0.01


@dataclass
class RehearsalResult:
    """What `gateway plc run` prints."""

    action: int
    done: bool
    error: bool
    error_id: int  #: the gateway's ErrorID (0 when none, or when the PLC itself gave up)
    plc_error: int | None  #: the programme's own error code (ERR_PLC_*), None when none
    plc_error_name: str | None
    scans: int
    cell_time_s: float
    outputs: dict[str, Any] = field(default_factory=dict)
    timed_out: bool = False  #: stopped by `timeout_s` before the programme reported an end
    modbus_requests: int = 0
    modbus_failures: int = 0
    last_modbus_failure: str = ""

    def as_json(self) -> dict[str, Any]:
        """The JSON document `gateway plc run` prints."""
        return dict(self.__dict__)


def load_line_program(directory: Path, binding: ModbusClientBinding | None, program: str | None = None
                      ) -> ProgramInstance:
    """The programme of `directory`, its FB_ModbusClient bound to `binding` (None: the ST stub)."""
    natives = {"FB_ModbusClient": binding} if binding is not None else None
    return ProgramInstance(Library.load_dir(directory, natives), program)


def _plc_error_name(library: Library, code: int) -> str | None:
    names = [d.name for d in library.global_decls.values()
             if d.name.upper().startswith("ERR_PLC_") and library.global_vars[d.key] == code]
    return names[0] if names else None


async def rehearse(host: str, port: int, action: int, plan: int | None = None, *, directory: Path | None = None,
                   timeout_s: float | None = None, clock: Clock | None = None, scan_s: float = DEFAULT_SCAN_S,
                   program: str | None = None, unit_id: int = 1, abort_after_s: float | None = None
                   ) -> RehearsalResult:
    """Run `action` once through the programme against the gateway at host:port.

    `abort_after_s`: set the programme's xAbort input that many seconds of cell time after the
    request (None: never).
    """
    clock = clock or Clock()
    binding = ModbusClientBinding(host, port)
    prg = load_line_program(directory or DEFAULT_PROGRAM_DIR, binding, program)
    if abort_after_s is not None and "XABORT" not in {d.key for d in prg.pou.section("input")}:
        binding.close()
        raise StTypeError(prg.pou.where, f"{prg.pou.name} has no VAR_INPUT xAbort: --abort-after needs one")
    for name, value in (("nAction", action), ("nPlanNumber", plan)):
        if value is not None:
            prg.set_input(name, value)
    _set_unit_id(prg, unit_id)
    prg.set_input("xPartPresent", True)
    t0 = clock.now()
    deadline = None if timeout_s is None else t0 + timeout_s
    timed_out = False
    try:
        next_scan = t0
        while True:
            now = clock.now()
            # xAbort rises at the first scan at or after abort_after_s, at the earliest the scan after the
            # request's Execute edge (scan 2): an edge before it would find the block idle and be ignored
            if abort_after_s is not None and now - t0 >= abort_after_s and prg.scans >= 2:
                prg.set_input("xAbort", True)
            prg.scan(round((now - t0) * 1000))
            if prg.get("xDone") or prg.get("xError"):
                break
            if deadline is not None and now >= deadline:
                timed_out = True
                break
            next_scan = max(next_scan + scan_s, clock.now())
            await clock.sleep_until(next_scan)
    finally:
        binding.close()
    code = int(prg.get("nErrorID")) if prg.get("xError") else 0
    plc_error = code if code >= PLC_ERROR_BASE else None
    return RehearsalResult(
        action=action, done=bool(prg.get("xDone")), error=bool(prg.get("xError")),
        error_id=0 if plc_error is not None else code, plc_error=plc_error,
        plc_error_name=_plc_error_name(prg.library, code) if plc_error is not None else None,
        scans=prg.scans, cell_time_s=round(clock.now() - t0, 3), outputs=prg.outputs(), timed_out=timed_out,
        modbus_requests=binding.requests, modbus_failures=binding.failures,
        last_modbus_failure=binding.last_failure)


def _set_unit_id(prg: ProgramInstance, unit_id: int) -> None:
    """Give every FB_ModbusClient instance of the programme the gateway's unit id."""
    for decl in prg.pou.vars.values():
        if getattr(decl.type, "key", None) == "FB_MODBUSCLIENT":
            prg.vars[decl.key].vars["UNITID"] = unit_id
