"""Build the configured digital I/O backend (the composition root calls this)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gateway.io.base import DigitalIO
from runtime.clock import Clock
from runtime.errors import ConfigError

#: Backend name -> "module:Class", imported only when that backend is configured.
BACKENDS = {
    "virtual": "gateway.io.virtual:VirtualDigitalIO",
    "modbus": "gateway.io.modbus_remote:ModbusRemoteIO",
    "canopen": "gateway.io.canopen_node:CanopenIONode",
}


@dataclass(frozen=True)
class IOConfig:
    """The `[io]` section of the cell configuration."""

    backend: str = "modbus"
    host: str = "127.0.0.1"  #: modbus
    port: int = 5021  #: modbus
    device_id: int = 1  #: modbus
    channel: str = "can0"  #: canopen
    interface: str = "socketcan"  #: canopen (python-can interface; "virtual" in tests)
    node_id: int = 0x21  #: canopen

    @classmethod
    def from_dict(cls, section: dict[str, Any]) -> IOConfig:
        """Validate an `[io]` table."""
        unknown = set(section) - set(cls.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"[io] has unknown keys {sorted(unknown)}; allowed: {sorted(cls.__dataclass_fields__)}")
        config = cls(**section)
        if config.backend not in BACKENDS:
            raise ConfigError(f"[io] backend {config.backend!r} unknown; choose one of {sorted(BACKENDS)}")
        return config


def build_digital_io(config: IOConfig, clock: Clock, device: object | None = None) -> DigitalIO:
    """The DigitalIO for `config` (not started). `device` is the in-process module for `virtual`."""
    import importlib

    module_name, class_name = BACKENDS[config.backend].split(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    if config.backend == "virtual":
        return cls(clock, device)
    if config.backend == "modbus":
        return cls(clock, config.host, config.port, config.device_id)
    return cls(clock, config.node_id, config.channel, config.interface)
