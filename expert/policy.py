"""The paper's pipeline (Fig. 2) as a scripted policy: perceive, plan, act; reposition when needed.

The expert acts only through the env's public interface, exactly these parts of it (``u`` is
``env.unwrapped``):

* actions: ``wbc_setpoint`` dicts through ``env.step`` (``base_pose``/``relocate`` where
  ``env.action_space`` has them); ``env.reset(seed=...)``;
* ``info``: ``info["table"]`` (the table's stored semantic information: frame, top shape and
  size, candidate base poses), ``is_success``, ``termination``, ``relocation``;
* ``u.head_pointcloud(None)`` (the head camera's full-resolution cloud) and ``u.gaze_point()``
  (the work area in front of the right hand);
* ``u.readout`` (:class:`toro_envs.readout.RobotReadout`, what the robot knows of itself): pelvis,
  TCP and camera poses, chain joint angles, finger closure, the controller targets in force,
  its own collision spheres, the sole corners, its configuration with objects unknown and the
  planning model (robot and tables; the checker ignores the objects);
* the env's settings: ``u.action_mode``, ``u.obs_mode``, ``u.dt``, ``u.gaze_xy`` and,
  with relocation, ``u.relocate_settle``.

It never reads the object's true pose; the observations it receives are not used beyond the
head cloud.

Stages of one episode (banner-marked in :meth:`GraspExpert.run`):

1. PERCEIVE: look at the table's work area (then around the table top if nothing is found), fit
   primitives to the cloud (:func:`expert.perception.parse_scene`) with the robot's own body
   filtered out; the target is the object nearest the right hand's work area.
2. PLAN: parametric grasps (:func:`expert.grasps.plan_grasps`), selection (collisions, the
   reachability map, 0.7 capability + 0.3 closeness), then for the best grasps IK
   (:mod:`expert.ik`) at the pre-grasp and grasp poses and an RRT-Connect path to the pre-grasp
   (:mod:`expert.planning`); the CoM of the planned motion is checked against the support polygon.
3. REPOSITION (no reachable or no executable grasp): rank the table's candidate hip frames with
   Algorithm 1 (:func:`expert.base_placement.rank_bases`) over all non-colliding grasps, ask the
   env to relocate there, and perceive again (bounded).
4. ACT: follow the planned motion to the pre-grasp, move in, close the hand (one synchronized
   closure), lift, hold. Failed grasps are detected from proprioception and the next grasp is
   tried (the paper's future work, here done): a hand that stops short of the grasp pose is not
   closed; a hand that closes on nothing is seen from the finger angles; an object lifted but not
   held (the env counts a grasp only with the thumb on it) is put back down before the hand
   opens; the hand opens fully before it backs off; when the arm then hides the object from the
   head camera, it goes back to its start posture and looks again.

Grasps are moved toward the thumb's side of the TCP before selection (:func:`thumb_shifts`):
the i-limb model's thumb closes 3.2 cm beside the TCP, so that on a narrow object centred at the
TCP it only grazes the object's side.

Baselines (``ExpertConfig.baseline``): ``"full"``; ``"no_reposition"``; ``"single_grasp"`` (the
base is chosen for the single best grasp only, inverse-reachability style as in Vahrenkamp 2013 /
Burget 2015); ``"no_cube"`` (Algorithm 1 with the cube shrunk to one voxel); ``"nearest_base"``
(no reachability at all: the candidate base whose work area in front of the right hand is nearest
the perceived object, the naive "walk up to it").
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
from ompl import util as ou

from expert.base_placement import hip_frames, rank_bases
from expert.grasps import GraspSet, HandSpec, plan_grasps
from expert.ik import IKSolver, IterationClock
from expert.perception import parse_scene
from expert.planning import (
    ChainKinematics,
    ChainPlanner,
    PlannedMotion,
    SceneCollisionChecker,
    cartesian_trajectory,
    check_com,
    time_parametrize,
)
from expert.selection import HandSpheres, SelectionWeights, hand_collisions, select_grasps
from reachability import CapabilityMap
from toro_envs import constants as C
from toro_envs.envs.base import quat_wxyz
from toro_envs.readout import RobotReadout
from toro_envs.robot import MANIPULATION_CHAIN, TORO_XML, Robot, joint_speed_limits
from toro_envs.scene import se2_to_matrix

BASELINES = ("full", "no_reposition", "single_grasp", "no_cube", "nearest_base")
#: The seed of OMPL's process-wide random generator (see :func:`seed_planning`).
PLANNING_SEED = 1


@functools.cache
def seed_planning(seed: int = PLANNING_SEED) -> None:
    """Seeds OMPL's process-wide generator, once per process. OMPL takes a seed only before its
    first random number, so the program calls this where it starts (the CLI's ``main()``, the
    expert's constructor): a fresh process running the same episodes in the same order then plans
    the same paths."""
    ou.RNG.setSeed(seed)


@dataclass(frozen=True)
class ExpertConfig:
    """Settings of the scripted expert.

    Attributes:
        baseline: one of :data:`BASELINES`.
        weights: grasp quality weights (paper: 0.7 capability, 0.3 closeness).
        cube: side of the grasping region of Algorithm 1, the positioning uncertainty [m].
        max_relocations: repositionings per episode before giving up.
        max_attempts: grasp executions per episode before giving up.
        candidates: best-ranked grasps that get IK and motion planning per attempt.
        plan_timeout: RRT-Connect time budget per plan [s].
        ik_timeout: IK time budget per pose [s], on ``ik_clock``.
        ik_clock: the IK race's clock: an :class:`~expert.ik.IterationClock` counts the solvers'
            iterations, so that the same episode makes the same choices on any machine and under
            any load (the same command gives the same table); None: the wall clock, as TRAC-IK
            (then the race's winner, and so the episode, can change with the machine's load).
        lift: lift of the hand after closing [m].
        close_time: time given to the hand to close [s].
        hold_time: time the object is held up [s].
        camera_settle: env steps to wait for a fresh camera frame.
        press: how far the hand moves past the grasp pose along a downward approach before
            closing, so the palm pins the object to the table while the fingers close [m].
        approach_time: duration of the straight move from the pre-grasp to the grasp [s].
        settle_steps: env steps the hand rests at the grasp pose before closing.
        spacing: grasp spacing (linear [m], angular [rad]) for ``plan_grasps``; None: the hand's default.
        retreat: after a failed grasp, take the arm back to its start posture before looking again
            (off by default: in a 25-episode trial it caused falls).
        safe_edge_distance: the grasp planner's least distance of a finger from an object edge [m]
            (0.015 leaves no top grasp on boxes under about 5 cm; 0.008 did not raise the success
            rate in a 50-episode trial).
        fallback_safe_edge_distance: the safe edge distance of a second grasp planning on boxes,
            whose grasps are added on the faces the first gives none (faces under about 5 cm);
            not below ``safe_edge_distance`` disables it [m].
        transit_clearance: least distance of the open hand's sphere model from the target along
            the planned transit to the pre-grasp [m] (the hand's tracking error; a knocked sphere
            rolls off the table).
        transit_speed: fraction of the joint speed limits that the planned transit uses (0.8
            gave 4 falls in 100 episodes, the fast arm swing throwing the robot off balance or the
            lagging hand into the table; 0.55 gave 1).
        reach_tolerance: a hand farther than this from the grasp pose at the end of the approach
            has not got there; the grasp counts as failed ("not_reached") without closing [m].
        grip_closed: finger closure (:meth:`~toro_envs.readout.RobotReadout.finger_closure`, fraction
            of the closed limit) above which the hand has closed on nothing [1].
        grip_open: finger closure below which the opening hand counts as open [1].
        reach_wait_steps: env steps a hand that lags at the end of the approach gets to reach the
            grasp pose (15 x 20 ms = 0.3 s).
        press_time: duration of the move from the grasp pose to the pressed pose [s].
        lift_time: duration of the lift after closing, and of putting a lifted object back [s].
        back_off_time: duration of the move back to the pre-grasp after a failed grasp [s].
        open_time: the most time the hand gets to open after a failed grasp, in units of
            ``close_time`` [1]; it opens at least ``open_min_steps`` env steps.
        open_min_steps: env steps the hand opens at least before its closure is looked at.
        max_steps: env steps after which the expert ends the episode itself (failure "step budget",
            e.g. to bound a test); None: only the env ends it (its time limit, a fall).
        max_approach_jump: largest change of a joint angle between the IK solutions at the
            pre-grasp and at the grasp [rad]; more means two IK branches, and the pre-grasp is
            solved again from the grasp's solution (else the candidate is not executable).
        min_tcp_height: a top grasp of a box whose TCP is lower above the table plane is raised to
            this height [m], so that the closing thumb's arc (it reaches about 3 cm past the TCP)
            stays above the table; 0 disables. Round objects are not raised: they squeeze out of a
            grasp above their middle (a sphere in reach dropped).
        thumb_offset: the most a grasp is moved along +y_tcp [m], so that the thumb lands on the
            object: the thumb closes in the plane y_tcp = -3.2 cm of the TCP frame, beside the
            fingers (y_tcp -2.8 ... +2.8 cm), and on a narrow object centred at the TCP it only
            grazes its side (a 4-5 cm box or a lying cylinder is lifted by fingers and palm alone,
            without the thumb, which is no grasp; a small sphere is pushed out sideways). Each
            grasp is moved just so far that the thumb's plane is 1 cm inside the object
            (:func:`thumb_shifts`), spheres by the whole amount. None: half the thumb's offset
            from the fingers' middle, read from the hand model (1.6 cm); 0 disables.
    """

    baseline: str = "full"
    weights: SelectionWeights = field(default_factory=SelectionWeights)
    cube: float = 0.20
    max_relocations: int = 3
    max_attempts: int = 3
    candidates: int = 6
    plan_timeout: float = 1.0
    ik_timeout: float = 0.01
    ik_clock: IterationClock | None = IterationClock()
    lift: float = 0.15
    close_time: float = 0.9
    hold_time: float = 1.3
    camera_settle: int = 1
    press: float = 0.015
    approach_time: float = 0.6
    settle_steps: int = 0
    spacing: tuple[float, float] | None = None
    retreat: bool = False
    safe_edge_distance: float = 0.015
    min_tcp_height: float = 0.04
    thumb_offset: float | None = None
    fallback_safe_edge_distance: float = 0.008
    transit_clearance: float = 0.03
    transit_speed: float = 0.55
    reach_tolerance: float = 0.025
    grip_closed: float = 0.93
    grip_open: float = 0.1
    reach_wait_steps: int = 15
    press_time: float = 0.3
    lift_time: float = 0.7
    back_off_time: float = 0.6
    open_time: float = 1.2
    open_min_steps: int = 15
    max_approach_jump: float = 0.8
    max_steps: int | None = None

    def __post_init__(self) -> None:
        if self.baseline not in BASELINES:
            raise ValueError(f"baseline={self.baseline!r} is not valid; valid values: {', '.join(BASELINES)}")
        if not self.cube > 0:
            raise ValueError("cube must be positive")
        if self.max_steps is not None and not self.max_steps >= 1:
            raise ValueError(f"max_steps must be None or >= 1, got {self.max_steps!r}")


def thumb_geometry(model: mujoco.MjModel | None = None) -> tuple[float, float]:
    """The right thumb's closing plane y_tcp in the TCP frame (negative: on the -y_tcp side of the
    TCP), and half its distance from the middle of the four fingers, in the open hand of the
    robot model [m]."""
    m = model if model is not None else mujoco.MjModel.from_xml_path(str(TORO_XML))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    tcp = m.site(C.CHAIN_TIP).id
    rot, pos = d.site_xmat[tcp].reshape(3, 3), d.site_xpos[tcp]

    def y_of(geom: str) -> float:
        return float((d.geom_xpos[m.geom(geom).id] - pos) @ rot[:, 1])

    fingers = np.mean([y_of(f"r_{f}_dist_col") for f in C.FINGERS[1:]])
    thumb = y_of("r_thumb_dist_col")
    return thumb, 0.5 * (fingers - thumb)


def shift_grasps(grasps: GraspSet, offset: float | np.ndarray) -> GraspSet:
    """The grasps (and their pre-grasps) moved by ``offset`` (scalar or (N,)) along their own y_tcp
    axis [m]."""
    offset = np.broadcast_to(np.asarray(offset, dtype=float), (len(grasps),))
    if len(grasps) == 0 or not np.any(offset):
        return grasps
    poses, pre = grasps.poses.copy(), grasps.pregrasp_poses.copy()
    poses[:, :3, 3] += offset[:, None] * poses[:, :3, 1]
    pre[:, :3, 3] += offset[:, None] * pre[:, :3, 1]
    return dataclasses.replace(grasps, poses=poses, pregrasp_poses=pre)


def concat_grasps(a: GraspSet, b: GraspSet) -> GraspSet:
    """The grasps of ``a`` followed by those of ``b`` (same primitive)."""
    return dataclasses.replace(a, **{k: np.concatenate([getattr(a, k), getattr(b, k)]) for k in GraspSet._ARRAYS})


def thumb_shifts(grasps: GraspSet, primitive, max_shift: float, thumb_y: float, margin: float = 0.01) -> np.ndarray:
    """Shift (N,) along +y_tcp [m] that puts the thumb's closing plane (``thumb_y`` < 0 in the TCP
    frame) ``margin`` inside the object, at most ``max_shift``: an object that reaches far enough
    toward the thumb's side of the TCP (a tall box grasped from the side) needs none, and a
    shifted side grasp could put the hand into the table. A sphere always gets ``max_shift``: it
    is held only when thumb and fingers squeeze it across its middle.
    """
    n = len(grasps)
    if n == 0 or max_shift <= 0:
        return np.zeros(n)
    if primitive.kind == "sphere":
        return np.full(n, max_shift)
    tcp, y = grasps.poses[:, :3, 3], grasps.poses[:, :3, 1]
    lo, hi = np.zeros(n), np.full(n, 0.5)  # distance from the TCP to the surface along -y_tcp
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        inside = primitive.signed_distance(tcp - mid[:, None] * y) < 0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return np.clip(-thumb_y + margin - lo, 0.0, max_shift)


@dataclass
class EpisodeLog:
    """What one episode did; one row of ``results.csv``."""

    seed: int
    success: bool = False
    failure: str = ""
    object_kind: str = ""  # the kind perception found (the true kind is not known to the expert)
    relocations: int = 0
    attempts: int = 0
    grasps_generated: int = 0
    grasps_collision_free: int = 0
    grasps_reachable: int = 0
    grasps_executable: int = 0
    perception_s: float = 0.0
    planning_s: float = 0.0
    rank_bases_s: float = 0.0
    wall_s: float = 0.0
    sim_s: float = 0.0
    fell: bool = False
    termination: str = ""
    plan_failures: dict = field(default_factory=dict)  # why candidate grasps were not executable
    outcomes: list = field(default_factory=list)  # outcome of each grasp execution


@dataclass
class GraspPlan:
    """An executable grasp: the motion to the pre-grasp and the joint angles at the grasp."""

    index: int
    motion: PlannedMotion
    q_pre: np.ndarray
    q_grasp: np.ndarray
    grasp_pose: np.ndarray
    pre_pose: np.ndarray


class GraspExpert:
    """The scripted expert for ``TORO/Grasp-v0`` and ``TORO/GraspReposition-v0``.

    Args:
        env: the environment, made with ``action_mode="wbc_setpoint"`` and
            ``obs_mode="pointcloud"`` (wrappers allowed).
        config: settings.
        cmap: the capability map (None: the shipped one).
    """

    def __init__(self, env, config: ExpertConfig = ExpertConfig(), cmap: CapabilityMap | None = None) -> None:
        self.env = env
        self.u = env.unwrapped
        if self.u.action_mode != "wbc_setpoint" or self.u.obs_mode != "pointcloud":
            raise ValueError("the expert needs an env made with action_mode='wbc_setpoint', obs_mode='pointcloud'")
        seed_planning()
        self.config = config
        self.cmap = cmap if cmap is not None else CapabilityMap.load()
        self.hand = HandSpec.ilimb(safe_edge_distance=config.safe_edge_distance)
        self.narrow_hand = (HandSpec.ilimb(safe_edge_distance=config.fallback_safe_edge_distance)
                            if config.fallback_safe_edge_distance < config.safe_edge_distance else None)
        self.spheres = HandSpheres.from_model()
        self.thumb_y, offset = thumb_geometry()
        self.thumb_offset = offset if config.thumb_offset is None else config.thumb_offset
        self.rng = np.random.default_rng(0)
        self._setup_done_for: Any = None

    # ---------------------------------------------------------------- the robot's own state
    @property
    def readout(self) -> RobotReadout:
        """What the robot knows of itself in the current scene (the env's readout)."""
        return self.u.readout

    def _per_scene_setup(self) -> None:
        """Planning structures for the current scene model (rebuilt when the env compiles a new one)."""
        planning = self.readout.planning_model()
        if self._setup_done_for is planning.model:
            return
        m = planning.model
        self.robot = Robot(m)
        # Objects are not known to the planner from the simulator: the target is checked against
        # its perceived primitive instead (see _path_clear_of).
        self.checker = SceneCollisionChecker(m, MANIPULATION_CHAIN, clearance=0.01,
                                             ignore_bodies=planning.ignore_bodies)
        self.rrt = ChainPlanner(self.checker, resolution=0.03)
        self.kin = ChainKinematics(self.robot, MANIPULATION_CHAIN)
        self.ik = IKSolver(self.robot.pin_full, MANIPULATION_CHAIN.joints, MANIPULATION_CHAIN.tip, C.CHAIN_BASE)
        self.vmax = joint_speed_limits(m, MANIPULATION_CHAIN.joints)
        self._setup_done_for = m

    def pelvis_pose(self) -> np.ndarray:
        return self.readout.pelvis_pose()

    def tcp_pose(self) -> np.ndarray:
        return self.readout.tcp_pose()

    def chain_q(self) -> np.ndarray:
        return self.readout.joint_positions(MANIPULATION_CHAIN.joints)

    def finger_closure(self) -> float:
        """Mean flexion of the four fingers relative to their closed limit, in [0, 1]."""
        return self.readout.finger_closure()

    # ---------------------------------------------------------------- acting
    def _setpoint(self, hand: np.ndarray, posture: np.ndarray, com: np.ndarray | None = None,
                  grip: float = 0.0, gaze: np.ndarray | None = None, hand_vel: np.ndarray | None = None,
                  relocate: np.ndarray | None = None) -> dict[str, np.ndarray]:
        t = self.readout.setpoints()
        a = {"com": (t.com if com is None else com).copy(), "com_quat": quat_wxyz(t.base_rot),
             "hand_pos": hand[:3, 3].copy(), "hand_quat": quat_wxyz(hand[:3, :3]),
             "hand_vel": np.zeros(6) if hand_vel is None else hand_vel, "posture": np.asarray(posture, float),
             "grip": np.array([grip]), "gaze": self._gaze if gaze is None else gaze}
        if "base_pose" in self.env.action_space.spaces:
            a["base_pose"] = self.readout.base_se2() if relocate is None else relocate
            a["relocate"] = np.array([0.0 if relocate is None else 1.0])
        return a

    def _step(self, action: dict) -> bool:
        """One env step; False once the episode is over."""
        self.obs, _, terminated, truncated, self.info = self.env.step(action)
        self.sim_time += self.u.dt
        if self.info.get("relocation") == "done" and action.get("relocate", [0])[0] > 0.5:
            self.sim_time += self.u.relocate_settle
        self.steps += 1
        self.out_of_steps = self.config.max_steps is not None and self.steps >= self.config.max_steps
        self.done = terminated or truncated or self.out_of_steps
        return not self.done

    def _hold(self, steps: int, grip: float = 0.0) -> bool:
        hand, posture = self.readout.setpoints().hands[0], self.chain_q()
        for _ in range(steps):
            if not self._step(self._setpoint(hand, posture, grip=grip)):
                return False
        return True

    def _follow(self, motion: PlannedMotion, grip: float = 0.0) -> bool:
        """Streams a planned motion, one setpoint per env step (its dt is the env step)."""
        hand = motion.hand
        vel = np.zeros((len(hand), 6))
        dt = max(float(motion.t[1] - motion.t[0]), 1e-6) if len(motion.t) > 1 else 1.0
        vel[1:, :3] = np.diff(hand[:, :3, 3], axis=0) / dt
        for k in range(len(motion.t)):
            if not self._step(self._setpoint(hand[k], motion.q[k], com=motion.com[k], grip=grip, hand_vel=vel[k])):
                return False
        return True

    def _cartesian(self, start: np.ndarray, goal: np.ndarray, q_goal: np.ndarray, duration: float,
                   grip: float) -> bool:
        """A straight hand motion start -> goal in ``duration`` s, posture blending to ``q_goal``."""
        steps = max(int(round(duration / self.u.dt)), 1)
        q0 = self.chain_q()
        r0, r1 = start[:3, :3], goal[:3, :3]
        rel = pin.log3(r0.T @ r1)
        for k in range(1, steps + 1):
            s = k / steps
            s = s * s * (3 - 2 * s)
            pose = np.eye(4)
            pose[:3, 3] = start[:3, 3] + s * (goal[:3, 3] - start[:3, 3])
            pose[:3, :3] = r0 @ pin.exp3(s * rel)
            if not self._step(self._setpoint(pose, q0 + s * (q_goal - q0), grip=grip)):
                return False
        return True

    # ---------------------------------------------------------------- 1. perceive
    def _self_filter(self, points: np.ndarray, margin: float = 0.03) -> np.ndarray:
        """Drops points on the robot's own body (its collision geoms' bounding spheres; proprioception)."""
        keep = np.ones(len(points), dtype=bool)
        for centre, radius in zip(*self.readout.self_spheres(), strict=True):
            keep &= np.linalg.norm(points - centre, axis=1) > radius + margin
        return points[keep]

    def work_point(self) -> np.ndarray:
        """The table top in front of the right hand (where the env's head looks by default)."""
        return self.u.gaze_point()

    def _gaze_points(self) -> list[np.ndarray]:
        """The work area, then the table centre and points around the table top."""
        t = self.table
        centre = t["frame"][:3, 3]
        pts = [self.work_point(), centre.copy()]
        r = 0.5 * (min(t["top_size"]) if t["top_shape"] == "box" else t["top_size"][0])
        for a in np.linspace(0, 2 * np.pi, 6, endpoint=False):
            pts.append(centre + t["frame"][:3, :3] @ np.array([r * np.cos(a), r * np.sin(a), 0.0]))
        return pts

    def perceive(self, log: EpisodeLog):
        """Finds the target primitive; returns (primitive, parsed scene) or (None, last result)."""
        best, best_res = None, None
        for gaze in self._gaze_points():
            self._gaze = gaze
            if not self._hold(self.config.camera_settle + 2):
                return None, None
            t0 = time.perf_counter()
            pts, _ = self.u.head_pointcloud(None)
            pts = self._self_filter(pts)
            cam = self.readout.camera_pose()[:3, 3]
            res = parse_scene(pts, viewpoint=cam)
            log.perception_s += time.perf_counter() - t0
            best_res = res
            if res.objects:
                work = self.work_point()
                best = min(res.objects, key=lambda o: np.linalg.norm(o.pose[:2, 3] - work[:2]))
                return best, res
        return best, best_res

    @staticmethod
    def _obstacles_apart_from(obstacles: np.ndarray, primitive, margin: float = 0.03) -> np.ndarray:
        """Unmodelled points without those hugging the target: a single view leaves parts of the
        target unexplained (its far side fitted short), and they must not block its own grasps."""
        if obstacles is None or len(obstacles) == 0:
            return obstacles
        return obstacles[primitive.signed_distance(obstacles) > margin]

    # ---------------------------------------------------------------- 2. plan
    def _path_clear_of(self, motion: PlannedMotion, primitive) -> bool:
        """The hand along the whole transit keeps ``transit_clearance`` from the target: the
        compliant hand lags its setpoints by up to 2-3 cm and 0.2 rad on a fast transit (10 cm
        from the TCP that is 2 cm), and the fitted primitive is off by about 1 cm."""
        poses = motion.hand
        centres = self.spheres.in_world(poses).reshape(-1, 3)
        radii = np.tile(self.spheres.radii, len(poses))
        return bool(np.all(primitive.signed_distance(centres) > radii + self.config.transit_clearance))

    def plan_grasp(self, grasps, selection, primitive, log: EpisodeLog) -> GraspPlan | None:
        """IK and RRT for the best-ranked grasps; the first executable one."""
        self._per_scene_setup()
        base = self.pelvis_pose()
        qpos = self.readout.configuration()
        self.checker.set_state(qpos)
        q_now = self.chain_q()
        self.checker.keep_out = self._hand_clear_of(primitive)
        q_start = q_now if self.checker.is_valid(q_now) else self._escape(q_now)
        corners = self.readout.sole_corners_xy()
        t0 = time.perf_counter()
        found = None
        tried = 0
        clock = self.config.ik_clock if self.config.ik_clock is not None else time.perf_counter
        ik_args = {"timeout": self.config.ik_timeout, "rng": self.rng, "clock": clock}
        for idx in selection.order:
            if tried >= self.config.candidates:
                break
            if idx in self._failed:
                continue
            tried += 1
            pre, grasp = grasps.pregrasp_poses[idx], grasps.poses[idx]
            fail = log.plan_failures
            ik_pre = self.ik.solve(pre, q_now, base_pose=base, **ik_args)
            if not ik_pre.success:
                fail["ik_pregrasp"] += 1
                continue
            if not self.checker.is_valid(ik_pre.q):
                fail["pregrasp_collides"] += 1
                continue
            ik_g = self.ik.solve(grasp, ik_pre.q, base_pose=base, **ik_args)
            if not ik_g.success:
                fail["ik_grasp"] += 1
                continue
            if self._jump(ik_g.q, ik_pre.q) > self.config.max_approach_jump:
                # Another IK branch (the seed's Newton ran into a joint limit, a restart won): the
                # straight 10 cm approach would swing the arm across and stop short. The
                # pre-grasp in the grasp's branch instead.
                again = self.ik.solve(pre, ik_g.q, base_pose=base, **ik_args)
                if not (again.success and self._jump(again.q, ik_g.q) <= self.config.max_approach_jump
                        and self.checker.is_valid(again.q)):
                    fail["ik_branch"] += 1
                    continue
                ik_pre = again
            if q_start is None:
                fail["start_collides"] += 1
                continue
            result = self.rrt.plan(q_start, ik_pre.q, timeout=self.config.plan_timeout)
            if not result.success:
                fail["rrt"] += 1
                continue
            if q_start is not q_now:
                result = dataclasses.replace(result, path=np.vstack([q_now, result.path]))
            traj = time_parametrize(result.path, self.vmax, dt=self.u.dt, speed_scale=self.config.transit_speed)
            motion = cartesian_trajectory(self.kin, qpos, traj, path=result.path)
            if not check_com(motion.com, corners).valid:  # paper Sec. V-C: execution refused
                fail["com_invalid"] += 1
                continue
            if not self._path_clear_of(motion, primitive):
                fail["path_hits_object"] += 1
                continue
            found = GraspPlan(int(idx), motion, ik_pre.q, ik_g.q, grasp, pre)
            break
        self.checker.keep_out = None
        log.planning_s += time.perf_counter() - t0
        return found

    def _hand_clear_of(self, primitive):
        """The planner's extra validity test: the open hand keeps ``transit_clearance`` from the
        perceived target (the simulator's geoms of the object are not the planner's to know)."""
        tcp = self.checker.model.site(C.CHAIN_TIP).id
        centers, radii = self.spheres.centers, self.spheres.radii + self.config.transit_clearance

        def keep_out(data) -> bool:
            world = centers @ data.site_xmat[tcp].reshape(3, 3).T + data.site_xpos[tcp]
            return bool(np.all(primitive.signed_distance(world) > radii))

        return keep_out

    @staticmethod
    def _jump(a: np.ndarray, b: np.ndarray) -> float:
        """Largest joint angle difference between two chain configurations [rad]."""
        return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))

    def _escape(self, q: np.ndarray, tries: int = 100) -> np.ndarray | None:
        """A valid chain configuration near ``q``, which is within the planner's clearance of the
        scene but not in it (after a relocation a thumb may stand 5 mm above the table top): the
        RRT starts there, behind a straight move that keeps every contact distance positive.
        None when ``q`` penetrates the scene or nothing valid is found nearby."""
        c = self.checker
        if any(dist <= 0 for _, _, dist in c.collisions(q)):
            return None
        for scale in (0.03, 0.08, 0.15):
            for _ in range(tries):
                cand = np.clip(q + self.rng.normal(0.0, scale, q.shape), c.lower, c.upper)
                if not c.is_valid(cand):
                    continue
                steps = np.linspace(0.0, 1.0, 8)[1:-1]
                if all(dist > 0 for s in steps for _, _, dist in c.collisions(q + s * (cand - q))):
                    return cand
        return None

    # ---------------------------------------------------------------- 3. reposition
    def choose_base(self, grasps, selection, log: EpisodeLog, rule: str | None = None) -> np.ndarray | None:
        """The candidate base of the table to go to, (x, y, yaw) world, by Algorithm 1 or a baseline's
        rule (``rule``, one of :data:`BASELINES` but ``"no_reposition"``; None: the configured one)."""
        cfg = self.config
        rule = cfg.baseline if rule is None else rule
        if rule not in BASELINES or rule == "no_reposition":
            valid = ", ".join(b for b in BASELINES if b != "no_reposition")
            raise ValueError(f"rule={rule!r} chooses no base; valid: {valid}")
        cands = np.asarray(self.table["base_candidates"])
        hips = hip_frames(cands, self.pelvis_pose()[2, 3])
        free = grasps.poses[selection.collision_free]
        if len(free) == 0 or rule == "nearest_base":
            return self._nearest_base(cands)
        t0 = time.perf_counter()
        if rule == "single_grasp":
            # Inverse reachability for one grasp: the best single (grasp, base) pair by the map.
            inv = np.linalg.inv(hips)
            in_base = np.einsum("mij,njk->mnik", inv, free)
            score = (self.cmap.is_reachable(in_base.reshape(-1, 4, 4))
                     * self.cmap.capability(in_base.reshape(-1, 4, 4))).reshape(len(hips), len(free))
            d = score.max(axis=1)
        else:
            cube = self.cmap.resolution if rule == "no_cube" else cfg.cube
            d = rank_bases(self.cmap, free, hips, cube=cube)
        log.rank_bases_s += time.perf_counter() - t0
        order = np.argsort(-d)
        here = self.readout.base_se2()
        for j in order:  # the best frame that is not where the robot already stands
            if d[j] <= 0:
                return None
            if np.linalg.norm(cands[j, :2] - here[:2]) > 0.05 or abs(np.cos(cands[j, 2] - here[2]) - 1) > 0.01:
                return cands[j]
        return None

    def _nearest_base(self, cands: np.ndarray) -> np.ndarray | None:
        """The candidate base (not the current one) whose work area in front of the right hand is
        nearest the perceived object: the ``nearest_base`` rule, and every rule's move when no grasp
        is usable from here (a far, single view fits the object poorly), to look again closer."""
        if self._target is None:
            return None
        here = self.readout.base_se2()
        work = np.array([se2_to_matrix(*c)[:2, :2] @ np.array(self.u.gaze_xy) + c[:2] for c in cands])
        dist = np.linalg.norm(work - self._target.pose[:2, 3], axis=1)
        for j in np.argsort(dist):
            if np.linalg.norm(cands[j, :2] - here[:2]) > 0.05:
                return cands[j]
        return None

    def relocate(self, base: np.ndarray) -> bool:
        self._gaze = self.work_point()
        hand, posture = self.readout.setpoints().hands[0], self.chain_q()
        return self._step(self._setpoint(hand, posture, relocate=np.asarray(base, float)))

    # ---------------------------------------------------------------- 4. act
    def execute(self, plan: GraspPlan) -> str:
        """Transit, approach, close, lift, hold. Returns "success", "not_reached", "empty_grasp",
        "dropped", "not_lifted" or "ended"."""
        cfg = self.config
        self._closed_at = None  # the hand pose where the hand closed, once it did
        self._gaze = plan.grasp_pose[:3, 3].copy()
        if not self._follow(plan.motion):
            return "ended"
        if not self._cartesian(self.readout.setpoints().hands[0], plan.grasp_pose, plan.q_grasp, cfg.approach_time,
                               grip=0.0):
            return "ended"
        for _ in range(cfg.reach_wait_steps):  # a lagging hand gets a little more time to get there
            if np.linalg.norm(self.tcp_pose()[:3, 3] - plan.grasp_pose[:3, 3]) <= cfg.reach_tolerance:
                break
            if not self._step(self._setpoint(plan.grasp_pose, plan.q_grasp, grip=0.0)):
                return "ended"
        if np.linalg.norm(self.tcp_pose()[:3, 3] - plan.grasp_pose[:3, 3]) > cfg.reach_tolerance:
            # The hand stopped short (it ends within 1 cm where it can get there): closing here
            # would only push the object away.
            return "not_reached"
        hand = self._pressed(plan.grasp_pose)
        if not self._cartesian(self.readout.setpoints().hands[0], hand, plan.q_grasp, cfg.press_time, grip=0.0):
            return "ended"
        if cfg.settle_steps and not self._hold(cfg.settle_steps):
            return "ended"
        steps = int(round(cfg.close_time / self.u.dt))
        self._closed_at = hand.copy()
        for _ in range(steps):
            if not self._step(self._setpoint(hand, plan.q_grasp, grip=1.0)):
                return "ended"
        if self.finger_closure() > cfg.grip_closed:
            return "empty_grasp"
        lifted = hand.copy()
        lifted[2, 3] += cfg.lift
        if not self._cartesian(hand, lifted, plan.q_grasp, cfg.lift_time, grip=1.0):
            return "ended" if not self.info.get("termination") == "object_dropped" else "dropped"
        steps = int(round(cfg.hold_time / self.u.dt))
        for _ in range(steps):
            if not self._step(self._setpoint(lifted, plan.q_grasp, grip=1.0)):
                break
            if self.info.get("is_success"):
                return "success"
        if self.info.get("is_success"):
            return "success"
        return "dropped" if self.finger_closure() > cfg.grip_closed else "not_lifted"

    def _pressed(self, grasp: np.ndarray) -> np.ndarray:
        """The grasp pose moved up to ``press`` further along a downward approach, as far as the
        hand stays clear of the table plane (or raised to ``min_tcp_height`` above it)."""
        if grasp[2, 2] > -0.7 or self._plane is None:  # not a top grasp: pressing would push it away
            return grasp
        height = float(self._plane.height(grasp[:3, 3][None])[0])
        # Flat-sided boxes stay held when grasped above their middle; round objects squeeze out.
        if self._target is not None and self._target.kind == "box" and height < self.config.min_tcp_height:
            pose = grasp.copy()
            pose[:3, 3] -= (self.config.min_tcp_height - height) * grasp[:3, 2]
            return pose
        for press in np.linspace(self.config.press, 0.0, 4):
            pose = grasp.copy()
            pose[:3, 3] += press * grasp[:3, 2]
            if not hand_collisions(self.spheres, pose[None], plane=self._plane)["table"][0]:
                return pose
        return grasp

    def _recover(self, plan: GraspPlan) -> bool:
        """Puts a held object back down (the hand goes back to where it closed when it holds
        something), opens the hand, backs off to the pre-grasp, and (``retreat``) takes the arm back
        to where it started, out of the camera's view, before the next look."""
        cfg = self.config
        if self._closed_at is not None and self.finger_closure() <= cfg.grip_closed:
            # Opened up in the air, a held object would fall from the lift height and roll or tip.
            if not self._cartesian(self.readout.setpoints().hands[0], self._closed_at, plan.q_grasp, cfg.lift_time,
                                   grip=1.0):
                return False
        # Open fully before backing off: half-closed fingers that pull out sweep the object away.
        for k in range(int(round(cfg.open_time * cfg.close_time / self.u.dt))):
            if not self._step(self._setpoint(self.readout.setpoints().hands[0], plan.q_grasp, grip=0.0)):
                return False
            if k >= cfg.open_min_steps and self.finger_closure() < cfg.grip_open:
                break
        if not self._cartesian(self.readout.setpoints().hands[0], plan.pre_pose, plan.q_pre, cfg.back_off_time,
                               grip=0.0):
            return False
        if not self.config.retreat:
            return True
        return self._retreat()

    def _retreat(self) -> bool:
        """Takes the arm back to its start posture (RRT-Connect), out of the camera's view; False
        once the episode is over."""
        self.checker.set_state(self.readout.configuration())
        back = self.rrt.plan(self.chain_q(), self._home_q, timeout=self.config.plan_timeout) \
            if self.checker.is_valid(self.chain_q()) else None
        if back is None or not back.success:
            return True
        traj = time_parametrize(back.path, self.vmax, dt=self.u.dt, speed_scale=self.config.transit_speed)
        return self._follow(cartesian_trajectory(self.kin, self.readout.configuration(), traj, path=back.path))

    # ---------------------------------------------------------------- the episode
    def run(self, seed: int) -> EpisodeLog:
        """One episode from ``env.reset(seed=seed)``."""
        log = EpisodeLog(seed=seed)
        log.plan_failures = Counter()
        t_wall = time.perf_counter()
        self.obs, info = self.env.reset(seed=seed)
        self.info, self.done, self.sim_time = info, False, 0.0
        self.steps, self.out_of_steps = 0, False
        self.table = info["table"]
        self.rng = np.random.default_rng(seed)
        self._failed: set[int] = set()
        self._plane, self._target, self._closed_at = None, None, None
        self._per_scene_setup()
        self._gaze = self.work_point()
        self._home_q = self.chain_q()
        cfg = self.config
        retreated, refusals = False, 0
        while not self.done:
            # ============================== PERCEIVE ==============================
            primitive, scene = self.perceive(log)
            if self.done:
                break
            if primitive is None and log.attempts and not retreated:
                # After a failed grasp the hand, at the pre-grasp above the object, hides it from
                # the head camera: take the arm out of the view and look once more.
                retreated = True
                if not self._retreat():
                    break
                continue
            if primitive is None:
                log.failure = "perception: " + (scene.reason if scene is not None else "no cloud")
                break
            log.object_kind = primitive.kind
            self._plane, self._target = scene.plane, primitive
            # ============================== PLAN ==================================
            grasps = plan_grasps(primitive, self.hand, spacing=cfg.spacing, support_plane=scene.plane)
            if primitive.kind == "box" and self.narrow_hand is not None:
                # A face narrower than the finger patch plus both safe distances gets no grasp (the
                # top of a tall 4.5 cm box, every face of a small one): grasp it nearer its edges.
                narrow = plan_grasps(primitive, self.narrow_hand, spacing=cfg.spacing, support_plane=scene.plane)
                extra = ~np.isin(narrow.regions, grasps.regions)
                if extra.any():
                    grasps = concat_grasps(grasps, narrow.subset(extra)) if len(grasps) else narrow.subset(extra)
            grasps = shift_grasps(grasps, thumb_shifts(grasps, primitive, self.thumb_offset, self.thumb_y))
            others = [o for o in scene.objects if o is not primitive]
            selection = select_grasps(grasps, self.cmap, self.pelvis_pose(), self.tcp_pose(), self.spheres,
                                      plane=scene.plane, neighbours=others,
                                      obstacles=self._obstacles_apart_from(scene.obstacles, primitive),
                                      weights=cfg.weights)
            log.grasps_generated = len(grasps)
            log.grasps_collision_free = int(selection.collision_free.sum())
            log.grasps_reachable = int((selection.collision_free & selection.reachable).sum())
            plan = self.plan_grasp(grasps, selection, primitive, log) if len(selection.order) else None
            log.grasps_executable = int(plan is not None)
            if plan is None:
                # ========================== REPOSITION ============================
                if cfg.baseline == "no_reposition" or "base_pose" not in self.env.action_space.spaces:
                    log.failure = "no reachable grasp" if not len(selection.order) else "no executable grasp"
                    break
                if log.relocations >= cfg.max_relocations:
                    log.failure = "no executable grasp after repositioning"
                    break
                base = self.choose_base(grasps, selection, log)
                if base is None:
                    log.failure = "no base with reachable grasps"
                    break
                log.relocations += 1
                self._failed.clear()
                if not self.relocate(base):
                    break
                if self.info.get("relocation") == "refused" and refusals < cfg.max_relocations:
                    # The positioning error drawn would have put the robot into the table: nothing
                    # moved, so this one does not count; the next request draws a new error.
                    refusals += 1
                    log.relocations -= 1
                continue
            # ============================== ACT ===================================
            log.attempts += 1
            outcome = self.execute(plan)
            log.outcomes.append(outcome)
            if outcome == "success":
                log.success = True
                break
            if outcome == "ended":
                break
            self._failed.add(plan.index)
            if log.attempts >= cfg.max_attempts:
                log.failure = f"grasp failed ({outcome})"
                break
            if not self._recover(plan):
                break
        log.termination = str(self.info.get("termination") or "")
        log.fell = log.termination.startswith("fall")
        if not log.success and not log.failure:
            log.failure = log.termination or ("step budget" if self.out_of_steps else "time limit")
        log.plan_failures = dict(log.plan_failures)
        log.sim_s = self.sim_time
        log.wall_s = time.perf_counter() - t_wall
        return log
