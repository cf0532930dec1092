<!--
  A Franka-Panda-like 7-DoF arm, written for iiwa_mj from Franka's published
  figures: the modified (Craig) DH table (d1 0.333, d3 0.316, a4 0.0825,
  a5 -0.0825, d5 0.384, a7 0.088, flange d 0.107; alpha 0 -pi/2 pi/2 pi/2 -pi/2
  pi/2 pi/2), joint ranges, rated torques (87 N m joints 1-4, 12 N m joints 5-7)
  and link masses / centres of mass. Primitive geometry only. Units: m, rad, kg.
  Every joint turns about its body's local +z.

  This one carries a two-finger gripper on the flange: two slide finger joints
  (0..0.04 m) held equal by a joint equality, and ONE gripper actuator on their
  mean (tendon split), declared after joint 4's servo. Control site: tcp, between
  the fingertips, = flange * Rz(-pi/4) * Tz(0.1034).
-->
<mujoco model="panda_gripper">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <!-- Frames the arm in its home pose. -->
  <statistic center="0.1 0 0.4" extent="0.9"/>

  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="0.5"/>
      <position forcelimited="true"/>
      <geom type="capsule" contype="1" conaffinity="0" group="2" rgba="0.95 0.95 0.95 1"/>
      <site group="3"/>
      <default class="panda_wrist">
        <joint armature="0.05" damping="0.2"/>
      </default>
      <default class="panda_dark">
        <geom rgba="0.25 0.25 0.25 1"/>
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
    <!-- Panda-like arm. The world frame is the DH base frame; body i IS frame i of the
         modified (Craig) DH table, T_i = Rx(alpha_i) Tx(a_i) Rz(q_i) Tz(d_i) with the
         table's row-i values (Franka's own table), so each body's pos/quat is
         Rx(alpha_i) Tx(a_i) Tz(d_i) and its joint turns about its z. Inertials: the
         published masses and centres of mass (Franka, in DH frame i); diagonal inertias
         are cylinder estimates. -->
    <body name="link0" childclass="panda">
      <inertial pos="-0.04 0 0.05" mass="2.8" diaginertia="0.013 0.017 0.02"/>
      <geom name="link0" class="panda_dark" type="cylinder" size="0.07 0.07" pos="0 0 0.07"/>
      <body name="link1" pos="0 0 0.333">
        <inertial pos="0.0039 0.0021 -0.0936" mass="4.97" diaginertia="0.0418 0.0418 0.0089"/>
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom name="link1" size="0.06" fromto="0 0 -0.19 0 0 -0.02"/>
        <body name="link2" quat="1 -1 0 0">
          <inertial pos="-0.0031 -0.0288 0.0036" mass="0.65" diaginertia="0.0018 0.00117 0.0018"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom name="link2_housing" type="cylinder" size="0.06" fromto="0 0 -0.06 0 0 0.06"/>
          <geom name="link2" size="0.06" fromto="0 0 0 0 -0.15 0"/>
          <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
            <inertial pos="0.0275 0.0392 -0.0665" mass="3.23" diaginertia="0.0137 0.0137 0.0058"/>
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom name="link3" size="0.06" fromto="0 0 -0.166 0 0 0"/>
            <geom name="link3_elbow" size="0.055" fromto="0 0 0 0.0825 0 0"/>
            <body name="link4" pos="0.0825 0 0" quat="1 1 0 0">
              <inertial pos="-0.0532 0.1044 0.0275" mass="3.59" diaginertia="0.0152 0.0065 0.0152"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom name="link4_housing" class="panda_dark" type="cylinder" size="0.055" fromto="0 0 -0.06 0 0 0.06"/>
              <geom name="link4_elbow" size="0.055" fromto="0 0 0 -0.0825 0 0"/>
              <geom name="link4" size="0.055" fromto="-0.0825 0 0 -0.0825 0.16 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
                <inertial pos="-0.012 0.041 -0.0384" mass="1.23" diaginertia="0.0072 0.0072 0.0015"/>
                <joint name="joint5" class="panda_wrist" range="-2.8973 2.8973"/>
                <geom name="link5" size="0.05" fromto="0 0 -0.224 0 0 -0.03"/>
                <body name="link6" quat="1 1 0 0">
                  <inertial pos="0.0601 -0.0141 -0.0105" mass="1.67" diaginertia="0.0024 0.0024 0.0021"/>
                  <joint name="joint6" class="panda_wrist" range="-0.0175 3.7525"/>
                  <geom name="link6_housing" class="panda_dark" type="cylinder" size="0.05" fromto="0 0 -0.06 0 0 0.04"/>
                  <geom name="link6" size="0.045" fromto="0 0 0 0.088 0 0"/>
                  <body name="link7" pos="0.088 0 0" quat="1 1 0 0">
                    <inertial pos="0.0105 -0.0043 0.0616" mass="0.74" diaginertia="0.00099 0.00099 0.00075"/>
                    <joint name="joint7" class="panda_wrist" range="-2.8973 2.8973"/>
                    <geom name="link7" size="0.045" fromto="0 0 -0.04 0 0 0.06"/>
                    <geom name="flange_plate" class="panda_dark" type="cylinder" size="0.04" fromto="0 0 0.08 0 0 0.107"/>
                    <site name="flange" pos="0 0 0.107" size="0.005"/>
                    <!-- A Franka-Hand-like gripper, mounted on the flange turned by -pi/4
                         about its z as on the real arm (0.73 kg). The fingers slide along the
                         hand's +y and -y, 0 (closed) to 0.04 m (open) each. -->
                    <body name="hand" pos="0 0 0.107" quat="0.9238795325112867 0 0 -0.3826834323650898">
                      <inertial pos="0 0 0.03" mass="0.73" diaginertia="0.0025 0.0003 0.0025"/>
                      <geom name="hand" class="panda_dark" type="box" size="0.02 0.1 0.025" pos="0 0 0.033"/>
                      <!-- Tool centre point: between the fingertips, 0.1034 m along the
                           flange z (Franka's default end-effector frame). -->
                      <site name="tcp" pos="0 0 0.1034" size="0.005" rgba="0.1 0.3 1 1"/>
                      <body name="finger_left" pos="0 0 0.0584">
                        <inertial pos="0 0.01 0.0225" mass="0.015" diaginertia="3e-6 3e-6 1e-6"/>
                        <joint name="finger_left" type="slide" axis="0 1 0" range="0 0.04" armature="0.01" damping="1"/>
                        <geom name="finger_left" type="box" size="0.01 0.01 0.0225" pos="0 0.01 0.0225"/>
                      </body>
                      <body name="finger_right" pos="0 0 0.0584">
                        <inertial pos="0 -0.01 0.0225" mass="0.015" diaginertia="3e-6 3e-6 1e-6"/>
                        <joint name="finger_right" type="slide" axis="0 -1 0" range="0 0.04" armature="0.01" damping="1"/>
                        <geom name="finger_right" type="box" size="0.01 0.01 0.0225" pos="0 -0.01 0.0225"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="split">
      <joint joint="finger_left" coef="0.5"/>
      <joint joint="finger_right" coef="0.5"/>
    </fixed>
  </tendon>

  <equality>
    <joint name="fingers" joint1="finger_left" joint2="finger_right" polycoef="0 1 0 0 0"/>
  </equality>

  <actuator>
    <position name="joint1" class="panda" joint="joint1" kp="2000" kv="200" ctrlrange="-2.8973 2.8973" forcerange="-87 87"/>
    <position name="joint2" class="panda" joint="joint2" kp="2000" kv="200" ctrlrange="-1.7628 1.7628" forcerange="-87 87"/>
    <position name="joint3" class="panda" joint="joint3" kp="2000" kv="200" ctrlrange="-2.8973 2.8973" forcerange="-87 87"/>
    <position name="joint4" class="panda" joint="joint4" kp="2000" kv="200" ctrlrange="-3.0718 -0.0698" forcerange="-87 87"/>
    <!-- The gripper, declared among the arm's servos (actuator index != joint index):
         a position servo on the fingers' mean opening (tendon split), ctrl 0..0.04 m. -->
    <position name="gripper" class="panda" tendon="split" kp="200" kv="20" ctrlrange="0 0.04" forcerange="-70 70"/>
    <position name="joint5" class="panda" joint="joint5" kp="300" kv="30" ctrlrange="-2.8973 2.8973" forcerange="-12 12"/>
    <position name="joint6" class="panda" joint="joint6" kp="300" kv="30" ctrlrange="-0.0175 3.7525" forcerange="-12 12"/>
    <position name="joint7" class="panda" joint="joint7" kp="300" kv="30" ctrlrange="-2.8973 2.8973" forcerange="-12 12"/>
  </actuator>

  <keyframe>
    <!-- The profile's q0, fingers open (0.04 m each); ctrl has the gripper's 0.04 fifth. -->
    <key name="home" qpos="0 -0.785 0 -2.356 0 1.571 0.785 0.04 0.04" ctrl="0 -0.785 0 -2.356 0.04 0 1.571 0.785"/>
  </keyframe>
</mujoco>
