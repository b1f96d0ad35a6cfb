"""Protocol emulators that serve the twin as hardware, so the real drivers run unchanged in tests.

    tcp_service.py        the accept loop every plain-TCP server shares
    modes.py              the controller's robot / safety / runtime mode enums (UR's numbering)
    dashboard.py          the dashboard server (TCP 29999)
    rtde_server.py        the RTDE server (TCP 30004), protocol versions 1 and 2
    script_server.py      the script port (TCP 30003) and ur_rtde's uploaded control script
    ur_controller.py      `URControllerEmulator`: robot state, registers, the three servers
    kinematic_arm.py      a kinematic UR5e advancing in real time (the controller's default arm)
    kinematic_gripper.py  the 3F's externally visible behaviour, kinematic
    modbus_gripper.py     a Modbus TCP server that plays the 3F over any gripper backend
    child_process.py      run a server in a spawned child process, drive it over a pipe
    twin_backend.py       the twin behind the emulated controller: real-time pacing, arm backend
    twin_server.py        `TwinServer`: one process serving a seeded twin over the real protocols
    twin_state.py         the twin's world state over a local socket (what ``--camera twin`` sees)
"""
