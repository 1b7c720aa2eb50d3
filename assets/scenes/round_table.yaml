# Stored semantic information of the table (paper Sec. IV): read by toro_envs.scene.load_table.
# As the robot stores it offline, it is relative to the table's AprilTag (paper Sec. II): poses in
# the tag frame (toro_envs.tags: origin at the centre of the tag's black square on its printed face,
# x right and y up of the tag image, z out of the tag, here up) [m, rad]. The table frame of the
# model (origin at the centre of the top surface, z up) is given in the tag frame.
name: round_table
model: round_table.xml
height: 0.92
tag:                    # printed on a 1 mm plate lying face up at the centre of the top
  family: tag36h11
  id: 1
  size: 0.16            # [m]
table_in_tag:
  xyz: [0.0, 0.0, -0.001]
  yaw: 0.0
top:
  shape: cylinder
  size: [0.40]          # radius [m]
# Pelvis [x, y, yaw] in the tag frame: 16 poses on a circle of 0.65 m, facing the centre.
base_candidates:
  - [-0.650, 0.000, -0.0000]
  - [-0.601, -0.249, 0.3927]
  - [-0.460, -0.460, 0.7854]
  - [-0.249, -0.601, 1.1781]
  - [-0.000, -0.650, 1.5708]
  - [0.249, -0.601, 1.9635]
  - [0.460, -0.460, 2.3562]
  - [0.601, -0.249, 2.7489]
  - [0.650, -0.000, 3.1416]
  - [0.601, 0.249, -2.7489]
  - [0.460, 0.460, -2.3562]
  - [0.249, 0.601, -1.9635]
  - [0.000, 0.650, -1.5708]
  - [-0.249, 0.601, -1.1781]
  - [-0.460, 0.460, -0.7854]
  - [-0.601, 0.249, -0.3927]
