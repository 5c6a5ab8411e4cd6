"""Simulated KUKA KR 8 R1620 running the handshake-and-probe program of plc_programs/kuka."""

from protocol.robot_messages import RobotReport, RobotTarget
from sim_devices.robot.robot import SimRobot

__all__ = ["RobotReport", "RobotTarget", "SimRobot"]
