"""The simulated robot's end of the pose stream over Zenoh (EthernetKRL in a real cell).

    <prefix>/target  gateway -> robot  {"seq", "pose": [x,y,z,a,b,c], "approach": [dx,dy,dz] | null, "probing"}
    <prefix>/state   robot -> gateway  {"seq", "status", "pose_act_mes": [x,y,z,a,b,c], "cell_time",
                                        "touch_cell_time": float | null, "message",
                                        "pose_at_touch": [x,y,z,a,b,c] | null}

JSON, one sample per message, published with CongestionControl.BLOCK (a report must not drop).
The gateway's codec is gateway/robot/wire.py; tests check the two agree.
"""

from __future__ import annotations

import asyncio
import json
import logging
from dataclasses import asdict

import zenoh

from runtime.zenoh_pubsub import CellPublisher, CellSubscriber
from sim_devices.robot.robot import MoveReport, RobotTarget, SimRobot

log = logging.getLogger(__name__)
DEFAULT_PREFIX = "cell/robot"


def decode_target(payload: bytes) -> RobotTarget:
    """A target message -> RobotTarget (ValueError when malformed)."""
    doc = json.loads(payload)
    pose = tuple(float(v) for v in doc["pose"])
    if len(pose) != 6:
        raise ValueError("pose needs 6 numbers")
    approach = doc.get("approach")
    approach_t = None if approach is None else tuple(float(v) for v in approach)
    if approach_t is not None and len(approach_t) != 3:
        raise ValueError("approach needs 3 numbers")
    via = tuple(tuple(float(v) for v in p) for p in doc.get("via") or ())
    if any(len(p) != 6 for p in via):
        raise ValueError("every via pose needs 6 numbers")
    return RobotTarget(int(doc["seq"]), pose, approach_t, bool(doc.get("probing", False)), via)  # type: ignore[arg-type]


def encode_report(report: MoveReport) -> bytes:
    """MoveReport -> state message bytes."""
    return json.dumps(asdict(report)).encode()


class RobotStreamServer:
    """Subscribes to targets for a SimRobot and publishes its move reports."""

    def __init__(self, robot: SimRobot, session: zenoh.Session, prefix: str = DEFAULT_PREFIX) -> None:
        self.robot = robot
        self.session = session
        self.prefix = prefix
        self._loop: asyncio.AbstractEventLoop | None = None
        self._subscriber: CellSubscriber | None = None
        self._publisher: CellPublisher | None = None
        self.rejected_messages = 0

    async def start(self) -> None:
        """Declare the subscriber and the publisher."""
        self._loop = asyncio.get_running_loop()
        self._publisher = CellPublisher(self.session, f"{self.prefix}/state")
        self._subscriber = CellSubscriber(self.session, f"{self.prefix}/target", self._on_sample)
        self.robot.add_report_listener(self._publish)

    async def stop(self) -> None:
        """Undeclare."""
        if self._subscriber is not None:
            self._subscriber.close()
            self._subscriber = None
        if self._publisher is not None:
            self._publisher.close()
            self._publisher = None

    def _on_sample(self, payload: bytes) -> None:  # on the loop
        try:
            target = decode_target(payload)
        except (ValueError, KeyError, TypeError) as exc:
            self.rejected_messages += 1
            log.warning("robot stream: malformed target ignored: %s", exc)
            return
        self.robot.submit(target)

    def _publish(self, report: MoveReport) -> None:
        if self._publisher is not None:
            self._publisher.put(encode_report(report))
