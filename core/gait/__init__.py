"""Gait kinematics and dynamics: inverse kinematics, filters, inverse dynamics, offline tools."""
