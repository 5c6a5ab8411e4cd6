"""Simulated line PLC: a Modbus TCP client running the PlcAction handshake from the PLC side."""

from sim_devices.line_plc.plc import CycleOutcome, HandshakeTimeout, SimLinePlc

__all__ = ["CycleOutcome", "HandshakeTimeout", "SimLinePlc"]
