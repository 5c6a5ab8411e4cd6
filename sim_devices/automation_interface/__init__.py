"""Simulated Leica Automation Interface: the digital lines between tracker, robot and gateway.

`AutomationInterface` holds the line logic; `ModbusIOModule` and `SimCanopenIONode` expose its
I/O image on the wire (Modbus TCP server, CANopen CiA 401 node); the in-process image methods
serve the gateway's virtual backend.
"""

from sim_devices.automation_interface.interface import AutomationInterface

__all__ = ["AutomationInterface"]
