"""Optional Modbus RTU slave on a serial line (pyserial), serving the same map and handshake."""

from __future__ import annotations

from dataclasses import dataclass

from pymodbus.framer import FramerType
from pymodbus.server import ModbusSerialServer

from gateway.plc.modbus_server import ModbusFrontEnd
from runtime.errors import TransportError


@dataclass(frozen=True)
class SerialSettings:
    """Serial line parameters of the RTU slave."""

    port: str
    baudrate: int = 19200
    parity: str = "E"  # Modbus RTU default: 8E1
    stopbits: int = 1
    bytesize: int = 8


class PlcRtuSlave:
    """Modbus RTU slave over a serial port, sharing the TCP server's front end (same image)."""

    def __init__(self, front_end: ModbusFrontEnd, settings: SerialSettings) -> None:
        self.front_end = front_end
        self.settings = settings
        self._server: ModbusSerialServer | None = None

    async def start(self) -> None:
        """Open the serial port and serve; raises TransportError when it cannot be opened."""
        s = self.settings
        self._server = ModbusSerialServer(
            self.front_end.sim_devices(), framer=FramerType.RTU, port=s.port, baudrate=s.baudrate,
            parity=s.parity, stopbits=s.stopbits, bytesize=s.bytesize, trace_pdu=self.front_end.trace_pdu,
        )
        try:
            await self._server.serve_forever(background=True)
        except (RuntimeError, OSError) as exc:
            self._server = None
            raise TransportError(f"cannot open the RTU serial port {s.port} ({exc}); check plc.rtu.port") from exc
        self.front_end.events.record("modbus_rtu_listening", f"Modbus RTU on {s.port}", port=s.port)

    async def stop(self) -> None:
        """Close the serial port."""
        if self._server is not None:
            await self._server.shutdown()
            self._server = None
