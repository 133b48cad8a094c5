"""Runtime: controllers and (later) the session, bus and recorder."""
