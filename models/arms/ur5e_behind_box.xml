<!--
  A UR5e-like 6-DoF arm, written for iiwa_mj from Universal Robots' published
  figures: the UR5e DH table (d1 0.1625, a2 -0.425, a3 -0.3922, d4 0.1333,
  d5 0.0997, d6 0.0996; alpha pi/2 0 0 pi/2 -pi/2 0), link masses and centres of
  mass, joint ranges (+-2 pi, elbow +-pi) and rated torques (150 N m base,
  shoulder, elbow; 28 N m wrists). Primitive geometry only, laid on the DH lines
  (the real arm's shoulder/elbow offsets along the joint axes, which cancel in
  the DH table, are left out). Units: m, rad, kg. Every joint turns about its
  body's local +z. Control site: tool0, the DH flange frame.

  This scene puts a free box (a body with a free joint) before the arm, so the
  arm's qpos addresses are 7..12 and its dof addresses 6..11.
-->
<mujoco model="ur5e_behind_box">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <!-- Frames the arm in its home pose (MuJoCo's own estimate is taken at qpos 0,
       where the UR lies stretched out at shoulder height). -->
  <statistic center="0.15 0 0.35" extent="1"/>

  <default>
    <default class="ur5e">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="0.5"/>
      <position forcelimited="true"/>
      <geom type="capsule" contype="1" conaffinity="0" group="2" rgba="0.55 0.65 0.75 1"/>
      <site group="3"/>
      <default class="ur5e_wrist">
        <joint armature="0.02" damping="0.1"/>
      </default>
      <default class="ur5e_dark">
        <geom rgba="0.2 0.2 0.22 1"/>
      </default>
    </default>
  </default>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>

  <asset>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.82 0.82 0.8"
             rgb2="0.72 0.72 0.7" markrgb="0.6 0.6 0.6" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0.5 -0.8 2.5" dir="-0.2 0.3 -1" directional="true"/>
    <light pos="-1 1 2" dir="0.4 -0.4 -1" diffuse="0.3 0.3 0.3"/>
    <!-- The floor (contype 0, conaffinity 1) collides with the links (contype 1,
         conaffinity 0), which never collide with each other. -->
    <geom name="floor" size="6 6 1" type="plane" material="groundplane" contype="0" conaffinity="1"/>
    <!-- A free-floating box declared before the arm, so the arm's joints are not
         first in qpos: its free joint takes qpos 0..6 and dofs 0..5. It collides with
         the floor only. -->
    <body name="box" pos="0.8 0 0.05">
      <freejoint name="box"/>
      <geom name="box" type="box" size="0.05 0.05 0.05" mass="1" contype="1" conaffinity="0"
            rgba="0.3 0.5 0.8 1"/>
    </body>
    <!-- UR5e-like arm. The world frame is the DH base frame; body i is DH frame i-1
         turned by q_i about its z (standard DH: T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)),
         so each body's pos/quat is the fixed part Tz(d) Tx(a) Rx(alpha) of the row before.
         Inertials: published UR5e masses and centres of mass (given in DH frame i,
         moved here into body i); diagonal inertias are cylinder estimates. -->
    <body name="base" childclass="ur5e">
      <inertial pos="0 0 0.04" mass="2" diaginertia="0.004 0.004 0.006"/>
      <geom name="base" class="ur5e_dark" type="cylinder" size="0.075 0.043" pos="0 0 0.043"/>
      <body name="shoulder_link">
        <inertial pos="0 -0.00193 0.13689" mass="3.761" diaginertia="0.0104 0.0104 0.0068"/>
        <joint name="shoulder_pan" range="-6.283185307179586 6.283185307179586"/>
        <geom name="shoulder_link" size="0.06" fromto="0 0 0.1 0 0 0.1625"/>
        <body name="upper_arm_link" pos="0 0 0.1625" quat="1 1 0 0">
          <inertial pos="-0.2125 0 0.11336" mass="8.058" diaginertia="0.0145 0.1285 0.1285"/>
          <joint name="shoulder_lift" range="-6.283185307179586 6.283185307179586"/>
          <geom name="shoulder_housing" class="ur5e_dark" type="cylinder" size="0.06" fromto="0 0 -0.06 0 0 0.18"/>
          <geom name="upper_arm_link" size="0.054" fromto="0 0 0.12 -0.425 0 0.12"/>
          <body name="forearm_link" pos="-0.425 0 0">
            <inertial pos="-0.2422 0 0.0265" mass="2.846" diaginertia="0.0029 0.0379 0.0379"/>
            <joint name="elbow" range="-3.141592653589793 3.141592653589793"/>
            <geom name="elbow_housing" class="ur5e_dark" type="cylinder" size="0.05" fromto="0 0 -0.04 0 0 0.17"/>
            <geom name="forearm_link" size="0.04" fromto="0 0 0 -0.3922 0 0"/>
            <body name="wrist_1_link" pos="-0.3922 0 0">
              <inertial pos="0 -0.01634 0.1315" mass="1.37" diaginertia="0.00234 0.00234 0.00139"/>
              <joint name="wrist_1" class="ur5e_wrist" range="-6.283185307179586 6.283185307179586"/>
              <geom name="wrist_1_link" size="0.04" fromto="0 0 -0.03 0 0 0.1333"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="1 1 0 0">
                <inertial pos="0 0.01634 0.0979" mass="1.3" diaginertia="0.00222 0.00222 0.00132"/>
                <joint name="wrist_2" class="ur5e_wrist" range="-6.283185307179586 6.283185307179586"/>
                <geom name="wrist_2_link" class="ur5e_dark" size="0.04" fromto="0 0 -0.03 0 0 0.0997"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="1 -1 0 0">
                  <inertial pos="0 0 0.09844" mass="0.365" diaginertia="0.000195 0.000195 0.000292"/>
                  <joint name="wrist_3" class="ur5e_wrist" range="-6.283185307179586 6.283185307179586"/>
                  <geom name="wrist_3_link" type="cylinder" size="0.04" fromto="0 0 0.04 0 0 0.0996"/>
                  <!-- A thin tool rod, 0.1 m along the flange z (the profile's tip), visual only. -->
                  <geom name="tool" size="0.006" fromto="0 0 0.0996 0 0 0.1996"
                        contype="0" conaffinity="0" rgba="0.15 0.15 0.15 1"/>
                  <!-- The flange: the DH flange frame (z out of the flange). -->
                  <site name="tool0" pos="0 0 0.0996" size="0.005"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="shoulder_pan" class="ur5e" joint="shoulder_pan" kp="2000" kv="200" ctrlrange="-6.283185307179586 6.283185307179586" forcerange="-150 150"/>
    <position name="shoulder_lift" class="ur5e" joint="shoulder_lift" kp="2000" kv="200" ctrlrange="-6.283185307179586 6.283185307179586" forcerange="-150 150"/>
    <position name="elbow" class="ur5e" joint="elbow" kp="2000" kv="200" ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-150 150"/>
    <position name="wrist_1" class="ur5e" joint="wrist_1" kp="500" kv="50" ctrlrange="-6.283185307179586 6.283185307179586" forcerange="-28 28"/>
    <position name="wrist_2" class="ur5e" joint="wrist_2" kp="500" kv="50" ctrlrange="-6.283185307179586 6.283185307179586" forcerange="-28 28"/>
    <position name="wrist_3" class="ur5e" joint="wrist_3" kp="500" kv="50" ctrlrange="-6.283185307179586 6.283185307179586" forcerange="-28 28"/>
  </actuator>

  <keyframe>
    <!-- The profile's q0. -->
    <key name="home" qpos="0.8 0 0.05 1 0 0 0  0 -1.57 1.57 -1.57 -1.57 0" ctrl="0 -1.57 1.57 -1.57 -1.57 0"/>
  </keyframe>
</mujoco>
