"""Simulated CANopen drives for tests and the virtual-bus backend: what canopen's LocalNode
lacks (SYNC-triggered TPDOs, RPDOs written into the object dictionary, the CiA 402 state
machine, faults with EMCY), with motion supplied by the caller (plant_sim)."""
