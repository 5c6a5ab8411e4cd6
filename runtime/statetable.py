"""State machines described by data: one `StateTable` per machine, at the top of its module.

The table is the documentation: `mermaid()` renders it for docs/state-machines.md, and
`machine_kwargs()` feeds it to `transitions` (AsyncMachine or Machine). Every module under
`gateway/` or `sim_devices/` that defines a module-level StateTable is picked up by the docs
generator (gateway/docs_gen.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Transition:
    """One row of a state table: `trigger` moves `source` to `dest` (source may be '*')."""

    trigger: str
    source: str | list[str]
    dest: str
    conditions: str | list[str] | None = None
    unless: str | list[str] | None = None
    before: str | list[str] | None = None
    after: str | list[str] | None = None
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The keyword form `transitions` expects."""
        out: dict[str, Any] = {"trigger": self.trigger, "source": self.source, "dest": self.dest}
        for key in ("conditions", "unless", "before", "after"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


@dataclass(frozen=True)
class StateTable:
    """A machine as data: states (with optional per-state timeouts), transitions, initial state."""

    name: str
    title: str
    states: list[str | dict[str, Any]]
    transitions: list[Transition]
    initial: str
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def state_names(self) -> list[str]:
        """Names of all states, in table order."""
        return [s if isinstance(s, str) else s["name"] for s in self.states]

    def machine_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for transitions.Machine / AsyncMachine."""
        return {
            "states": [dict(s) if isinstance(s, dict) else s for s in self.states],
            "transitions": [t.as_dict() for t in self.transitions],
            "initial": self.initial,
            **self.extra,
        }

    def mermaid(self) -> str:
        """A Mermaid stateDiagram-v2 of the table."""
        lines = ["stateDiagram-v2", f"    [*] --> {self.initial}"]
        for t in self.transitions:
            sources = self.state_names if t.source == "*" else (
                [t.source] if isinstance(t.source, str) else list(t.source)
            )
            label = t.trigger
            for guard in _as_list(t.conditions):
                label += f" [{guard}]"
            for guard in _as_list(t.unless):
                label += f" [not {guard}]"
            for source in sources:
                dest = source if t.dest == "=" else t.dest
                lines.append(f"    {source} --> {dest}: {label}")
        for s in self.states:
            if isinstance(s, dict) and s.get("timeout"):
                lines.append(f"    note right of {s['name']}: timeout {s['timeout']} s -> {s.get('on_timeout')}")
        return "\n".join(lines)


def _as_list(value: str | list[str] | None) -> list[str]:
    if value is None:
        return []
    return [value] if isinstance(value, str) else list(value)
