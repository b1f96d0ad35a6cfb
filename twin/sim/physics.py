"""Physics settings shared by every scene (measured on this machine, see ../shared/FACTS.md).

Elliptic friction cones with ``impratio`` 10 keep stacked and held boxes from creeping (slip of a
box held at 30 N: 0.15 mm/s vs 3 mm/s with pyramidal cones); ``implicitfast`` keeps the position
servos of the arm stable at a 2 ms step.
"""

from __future__ import annotations

TIMESTEP = 0.002  # s
IMPRATIO = 10.0
CONE = "elliptic"
INTEGRATOR = "implicitfast"
GRAVITY = (0.0, 0.0, -9.81)  # m/s^2
TABLE_TOP_Z = -0.30  # m, in the UR base frame (= MuJoCo world); the arm stands on a 0.30 m pedestal
PILE_CENTER = (0.50, 0.0)  # m, x/y in the base frame
OBJECT_DENSITY = 140.0  # kg/m^3, the paper's cuboids
SLEEP_TOLERANCE = 1e-2  # MuJoCo 4 sleeping: a settled pile sleeps at 1e-2 (FACTS.md)

# "At rest" for settling (the scenario contract): every object slower than these.
REST_LINEAR = 0.005  # m/s
REST_ANGULAR = 0.1  # rad/s
