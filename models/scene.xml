<!--
  The iiwa 14 on a floor with lights, a camera that frames the workspace, and
  the goal: a mocap body carrying a small marker and a see-through sphere of
  the 3 mm tolerance. Open it with: python -m mujoco.viewer --mjcf models/scene.xml
-->
<mujoco model="iiwa14 scene">
  <include file="iiwa14.xml"/>

  <statistic center="0 0 0.55" extent="1.1"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="960" azimuth="150" elevation="-25"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.85 0.9 0.95" rgb2="0.35 0.4 0.5" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.82 0.82 0.8"
             rgb2="0.72 0.72 0.7" markrgb="0.6 0.6 0.6" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0.5 -0.8 2.5" dir="-0.2 0.3 -1" directional="true"/>
    <light pos="-1 1 2" dir="0.4 -0.4 -1" diffuse="0.3 0.3 0.3"/>
    <!-- 12 m square, not infinite (size 0): an infinite plane is drawn as many
         small quads and doubles the frame time in software GL. Collisions
         treat a plane as infinite either way. -->
    <geom name="floor" size="6 6 1" type="plane" material="groundplane" contype="0" conaffinity="1"/>
    <camera name="workspace" pos="1.45 -1.25 1.05" xyaxes="0.674 0.738 0 -0.209 0.191 0.959"/>
    <!-- The goal. Its position is set at run time (mocap_pos). -->
    <body name="goal" mocap="true" pos="-0.5 0 0.1">
      <geom name="goal_marker" type="sphere" size="0.0015" rgba="0.85 0.1 0.1 1" contype="0" conaffinity="0"/>
      <geom name="goal_sphere" type="sphere" size="0.003" rgba="0.1 0.8 0.2 0.3" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
