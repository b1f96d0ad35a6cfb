<!--
  Robotiq 3-Finger Adaptive Gripper, authored for the ClutterNav twin from published geometry
  (see README.md for the source of every number and for the simplifications).

  Root frame = the mount on the UR5e flange (tool0): z out of the flange (approach), x the pinch
  closing direction (finger A on +x, fingers B and C on -x), y = z cross x.
  Bodies are written in the OPEN PINCH pose; every joint's `ref` is its value in that pose, so a
  model with the joints removed is the open pinch gripper.

  Actuation (simplified under-actuation):
    close   : one position servo on the tendon `closure` = mean of the three finger_x_joint_1,
              ctrl 0..255 = Robotiq position request, mapped linearly to joint_1 in
              [0.0495, 0.6431] rad (the pinch stroke: pad gap 125 mm .. about 2 mm).
    scissor : position servo on the mean of scissor_b / scissor_c, ctrl in rad
              (basic 0, pinch 0.16, wide -0.178).
  Every body has gravcomp="1": the UR controller compensates the configured payload.
  Equality constraints make joint_2 = 0.05 + 0.25 (joint_1 - 0.0495) and keep the distal
  phalanx (and its pad) parallel to the approach axis; fingers B and C follow A rigidly and
  scissor_c follows scissor_b.
-->
<mujoco model="robotiq_3f">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="robotiq_3f">
      <geom type="box" contype="1" conaffinity="1"/>
      <default class="link">
        <geom rgba="0.2 0.2 0.2 1" friction="0.6 0.005 0.0001" group="2"/>
      </default>
      <default class="housing">
        <geom rgba="0.35 0.35 0.38 1" friction="0.6 0.005 0.0001" group="2"/>
      </default>
      <default class="pad">
        <geom size="0.003 0.014 0.016" mass="0.01" condim="4" friction="1.0 0.01 0.0002"
              solref="0.004 1" solimp="0.95 0.99 0.001" priority="1" rgba="0.75 0.3 0.1 1" group="2"/>
      </default>
      <default class="joint_1">
        <joint type="hinge" axis="0 1 0" range="0.0495 1.2218" ref="0.0495" armature="0.01" damping="0.2"/>
      </default>
      <default class="joint_2">
        <joint type="hinge" axis="0 1 0" range="0 1.5708" ref="0.05" armature="0.002" damping="0.05"/>
      </default>
      <default class="joint_3">
        <joint type="hinge" axis="0 1 0" range="-1.2217 -0.0523" ref="-0.06" armature="0.002" damping="0.05"/>
      </default>
      <default class="scissor">
        <joint type="hinge" range="-0.178 0.192" ref="0.16" armature="0.005" damping="0.5"/>
      </default>
      <site group="4" rgba="1 0 0 0.5" size="0.004"/>
    </default>
  </default>

  <worldbody>
    <body name="palm" childclass="robotiq_3f" gravcomp="1">
      <inertial pos="0 0 0.045" mass="1.3" diaginertia="0.0023 0.00203 0.00339"/>
      <geom name="coupling" class="housing" type="cylinder" size="0.0375 0.006" pos="0 0 0.006"/>
      <geom name="palm" class="housing" size="0.065 0.06 0.033" pos="0 0 0.045"/>
      <site name="mount" pos="0 0 0"/>
      <site name="tcp" pos="0 0 0.2185"/>
      <body name="finger_a_base" pos="0.0455 0 0.0814" euler="0 0 3.14159265" gravcomp="1">
        <geom name="finger_a_knuckle" class="link" size="0.012 0.014 0.01" pos="0 0 0.01" mass="0.08"/>
        <body name="finger_a_proximal" pos="0 0 0.020" euler="0 -0.34922 0" gravcomp="1">
          <joint name="finger_a_joint_1" class="joint_1"/>
          <geom name="finger_a_proximal" class="link" size="0.009 0.013 0.0285" pos="0 0 0.0285" mass="0.10"/>
          <body name="finger_a_medial" pos="0 0 0.057" euler="0 0.05 0" gravcomp="1">
            <joint name="finger_a_joint_2" class="joint_2"/>
            <geom name="finger_a_medial" class="link" size="0.008 0.013 0.0195" pos="0 0 0.0195" mass="0.06"/>
            <body name="finger_a_distal" pos="0 0 0.039" euler="0 0.29922 0" gravcomp="1">
              <joint name="finger_a_joint_3" class="joint_3"/>
              <geom name="finger_a_distal" class="link" size="0.008 0.013 0.02" pos="0 0 0.02" mass="0.04"/>
              <geom name="pad_a" class="pad" pos="0.011 0 0.022" euler="0 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="finger_b_base" pos="-0.0455 0.036 0.0814" euler="0 0 -0.16" gravcomp="1">
        <joint name="scissor_b" class="scissor" axis="0 0 -1"/>
        <geom name="finger_b_knuckle" class="link" size="0.012 0.014 0.01" pos="0 0 0.01" mass="0.08"/>
        <body name="finger_b_proximal" pos="0 0 0.020" euler="0 -0.34922 0" gravcomp="1">
          <joint name="finger_b_joint_1" class="joint_1"/>
          <geom name="finger_b_proximal" class="link" size="0.009 0.013 0.0285" pos="0 0 0.0285" mass="0.10"/>
          <body name="finger_b_medial" pos="0 0 0.057" euler="0 0.05 0" gravcomp="1">
            <joint name="finger_b_joint_2" class="joint_2"/>
            <geom name="finger_b_medial" class="link" size="0.008 0.013 0.0195" pos="0 0 0.0195" mass="0.06"/>
            <body name="finger_b_distal" pos="0 0 0.039" euler="0 0.29922 0" gravcomp="1">
              <joint name="finger_b_joint_3" class="joint_3"/>
              <geom name="finger_b_distal" class="link" size="0.008 0.013 0.02" pos="0 0 0.02" mass="0.04"/>
              <geom name="pad_b" class="pad" pos="0.011 0 0.022" euler="0 0 0.16"/>
            </body>
          </body>
        </body>
      </body>
      <body name="finger_c_base" pos="-0.0455 -0.036 0.0814" euler="0 0 0.16" gravcomp="1">
        <joint name="scissor_c" class="scissor" axis="0 0 1"/>
        <geom name="finger_c_knuckle" class="link" size="0.012 0.014 0.01" pos="0 0 0.01" mass="0.08"/>
        <body name="finger_c_proximal" pos="0 0 0.020" euler="0 -0.34922 0" gravcomp="1">
          <joint name="finger_c_joint_1" class="joint_1"/>
          <geom name="finger_c_proximal" class="link" size="0.009 0.013 0.0285" pos="0 0 0.0285" mass="0.10"/>
          <body name="finger_c_medial" pos="0 0 0.057" euler="0 0.05 0" gravcomp="1">
            <joint name="finger_c_joint_2" class="joint_2"/>
            <geom name="finger_c_medial" class="link" size="0.008 0.013 0.0195" pos="0 0 0.0195" mass="0.06"/>
            <body name="finger_c_distal" pos="0 0 0.039" euler="0 0.29922 0" gravcomp="1">
              <joint name="finger_c_joint_3" class="joint_3"/>
              <geom name="finger_c_distal" class="link" size="0.008 0.013 0.02" pos="0 0 0.02" mass="0.04"/>
              <geom name="pad_c" class="pad" pos="0.011 0 0.022" euler="0 0 -0.16"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="palm" body2="finger_a_proximal"/>
    <exclude body1="palm" body2="finger_b_proximal"/>
    <exclude body1="palm" body2="finger_c_proximal"/>
    <exclude body1="finger_a_base" body2="finger_a_proximal"/>
    <exclude body1="finger_b_base" body2="finger_b_proximal"/>
    <exclude body1="finger_c_base" body2="finger_c_proximal"/>
  </contact>

  <tendon>
    <fixed name="closure">
      <joint joint="finger_a_joint_1" coef="0.3333333333"/>
      <joint joint="finger_b_joint_1" coef="0.3333333333"/>
      <joint joint="finger_c_joint_1" coef="0.3333333333"/>
    </fixed>
    <fixed name="scissor_mean">
      <joint joint="scissor_b" coef="0.5"/>
      <joint joint="scissor_c" coef="0.5"/>
    </fixed>
  </tendon>

  <equality>
    <joint name="finger_a_couple_2" joint1="finger_a_joint_2" joint2="finger_a_joint_1" polycoef="0 0.25 0 0 0"/>
    <joint name="finger_a_couple_3" joint1="finger_a_joint_3" joint2="finger_a_joint_1" polycoef="0 -1.25 0 0 0"/>
    <joint name="finger_b_couple_2" joint1="finger_b_joint_2" joint2="finger_b_joint_1" polycoef="0 0.25 0 0 0"/>
    <joint name="finger_b_couple_3" joint1="finger_b_joint_3" joint2="finger_b_joint_1" polycoef="0 -1.25 0 0 0"/>
    <joint name="finger_c_couple_2" joint1="finger_c_joint_2" joint2="finger_c_joint_1" polycoef="0 0.25 0 0 0"/>
    <joint name="finger_c_couple_3" joint1="finger_c_joint_3" joint2="finger_c_joint_1" polycoef="0 -1.25 0 0 0"/>
    <joint name="finger_b_follows_a" joint1="finger_b_joint_1" joint2="finger_a_joint_1" polycoef="0 1 0 0 0"/>
    <joint name="finger_c_follows_a" joint1="finger_c_joint_1" joint2="finger_a_joint_1" polycoef="0 1 0 0 0"/>
    <joint name="scissor_c_follows_b" joint1="scissor_c" joint2="scissor_b" polycoef="0 1 0 0 0"/>
  </equality>

  <!-- close: force = kp (0.0495 + ctrl * 0.5936 / 255 - closure) - kv d(closure)/dt, with
       kp = 500 N m/rad, kv = 10 N m s/rad; the force limit (grip force) is set at run time by
       SimGripper through actuator_forcerange. -->
  <actuator>
    <general name="close" tendon="closure" ctrlrange="0 255" forcerange="-15 15"
             gainprm="1.163922 0 0" biasprm="24.75 -500 -10" biastype="affine" gaintype="fixed"/>
    <position name="scissor" tendon="scissor_mean" ctrlrange="-0.178 0.192" kp="20" kv="1"
              forcerange="-5 5"/>
  </actuator>
</mujoco>
