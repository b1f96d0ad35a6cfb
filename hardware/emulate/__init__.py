"""Protocol emulators that serve the twin as hardware (Modbus gripper, UR controller)."""
