"""Fault injection for rehearsal: the simulated cell takes faults on a Zenoh key, in cell time.

`gateway sim fault KIND [--duration S]` (gateway/cli/sim_fault.py) asks the running simulated
cell on ``{key_prefix}/sim/fault`` (Zenoh query, JSON ``{"kind": ..., "duration_s": ...}``; the
key prefix is the tracker's, ``cell`` by default); the cell applies the fault on its event loop at
the current cell time, ends it `duration_s` cell seconds later (0 = until ``clear``) and replies
``{"kind", "applied_at", "until", "effect"}`` or an error. The query comes from another process,
so it is not counted by the cell clock: the fault starts at whatever cell time the cell has reached
when the query arrives (in a paced cell, about the wall time); its duration is cell time.

Kinds (the simulated device each acts on; docs/faults.md lists what the gateway then does):

- ``io-mute``: the Automation Interface's Modbus I/O module stops answering (I/O link lost);
- ``tracker-silent``: the simulated AT960 publishes no frames (tracker link offline);
- ``beam-lost``: the tracker's beam is interrupted (no valid measurement);
- ``watchdog-loss``: the Automation Interface holds WATCHDOG low;
- ``probe-no-touch``: the robot's probing moves ignore HALT (the probe never touches);
- ``plc-double-pulse``: a second PLC on the gateway's Modbus port pulses PlcActionRequest twice
  (the second pulse lands while Busy and is refused with ErrorID 103; nothing else changes);
- ``task-crash``: the gateway's Automation Interface heartbeat task dies (rehearses a gateway bug:
  a component task dying; the fault reset restarts the robot side);
- ``deviating-part``: the line seats the deviating part of ``sim_devices/worlds/deviating.toml``
  (SPEC 6.2, a part that fails its inspection) with a new placement draw; the configured world's
  part comes back when the fault ends (a part is changed only while the gateway is not Busy);
- ``clear``: end every active fault now.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import zenoh

from runtime.errors import GatewayError

if TYPE_CHECKING:
    from gateway.cell import Cell
    from gateway.simulated_cell import SimulatedDevices

log = logging.getLogger(__name__)


class FaultError(GatewayError):
    """A fault cannot be injected (unknown kind, bad duration, the device is not simulated)."""


@dataclass(frozen=True)
class FaultKind:
    """One kind of injectable fault."""

    name: str
    default_duration_s: float
    description: str


FAULT_KINDS: dict[str, FaultKind] = {k.name: k for k in (
    FaultKind("io-mute", 2.0, "the Automation Interface's Modbus I/O module stops answering (I/O link lost)"),
    FaultKind("tracker-silent", 3.0, "the simulated tracker publishes no frames (tracker link offline)"),
    FaultKind("beam-lost", 30.0, "the tracker's beam is interrupted (no valid measurement)"),
    FaultKind("watchdog-loss", 3.0, "the Automation Interface holds WATCHDOG low"),
    FaultKind("probe-no-touch", 30.0, "the robot's probing moves ignore HALT (the probe never touches)"),
    FaultKind("plc-double-pulse", 0.0, "a second PLC pulses PlcActionRequest twice (the second pulse while Busy)"),
    FaultKind("task-crash", 0.0, "the gateway's Automation Interface heartbeat task dies (a component task dying)"),
    FaultKind("deviating-part", 0.0, "the line seats the deviating part (a part that fails its inspection)"),
    FaultKind("clear", 0.0, "end every active fault now"),
)}


def fault_key(key_prefix: str) -> str:
    """The Zenoh key the simulated cell takes faults on."""
    return f"{key_prefix}/sim/fault"


def parse_request(payload: bytes) -> tuple[str, float | None]:
    """(kind, duration_s or None for the default) from a request payload; FaultError when malformed."""
    try:
        doc = json.loads(payload.decode("utf-8")) if payload else {}
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FaultError(f"fault request is not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise FaultError("fault request must be a JSON object {\"kind\": ..., \"duration_s\": ...}")
    unknown = set(doc) - {"kind", "duration_s"}
    if unknown:
        raise FaultError(f"unknown field(s) {sorted(unknown)} in the fault request; known: kind, duration_s")
    kind = doc.get("kind")
    if kind not in FAULT_KINDS:
        raise FaultError(f"unknown fault kind {kind!r}; known: {', '.join(FAULT_KINDS)}")
    duration = doc.get("duration_s")
    if duration is not None:
        if isinstance(duration, bool) or not isinstance(duration, int | float) or not 0 <= duration <= 3600:
            raise FaultError(f"duration_s must be a number of cell seconds 0..3600 (0 = until clear), got {duration!r}")
        duration = float(duration)
    return str(kind), duration


class FaultInjector:
    """A cell component: applies faults to the simulated devices of `cell` (see the module docstring)."""

    def __init__(self, cell: Cell, key_prefix: str) -> None:
        self.cell = cell
        self.key = fault_key(key_prefix)
        self._queryable: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        #: Active faults: kind -> (the function that ends it, the task that ends it on time).
        self._active: dict[str, tuple[Callable[[], None], asyncio.Task[None] | None]] = {}
        #: (cell_time, kind, duration_s) of every fault applied.
        self.history: list[tuple[float, str, float]] = []

    async def start(self) -> None:
        """Take faults on the simulated side's Zenoh session."""
        self._loop = asyncio.get_running_loop()
        assert self.cell.devices is not None, "fault injection needs simulated devices"
        self._queryable = self.cell.devices.sessions.sim_session().declare_queryable(self.key, self._on_query)

    async def stop(self) -> None:
        """Stop taking faults and end the active ones."""
        if self._queryable is not None:
            self._queryable.undeclare()
            self._queryable = None
        self.clear()

    # -- the channel (a Zenoh thread) ------------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        try:
            kind, duration = parse_request(query.payload.to_bytes() if query.payload is not None else b"")
            future = asyncio.run_coroutine_threadsafe(self.inject(kind, duration), loop)
            answer = future.result(timeout=10.0)
        except FaultError as exc:
            log.warning("fault injection refused: %s", exc)
            query.reply_err(json.dumps({"error": str(exc)}))
            return
        except Exception as exc:  # the channel must answer, never die
            log.error("fault injection failed: %s: %s", type(exc).__name__, exc)
            query.reply_err(json.dumps({"error": f"{type(exc).__name__}: {exc}"}))
            return
        query.reply(query.key_expr, json.dumps(answer))

    # -- applying faults (the cell's loop) ---------------------------------------------------------
    async def inject(self, kind: str, duration_s: float | None = None) -> dict[str, Any]:
        """Apply a fault now; it ends after `duration_s` cell seconds (None = the kind's default,
        0 = until `clear`). Returns what was done."""
        spec = FAULT_KINDS.get(kind)
        if spec is None:
            raise FaultError(f"unknown fault kind {kind!r}; known: {', '.join(FAULT_KINDS)}")
        clock = self.cell.clock
        now = clock.now()
        if kind == "clear":
            ended = sorted(self._active)
            self.clear()
            return {"kind": kind, "applied_at": now, "until": None, "effect": f"ended: {', '.join(ended) or 'none'}"}
        if kind in ("plc-double-pulse", "task-crash"):
            effect = await self._double_pulse() if kind == "plc-double-pulse" else self._crash_task()
            self.history.append((now, kind, 0.0))
            return {"kind": kind, "applied_at": now, "until": None, "effect": effect}
        duration = spec.default_duration_s if duration_s is None else duration_s
        if kind == "deviating-part" and self.cell.image.get("Busy"):
            raise FaultError("deviating-part: the line changes the part between cycles; the gateway is Busy")
        self._end(kind)  # a repeated fault restarts its duration
        end = self._start(kind)
        timer = None if duration == 0 else asyncio.get_running_loop().create_task(
            self._end_after(kind, duration), name=f"sim-fault-{kind}")
        self._active[kind] = (end, timer)
        self.history.append((now, kind, duration))
        log.warning("simulated fault %s for %s", kind, f"{duration:g} s (cell time)" if duration else "until clear")
        return {"kind": kind, "applied_at": now, "until": None if duration == 0 else now + duration,
                "effect": spec.description}

    def clear(self) -> None:
        """End every active fault now."""
        for kind in list(self._active):
            self._end(kind)

    @property
    def active(self) -> list[str]:
        """Kinds of the faults active now."""
        return sorted(self._active)

    async def _end_after(self, kind: str, duration: float) -> None:
        await self.cell.clock.sleep(duration)
        self._active.pop(kind, (None, None))[0]()  # type: ignore[misc]
        log.warning("simulated fault %s ended", kind)

    def _end(self, kind: str) -> None:
        entry = self._active.pop(kind, None)
        if entry is None:
            return
        end, timer = entry
        if timer is not None and not timer.done() and timer is not asyncio.current_task():
            timer.cancel()
        end()

    def _start(self, kind: str) -> Callable[[], None]:
        """Switch the fault on; returns the function that switches it off."""
        devices = self.cell.devices
        sim = devices.sim if devices is not None else None
        tracker = devices.tracker if devices is not None else None
        if kind == "io-mute":
            modules = [e for e in (sim.exposures if sim is not None else []) if hasattr(e, "mute")]
            if not modules:
                raise FaultError("io-mute needs the simulated Automation Interface served as a Modbus I/O module "
                                 "([io] backend = \"modbus\")")
            for module in modules:
                module.mute()

            def unmute() -> None:
                for module in modules:
                    module.unmute()
            return unmute
        if kind in ("tracker-silent", "beam-lost"):
            if tracker is None:
                raise FaultError(f"{kind} needs the simulated tracker ([tracker] kind = \"simulated\")")
            if kind == "tracker-silent":
                tracker.silence(None)
                return tracker.resume
            tracker.lose_beam()
            return tracker.restore_beam
        if sim is None:
            raise FaultError(f"{kind} needs the simulated robot side ([robot] kind = \"simulated\")")
        if kind == "watchdog-loss":
            sim.interface.watchdog_forced_low = True
            return lambda: setattr(sim.interface, "watchdog_forced_low", False)
        if kind == "probe-no-touch":
            sim.robot.ignore_halt = True
            return lambda: setattr(sim.robot, "ignore_halt", False)
        if kind == "deviating-part":
            assert devices is not None  # sim is devices.sim
            return self._seat_deviating_part(devices)
        raise FaultError(f"fault kind {kind!r} has no effect defined")  # pragma: no cover - FAULT_KINDS is closed

    def _seat_deviating_part(self, devices: SimulatedDevices) -> Callable[[], None]:
        """The line changes the part on the table (between cycles only: never under the probe)."""
        configured = devices.seat_part("deviating")

        def seat_configured_part() -> None:
            if self.cell.image.get("Busy"):
                log.warning("the configured part comes back while the gateway is Busy (the cycle measures both)")
            devices.seat_part_of(configured)
        return seat_configured_part

    def _crash_task(self) -> str:
        robot = self.cell.robot
        side = None if robot is None else robot.side
        if side is None or side.supervisor._heartbeat_task is None:
            raise FaultError("task-crash needs a running robot side")
        side.supervisor._heartbeat_task.cancel()
        return "the Automation Interface heartbeat task was killed"

    async def _double_pulse(self) -> str:
        """Two request pulses in four consecutive writes from a second Modbus client (a PLC bug)."""
        from gateway.plc.register_map import entry
        from runtime.modbus_client import CellModbusTcpClient

        plc = self.cell.config.plc
        client = CellModbusTcpClient(plc.host, port=plc.port, timeout=2, retries=0)
        address = entry("PlcActionRequest").address
        try:
            if not await client.connect():
                raise FaultError(f"plc-double-pulse: cannot reach the gateway's Modbus server at {plc.host}:{plc.port}")
            before = int(self.cell.image.get("RefusalCount"))
            for value in (True, False, True, False):
                rr = await client.write_coil(address, value, device_id=plc.unit_id)
                if rr.isError():
                    raise FaultError(f"plc-double-pulse: the gateway refused the write ({rr})")
            refused = (int(self.cell.image.get("RefusalCount")) - before) & 0xFFFF
        finally:
            with contextlib.suppress(Exception):
                client.close()
        return (f"PlcActionRequest pulsed twice with PlcAction {int(self.cell.image.get('PlcAction'))}; "
                f"{refused} request(s) refused (LastRefusal {int(self.cell.image.get('LastRefusal'))})")
