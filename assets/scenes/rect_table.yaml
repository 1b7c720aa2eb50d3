# Stored semantic information of the table (paper Sec. IV): read by toro_envs.scene.load_table.
# Frames: the table frame has its origin at the centre of the top surface, z up; poses [m, rad].
name: rect_table
model: rect_table.xml
height: 0.92            # default height of the top surface above the floor [m]
top:
  shape: box
  size: [0.70, 1.20]    # extents along x and y [m]
marker:                 # the AprilTag analogue at the centre of the top, pose in the table frame
  xyz: [0.0, 0.0, 0.001]
  yaw: 0.0
# Finite set of candidate base poses: pelvis [x, y, yaw] in the table frame, facing the table;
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
