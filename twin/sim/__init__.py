"""The simulated world: the MJCF model, the scene at run time, and the seeded scenarios.

    assets.py        where the MJCF assets live, loading with actionable errors
    compose.py       PyMJCF composition: work cell + UR5e + Robotiq 3F + objects
    physics.py       timestep, solver and sleep settings measured on this machine
    scene.py         `Scene`: a compiled model with named objects, stepping, snapshots, settling
    scenarios.py     the paper's four cuboid arrangements (seeded) and the registry of all of them
    hw_scenarios.py  the paper's hardware-validation settings (seeded)
    ycb.py           YCB objects: loading, convex decomposition, mass, the ``ycb`` pile
"""
