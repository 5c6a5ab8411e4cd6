"""The small runtime shared by the gateway and the simulated devices.

The cell clock, state tables, frame transports, Zenoh sessions and the error hierarchy. It
imports only `protocol/` and third-party libraries, never `gateway/` or `sim_devices/`, so the
simulated twins and the gateway meet here and on the wire, nowhere else.
"""
