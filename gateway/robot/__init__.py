"""The gateway's robot link: motion handshake over the Automation Interface lines, pose stream."""

from gateway.robot.link import ROBOT_LINK_TABLE, MoveResult, RobotLink, RobotLinkAborted, RobotLinkError
from gateway.robot.pose import KukaPose

__all__ = ["ROBOT_LINK_TABLE", "KukaPose", "MoveResult", "RobotLink", "RobotLinkAborted", "RobotLinkError"]
