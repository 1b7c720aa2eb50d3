# Default scene description: search a sphere, box or cylinder on a table.
# The analogue of Listing 1 of the paper (Sec. III-A):
#
#   plane "table"
#   volume "tabletop" : outside of "table"   # along surface normal, bounded by contour
#   sphere box cylinder "object" in "tabletop"
#   precluster 3cm 50                        # minimum number of points
#       BSdiameter: [2cm - 35cm]
#       width: [2cm - 30cm]   # x axis
#       height: [2cm - 30cm]  # y axis
#       depth: [2cm - 30cm]   # z axis
#
# Lengths are metres, or strings with a unit: "3cm", "8 mm", "0.4m".
# Loaded with yaml.safe_load and validated by expert.perception.description.

plane:
  name: table
  distance: 1cm          # RANSAC inlier distance of the dominant plane
  min_points: 500        # fewer inliers than this: "no plane"

volume:
  name: tabletop
  outside_of: table      # the side the plane normal points to, bounded by the plane's contour
  clearance: 8mm         # points closer to the plane than this belong to the plane
  max_height: 40cm       # and points higher than this are outside the volume

object:
  name: object
  shapes: [sphere, box, cylinder]   # the best fit per cluster is returned
  in: tabletop
  precluster:
    distance: 3cm        # Euclidean cluster tolerance (DBSCAN eps)
    min_points: 50       # smaller clusters are obstacles
  constraints:           # common to all shapes
    bs_diameter: [2cm, 35cm]
    extents:             # full extents along the primitive's pose axes
      x: [2cm, 30cm]     # Listing 1's width
      y: [2cm, 30cm]     # Listing 1's height
      z: [2cm, 30cm]     # Listing 1's depth

fitting:
  inlier_distance: 6mm   # about 3 sigma of the Xtion depth noise at 1 m
  coverage_distance: 12mm  # a surface sample counts as seen if a point is this close
  min_coverage: 0.45     # of the surface the camera should see
  hypotheses: 96         # RANSAC hypotheses per shape
  seed: 0                # fixed seed: the same cloud gives the same result

# Optional: the object the task names (TORO/GraspClutter-v0 gives this section in info["task"]):
#   target:
#     kind: box            # sphere, box or cylinder
#     colour: red          # red, yellow, green, blue, purple (expert.perception.colour); optional
# parse_scene(points, description, colours=rgb) then returns it as ParsedScene.target.
