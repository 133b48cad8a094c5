"""Trajectory readers, lab mapping and planning (later issue). Imports neither zenoh nor can."""
