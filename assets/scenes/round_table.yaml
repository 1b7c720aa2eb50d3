# Stored semantic information of the table (paper Sec. IV): read by toro_envs.scene.load_table.
# Frames: the table frame has its origin at the centre of the top surface, z up; poses [m, rad].
name: round_table
model: round_table.xml
height: 0.92
top:
  shape: cylinder
  size: [0.40]          # radius [m]
marker:
  xyz: [0.0, 0.0, 0.001]
  yaw: 0.0
# Pelvis [x, y, yaw] in the table frame: 16 poses on a circle of 0.65 m, facing the centre.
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
