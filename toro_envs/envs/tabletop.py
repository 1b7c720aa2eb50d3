"""Table-top tasks: TORO/Reach-v0/v1, TORO/Grasp-v0, TORO/GraspReposition-v0."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from toro_envs import constants as C
from toro_envs.envs.base import PHYSICS_DT, ToroEnv, check_number
from toro_envs.locomotion import Relocate, Walk
from toro_envs.scene import (
    KNOWN_TABLES,
    OBJECT_KINDS,
    TABLES,
    ObjectSpec,
    SceneConfig,
    TableInfo,
    load_table,
    place_on_table,
)
from toro_envs.spatial import mat_to_rotvec, matrix_to_se2, quat_wxyz, rot_z, se2_to_matrix

#: Where the right hand works well at table height, in the pelvis frame [m] (x ahead, y left).
REACH_ZONE = ((0.30, 0.45), (-0.30, -0.08))
#: Reach-v4's goal zone (``goal_zone``, pelvis frame [m]): REACH_ZONE kept 15 cm right of the midline. Nearer the
#: midline a palm-down goal puts the right forearm on the torso (19-82 N): moving the hand target straight to
#: the goal missed 16 of 100 Reach-v3 goals, all at y > -0.19 m and 14 at y > -0.15 (README "Training").
CLEAR_OF_BODY_ZONE = ((0.30, 0.45), (-0.30, -0.15))
#: Reach's default goal yaw range from the robot's heading, (lo, hi) [rad] (v0, v1; ``goal_yaw``).
GOAL_YAW = (-0.6, 0.6)
#: length scale of the bounded distance rewards, 1 - tanh(d / REWARD_LENGTH) [m]
REWARD_LENGTH = 0.2
#: Reach-v1's start: the right TCP this far above the table top [m], palm down, at READY_XY in the pelvis
#: frame (x ahead, y left) [m], above the table and clear of its edge.
READY_CLEARANCE = 0.12
READY_XY = (0.28, -0.22)
#: Damped least squares of the ready pose: iterations, damping [m], and the tolerance [m, rad] it must reach.
READY_IK_ITERATIONS = 60
READY_IK_DAMPING = 0.05
READY_IK_TOL = 0.01
#: The table heights a table-top env takes, (lo, hi) [m] (``table_height`` and ``options["table_height"]``).
TABLE_HEIGHT_LIMITS = (0.5, 1.2)
#: The object this far below the table top [m] has fallen off the table (``"object_dropped"``).
DROP_DEPTH = 0.05
#: GraspReposition starts at a candidate base farther than this from the object [m] (out of reach).
OUT_OF_REACH = 0.8
#: Draws of an object's place before the scene counts as impossible.
_PLACEMENT_TRIES = 100
#: Randomization ranges of the objects: sizes [m] per kind, mass [kg], friction.
SIZE_RANGES = {"sphere": ((0.030, 0.045),), "box": ((0.04, 0.07), (0.04, 0.07), (0.05, 0.10)),
               "cylinder": ((0.025, 0.040), (0.08, 0.15))}


class TableTopEnv(ToroEnv):
    """Common part of the table-top tasks: the table, its stored semantic information, the start."""

    #: The tables a reset draws from when no table is chosen (any of ``KNOWN_TABLES`` can be chosen).
    table_pool: tuple[str, ...] = TABLES

    def __init__(self, table: str | None = None, table_height: tuple[float, float] = (0.85, 0.95),
                 **kwargs: Any) -> None:
        if table is not None and table not in KNOWN_TABLES:
            raise ValueError(f"table={table!r} is not valid; valid values: None (random), {', '.join(KNOWN_TABLES)}")
        lo, hi = TABLE_HEIGHT_LIMITS
        if not (np.shape(table_height) == (2,) and lo <= table_height[0] <= table_height[1] <= hi):
            raise ValueError(f"table_height must be (min, max) within [{lo}, {hi}] m, got {table_height!r}")
        self.table_choice, self.table_height_range = table, table_height
        super().__init__(**kwargs)

    reset_options = ("table", "table_height")

    def _sample_table(self, rng: np.random.Generator) -> tuple[str, float, tuple[float, float, float]]:
        pool = self.table_pool
        name = self._options.get("table") or self.table_choice or pool[int(rng.integers(len(pool)))]
        if name not in KNOWN_TABLES:
            raise ValueError(f"options['table']={name!r} is not valid; valid values: {', '.join(KNOWN_TABLES)}")
        height = float(rng.uniform(*self.table_height_range))  # drawn either way: the same stream of draws
        if "table_height" in self._options:
            height = self._options["table_height"]
            lo, hi = TABLE_HEIGHT_LIMITS
            if not (isinstance(height, (int, float, np.number)) and lo <= height <= hi):  # NaN fails the bounds
                raise ValueError(f"options['table_height'] must be a height within [{lo}, {hi}] m, got {height!r}")
        return name, float(height), (0.0, 0.0, 0.0)

    @staticmethod
    def _pelvis_to_table(table_frame: np.ndarray, base_local: np.ndarray, xy_pelvis: np.ndarray) -> np.ndarray:
        """A point given in a candidate pelvis frame (table frame coordinates of the base) -> table frame xy."""
        return base_local[:2] + rot_z(base_local[2])[:2, :2] @ xy_pelvis

    def _sample_object(self, rng: np.random.Generator, table_info, table_frame: np.ndarray,
                       base_local: np.ndarray) -> ObjectSpec:
        """An object resting in the reach zone of the candidate base ``base_local`` (table frame),
        or the one of ``options["object"]``: a dict with ``kind``, ``size`` and ``xy`` (table frame)
        and optionally ``yaw``, ``lying``, ``mass``, ``friction``."""
        fixed = self._options.get("object")
        if fixed is not None:
            missing = {"kind", "size", "xy"} - set(fixed)
            if missing:
                raise ValueError(f"options['object'] misses keys {sorted(missing)}")
            return place_on_table(fixed["kind"], tuple(fixed["size"]), table_frame, np.asarray(fixed["xy"], float),
                                  yaw=float(fixed.get("yaw", 0.0)), lying=bool(fixed.get("lying", False)),
                                  mass=float(fixed.get("mass", 0.2)), friction=float(fixed.get("friction", 1.0)))
        kind = OBJECT_KINDS[int(rng.integers(len(OBJECT_KINDS)))]
        size = tuple(float(rng.uniform(*r)) for r in SIZE_RANGES[kind])
        for _ in range(_PLACEMENT_TRIES):
            xy = self._reach_zone_xy(rng, table_info, table_frame, base_local)
            lying = kind == "cylinder" and rng.uniform() < 0.3
            spec = place_on_table(kind, size, table_frame, xy, yaw=float(rng.uniform(-np.pi, np.pi)), lying=lying,
                                  mass=float(rng.uniform(0.1, 0.4)), friction=float(rng.uniform(0.6, 1.2)))
            if table_info.clear_of_tag(xy, spec.footprint_radius)[0]:
                return spec
        raise RuntimeError(f"no object position off the tag of {table_info.name} in the reach zone "
                           "(check the table data)")

    def _reach_zone_xy(self, rng: np.random.Generator, table_info: TableInfo, table_frame: np.ndarray,
                       base_local: np.ndarray) -> np.ndarray:
        """A point (table frame) of the ``REACH_ZONE`` of the candidate base ``base_local``, 6 cm inside the top."""
        for _ in range(_PLACEMENT_TRIES):
            xy_p = np.array([rng.uniform(*REACH_ZONE[0]), rng.uniform(*REACH_ZONE[1])])
            xy = self._pelvis_to_table(table_frame, base_local, xy_p)
            if table_info.contains_xy(xy[None], margin=0.06)[0]:
                return xy
        raise RuntimeError("no object position on the table inside the reach zone (check the table data)")


def _check_zone(zone) -> tuple[tuple[float, float], tuple[float, float]]:
    """``goal_zone`` as ((x lo, x hi), (y lo, y hi)) [m], pelvis frame, inside ``REACH_ZONE``."""
    try:
        (x0, x1), (y0, y1) = ((float(a), float(b)) for a, b in zone)
    except (TypeError, ValueError):
        raise ValueError(f"goal_zone must be ((x lo, x hi), (y lo, y hi)) [m], got {zone!r}") from None
    (zx0, zx1), (zy0, zy1) = REACH_ZONE
    if not (zx0 <= x0 <= x1 <= zx1 and zy0 <= y0 <= y1 <= zy1):
        raise ValueError(f"goal_zone must lie inside REACH_ZONE {REACH_ZONE} with lo <= hi [m], got {zone!r}")
    return (x0, x1), (y0, y1)


class ReachEnv(TableTopEnv):
    """## Description
    Bring TORO's right hand (TCP ``r_hand_tcp``) to a random target pose above the table, in the
    table's height band, while the balancing controller keeps the robot standing.

    ## Action space
    ``hand_delta`` (default) or ``wbc_setpoint``, see :class:`ToroEnv`.

    ## Observation space
    Proprioception (91) + goal: target position (3) and quaternion (w, x, y, z) (4); with
    ``goal_error_obs`` (v1) also the goal relative to the TCP in world, the action's frame: position
    error ``p* - p`` (3) [m] and rotation error ``R* R^T`` as a rotation vector (3) [rad]; with
    ``target_error_obs`` (v2) then the goal relative to the controller's hand target, which the
    ``hand_delta`` action moves, the same way (6).

    ## Rewards
    ``reward = distance + orientation + success + alive`` with ``distance = w_dist * (1 -
    tanh(|p - p*| / 0.2 m))``, ``orientation = w_rot * (1 - angle(R, R*) / pi)`` (with ``rot_scale``:
    ``w_rot * (1 - tanh(angle / rot_scale))``, v3), ``success =
    w_success`` inside the tolerance (``pos_tol`` = 0.02 m and ``rot_tol`` = 0.2 rad), ``alive =
    w_alive``. Every term is >= 0, so ending the episode early (a fall) never pays: with
    distance penalties instead, PPO learned to fall within 150k steps.

    ## Starting state
    ``stand`` at the table's first candidate base (facing it); rectangular or round table, height
    in ``table_height``; target: position in the pelvis frame x in [0.30, 0.45] m, y in
    [-0.30, -0.08] m (``goal_zone``; v4: y in [-0.30, -0.15] m), 5-25 cm above the table; palm down, yaw from
    the robot's heading uniform in ``goal_yaw`` (v0, v1: +/-0.6 rad; v2-v4: 0 to 0.6 rad, turned toward the
    body). The hand: ``start="stand"`` (v0) hangs beside the thigh, below the table top and about 1.9 rad from the
    target's orientation; ``start="ready"`` (v1) is raised above the table (``READY_XY``,
    ``READY_CLEARANCE``), palm down facing ahead, the arm placed by inverse kinematics before the
    settling.

    ## Episode end
    Terminated on a fall; truncated after 150 steps (3 s; v1-v3: 100 steps, 2 s). ``info["is_success"]``
    inside the tolerance.

    ## Arguments
    ``table`` (None: random), ``table_height``, ``pos_tol``, ``rot_tol``, ``w_dist`` = 1,
    ``w_rot`` = 0.1, ``w_success`` = 1, ``w_alive`` = 0.1, ``start`` ("stand" or "ready"),
    ``goal_error_obs`` (False), ``goal_yaw`` (``GOAL_YAW``), ``target_error_obs`` (False), ``rot_scale`` [rad]
    (None: the linear orientation term), ``goal_zone`` (``REACH_ZONE``: the goals' x and y ranges in the
    base frame [m], inside it); and those of
    :class:`ToroEnv`.

    ## Version history
    * v4: v3 with the goals' lateral range y in [-0.30, -0.15] m (``goal_zone`` = ``CLEAR_OF_BODY_ZONE``; was
      [-0.30, -0.08]). Measured (README "Training"): moving the hand target straight to the goal missed 16 of
      100 v3 goals, each with the right forearm pressed on the torso (19-82 N) and all at y > -0.19 m; PPO missed
      all 16 too. On v4's goals the same policy succeeds in 97 of 100.
    * v3: v2 with a steeper orientation term: ``w_rot * (1 - tanh(angle / rot_scale))``, ``rot_scale`` =
      0.2 rad (the tolerance), ``w_rot`` = 1. Measured (README "Training"): PPO on v2 brought the TCP within
      the 2 cm tolerance (median 1.0 cm at the last step) but left the hand 0.30 rad (median) from the goal's
      orientation: v2's term gives 0.16 per rad and step, so closing the last 0.1 rad paid 0.016 a step.
    * v2: v1 with the goal's yaw from the robot's heading in [0, 0.6] rad (was +/-0.6) and the goal
      relative to the hand target in the observation (``target_error_obs``, 19 goal entries). Measured
      (README "Training"): the right arm cannot turn the palm-down hand outward (negative yaw) from
      the ready pose: ``r_shoulder_abd`` runs into its lower limit (-0.26 rad) and the hand stops
      6-15 cm short; every failure of a scripted policy that moves the hand target straight to the
      goal (``train.diagnose_reach --policy target``) on v1 ended so.
    * v1: the hand starts raised above the table (``start="ready"``), the observation has the goal
      error (``goal_error_obs``), the hand target is leashed to 5 cm of the TCP (``target_leash``),
      ``w_rot`` = 0.5, 100 steps. Measured on v0 with a scripted policy that moves the target
      straight toward the goal at full action: the hand hits the table's edge from below and 6 of
      10 episodes fall; going up first reaches the goals but 10 of 10 fall (the target running
      15 cm ahead of the hand tips the torso), 0 of 8 with a 5 cm leash (README "Training").
    * v0: first version (before the first release the distance and orientation terms became
      bounded rewards instead of penalties).
      Camera observations (``pointcloud``, ``rgbd``) come at the camera's 30 Hz with ``frame_age``
      (``camera_fps``; before the first release they were rendered every step, ``camera_period``).
    """

    goal_dim = 7
    starts = ("stand", "ready")

    def __init__(self, pos_tol: float = 0.02, rot_tol: float = 0.2, w_dist: float = 1.0, w_rot: float = 0.1,
                 w_success: float = 1.0, w_alive: float = 0.1, start: str = "stand", goal_error_obs: bool = False,
                 goal_yaw: tuple[float, float] = GOAL_YAW, target_error_obs: bool = False,
                 rot_scale: float | None = None, goal_zone: tuple = REACH_ZONE, **kwargs: Any) -> None:
        if start not in self.starts:
            raise ValueError(f"start={start!r} is not valid; valid values: {', '.join(self.starts)}")
        if not (len(goal_yaw) == 2 and -np.pi <= goal_yaw[0] <= goal_yaw[1] <= np.pi):
            raise ValueError(f"goal_yaw must be (lo, hi) with -pi <= lo <= hi <= pi [rad], got {goal_yaw!r}")
        if rot_scale is not None and not rot_scale > 0:
            raise ValueError(f"rot_scale must be > 0 [rad] (None: the linear orientation term), got {rot_scale!r}")
        self.goal_yaw = (float(goal_yaw[0]), float(goal_yaw[1]))
        self.goal_zone = _check_zone(goal_zone)
        self.rot_scale = None if rot_scale is None else float(rot_scale)
        check_number("pos_tol", pos_tol, "[m]", low=0.0, strict=True)
        check_number("rot_tol", rot_tol, "[rad]", low=0.0, strict=True)
        for name, w in (("w_dist", w_dist), ("w_rot", w_rot), ("w_success", w_success), ("w_alive", w_alive)):
            check_number(name, w, "(a reward weight)", low=0.0)
        self.pos_tol, self.rot_tol = pos_tol, rot_tol
        self.w_dist, self.w_rot, self.w_success, self.w_alive = w_dist, w_rot, w_success, w_alive
        self.start, self.goal_error_obs = start, bool(goal_error_obs)
        self.target_error_obs = bool(target_error_obs)
        self.goal_dim = 7 + 6 * self.goal_error_obs + 6 * self.target_error_obs
        super().__init__(**kwargs)
        EzPickle.__init__(self, pos_tol=pos_tol, rot_tol=rot_tol, w_dist=w_dist, w_rot=w_rot, w_success=w_success,
                          w_alive=w_alive, start=start, goal_error_obs=goal_error_obs, goal_yaw=goal_yaw,
                          target_error_obs=target_error_obs, rot_scale=rot_scale, goal_zone=goal_zone, **kwargs)

    def _scene_config(self, rng: np.random.Generator) -> tuple[SceneConfig, np.ndarray]:
        name, height, pose = self._sample_table(rng)
        frame = se2_to_matrix(*pose, z=height)
        base = matrix_to_se2(frame @ se2_to_matrix(*load_table(name).base_candidates[0]))
        return SceneConfig(table=name, table_pose=pose, table_height=height), base

    def _reset_task(self, rng: np.random.Generator) -> None:
        base = se2_to_matrix(*self.episode.base_se2)
        xy = np.array([rng.uniform(*self.goal_zone[0]), rng.uniform(*self.goal_zone[1])])
        pos = base[:3, :3] @ np.array([xy[0], xy[1], 0.0]) + base[:3, 3]
        pos[2] = self.episode.scene.table_height + rng.uniform(0.05, 0.25)
        yaw = self.episode.base_se2[2] + rng.uniform(*self.goal_yaw)
        self.goal = np.eye(4)
        self.goal[:3, :3], self.goal[:3, 3] = _palm_down(yaw), pos
        if self.start == "ready":
            self._start_ready()

    def _ready_pose(self) -> np.ndarray:
        """The TCP pose of ``start="ready"`` in world: above the table at ``READY_XY``, palm down."""
        base = se2_to_matrix(*self.episode.base_se2)
        pose = np.eye(4)
        pose[:3, 3] = base[:3, :3] @ np.array([*READY_XY, 0.0]) + base[:3, 3]
        pose[2, 3] = self.episode.scene.table_height + READY_CLEARANCE
        pose[:3, :3] = _palm_down(self.episode.base_se2[2])
        return pose

    def _start_ready(self) -> None:
        """Places the chain (waist and right arm) so that the TCP is at :meth:`_ready_pose` (damped least
        squares on the chain's joints, within their ranges), makes it the posture the controller holds, and settles."""
        m, d = self.model, self.data
        joints = [m.joint(j) for j in C.CHAIN_JOINTS]
        qadr = np.array([j.qposadr[0] for j in joints])
        dadr = np.array([j.dofadr[0] for j in joints])
        lo, hi = np.array([j.range for j in joints]).T
        goal = self._ready_pose()
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for _ in range(READY_IK_ITERATIONS):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err = np.concatenate([goal[:3, 3] - d.site_xpos[self._tcp_site],
                                  mat_to_rotvec(goal[:3, :3] @ d.site_xmat[self._tcp_site].reshape(3, 3).T)])
            if np.linalg.norm(err) < READY_IK_TOL:
                break
            mujoco.mj_jacSite(m, d, jp, jr, self._tcp_site)
            jac = np.vstack([jp, jr])[:, dadr]
            step = jac.T @ np.linalg.solve(jac @ jac.T + READY_IK_DAMPING**2 * np.eye(6), err)
            d.qpos[qadr] = np.clip(d.qpos[qadr] + step, lo, hi)
        d.qvel[dadr] = 0.0
        mujoco.mj_forward(m, d)
        body = [C.BODY_JOINTS.index(j.name) for j in joints]
        self.episode.stand_posture[body] = d.qpos[qadr]
        self._hold()
        self.wbc.step(self.targets, int(round(self.settle_time / PHYSICS_DT)))

    def _goal_obs(self) -> np.ndarray:
        parts = [self.goal[:3, 3], quat_wxyz(self.goal[:3, :3])]
        if self.goal_error_obs:
            d, tcp = self.data, self._tcp_site
            parts += _pose_error(self.goal, d.site_xpos[tcp], d.site_xmat[tcp].reshape(3, 3))
        if self.target_error_obs:
            target = self.targets.hands[0]
            parts += _pose_error(self.goal, target[:3, 3], target[:3, :3])
        return np.concatenate(parts)

    def _errors(self) -> tuple[float, float]:
        d, tcp = self.data, self._tcp_site
        dist = float(np.linalg.norm(d.site_xpos[tcp] - self.goal[:3, 3]))
        rel = d.site_xmat[tcp].reshape(3, 3) @ self.goal[:3, :3].T
        angle = float(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1.0, 1.0)))
        return dist, angle

    def _evaluate(self) -> dict[str, Any]:
        dist, angle = self._errors()
        return {"success": dist < self.pos_tol and angle < self.rot_tol, "distance": dist, "angle": angle}

    def _reward(self, action: Any) -> tuple[float, dict[str, float]]:
        ev = self._evaluation
        terms = {"distance": self.w_dist * (1.0 - math.tanh(ev["distance"] / REWARD_LENGTH)),
                 "orientation": self.w_rot * self._orientation_score(ev["angle"]),
                 "success": self.w_success * float(ev["success"]), "alive": self.w_alive}
        return sum(terms.values()), terms

    def _orientation_score(self, angle: float) -> float:
        """The orientation term's shape in [0, 1] at ``angle`` [rad] from the goal: linear over [0, pi] (v0-v2),
        or ``1 - tanh(angle / rot_scale)``."""
        if self.rot_scale is None:
            return 1.0 - angle / math.pi
        return 1.0 - math.tanh(angle / self.rot_scale)


def _pose_error(goal: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> list[np.ndarray]:
    """The goal (4, 4) relative to a pose in world: position error ``p* - p`` (3) [m] and rotation error
    ``R* R^T`` as a rotation vector (3) [rad]."""
    return [goal[:3, 3] - pos, mat_to_rotvec(goal[:3, :3] @ rot.T)]


def _palm_down(yaw: float) -> np.ndarray:
    """The TCP orientation with the palm down (z toward the floor), closing direction x horizontal at ``yaw``."""
    return np.array([[np.cos(yaw), np.sin(yaw), 0.0], [np.sin(yaw), -np.cos(yaw), 0.0], [0.0, 0.0, -1.0]])


class GraspEnv(TableTopEnv):
    """## Description
    A table (rectangular or round) with one object on it: a sphere (apple-like), a box or a
    cylinder of random size, mass, friction and pose, within reach of TORO's right hand. Pick it
    up: success is the object lifted 10 cm above the table and held for 1 s.

    ## Action space
    ``hand_delta`` (default) or ``wbc_setpoint``, see :class:`ToroEnv`.

    ## Observation space
    ``state``: proprioception (91) + the object's privileged state (19): position (3), quaternion
    (w, x, y, z) (4), linear and angular velocity (6), size (3, Primitive convention, zero-padded),
    kind one-hot (sphere, box, cylinder) (3). ``pointcloud`` / ``rgbd``: proprioception only plus
    the head camera; the object's pose is never given. The table's stored semantic information
    (frame, marker, candidate base poses) is in ``info["table"]`` at reset (a read-only mapping, kept
    whole per sub-env by vector envs) and in :meth:`table_info`.

    ## Rewards
    ``reward = reach + grasp + lift + success`` with ``reach = w_reach * (1 - tanh(|p_tcp -
    p_obj| / 0.2 m))``,
    ``grasp = w_grasp`` when the thumb and at least one finger touch the object, ``lift = w_lift *
    clip(h / 0.1, 0, 1)`` with h [m] the lift of the object above its resting height (only while
    grasped), ``success = w_success`` once held for ``hold_time``. Every term is >= 0 (a fall or
    a dropped object ends the episode and its rewards; it never pays).

    ## Randomizations
    Table kind and height (0.85-0.95 m); object kind; size (sphere r 3-4.5 cm; box 4-7 x 4-7 x
    5-10 cm; cylinder r 2.5-4 cm, h 8-15 cm, 30 % lying); mass 0.1-0.4 kg; friction 0.6-1.2;
    position in the reach zone (off the table's tag, ``toro_envs.scene.TAG_CLEARANCE``) and yaw;
    head-camera noise (``sensor_noise``).

    ## Success conditions
    The object's lift above its resting height >= ``lift_height`` (0.10 m) while grasped, for
    ``hold_time`` (1 s) in a row.

    ## Episode end
    Terminated on a fall (the fall checks of :class:`ToroEnv`: ``fall_pelvis_height``,
    ``fall_body_contact``, ``fall_torso_tilt``, ``fall_com_outside_support``), when the object falls
    off the table (``object_dropped``), or with ``terminate_on_success`` on success (``"success"``);
    ``info["termination"]`` names it. Truncated after 500 steps (10 s).

    ## Reset options
    ``env.reset(options=...)`` fixes what is otherwise random: ``table`` (name), ``table_height``
    [m], ``object`` (dict: ``kind``, ``size``, ``xy`` in the table frame [m], optional ``yaw``,
    ``lying``, ``mass``, ``friction``), ``start_base`` (index of the candidate base to start at).
    Unknown keys raise ValueError.

    ## Arguments
    ``table``, ``table_height``, ``lift_height``, ``hold_time``, ``w_reach`` = 1, ``w_grasp`` =
    0.5, ``w_lift`` = 2, ``w_success`` = 5, ``terminate_on_success`` = False; and those of
    :class:`ToroEnv`.

    ## Version history
    * v0: first version (before the first release the reach term became a bounded reward instead
      of a distance penalty).
      Camera observations (``pointcloud``, ``rgbd``) come at the camera's 30 Hz with ``frame_age``
      (``camera_fps``; before the first release they were rendered every step, ``camera_period``).
    """

    privileged_dim = 19
    reset_options = ("table", "table_height", "object", "start_base")
    #: Whether the object may lie at any candidate base's reach zone (else the first one's).
    random_object_base = False

    def __init__(self, lift_height: float = 0.10, hold_time: float = 1.0, w_reach: float = 1.0,
                 w_grasp: float = 0.5, w_lift: float = 2.0, w_success: float = 5.0,
                 terminate_on_success: bool = False, **kwargs: Any) -> None:
        check_number("lift_height", lift_height, "[m]", low=0.0, strict=True)
        check_number("hold_time", hold_time, "[s]", low=0.0)
        self.lift_height, self.hold_time = lift_height, hold_time
        for name, w in (("w_reach", w_reach), ("w_grasp", w_grasp), ("w_lift", w_lift), ("w_success", w_success)):
            check_number(name, w, "(a reward weight)", low=0.0)
        self.w_reach, self.w_grasp, self.w_lift, self.w_success = w_reach, w_grasp, w_lift, w_success
        self.terminate_on_success = terminate_on_success
        super().__init__(**kwargs)
        EzPickle.__init__(self, lift_height=lift_height, hold_time=hold_time, w_reach=w_reach, w_grasp=w_grasp,
                          w_lift=w_lift, w_success=w_success, terminate_on_success=terminate_on_success, **kwargs)

    # --- scene ----------------------------------------------------------------------------------
    def _choose_start(self, rng: np.random.Generator, bases_world: np.ndarray, object_base: int) -> int:
        """Index of the candidate base the robot starts at: the one the object was placed for."""
        return object_base

    def _scene_config(self, rng: np.random.Generator) -> tuple[SceneConfig, np.ndarray]:
        name, height, pose = self._sample_table(rng)
        info: TableInfo = load_table(name)
        frame = se2_to_matrix(*pose, z=height)
        object_base = int(rng.integers(len(info.base_candidates))) if self.random_object_base else 0
        objects = self._scene_objects(rng, info, frame, info.base_candidates[object_base])
        bases = np.array([matrix_to_se2(frame @ se2_to_matrix(*b)) for b in info.base_candidates])
        start = self._choose_start(rng, bases, object_base)
        if "start_base" in self._options:
            start = self._options["start_base"]
            if not (isinstance(start, (int, np.integer)) and not isinstance(start, bool) and 0 <= start < len(bases)):
                raise ValueError(f"options['start_base'] must be a candidate index (an int) in [0, {len(bases) - 1}], "
                                 f"got {start!r}")
            start = int(start)
        config = SceneConfig(table=name, table_pose=pose, table_height=height, objects=objects)
        return config, bases[start]

    def _scene_objects(self, rng: np.random.Generator, info: TableInfo, frame: np.ndarray,
                       base: np.ndarray) -> tuple[ObjectSpec, ...]:
        """The episode's objects on the table (the task's object first, set as ``object_spec``),
        placed for the candidate ``base`` (x, y, yaw in the table frame)."""
        self.object_spec = self._sample_object(rng, info, frame, base)
        return (self.object_spec,)

    def _reset_task(self, rng: np.random.Generator) -> None:
        m = self.model
        self.object_body = m.body(self.episode.scene.object_bodies[0]).id
        self.object_geom = m.geom(f"{self.episode.scene.object_bodies[0]}_geom").id
        self.rest_height = float(self.data.xpos[self.object_body][2])
        self.thumb_geoms = np.array([m.geom(f"r_thumb_{p}_col").id for p in ("prox", "dist")])
        self.finger_geoms = np.array([m.geom(f"r_{f}_{p}_col").id for f in C.FINGERS[1:] for p in ("prox", "dist")]
                                     + [m.geom("r_palm_pad").id])
        self._held_steps = 0

    # --- evaluation -----------------------------------------------------------------------------
    def _object_contacts(self) -> tuple[bool, bool]:
        geoms = self.data.contact.geom[: self.data.ncon]
        other = geoms[(geoms == self.object_geom).any(axis=1)].ravel()
        return bool(np.isin(self.thumb_geoms, other).any()), bool(np.isin(self.finger_geoms, other).any())

    def _evaluate(self) -> dict[str, Any]:
        thumb, finger = self._object_contacts()
        grasped = thumb and finger
        lift = float(self.data.xpos[self.object_body][2] - self.rest_height)
        self._held_steps = self._held_steps + 1 if (grasped and lift >= self.lift_height) else 0
        success = self._held_steps * self.dt >= self.hold_time - 1e-9
        tcp = self.data.site_xpos[self._tcp_site]
        return {"success": success, "grasped": grasped, "lift": lift,
                "tcp_to_object": float(np.linalg.norm(tcp - self.data.xpos[self.object_body]))}

    def _reward(self, action: Any) -> tuple[float, dict[str, float]]:
        ev = self._evaluation
        terms = {"reach": self.w_reach * (1.0 - math.tanh(ev["tcp_to_object"] / REWARD_LENGTH)),
                 "grasp": self.w_grasp * float(ev["grasped"]),
                 "lift": self.w_lift * float(np.clip(ev["lift"] / self.lift_height, 0.0, 1.0)) * float(ev["grasped"]),
                 "success": self.w_success * float(ev["success"])}
        return sum(terms.values()), terms

    def _termination(self) -> str | None:
        reason = super()._termination()
        if reason is None and self.data.xpos[self.object_body][2] < self.episode.scene.table_height - DROP_DEPTH:
            reason = "object_dropped"
        if reason is None and self.terminate_on_success and self._evaluation["success"]:
            reason = "success"
        return reason

    def _privileged_obs(self) -> np.ndarray:
        d, b = self.data, self.object_body
        size = np.zeros(3)
        size[: len(self.object_spec.size)] = self.object_spec.size
        onehot = np.zeros(3)
        onehot[OBJECT_KINDS.index(self.object_spec.kind)] = 1.0
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
        return np.concatenate([d.xpos[b], d.xquat[b], vel[3:], vel[:3], size, onehot])


class GraspRepositionEnv(GraspEnv):
    """## Description
    Like :class:`GraspEnv`, but TORO starts at a candidate base of the table from where the
    object is not graspable (out of the right hand's reach zone). The action adds a base
    relocation request: a target pelvis SE(2) pose and a trigger; it becomes the base goal of the
    step's command, executed by the locomotion layer (``env.unwrapped.locomotion``, chosen by
    ``locomotion``):

    * ``"relocate"`` (v0, the fast approximation; :class:`toro_envs.locomotion.Relocate`): within the
      step the robot is moved to the requested pose with a positioning error drawn uniformly from a
      cube of side ``positioning_error`` (x, y) and +/- ``yaw_error``, then it settles under the
      balancing controller for ``relocate_settle`` s before control returns (the rest of the step's
      command is replaced by holding the new stance, hand open, head on :meth:`gaze_point`);
      ``info["relocation"]`` is None, ``"done"`` or ``"refused"`` (a pose that would put the robot
      into the table).
    * ``"walk"`` (v1; :class:`toro_envs.locomotion.Walk`): TORO walks there under the balancing
      controller across env steps (the env keeps its step; the arm's targets keep applying and move
      with the walking frame); ``info["relocation"]`` is ``"walking"`` (``info["walk_progress"]`` in
      [0, 1]), ``"done"``, ``"refused"`` (goal beyond ``walk_range`` m, the feet or the arms in or
      near the table, no path) or ``"fell"`` (the episode ends as ``"fall_while_walking"``). With
      ``walk_in_one_step`` the request's env step lasts until the walk ends (a macro step). A
      request while walking is ignored.
    * Both: a refusal's reason is in ``info["relocation_refusal"]`` ("" otherwise), its kind for programs in
      ``info["relocation_refusal_kind"]`` (one of :data:`toro_envs.locomotion.REFUSAL_KINDS`, "" otherwise).

    ``info["locomotion"]`` names the mode, ``info["relocations"]`` counts the finished moves.

    ## Action space
    ``hand_delta``: Box[-1, 1]^11 = the 7 hand entries of :class:`ToroEnv` + base request
    (x, y, yaw) normalized to the table centre +/- ``base_range`` m and +/- pi + trigger
    (> 0.5 relocates; ``relocate``: at most once per ``relocate_cooldown`` steps; ``walk``: not while
    walking). ``wbc_setpoint``: the Dict of :class:`ToroEnv` + ``base_pose`` (3) absolute (x, y, yaw)
    in world + ``relocate`` (1) > 0.5.

    ## Rewards
    Those of :class:`GraspEnv` + ``relocation = -w_relocation`` for each finished relocation.

    ## Episode end
    As :class:`GraspEnv` (a fall while walking included; the fall checks of :class:`ToroEnv`);
    truncated after 1000 steps (20 s, v0) or 3000 steps (60 s, v1: walks take time).

    ## Arguments
    ``locomotion`` = ``"relocate"`` (``"walk"`` in v1), ``positioning_error`` = 0.2 m (the paper's
    cube), ``yaw_error`` = 0.1 rad, ``relocate_settle`` = 0.5 s, ``relocate_cooldown`` = 25 (these
    four: ``relocate`` only), ``walk_range`` = 3.0 m, ``walk_in_one_step`` = False, ``walk_free_hand`` =
    False (the free hand's Cartesian task, :class:`toro_envs.locomotion.Walk`; these three: ``walk`` only),
    ``base_range`` = 1.2 m, ``w_relocation`` = 0.5; and those of :class:`GraspEnv`.

    ## Version history
    * v0: first version (``relocate`` locomotion mode).
      Camera observations (``pointcloud``, ``rgbd``) come at the camera's 30 Hz with ``frame_age``
      (``camera_fps``; before the first release they were rendered every step, ``camera_period``).
    * v1: relocation requests walk (``walk`` locomotion mode), 3000 steps; fall checks for a collapse
      with the pelvis up (torso tilt, CoM outside the support polygon; in every version). Walks keep
      the arms clear of the table and correct their last steps from the measured feet
      (:class:`toro_envs.locomotion.Walk`; measured by ``benchmarks/bench_walking.py``). Refusals of
      both modes are ``"refused"`` with the reason in ``info["relocation_refusal"]`` and its kind in
      ``info["relocation_refusal_kind"]``.
    """

    extra_action_dim = 4

    def __init__(self, positioning_error: float = 0.2, yaw_error: float = 0.1, relocate_settle: float = 0.5,
                 base_range: float = 1.2, relocate_cooldown: int = 25, w_relocation: float = 0.5,
                 locomotion: str = "relocate", walk_range: float = 3.0, walk_in_one_step: bool = False,
                 walk_free_hand: bool = False, **kwargs: Any) -> None:
        if locomotion == "relocate":
            mode = Relocate(positioning_error, yaw_error, relocate_settle, relocate_cooldown)
        elif locomotion == "walk":
            mode = Walk(max_distance=walk_range, one_step=walk_in_one_step, free_hand=walk_free_hand)
        else:
            raise ValueError(f"locomotion={locomotion!r} is not valid; valid values: 'relocate', 'walk'")
        check_number("base_range", base_range, "[m]", low=0.0, strict=True)
        check_number("w_relocation", w_relocation, "(a reward weight)", low=0.0)
        self.base_range, self.w_relocation = base_range, w_relocation
        super().__init__(**kwargs)
        self.locomotion = mode
        EzPickle.__init__(self, positioning_error=positioning_error, yaw_error=yaw_error,
                          relocate_settle=relocate_settle, base_range=base_range,
                          relocate_cooldown=relocate_cooldown, w_relocation=w_relocation, locomotion=locomotion,
                          walk_range=walk_range, walk_in_one_step=walk_in_one_step, walk_free_hand=walk_free_hand,
                          **kwargs)

    def _setpoint_space(self) -> dict[str, spaces.Space]:
        sp = super()._setpoint_space()
        sp["base_pose"] = spaces.Box(-np.inf, np.inf, (3,), np.float64)
        sp["relocate"] = spaces.Box(0.0, 1.0, (1,), np.float64)
        return sp

    random_object_base = True

    def _choose_start(self, rng: np.random.Generator, bases_world: np.ndarray, object_base: int) -> int:
        """A candidate from where the object is out of reach: more than ``OUT_OF_REACH`` from it, at random."""
        dist = np.linalg.norm(bases_world[:, :2] - self.object_spec.pose[:2, 3], axis=1)
        far = np.flatnonzero(dist > OUT_OF_REACH)
        return int(rng.choice(far)) if len(far) else int(np.argmax(dist))

    def _base_goal(self, extra: np.ndarray | dict) -> np.ndarray | None:
        """The base request of the action: ``base_pose`` if ``relocate`` > 0.5 (``wbc_setpoint``), or
        the normalized (x, y, yaw) if the trigger > 0.5 and the cooldown is over (``hand_delta``)."""
        if isinstance(extra, dict):
            return extra["base_pose"] if float(extra["relocate"][0]) > 0.5 else None
        if not (extra[3] > 0.5 and self.locomotion.ready):
            return None
        centre = self.episode.scene.table_frame[:2, 3]
        return np.array([centre[0] + extra[0] * self.base_range, centre[1] + extra[1] * self.base_range,
                         extra[2] * np.pi])

    @property
    def relocate_settle(self) -> float:
        """Simulated time the robot settles after a relocation [s] (not counted in env steps; 0 when walking)."""
        return getattr(self.locomotion, "settle_time", 0.0)

    @property
    def positioning_error(self) -> float:
        """Side of the square of the relocation's landing error in x and y [m] (``relocate``; 0 when
        walking: a walk's error is measured, ``benchmarks/bench_walking.py``)."""
        return getattr(self.locomotion, "positioning_error", 0.0)

    def _evaluate(self) -> dict[str, Any]:
        ev = super()._evaluate()
        ev.update(self.locomotion.info())
        return ev

    def _reward(self, action: Any) -> tuple[float, dict[str, float]]:
        _, terms = super()._reward(action)
        terms["relocation"] = -self.w_relocation * float(self.locomotion.relocated)
        return sum(terms.values()), terms


def hand_setpoint_from_pose(pose: np.ndarray) -> dict[str, np.ndarray]:
    """The ``hand_pos`` / ``hand_quat`` entries of a ``wbc_setpoint`` action for a 4x4 TCP pose."""
    return {"hand_pos": np.asarray(pose)[:3, 3].copy(), "hand_quat": quat_wxyz(np.asarray(pose)[:3, :3])}


__all__ = ["GraspEnv", "GraspRepositionEnv", "ReachEnv", "hand_setpoint_from_pose"]
