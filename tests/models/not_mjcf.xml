<!-- Not valid MJCF: MuJoCo's parser refuses the element <link>. -->
<mujoco model="broken">
  <worldbody>
    <link name="l1"/>
  </worldbody>
</mujoco>
