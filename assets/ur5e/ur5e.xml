<!--
  UR5e arm, authored for this project from Universal Robots' published numbers (see README.md).

  Frames: the model root is UR's controller `base` frame (= DH frame 0 = MuJoCo world of the
  twin). Body `<link>_link` i carries joint i about its own z axis; its frame is DH frame i-1
  turned by q_i about z, so body i+1 sits at (a_i, 0, d_i) with quat = Rx(alpha_i) inside body i
  (standard DH, a/d/alpha from UR's DH article). Site `flange` is UR's tool0 (DH frame 6).
  Inertials: link masses, centres of mass and inertia tensors from UR / the UR ROS 2
  description, rotated from the DH link frames into the body frames.

  Geom groups: 2 = visual (no contacts), 3 = collision (contype 2, conaffinity 1: the arm hits
  everything with the default contype 1 but never itself; self-collision is left to planning).
  Units: m, kg, rad, N·m.
-->
<mujoco model="ur5e">
  <compiler angle="radian"/>
  <!-- The stiff servos below need the implicit treatment of actuator damping (kv dt / I > 2 on
       the wrists would make Euler unstable). The project uses implicitfast everywhere; a parent
       that chooses another integrator gets PyMJCF's "conflicting values" error on attach. -->
  <option integrator="implicitfast"/>

  <default>
    <default class="ur5e">
      <joint axis="0 0 1" armature="0.1" damping="0" actuatorgravcomp="true"
             range="-6.28318531 6.28318531" actuatorfrclimited="true"/>
      <position inheritrange="1" forcelimited="true"/>
      <site group="4" rgba="1 0.2 0.2 1" size="0.005"/>
      <default class="size3">
        <joint actuatorfrcrange="-150 150"/>
        <position kp="50000" kv="2500" forcerange="-150 150"/>
        <default class="size3_limited">
          <joint range="-3.14159265 3.14159265"/>
        </default>
      </default>
      <default class="size1">
        <joint actuatorfrcrange="-28 28"/>
        <position kp="5000" kv="200" forcerange="-28 28"/>
      </default>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" material="ur_grey"/>
      </default>
      <default class="collision">
        <geom group="3" contype="2" conaffinity="1" rgba="0.9 0.5 0.1 0.25"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="ur_grey" rgba="0.78 0.78 0.80 1"/>
    <material name="ur_blue" rgba="0.19 0.53 0.80 1"/>
    <material name="ur_black" rgba="0.12 0.12 0.13 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="ur5e">
      <inertial pos="0 0 0.03" mass="4.0" diaginertia="0.0061 0.0061 0.0072"/>
      <geom name="base_visual" class="visual" type="cylinder" size="0.075 0.045" pos="0 0 0.045"
            material="ur_black"/>
      <geom name="base_collision" class="collision" type="cylinder" size="0.075 0.045"
            pos="0 0 0.045"/>

      <body name="shoulder_link" gravcomp="1">
        <inertial pos="0 -0.00193 0.13689" mass="3.761"
                  fullinertia="0.0070021 0.00657286 0.00648091 1.053e-05 7.3e-07 -0.00049994"/>
        <joint name="shoulder_pan_joint" class="size3"/>
        <geom name="shoulder_pan_visual" class="visual" type="cylinder" size="0.06 0.04"
              pos="0 0 0.13" material="ur_blue"/>
        <geom name="shoulder_lift_housing_visual" class="visual" type="cylinder" size="0.06 0.07"
              pos="0 -0.03 0.1625" quat="0.70710678 0.70710678 0 0"/>
        <geom name="shoulder_collision" class="collision" type="capsule" size="0.065"
              fromto="0 0 0.10 0 0 0.1625"/>
        <geom name="shoulder_lift_housing_collision" class="collision" type="cylinder"
              size="0.065 0.07" pos="0 -0.03 0.1625" quat="0.70710678 0.70710678 0 0"/>

        <body name="upper_arm_link" pos="0 0 0.1625" quat="0.70710678 0.70710678 0 0"
              gravcomp="1">
          <inertial pos="-0.2125 0 0.11336" mass="8.058"
                    fullinertia="0.01505885 0.33388086 0.33247207 -5.4e-05 5.63e-06 -1.81e-06"/>
          <joint name="shoulder_lift_joint" class="size3"/>
          <geom name="upper_arm_root_visual" class="visual" type="cylinder" size="0.06 0.05"
                pos="0 0 0.138" material="ur_blue"/>
          <geom name="upper_arm_tube_visual" class="visual" type="capsule" size="0.054"
                fromto="-0.06 0 0.138 -0.365 0 0.138"/>
          <geom name="upper_arm_elbow_visual" class="visual" type="cylinder" size="0.06 0.055"
                pos="-0.425 0 0.135" material="ur_blue"/>
          <geom name="upper_arm_collision" class="collision" type="capsule" size="0.065"
                fromto="0 0 0.138 -0.425 0 0.138"/>
          <geom name="upper_arm_elbow_collision" class="collision" type="cylinder"
                size="0.065 0.055" pos="-0.425 0 0.135"/>

          <body name="forearm_link" pos="-0.425 0 0" gravcomp="1">
            <inertial pos="-0.2422 0 0.0265" mass="2.846"
                      fullinertia="0.00399632 0.07879254 0.0784851 -1.365e-05 0.00137272 -6.6e-06"/>
            <joint name="elbow_joint" class="size3_limited"/>
            <geom name="forearm_elbow_visual" class="visual" type="cylinder" size="0.05 0.05"
                  pos="0 0 0.03"/>
            <geom name="forearm_tube_visual" class="visual" type="capsule" size="0.04"
                  fromto="-0.05 0 0.01 -0.35 0 0.01"/>
            <geom name="forearm_wrist_visual" class="visual" type="cylinder" size="0.045 0.05"
                  pos="-0.3922 0 0.06" material="ur_blue"/>
            <geom name="forearm_collision" class="collision" type="capsule" size="0.05"
                  fromto="0 0 0.01 -0.3922 0 0.01"/>
            <geom name="forearm_wrist_collision" class="collision" type="cylinder"
                  size="0.05 0.05" pos="-0.3922 0 0.06"/>

            <body name="wrist_1_link" pos="-0.3922 0 0" gravcomp="1">
              <inertial pos="0 -0.01634 0.1315" mass="1.37"
                        fullinertia="0.00165491 0.00126279 0.00135962 4.38e-06 -2.82e-06 -0.00010157"/>
              <joint name="wrist_1_joint" class="size1"/>
              <geom name="wrist_1_visual" class="visual" type="cylinder" size="0.045 0.03"
                    pos="0 0 0.1333" quat="0.70710678 0.70710678 0 0" material="ur_blue"/>
              <geom name="wrist_1_collision" class="collision" type="cylinder" size="0.05 0.035"
                    pos="0 0 0.1333" quat="0.70710678 0.70710678 0 0"/>

              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.70710678 0.70710678 0 0"
                    gravcomp="1">
                <inertial pos="0 0.01634 0.0979" mass="1.3"
                          fullinertia="0.00135617 0.00096614 0.00127827 4.44e-06 2.74e-06 5.048e-05"/>
                <joint name="wrist_2_joint" class="size1"/>
                <geom name="wrist_2_visual" class="visual" type="cylinder" size="0.045 0.04"
                      pos="0 0 0.075"/>
                <geom name="wrist_2_collision" class="collision" type="cylinder" size="0.05 0.04"
                      pos="0 0 0.075"/>

                <body name="wrist_3_link" pos="0 0 0.0997" quat="0.70710678 -0.70710678 0 0"
                      gravcomp="1">
                  <inertial pos="0 0 0.098441" mass="0.365"
                            fullinertia="0.00018694 0.00018908 0.00025756 6e-08 -1.7e-07 -9.2e-07"/>
                  <joint name="wrist_3_joint" class="size1"/>
                  <geom name="wrist_3_visual" class="visual" type="cylinder" size="0.045 0.03"
                        pos="0 0 0.065" material="ur_blue"/>
                  <geom name="flange_visual" class="visual" type="cylinder" size="0.0315 0.0045"
                        pos="0 0 0.0951" material="ur_black"/>
                  <geom name="wrist_3_collision" class="collision" type="cylinder"
                        size="0.047 0.0348" pos="0 0 0.0648"/>
                  <site name="flange" pos="0 0 0.0996"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="shoulder_pan_joint" class="size3" joint="shoulder_pan_joint"/>
    <position name="shoulder_lift_joint" class="size3" joint="shoulder_lift_joint"/>
    <position name="elbow_joint" class="size3" joint="elbow_joint"/>
    <position name="wrist_1_joint" class="size1" joint="wrist_1_joint"/>
    <position name="wrist_2_joint" class="size1" joint="wrist_2_joint"/>
    <position name="wrist_3_joint" class="size1" joint="wrist_3_joint"/>
  </actuator>

  <keyframe>
    <!-- Flange at (0.20, 0.35, 0.45) m pointing straight down, rotvec (pi, 0, 0); elbow up. -->
    <key name="home"
         qpos="-2.426963 -1.834494 1.893705 -1.630007 -1.570796 -0.856167"
         ctrl="-2.426963 -1.834494 1.893705 -1.630007 -1.570796 -0.856167"/>
  </keyframe>
</mujoco>
