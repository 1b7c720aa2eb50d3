<!-- Round table of the cluttered task (TORO/GraspClutter-v0), radius 0.50 m. Table frame: origin at
     the centre of the top surface, z up. Heights are rescaled by toro_envs.scene. The table's
     AprilTag is added by toro_envs.scene from the table's YAML file. -->
<mujoco model="round_cafe_table">
  <asset>
    <material name="wood" rgba="0.52 0.40 0.29 1"/>
  </asset>
  <worldbody>
    <body name="table" pos="0 0 0">
      <geom name="top" type="cylinder" size="0.5 0.02" pos="0 0 -0.02" material="wood" friction="0.8 0.02 0.001"/>
      <geom name="column" type="cylinder" size="0.045 0.44" pos="0 0 -0.48" material="wood"/>
      <geom name="base" type="cylinder" size="0.30 0.01" pos="0 0 -0.91" material="wood"/>
    </body>
  </worldbody>
</mujoco>
