<!-- Rectangular table of the paper's Experiment II. Table frame: origin at the centre of the top
     surface, x away from the robot's default side, z up. Heights are rescaled by
     toro_envs.scene (legs and top follow the requested height). -->
<mujoco model="rect_table">
  <asset>
    <material name="wood" rgba="0.62 0.47 0.33 1"/>
    <material name="tag" rgba="0.05 0.05 0.05 1"/>
    <material name="tag_border" rgba="0.95 0.95 0.95 1"/>
  </asset>
  <worldbody>
    <body name="table" pos="0 0 0">
      <geom name="top" type="box" size="0.35 0.6 0.02" pos="0 0 -0.02" material="wood" friction="0.8 0.02 0.001"/>
      <geom name="leg_fl" type="box" size="0.025 0.025 0.44" pos="0.3 0.55 -0.48" material="wood"/>
      <geom name="leg_fr" type="box" size="0.025 0.025 0.44" pos="0.3 -0.55 -0.48" material="wood"/>
      <geom name="leg_bl" type="box" size="0.025 0.025 0.44" pos="-0.3 0.55 -0.48" material="wood"/>
      <geom name="leg_br" type="box" size="0.025 0.025 0.44" pos="-0.3 -0.55 -0.48" material="wood"/>
      <!-- AprilTag analogue: the marker the robot localises the table by (paper Sec. II). -->
      <geom name="tag_border" type="box" size="0.06 0.06 0.0005" pos="0 0 0.0005" material="tag_border"
        contype="0" conaffinity="0"/>
      <geom name="tag" type="box" size="0.045 0.045 0.0007" pos="0 0 0.0007" material="tag"
        contype="0" conaffinity="0"/>
      <site name="marker" pos="0 0 0.001" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
