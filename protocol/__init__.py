"""Pure wire codecs and conversions of the measurement cell: bytes in, typed values out, and back.

No sockets, no clocks, no logging live here; `gateway/` and `sim_devices/` both build on it.
"""
