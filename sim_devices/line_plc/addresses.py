"""Register addresses as a PLC programmer would copy them from docs/register-map.md.

The simulator meets the gateway only on the wire, so it keeps its own copy of the addresses
(like the ST code in plc_programs/); a test checks both against the gateway's register map.
"""

from __future__ import annotations

# coils
PLC_ACTION_REQUEST = 0
# discrete inputs
ROBOT_READY = 0
BUSY = 1
DONE = 2
ERROR = 3
# holding registers
PLC_ACTION = 0
GOTO_HZ = 10
GOTO_V = 12
GOTO_DISTANCE = 14
GOTO_FIND_TARGET = 16
STATIONARY_MODE = 17
TARGET_ID = 18
PLAN_NUMBER = 19
# input registers
HEARTBEAT = 0
HANDSHAKE_STATUS = 1
ERROR_ID = 2
CELL_STATUS = 3
LATCHED_ACTION = 4
REQUEST_COUNT = 5
LAST_REFUSAL = 6
REFUSAL_COUNT = 7
TRACKER_ERROR_CODE = 13
MEAS_X = 20
MEAS_Y = 22
MEAS_Z = 24
MEAS_Q0 = 26
MEAS_TRACKER_STATUS = 34
MEAS_VALID = 36
MEAS_X64 = 40

#: Holding-register arguments by name: (address, type).
ARGUMENTS: dict[str, tuple[int, str]] = {
    "GoToHz": (GOTO_HZ, "f32"),
    "GoToV": (GOTO_V, "f32"),
    "GoToDistance": (GOTO_DISTANCE, "f32"),
    "GoToFindTarget": (GOTO_FIND_TARGET, "u16"),
    "StationaryMode": (STATIONARY_MODE, "u16"),
    "TargetId": (TARGET_ID, "u16"),
    "PlanNumber": (PLAN_NUMBER, "u16"),
}
