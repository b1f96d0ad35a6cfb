"""Drivers of the real cell, each behind the twin's action interface or camera conventions.

    ur_arm.py             `URArm`: the UR5e over ur_rtde (control + receive), `twin.robot.interface.Arm`
    probe.py              bounded reachability checks of a UR controller before ur_rtde connects
    envelope.py           the safety envelope every arm command is checked against before it is sent
    planner.py            `TwinPlanner`: the arm plans with the twin's own planner and model
    robotiq3f.py          `Robotiq3F`: the 3-Finger gripper over Modbus TCP, `twin.robot.interface.Gripper`
    robotiq_registers.py  the 3F's register codec (request/status bytes <-> Modbus registers, no I/O)
    realsense.py          depth (and colour) from an Intel RealSense, in the twin's camera conventions
    calibration.py        the camera-to-base calibration file

Drivers never import the emulators (`hardware.emulate`): the emulators serve the same protocols
so that these drivers run unchanged against them in the tests.
"""
