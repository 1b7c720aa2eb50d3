# Stored semantic information of the table (paper Sec. IV): read by toro_envs.scene.load_table.
# A table of the cluttered task (TORO/GraspClutter-v0). As the robot stores it offline, it is
# relative to the table's AprilTag (paper Sec. II): poses in the tag frame (toro_envs.tags) [m, rad].
# Its candidate bases are sparser than rect_table's (0.15 m apart): two per long side, 0.40 m apart, one per end.
name: cafe_table
model: cafe_table.xml
height: 0.92
tag:                    # printed on a 1 mm plate lying face up at the centre of the top
  family: tag36h11
  id: 2
  size: 0.16            # [m]
table_in_tag:
  xyz: [0.0, 0.0, -0.001]
  yaw: 0.0
top:
  shape: box
  size: [0.60, 0.80]
# pelvis [x, y, yaw] in the tag frame, facing the table, 0.25 m from its edge; the first is the default start.
base_candidates:
  - [-0.550, 0.200, 0.0000]
  - [-0.550, -0.200, 0.0000]
  - [0.550, -0.200, 3.1416]
  - [0.550, 0.200, 3.1416]
  - [0.000, -0.650, 1.5708]
  - [0.000, 0.650, -1.5708]
