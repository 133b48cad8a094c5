"""Simulated plant: integrates the rig model and emulates the SmartMotor firmware."""
