<!-- A planar two-link arm for the bad-input cases: hinges j1 and j2, a site 'tip'. -->
<mujoco model="two_link">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="l1" pos="0 0 0.5">
      <joint name="j1" axis="0 0 1" range="-3 3"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
      <body name="l2" pos="0.3 0 0">
        <joint name="j2" axis="0 0 1" range="-2 2"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
        <site name="tip" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="j1" kp="100" kv="10"/>
    <position joint="j2" kp="100" kv="10"/>
  </actuator>
</mujoco>
