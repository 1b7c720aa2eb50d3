<!-- Rectangular table of the paper's Experiment II. Table frame: origin at the centre of the top
     surface, x away from the robot's default side, z up. Heights are rescaled by
     toro_envs.scene (legs and top follow the requested height). The table's AprilTag is
     added by toro_envs.scene from the table's YAML file (its id, size and pose). -->
<mujoco model="rect_table">
  <asset>
    <material name="wood" rgba="0.62 0.47 0.33 1"/>
  </asset>
  <worldbody>
    <body name="table" pos="0 0 0">
      <geom name="top" type="box" size="0.35 0.6 0.02" pos="0 0 -0.02" material="wood" friction="0.8 0.02 0.001"/>
      <geom name="leg_fl" type="box" size="0.025 0.025 0.44" pos="0.3 0.55 -0.48" material="wood"/>
      <geom name="leg_fr" type="box" size="0.025 0.025 0.44" pos="0.3 -0.55 -0.48" material="wood"/>
      <geom name="leg_bl" type="box" size="0.025 0.025 0.44" pos="-0.3 0.55 -0.48" material="wood"/>
      <geom name="leg_br" type="box" size="0.025 0.025 0.44" pos="-0.3 -0.55 -0.48" material="wood"/>
    </body>
  </worldbody>
</mujoco>
