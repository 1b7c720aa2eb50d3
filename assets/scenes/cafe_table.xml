<!-- Small rectangular cafe table of the cluttered task (TORO/GraspClutter-v0), 0.60 x 0.80 m.
     Table frame: origin at the centre of the top surface, z up. Heights are rescaled by
     toro_envs.scene. The table's AprilTag is added by toro_envs.scene from the table's YAML file. -->
<mujoco model="cafe_table">
  <asset>
    <material name="wood" rgba="0.66 0.52 0.38 1"/>
  </asset>
  <worldbody>
    <body name="table" pos="0 0 0">
      <geom name="top" type="box" size="0.30 0.40 0.02" pos="0 0 -0.02" material="wood" friction="0.8 0.02 0.001"/>
      <geom name="leg_fl" type="box" size="0.025 0.025 0.44" pos="0.25 0.35 -0.48" material="wood"/>
      <geom name="leg_fr" type="box" size="0.025 0.025 0.44" pos="0.25 -0.35 -0.48" material="wood"/>
      <geom name="leg_bl" type="box" size="0.025 0.025 0.44" pos="-0.25 0.35 -0.48" material="wood"/>
      <geom name="leg_br" type="box" size="0.025 0.025 0.44" pos="-0.25 -0.35 -0.48" material="wood"/>
    </body>
  </worldbody>
</mujoco>
