<!-- Round table of the paper's Experiment I. Table frame: origin at the centre of the top surface,
     z up. Heights are rescaled by toro_envs.scene. -->
<mujoco model="round_table">
  <asset>
    <material name="wood" rgba="0.55 0.42 0.30 1"/>
    <material name="tag" rgba="0.05 0.05 0.05 1"/>
    <material name="tag_border" rgba="0.95 0.95 0.95 1"/>
  </asset>
  <worldbody>
    <body name="table" pos="0 0 0">
      <geom name="top" type="cylinder" size="0.4 0.02" pos="0 0 -0.02" material="wood" friction="0.8 0.02 0.001"/>
      <geom name="column" type="cylinder" size="0.04 0.44" pos="0 0 -0.48" material="wood"/>
      <geom name="base" type="cylinder" size="0.25 0.01" pos="0 0 -0.91" material="wood"/>
      <geom name="tag_border" type="box" size="0.06 0.06 0.0005" pos="0 0 0.0005" material="tag_border"
        contype="0" conaffinity="0"/>
      <geom name="tag" type="box" size="0.045 0.045 0.0007" pos="0 0 0.0007" material="tag"
        contype="0" conaffinity="0"/>
      <site name="marker" pos="0 0 0.001" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
