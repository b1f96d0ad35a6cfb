"""The robot: the sim/real action interface, UR5e kinematics and timing, and the twin's arm and
gripper that implement the interface on a `twin.sim.scene.Scene`.

    interface.py      `Arm` and `Gripper` protocols, UR conventions and limits, motion results
    ur_kinematics.py  UR5e forward kinematics (UR's DH parameters), Jacobian, joint limits
    profiles.py       trapezoidal moveJ / moveL timing
    servo.py          latency + first-order servo model between command and joints
    ik.py             differential IK with mink: reach poses, plan straight lines
    sim_arm.py        `SimArm`: the twin's UR5e behind `Arm`
    sim_gripper.py    `SimGripper`: the twin's Robotiq 3F behind `Gripper` (0-255 requests)
    contact.py        the external force on the tool, from MuJoCo contacts
    guarded.py        guarded straight-line motion (UR's moveUntilContact)
    pinch_model.py    the space the 3F's pinch occupies, read off its MJCF
"""
