<!-- The work cell around the robot: table, pedestal under the arm, drop bin, overhead RGB-D
     camera and lights. World frame = UR5e base frame (the arm stands on the pedestal at the
     origin); the table top is the plane z = -0.30. Numbers and their sources: README.md. -->
<mujoco model="workcell">
  <compiler angle="radian"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.80" rgb2="0.74 0.74 0.72"
             width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="6 6" reflectance="0"/>
    <material name="table" rgba="0.62 0.50 0.38 1"/>
    <material name="metal" rgba="0.55 0.57 0.60 1"/>
    <material name="bin" rgba="0.20 0.35 0.65 1"/>
  </asset>
  <default>
    <default class="workcell">
      <geom friction="0.8 0.005 0.0001" condim="3" contype="1" conaffinity="1"/>
    </default>
  </default>
  <worldbody>
    <light name="key" pos="0.6 0.4 2.2" dir="-0.1 -0.2 -1" directional="true" diffuse="0.6 0.6 0.6"
           castshadow="false"/>
    <light name="fill" pos="-0.5 -0.6 2.0" dir="0.3 0.3 -1" directional="true" diffuse="0.3 0.3 0.3"
           castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.05" pos="0 0 -1.05" material="floor" class="workcell"/>
    <body name="table" childclass="workcell">
      <geom name="table_top" type="box" size="0.65 0.80 0.02" pos="0.35 0 -0.32" material="table"/>
      <geom name="leg_1" type="box" size="0.03 0.03 0.355" pos="-0.25 -0.75 -0.695" material="metal"/>
      <geom name="leg_2" type="box" size="0.03 0.03 0.355" pos="-0.25 0.75 -0.695" material="metal"/>
      <geom name="leg_3" type="box" size="0.03 0.03 0.355" pos="0.95 -0.75 -0.695" material="metal"/>
      <geom name="leg_4" type="box" size="0.03 0.03 0.355" pos="0.95 0.75 -0.695" material="metal"/>
      <geom name="pedestal" type="cylinder" size="0.09 0.15" pos="0 0 -0.15" material="metal"/>
    </body>
    <body name="bin" pos="0.08 -0.60 -0.30" childclass="workcell">
      <geom name="bin_floor" type="box" size="0.16 0.16 0.005" pos="0 0 0.005" material="bin"/>
      <geom name="bin_wall_px" type="box" size="0.005 0.16 0.075" pos="0.155 0 0.075" material="bin"/>
      <geom name="bin_wall_nx" type="box" size="0.005 0.16 0.075" pos="-0.155 0 0.075" material="bin"/>
      <geom name="bin_wall_py" type="box" size="0.15 0.005 0.075" pos="0 0.155 0.075" material="bin"/>
      <geom name="bin_wall_ny" type="box" size="0.15 0.005 0.075" pos="0 -0.155 0.075" material="bin"/>
      <site name="bin_drop" pos="0 0 0.15" size="0.01" rgba="0 1 0 0.3" group="4"/>
    </body>
    <!-- RealSense-D435-like depth pinhole: 640x480, vertical FOV 58 deg, looking straight down,
         image up (+y of the MuJoCo camera) = +x of the base. -->
    <camera name="overhead" pos="0.5 0 1.0" xyaxes="0 -1 0 1 0 0" fovy="58" resolution="640 480"/>
  </worldbody>
</mujoco>
