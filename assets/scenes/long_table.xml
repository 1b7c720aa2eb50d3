<!-- Long rectangular table of the cluttered task (TORO/GraspClutter-v0), 0.80 x 1.60 m.
     Table frame: origin at the centre of the top surface, z up. Heights are rescaled by
     toro_envs.scene. The table's AprilTag is added by toro_envs.scene from the table's YAML file. -->
<mujoco model="long_table">
  <asset>
    <material name="wood" rgba="0.58 0.44 0.31 1"/>
  </asset>
  <worldbody>
    <body name="table" pos="0 0 0">
      <geom name="top" type="box" size="0.40 0.80 0.02" pos="0 0 -0.02" material="wood" friction="0.8 0.02 0.001"/>
      <geom name="leg_fl" type="box" size="0.025 0.025 0.44" pos="0.35 0.75 -0.48" material="wood"/>
      <geom name="leg_fr" type="box" size="0.025 0.025 0.44" pos="0.35 -0.75 -0.48" material="wood"/>
      <geom name="leg_bl" type="box" size="0.025 0.025 0.44" pos="-0.35 0.75 -0.48" material="wood"/>
      <geom name="leg_br" type="box" size="0.025 0.025 0.44" pos="-0.35 -0.75 -0.48" material="wood"/>
    </body>
  </worldbody>
</mujoco>
