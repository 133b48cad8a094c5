"""CAN drivers (CiA 402) for the SmartMotors and leg actuators (later issue)."""
