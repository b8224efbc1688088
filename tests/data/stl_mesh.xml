<!-- An MJCF hand whose palm is an STL mesh (meshes/palm.stl, written by the test): Drake's MJCF
     parser reads only OBJ, so load_hand converts it. -->
<mujoco model="stl_pinch">
  <compiler angle="radian" meshdir="meshes"/>
  <asset><mesh name="palm_mesh" file="palm.stl"/></asset>
  <worldbody>
    <body name="palm">
      <inertial pos="0 0 0.03" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
      <geom name="palm_geom" type="mesh" mesh="palm_mesh"/>
      <body name="a_link" pos="0 0.02 0.065">
        <inertial pos="0 0 0.02" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
        <joint name="a_joint" type="hinge" axis="0 1 0" range="0 1.5"/>
        <geom name="a_capsule" type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
        <geom name="a_tip" type="sphere" pos="0 0 0.04" size="0.009"/>
      </body>
      <body name="b_link" pos="0 -0.02 0.065">
        <inertial pos="0 0 0.02" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
        <joint name="b_joint" type="hinge" axis="0 1 0" range="0 1.5"/>
        <geom name="b_capsule" type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
        <geom name="b_tip" type="sphere" pos="0 0 0.04" size="0.009"/>
      </body>
    </body>
  </worldbody>
</mujoco>
