# Stored semantic information of the table (paper Sec. IV): read by toro_envs.scene.load_table.
# As the robot stores it offline, it is relative to the table's AprilTag (paper Sec. II): poses in
# the tag frame (toro_envs.tags: origin at the centre of the tag's black square on its printed face,
# x right and y up of the tag image, z out of the tag, here up) [m, rad]. The table frame of the
# model (origin at the centre of the top surface, z up) is given in the tag frame.
name: rect_table
model: rect_table.xml
height: 0.92            # default height of the top surface above the floor [m]
tag:                    # printed on a 1 mm plate lying face up at the centre of the top
  family: tag36h11
  id: 0
  size: 0.16            # width of the black square [m]; the white margin makes the plate 0.20 m wide
table_in_tag:           # the table frame in the tag frame
  xyz: [0.0, 0.0, -0.001]
  yaw: 0.0
top:                    # the top surface (the work area), centred on the table frame
  shape: box
  size: [0.70, 1.20]    # extents along the table frame's x and y [m]
# Finite set of candidate base poses: pelvis [x, y, yaw] in the tag frame, facing the table;
# the first is the default start (centre of the near side).
base_candidates:
  - [-0.600, 0.000, 0.0000]
  - [-0.600, -0.450, 0.0000]
  - [-0.600, -0.300, 0.0000]
  - [-0.600, -0.150, 0.0000]
  - [-0.600, 0.150, 0.0000]
  - [-0.600, 0.300, 0.0000]
  - [-0.600, 0.450, 0.0000]
  - [0.600, -0.450, 3.1416]
  - [0.600, -0.300, 3.1416]
  - [0.600, -0.150, 3.1416]
  - [0.600, 0.000, 3.1416]
  - [0.600, 0.150, 3.1416]
  - [0.600, 0.300, 3.1416]
  - [0.600, 0.450, 3.1416]
  - [-0.150, -0.850, 1.5708]
  - [0.000, -0.850, 1.5708]
  - [0.150, -0.850, 1.5708]
  - [-0.150, 0.850, -1.5708]
  - [0.000, 0.850, -1.5708]
  - [0.150, 0.850, -1.5708]
