"""Seeing a session: the rig as Foxglove frames and scene (scene.py), in the log and live."""
