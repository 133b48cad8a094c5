"""Equations of the rig (paper §2): kinematics, constraints, mass matrix, motor.

Shared by the plant simulation and the controllers (each with its own parameters).
"""
