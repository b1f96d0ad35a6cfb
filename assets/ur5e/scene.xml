<!--
  Viewing scene for the UR5e alone: the project's physics options (twin/sim/physics.py), a floor at
  the table-top height z = 0, lights, and the arm included unchanged. World frame = UR base.
-->
<mujoco model="ur5e_scene">
  <include file="ur5e.xml"/>

  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"
          gravity="0 0 -9.81"/>

  <statistic center="0.2 0.1 0.4" extent="1.0"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="140" elevation="-25"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.27 0.30" rgb2="0.20 0.22 0.25"
             width="256" height="256" mark="edge" markrgb="0.4 0.4 0.4"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.3 -0.5 2.0" dir="0 0.2 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor"/>
  </worldbody>
</mujoco>
