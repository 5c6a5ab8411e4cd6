"""Simulated KUKA KR 8 R1620 running the handshake-and-probe program of plc_programs/kuka."""

from sim_devices.robot.robot import MoveReport, RobotTarget, SimRobot

__all__ = ["MoveReport", "RobotTarget", "SimRobot"]
