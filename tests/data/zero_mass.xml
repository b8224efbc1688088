<!-- An MJCF hand with a zero-mass inertial: Drake aborts the process on it unless patched. -->
<mujoco model="zero_mass_pinch">
  <compiler angle="radian"/>
  <worldbody>
    <body name="palm">
      <inertial pos="0 0 0.03" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
      <geom name="palm_box" type="box" pos="0 0 0.03" size="0.015 0.03 0.03"/>
      <body name="a_link" pos="0 0.02 0.06">
        <inertial pos="0 0 0.02" mass="0" diaginertia="0 0 0"/>
        <joint name="a_joint" type="hinge" axis="0 1 0" range="0 1.5"/>
        <geom name="a_capsule" type="capsule" fromto="0 0 0 0 0 0.04" size="0.008" mass="0"/>
        <geom name="a_tip" type="sphere" pos="0 0 0.04" size="0.009" mass="0"/>
      </body>
      <body name="b_link" pos="0 -0.02 0.06">
        <inertial pos="0 0 0.02" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
        <joint name="b_joint" type="hinge" axis="0 1 0" range="0 1.5"/>
        <geom name="b_capsule" type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
        <geom name="b_tip" type="sphere" pos="0 0 0.04" size="0.009"/>
      </body>
    </body>
  </worldbody>
</mujoco>
