"""LOCALIZE: the table found by its AprilTag (paper Sec. II), carried between sightings by odometry.

The expert knows of the table only what a robot stores offline, relative to the table's tag
(:func:`toro_envs.scene.load_table` by the name in ``info["table"]``: tag id and size, the table
frame, the top, the candidate bases), and what it sees: the tag in the head camera's 640 x 480 RGB
image (``env.unwrapped.head_rgb()``, :func:`expert.perception.tags.locate_table`), with the camera's
pose from the robot's own pose estimate (``readout.odometry_pose()``, leg odometry and the IMU,
:class:`toro_envs.sensors.LegOdometry`) and its kinematics. It never reads the env's true table frame.

A sighting fixes the table frame in the odometry frame. Where the table is needed in the frame of the
commands and the head cloud (the controller's, ``readout.pelvis_pose()``), it is carried there
relative to the robot: the pelvis pose times the table as the odometry says it lies from the robot.
Between sightings (after a relocation) that relative pose is off by the odometry's drift since the
sighting (in ``relocate``, v0, by the whole landing error: the odometry counts the motion that was
asked for), which is why the expert looks at the tag again after every relocation.

Once found, the head turns back to the work area (where perception looks first). Where the tag is
not seen, the head looks for it: first where the last sighting and the odometry
predict it (or, at the start, where the head already looks), then at :data:`SCAN_POINTS`; still
not seen, the episode fails with ``"table not found: <the detector's reason>"`` (at the start,
:mod:`expert.stages.search` looks farther first).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from expert.context import EpisodeContext
from expert.perception.primitives import Primitive
from expert.perception.tags import TableLocation, locate_table
from expert.stages import command
from expert.stages.perceive import work_point
from toro_envs import constants as C
from toro_envs.scene import TableInfo, load_table
from toro_envs.sensors import camera_intrinsics
from toro_envs.spatial import matrix_to_se2, se2_to_matrix

#: The neck's search for the tag: gaze points (x ahead, y left) in the pelvis frame [m], in turn.
SCAN_POINTS = ((0.7, 0.0), (0.7, -0.45), (0.7, 0.45), (1.1, 0.0), (1.1, -0.7), (1.1, 0.7), (0.45, -0.3),
               (0.45, 0.3))
#: Height of the search's gaze points above the floor [m] (a table top's usual height).
SCAN_HEIGHT = 0.9
#: The neck has reached a new gaze when its angles (encoders) change less than this per env step [rad] ...
NECK_STILL = 2e-3
#: ... or after this many env steps.
NECK_SETTLE_STEPS = 40
#: A perceived object hides the tag from a camera where a line of sight to the tag's black square
#: passes within this of the object's fitted shape [m] ...
SIGHT_MARGIN = 0.01
#: ... sampled along the line of sight this often [m] ...
SIGHT_STEP = 0.005
#: ... to each point of a grid of this many points a side over the black square (its edges and
#: data cells: the detector needs them all; GraspClutter-v0 seed 362: a bottle hid the middle of
#: the square's near side, the lines of sight to its corners passed beside it).
SIGHT_GRID = 5


@dataclass
class TableEstimate:
    """What the expert knows of the table.

    Attributes:
        stored: the table's stored semantics (relative to its tag), read at the start by the name in
            ``info["table"]``.
        in_odometry: the table frame in the odometry frame at the last sighting, (4, 4); None
            before the first.
        sightings: how often the tag was found this episode.
    """

    stored: TableInfo
    in_odometry: np.ndarray | None = None
    sightings: int = 0

    @classmethod
    def from_info(cls, info: dict) -> TableEstimate:
        """Nothing seen yet: only the stored semantics of the table that ``info["table"]`` names."""
        return cls(load_table(info["table"]["name"]))


def semantics(stored: TableInfo, frame: np.ndarray) -> dict:
    """The table's semantics in a frame in which the table frame is ``frame`` (4, 4): ``name``,
    ``frame``, ``height`` (of the top) [m], ``base_candidates`` (M, 3) pelvis poses (x, y, yaw),
    ``top_shape``, ``top_size`` (the keys of the env's ``info["table"]`` that the stages read)."""
    bases = np.array([matrix_to_se2(frame @ se2_to_matrix(*b)) for b in stored.base_candidates])
    return {"name": stored.name, "frame": frame.copy(), "height": float(frame[2, 3]), "base_candidates": bases,
            "top_shape": stored.top_shape, "top_size": stored.top_size}


def odometry_to_controller(ctx: EpisodeContext) -> np.ndarray:
    """The odometry frame in the controller's frame, (4, 4): where the robot stands there, times the
    inverse of where its odometry says it stands (the table is carried relative to the robot)."""
    r = ctx.readout
    return r.pelvis_pose() @ np.linalg.inv(r.odometry_pose())


def predicted_table(ctx: EpisodeContext) -> dict | None:
    """The table's semantics in the controller's frame as the last sighting and the odometry since
    then put it (None before the first sighting)."""
    est = ctx.table_estimate
    if est.in_odometry is None:
        return None
    return semantics(est.stored, odometry_to_controller(ctx) @ est.in_odometry)


def look(ctx: EpisodeContext, stored: TableInfo) -> TableLocation:
    """The tag in one 640 x 480 RGB image of the head camera, located in the odometry frame (the
    camera's pose: the robot's pose estimate times the kinematics from the pelvis to the camera)."""
    u, r = ctx.env.unwrapped, ctx.readout
    image = u.head_rgb()
    k = camera_intrinsics(r.planning_model().model, C.HEAD_CAMERA, image.shape[1], image.shape[0])
    camera = r.odometry_pose() @ np.linalg.inv(r.pelvis_pose()) @ r.camera_pose()
    return locate_table(ctx.parts.tags, image, k, camera, stored)


def search_gazes(ctx: EpisodeContext) -> list[np.ndarray | None]:
    """Where the head looks for the tag, in turn: the predicted tag (None at the start: where the
    head already looks), then :data:`SCAN_POINTS`."""
    first = None
    predicted = predicted_table(ctx)
    if predicted is not None:
        first = (predicted["frame"] @ ctx.table_estimate.stored.marker_in_table)[:3, 3].copy()
    base = se2_to_matrix(*ctx.readout.base_se2())
    scan = [base[:3, :3] @ np.array([x, y, 0.0]) + base[:3, 3] * (1, 1, 0) + (0, 0, SCAN_HEIGHT)
            for x, y in SCAN_POINTS]
    return [first, *scan]


def settle_neck(ctx: EpisodeContext) -> bool:
    """Holds until the neck has turned to the context's gaze (:data:`NECK_STILL`,
    :data:`NECK_SETTLE_STEPS`); False once the episode is over."""
    prev = ctx.readout.joint_positions(C.NECK_JOINTS)
    for _ in range(NECK_SETTLE_STEPS):
        if not command.hold(ctx, 1):
            return False
        now = ctx.readout.joint_positions(C.NECK_JOINTS)
        if np.max(np.abs(now - prev)) < NECK_STILL:
            return True
        prev = now
    return True


def localize(ctx: EpisodeContext, gazes: list[np.ndarray | None] | None = None) -> bool:
    """Finds the table by its tag and makes ``ctx.table`` its semantics in the controller's frame.

    Args:
        gazes: where the head looks for the tag, in turn (None: where it looks now); None:
            :func:`search_gazes`.

    Returns:
        True when found; False when not (``ctx.log.failure`` says why) or the episode is over.
    """
    est = ctx.table_estimate
    reasons: Counter = Counter()
    t0 = time.perf_counter()
    for gaze in search_gazes(ctx) if gazes is None else gazes:
        if gaze is not None:
            ctx.gaze = gaze
            if not settle_neck(ctx):
                return False
        found = look(ctx, est.stored)
        if found.found:
            est.in_odometry, est.sightings = found.pose, est.sightings + 1
            ctx.table = predicted_table(ctx)
            ctx.log.sightings = est.sightings
            ctx.log.localize_s += time.perf_counter() - t0
            moved = gaze is not None
            ctx.gaze = work_point(ctx)  # the head back on the work area, where perception looks first
            return settle_neck(ctx) if moved else True
        reasons[found.reason] += 1
    ctx.log.localize_s += time.perf_counter() - t0
    ctx.log.failure = "table not found: " + reasons.most_common(1)[0][0]
    return False


def tag_hidden_from(ctx: EpisodeContext, base: np.ndarray) -> bool:
    """Whether an object that perception found (``ctx.scene``) would hide the tag from the head
    camera with the robot at ``base`` (x, y, yaw) [m, m, rad]: :func:`sight_clearance` below
    :data:`SIGHT_MARGIN`. False where nothing is known yet. (GraspClutter-v0: after a relocation the
    tag was hidden behind a neighbour at 11 of 17 "table not found" seeds of
    ``benchmarks/results/grasp_weights_e2e/paper``.)"""
    clearance = sight_clearance(ctx, base)
    return clearance is not None and clearance < SIGHT_MARGIN


def sight_clearance(ctx: EpisodeContext, base: np.ndarray, camera: np.ndarray | None = None) -> float | None:
    """Smallest distance [m] (negative: inside) of the lines of sight to the tag, as the last sighting
    and the odometry put it, from the objects that perception found (``ctx.scene``), with the robot
    at ``base`` (x, y, yaw) [m, m, rad]: the lines from the head camera (at ``camera`` (3,) [m] in
    world; None: where it is when it looks for the tag there, :func:`camera_at`) to a grid of points
    of the black square (:data:`SIGHT_GRID`), sampled every :data:`SIGHT_STEP`, against each object's
    fitted shape extended down to the top. None where nothing is known yet."""
    predicted = predicted_table(ctx)
    if predicted is None or ctx.scene is None or not ctx.scene.objects:
        return None
    stored = ctx.table_estimate.stored
    tag = predicted["frame"] @ stored.marker_in_table
    g = np.linspace(-0.5, 0.5, SIGHT_GRID) * stored.tag_size
    square = np.stack([*np.meshgrid(g, g), np.zeros((SIGHT_GRID, SIGHT_GRID))], axis=-1).reshape(-1, 3)
    points = square @ tag[:3, :3].T + tag[:3, 3]
    camera = camera_at(ctx, base, tag[:3, 3]) if camera is None else np.asarray(camera, float)
    n = int(np.ceil(np.max(np.linalg.norm(points - camera, axis=1)) / SIGHT_STEP)) + 1
    u = np.linspace(0.0, 1.0, n)[:, None, None]
    sight = (camera + u * (points - camera)).reshape(-1, 3)
    return min(float(np.min(obj.signed_distance(_down_to_top(sight, obj, predicted["height"]))))
               for obj in ctx.scene.objects)


def camera_at(ctx: EpisodeContext, base: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Position (3,) [m] in world of the head camera with the robot at ``base`` (x, y, yaw) [m, m, rad]
    looking at the world point ``point`` (3,) (the head's first look for the tag after a walk is at
    the predicted tag: :func:`search_gazes`): the robot moved rigidly in the floor plane from where it
    stands, its neck turned by the look-at law (``RobotReadout.camera_pose_looking_at``). The camera
    as it sits now is 1.5-10.4 cm from there, the neck looking elsewhere; this prediction is within
    2-3 mm of the camera at the look (``benchmarks/tag_sight_camera.py``: GraspClutter-v0, 12 seeds,
    20 relocations)."""
    r = ctx.readout
    move = se2_to_matrix(*base) @ np.linalg.inv(se2_to_matrix(*r.base_se2()))  # from here to the base
    camera = r.camera_pose_looking_at((np.linalg.inv(move) @ np.append(point, 1.0))[:3])
    return (move @ camera)[:3, 3]


def _down_to_top(points: np.ndarray, obj: Primitive, top: float) -> np.ndarray:
    """``points`` (N, 3) [m] with those between the table top (height ``top`` [m]) and the bottom of the
    object's fitted shape moved up to its bottom: the object stands on the top, and a shape fitted
    to the part of it that the camera saw may end above it."""
    half_z = 0.5 * float(np.abs(obj.pose[2, :3]) @ obj.extents)
    bottom = obj.pose[2, 3] - half_z
    out = points.copy()
    below = (out[:, 2] > top) & (out[:, 2] < bottom)
    out[below, 2] = bottom
    return out
