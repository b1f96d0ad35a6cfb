<!-- Viewing scene for the Robotiq 3F alone, with the project's physics options
     (twin/sim/physics.py): timestep 0.002 s, implicitfast, elliptic cones, impratio 10.
     The gripper hangs from a fixed mount 0.4 m above the floor, fingers pointing down; its
     names carry the prefix "robotiq_3f/" as they do when PyMJCF attaches it. -->
<mujoco model="robotiq_3f_scene">
  <compiler angle="radian"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <asset>
    <model name="robotiq_3f" file="robotiq_3f.xml"/>
  </asset>
  <visual>
    <global azimuth="120" elevation="-20"/>
  </visual>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0.5 0.5 0.01" rgba="0.8 0.8 0.8 1"/>
    <body name="mount" pos="0 0 0.4" euler="3.14159265 0 0">
      <attach model="robotiq_3f" prefix="robotiq_3f/"/>
    </body>
  </worldbody>
</mujoco>
