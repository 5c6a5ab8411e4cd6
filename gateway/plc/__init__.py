"""Line PLC link: register map, Modbus TCP/RTU server, PlcAction handshake, action registry."""
