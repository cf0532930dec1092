<!--
  KUKA LBR iiwa 14 R820, written for iiwa_mj from published figures
  (kinematics, inertials, limits: see README "Model"). Primitive geometry only.

  Units: m, rad, kg. Every joint turns about its body's local +z.
  The tool tip offset from the flange is a default here (0 0 0.1 in the flange
  frame); iiwa_mj.model.load_model() sets it through MjSpec at load time.
-->
<mujoco model="iiwa14">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="iiwa">
      <joint type="hinge" axis="0 0 1"/>
      <!-- Position servos (kp 2000 N m/rad, kv 200 N m s/rad) limited to the
           arm's rated torques, so large command jumps saturate as on the real arm. -->
      <position kp="2000" kv="200" forcelimited="true"/>
      <!-- Links collide with the floor only: self-contact is filtered out so the
           controller, which plans no collision avoidance, is studied on its own. -->
      <geom type="capsule" contype="1" conaffinity="0" group="2" rgba="0.9 0.45 0.05 1"/>
      <site group="3"/>
      <default class="iiwa_grey">
        <geom rgba="0.78 0.78 0.78 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="iiwa">
      <inertial pos="-0.1 0 0.07" mass="5" diaginertia="0.05 0.06 0.03"/>
      <geom name="base" class="iiwa_grey" type="cylinder" size="0.1 0.07875" pos="0 0 0.07875"/>
      <body name="link1" pos="0 0 0.1575">
        <inertial pos="0 -0.03 0.12" mass="5.76" diaginertia="0.0333 0.033 0.0123"/>
        <joint name="joint1" range="-2.96705972839036 2.96705972839036"/>
        <geom name="link1" size="0.07" fromto="0 0 0.03 0 0 0.2025"/>
        <body name="link2" pos="0 0 0.2025" quat="0 0 1 1">
          <inertial pos="0.0003 0.059 0.042" mass="6.35" diaginertia="0.0305 0.011 0.0304"/>
          <joint name="joint2" range="-2.09439510239320 2.09439510239320"/>
          <geom name="link2" class="iiwa_grey" size="0.07" fromto="0 0 0 0 0.2045 0"/>
          <body name="link3" pos="0 0.2045 0" quat="0 0 1 1">
            <inertial pos="0 0.03 0.13" mass="3.5" diaginertia="0.025 0.0238 0.0076"/>
            <joint name="joint3" range="-2.96705972839036 2.96705972839036"/>
            <geom name="link3" size="0.065" fromto="0 0 0 0 0 0.2155"/>
            <body name="link4" pos="0 0 0.2155" quat="1 1 0 0">
              <inertial pos="0 0.067 0.034" mass="3.5" diaginertia="0.017 0.006 0.0164"/>
              <joint name="joint4" range="-2.09439510239320 2.09439510239320"/>
              <geom name="link4" class="iiwa_grey" size="0.065" fromto="0 0 0 0 0.1845 0"/>
              <body name="link5" pos="0 0.1845 0" quat="0 0 1 1">
                <inertial pos="0.0001 0.021 0.076" mass="3.5" diaginertia="0.01 0.0087 0.00449"/>
                <joint name="joint5" range="-2.96705972839036 2.96705972839036"/>
                <!-- Link 5 is round at joint 5 and narrows to a strut on one side
                     (+y, along joint 6's axis) that carries joint 6: the flange
                     swings past it in the plane y = 0 at joint 6 = +-120 deg.
                     One capsule on the axis (a 0.06 m capsule to joint 6 met
                     the flange by up to 12 mm there) and one for the strut. -->
                <geom name="link5" size="0.06" fromto="0 0 0 0 0 0.06"/>
                <geom name="link5_wrist" size="0.042" fromto="0 0.035 0.09 0 0.065 0.19"/>
                <body name="link6" pos="0 0 0.2155" quat="1 1 0 0">
                  <inertial pos="0 0.0006 0.0004" mass="1.8" diaginertia="0.0049 0.0036 0.0047"/>
                  <joint name="joint6" range="-2.09439510239320 2.09439510239320"/>
                  <geom name="link6" class="iiwa_grey" size="0.06" fromto="0 -0.03 0 0 0.05 0"/>
                  <body name="link7" pos="0 0.081 0" quat="0 0 1 1">
                    <inertial pos="0 0 0.02" mass="1.2" diaginertia="0.001 0.001 0.001"/>
                    <joint name="joint7" range="-3.05432619099008 3.05432619099008"/>
                    <geom name="link7" type="cylinder" class="iiwa_grey" size="0.045 0.0225" pos="0 0 0.0225"/>
                    <!-- The tool: a thin rod from the flange to the tip, visual only.
                         load_model() keeps it ending at the tip. -->
                    <geom name="tool" size="0.006" fromto="0 0 0.045 0 0 0.145"
                          contype="0" conaffinity="0" rgba="0.15 0.15 0.15 1"/>
                    <site name="flange" pos="0 0 0.045" size="0.005"/>
                    <site name="tool_tip" pos="0 0 0.145" size="0.004" rgba="0.1 0.3 1 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="joint1" class="iiwa" joint="joint1" ctrlrange="-2.96705972839036 2.96705972839036" forcerange="-320 320"/>
    <position name="joint2" class="iiwa" joint="joint2" ctrlrange="-2.09439510239320 2.09439510239320" forcerange="-320 320"/>
    <position name="joint3" class="iiwa" joint="joint3" ctrlrange="-2.96705972839036 2.96705972839036" forcerange="-176 176"/>
    <position name="joint4" class="iiwa" joint="joint4" ctrlrange="-2.09439510239320 2.09439510239320" forcerange="-176 176"/>
    <position name="joint5" class="iiwa" joint="joint5" ctrlrange="-2.96705972839036 2.96705972839036" forcerange="-110 110"/>
    <position name="joint6" class="iiwa" joint="joint6" ctrlrange="-2.09439510239320 2.09439510239320" forcerange="-40 40"/>
    <position name="joint7" class="iiwa" joint="joint7" ctrlrange="-3.05432619099008 3.05432619099008" forcerange="-40 40"/>
  </actuator>

  <keyframe>
    <!-- The report's start pose q0 = [0, 0, 0, pi/2, 0, -pi/2, 0]. -->
    <key name="q0" qpos="0 0 0 1.5707963267949 0 -1.5707963267949 0"
         ctrl="0 0 0 1.5707963267949 0 -1.5707963267949 0"/>
  </keyframe>
</mujoco>
