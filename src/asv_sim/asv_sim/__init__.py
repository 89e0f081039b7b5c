"""Simulated ASV: scenario files, 3-DOF vessel and world truth, MAVLink 2 autopilot (ArduPilot Rover boat style) and the ROS-side MAVLink bridge."""
