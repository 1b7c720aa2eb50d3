"""The locomotion layer: moves TORO's base to a goal pelvis pose (DESIGN.md "Time", "Action layer").

A locomotion mode takes the base goal of the env step's :class:`toro_envs.command.Command` in the
env's ``before_step`` and reports its status in ``info``. The interface, for a move that ends within
the step (:class:`Relocate`, the fast approximation) and for one that runs across env steps
(:class:`Walk`):

* ``reset(env)`` once per episode, after the scene is compiled (ids are looked up there);
* ``before_step(env, goal)`` once per env step, before the physics substeps: ``goal`` (x, y, yaw)
  [m, m, rad] in world starts a move, None continues (or holds);
* ``before_substep(env)`` before every physics substep (a walk sets the controller's targets there);
* ``holds_step``: whether the env step goes on with more substeps (a walk as one macro step);
* ``fell()``: the env's fall check fired; returns whether a move was under way (the env then ends
  the episode as ``"fall_while_walking"``);
* ``status``: None before the first request, then ``"walking"`` (a walk under way), ``"done"``,
  ``"refused"`` (the goal is not admissible, the robot stays; the same form for both modes) or
  ``"fell"`` (a walk's fall);
* ``refusal``: why the last request was refused, "" if it was not; ``refusal_kind``: the same for
  programs, one of :data:`REFUSAL_KINDS` ("" if it was not refused);
* ``info()``: the entries the env adds to ``info``: ``locomotion`` (the mode's name),
  ``relocations`` (moves finished), ``relocation`` (``status``), ``relocation_refusal``
  (``refusal`` while ``status`` is ``"refused"``, else "") and ``relocation_refusal_kind``
  (``refusal_kind`` likewise); ``Walk`` adds ``walk_progress`` and
  ``walk_error`` (the last finished walk's pelvis error against its goal, [distance m, yaw rad],
  measured by the simulator when it was done; None before: a measurement for tables, not a sensor).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numba import njit

from controllers import (
    BodyClearance,
    ContactPlan,
    FootstepPlan,
    FootstepPlanner,
    FootTarget,
    StepLimits,
    WalkPlan,
    WalkSample,
    WalkTiming,
    dcm_tracking_force,
)
from controllers._kernels import (
    PLAN_F_MIN,
    PLAN_HAS_POSE,
    PLAN_HAS_TWIST,
    PLAN_LOAD,
    PLAN_POSE,
    PLAN_SWING,
    PLAN_TWIST,
    PLAN_WIDTH,
)
from controllers.dcm import GRAVITY, SAMPLE_FIELDS, sample_into
from controllers.footsteps import (  # noqa: F401  (the planner's kinds, re-exported: info's vocabulary)
    GOAL_BODY,
    GOAL_INSIDE,
    GOAL_REFUSALS,
    GOAL_SOLE,
    NO_PATH,
    mid_pose,
)
from controllers.footsteps import REFUSAL_KINDS as PLAN_REFUSAL_KINDS
from controllers.swing import SIDES
from toro_envs.spatial import matrix_to_se2, se2_to_matrix

if TYPE_CHECKING:
    from toro_envs.envs.base import ToroEnv


#: ``refusal_kind`` of a walk whose goal is farther than its ``max_distance`` from the pelvis.
BEYOND_RANGE = "beyond_range"
#: ``refusal_kind`` of a relocation (``relocate``) whose goal would have the robot touch the table or
#: the object.
GOAL_CONTACT = "goal_contact"
#: Every ``refusal_kind`` of a locomotion mode (``info["relocation_refusal_kind"]``): the footstep
#: planner's (:data:`controllers.footsteps.REFUSAL_KINDS`: ``GOAL_INSIDE``, ``GOAL_SOLE``, ``GOAL_BODY``,
#: ``NO_PATH``), :data:`BEYOND_RANGE` and :data:`GOAL_CONTACT`.
REFUSAL_KINDS = (*PLAN_REFUSAL_KINDS, BEYOND_RANGE, GOAL_CONTACT)


def draw_positioning_error(rng: np.random.Generator, positioning_error: float, yaw_error: float) -> np.ndarray:
    """One landing error of the ``relocate`` mode, (3,): x, y uniform in +/- ``positioning_error`` / 2
    [m] (a square of side ``positioning_error``, the paper's cube), yaw uniform in +/- ``yaw_error``
    [rad]."""
    return np.array([rng.uniform(-0.5, 0.5) * positioning_error, rng.uniform(-0.5, 0.5) * positioning_error,
                     rng.uniform(-1, 1) * yaw_error])


class Relocate:
    """The ``relocate`` mode: the robot is put down at the goal, without walking.

    The pelvis is moved to the goal plus a landing error (:func:`draw_positioning_error`), the
    robot stands in the ``stand`` keyframe there (the scene's objects stay where they are), and it
    settles under the balancing controller for ``settle_time`` before control returns, all within
    the env step of the request. A goal where the robot would touch anything but the floor (the
    table, the object) is refused and the robot stays.

    Args:
        positioning_error: side of the square of the landing error in x and y [m].
        yaw_error: largest landing error in yaw [rad].
        settle_time: simulated time the robot settles after landing [s].
        cooldown: env steps after a request during which :attr:`ready` is False (the ``hand_delta``
            action ignores requests then; ``wbc_setpoint`` requests are always executed).
    """

    name = "relocate"
    #: No Cartesian task for the free hand (:attr:`Walk.holds_free_hand`): the robot does not walk.
    holds_free_hand = False

    def __init__(self, positioning_error: float = 0.2, yaw_error: float = 0.1, settle_time: float = 0.5,
                 cooldown: int = 25) -> None:
        for name, value in (("positioning_error", positioning_error), ("yaw_error", yaw_error),
                            ("relocate_settle", settle_time)):
            if not (np.isfinite(value) and value >= 0):  # a NaN passes "< 0" and would make the landing NaN
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if int(cooldown) != cooldown or cooldown < 0:
            raise ValueError(f"relocate_cooldown must be an integer >= 0 (env steps), got {cooldown!r}")
        self.positioning_error, self.yaw_error = positioning_error, yaw_error
        self.settle_time, self.cooldown = settle_time, int(cooldown)
        self.status: str | None = None
        #: Why the last request was refused ("" if it was not); ``refusal_kind``: :data:`GOAL_CONTACT` then.
        self.refusal = self.refusal_kind = ""
        self.count = 0
        self.relocated = False
        self._cooldown_left = 0

    @property
    def ready(self) -> bool:
        """Whether the cooldown of the last request is over."""
        return self._cooldown_left == 0

    def reset(self, env: ToroEnv) -> None:
        """A new episode in a newly compiled scene: counters cleared, the robot's qpos looked up."""
        self.status, self.refusal, self.count, self.relocated, self._cooldown_left = None, "", 0, False, 0
        self.refusal_kind = ""
        m, scene = env.model, env.episode.scene
        self._robot_q = np.ones(m.nq, dtype=bool)  # the qpos entries of the robot (not the objects')
        for body in scene.object_bodies:
            adr = m.joint(f"{body}_free").qposadr[0]
            self._robot_q[adr : adr + 7] = False

    def before_step(self, env: ToroEnv, goal: np.ndarray | None) -> None:
        """Starts (and, for this mode, finishes) a move when ``goal`` is given."""
        self.relocated = False
        if goal is not None:
            goal = np.asarray(goal, dtype=float)
            if goal.shape != (3,) or not np.all(np.isfinite(goal)):
                raise ValueError(f"a relocation goal is a finite pelvis pose (x, y, yaw) [m, m, rad], got {goal!r}")
            self.status = self._relocate(env, goal)
            self._cooldown_left = self.cooldown
        self._cooldown_left = max(self._cooldown_left - 1, 0)

    #: A relocation never holds the env step beyond its physics substeps (it ends in ``before_step``).
    holds_step = False

    def before_substep(self, env: ToroEnv) -> None:
        """Nothing: a relocation ends within ``before_step``."""

    def fell(self) -> bool:
        """False: a relocation has ended within its step; a later fall is not its status."""
        return False

    def info(self) -> dict[str, Any]:
        refused = self.status == "refused"
        return {"locomotion": self.name, "relocations": self.count, "relocation": self.status,
                "relocation_refusal": self.refusal if refused else "",
                "relocation_refusal_kind": self.refusal_kind if refused else ""}

    def _relocate(self, env: ToroEnv, goal: np.ndarray) -> str:
        m, d = env.model, env.data
        landing = goal + draw_positioning_error(env.np_random, self.positioning_error, self.yaw_error)
        saved = (d.qpos.copy(), d.qvel.copy())
        d.qpos[self._robot_q] = env.stand_qpos[self._robot_q]
        env._place_robot(landing)
        clash = self._clash(env)
        if clash:  # the robot would stand in the table or on the object: refuse, restore
            d.qpos[:], d.qvel[:] = saved
            mujoco.mj_forward(m, d)
            self.refusal, self.refusal_kind = f"at the goal the robot would touch {clash}", GOAL_CONTACT
            return "refused"
        env.wbc.fingers["r"].reset(0.0)
        env._hold()
        env.wbc.step(env.targets, int(round(self.settle_time / m.opt.timestep)))
        self.count += 1
        self.relocated = True
        return "done"

    @staticmethod
    def _clash(env: ToroEnv) -> str:
        """The first contact of a robot geom with anything but the floor and the robot, as "A / B"
        geom names ("" if none)."""
        geoms = env.data.contact.geom[: env.data.ncon]
        robot = np.isin(geoms, env.robot_geoms)
        bad = np.flatnonzero(robot.any(axis=1) & ~robot.all(axis=1) & ~(geoms == env.floor_geom).any(axis=1))
        if not len(bad):
            return ""
        return " / ".join(env.model.geom(int(g)).name or str(int(g)) for g in geoms[bad[0]])


#: Largest distance of a walk's goal from the pelvis [m] (``Walk(max_distance=...)``).
WALK_MAX_DISTANCE = 3.0
#: Longest forward step of a walk [m] (``StepLimits.forward`` of the default planner): with the default
#: ``WalkTiming`` (0.7 s steps, 0.1 s double support) and foot damping, 2 m straight at 0.20 m steps
#: walks with no torque at its limit; 0.25 m steps hit the limits (benchmarks/bench_walking.py).
WALK_STEP_LENGTH = 0.20
#: Margin added around the tables' footprints for the footstep planner [m] (``Walk(obstacle_margin=...)``).
OBSTACLE_MARGIN = 0.05
#: Step sequences replanned from the measured feet after a walk's planned steps (``Walk(corrections=...)``).
WALK_CORRECTIONS = 1
#: Pose error (position [m], yaw [rad]) after the planned steps beyond which the steps are replanned
#: from the measured feet (``Walk(correct_tolerance=...)``).
CORRECT_TOLERANCE = (0.01, np.radians(1.0))
#: Shortest standing time after the planned steps before the walk is done or corrected [s].
WALK_SETTLE = 0.4
#: Pelvis speed below which the robot has settled after the planned steps [m/s] (measured: after a
#: walk in GraspReposition-v1 the pelvis stood 2.5 cm beside its final place and came back at about
#: 1 cm/s while the CoM stayed over the feet; a correction measured 0.4 s after the last step
#: overshot to the other side).
WALK_SETTLE_SPEED = 0.005
#: Longest standing time after the planned steps before the walk is done or corrected [s].
WALK_SETTLE_MAX = 3.0
#: DCM feedback gain of the tracking law [1/s] (``Walk(dcm_gain=...)``).
DCM_GAIN = 3.0
#: Depth below the floor of a landing foot's target until its touchdown is detected [m]: the foot
#: compliance presses it on with about foot_stiffness x depth (3000 N/m x 0.015 m = 45 N, above the
#: controller's touchdown force).
LAND_DEPTH = 0.015
#: Load bound of a landing foot until its touchdown is confirmed (above zero, so that it can enter the
#: wrench distribution).
LANDING_LOAD = 0.02
#: Samples of a round table top's outline as a polygon.
ROUND_TABLE_VERTICES = 16
#: Smallest distance of the robot's body above the soles (arms and hands at their targets, torso,
#: thighs) to the scene's fixed geoms while walking [m] (``Walk(body_clearance=...)``): 3 cm for the
#: pelvis' sideways sway with the DCM plus 2 cm (the hull at the candidate bases: ``BODY_HEIGHT_MARGIN``).
BODY_CLEARANCE = 0.05
#: The robot's parts this close above or below a fixed geom's height range count at its height [m]:
#: with 3 cm, hands hanging 5-15 cm below a table top went under it while walking and one palm touched
#: it from below (1 of 15 walks, bench_walking.py); with 15 cm the body's hull at the top's height
#: stands 6.1-8.5 cm from the top at the tables' candidate bases (above ``BODY_CLEARANCE``).
BODY_HEIGHT_MARGIN = 0.15
_BOX, _CAPSULE, _SPHERE, _CYLINDER = (int(t) for t in (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CAPSULE,
                                                         mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CYLINDER))
#: Vertices of the polygon circumscribing a capsule's or sphere's disc in the body's outline.
DISC_VERTICES = 8


@njit(cache=True, nogil=True)
def _walk_frame_into(foot_poses: np.ndarray, foot_twists: np.ndarray, com: np.ndarray, yaw0: float, rot0: np.ndarray,
                     hands_rel: np.ndarray, base_rot: np.ndarray, base_omega: np.ndarray, hands: np.ndarray) -> None:
    """The walking frame's part of a walk's tick, compiled (:meth:`Walk.before_substep`; the reference
    forms are :meth:`Walk._plan_yaw`, :meth:`Walk._hand_frame`, :func:`toro_envs.spatial.rot_z`; tests
    compare them): from the planned sole poses (2, 4, 4) [m] and twists (2, 6) [m/s, rad/s] and the planned
    CoM (3,) [m], the pelvis
    orientation ``rot_z(yaw - yaw0) rot0`` (yaw0 [rad], rot0 (3, 3)) into base_rot (3, 3), its yaw rate
    (the feet's mean) [rad/s] into base_omega[2] (the rest of base_omega left as it is),
    and each hand's target (frame @ hands_rel[j]) into hands (h, 4, 4), for the hands' frame (at the
    planned CoM's floor point, turned by the plan yaw)."""
    a = math.atan2(foot_poses[0, 1, 0], foot_poses[0, 0, 0])
    b = math.atan2(foot_poses[1, 1, 0], foot_poses[1, 0, 0])
    yaw = a + 0.5 * math.atan2(math.sin(b - a), math.cos(b - a))
    c, s = math.cos(yaw - yaw0), math.sin(yaw - yaw0)
    for j in range(3):
        base_rot[0, j] = c * rot0[0, j] - s * rot0[1, j]
        base_rot[1, j] = s * rot0[0, j] + c * rot0[1, j]
        base_rot[2, j] = rot0[2, j]
    base_omega[2] = 0.5 * (foot_twists[0, 5] + foot_twists[1, 5])
    frame = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    frame[0, 0], frame[0, 1], frame[1, 0], frame[1, 1] = c, -s, s, c
    frame[0, 3], frame[1, 3] = com[0], com[1]
    for h in range(hands.shape[0]):
        for r in range(4):
            for col in range(4):
                t = 0.0
                for k in range(4):
                    t += frame[r, k] * hands_rel[h, k, col]
                hands[h, r, col] = t


#: The form of a controller foot's part of the contact plan in a compiled tick (:func:`_walk_tick`'s
#: ``codes``; :meth:`Walk._foot_target`): planned in swing (pose and twist); landing before its touchdown is
#: confirmed (load ``LANDING_LOAD``, f_min 0, pose and twist); landing, confirmed (the same without the
#: twist); planned in stance (the tick's load and f_min, the pose).
FOOT_SWING, FOOT_LANDING, FOOT_LANDED, FOOT_STANCE = range(4)
#: Layout of a walk's constants for :func:`_walk_tick` (``Walk._consts``, set per leg): index of each, then
#: the walking frame's start orientation (3, 3) from ``_ROT0``; ``WALK_CONSTS`` floats in all.
(_MASS, _MASS_G, _FORCE_GAIN, _DCM_FEEDBACK, _B, _YAW0, _LAND_DEPTH, _FLOOR_Z, _TOUCHDOWN_HEIGHT, _F_MIN,
 _LANDING_LOAD, _ROT0) = range(12)
WALK_CONSTS = _ROT0 + 9
#: Layout of a walk's targets buffer (``Walk._out``): (start, stop) of each target array.
WALK_OUT_FIELDS = {"com": (0, 3), "com_vel": (3, 6), "com_acc": (6, 9), "base_rot": (9, 18), "base_omega": (18, 21)}
_S_DCM, _S_DCM_VEL, _S_COM, _S_COM_VEL, _S_POSES, _S_TWISTS, _S_SHARE = (
    SAMPLE_FIELDS[k][0] for k in ("dcm", "dcm_vel", "com", "com_vel", "foot_poses", "foot_twists", "load_share"))


@njit(cache=True, nogil=True)
def _walk_tick(t: float, lookup: np.ndarray, table: np.ndarray, index: np.ndarray, values: np.ndarray,
               swing: np.ndarray, com: np.ndarray, com_vel: np.ndarray, in_qp: np.ndarray, consts: np.ndarray,
               hands_rel: np.ndarray, feet: np.ndarray, out: np.ndarray, hands: np.ndarray, rows: np.ndarray,
               codes: np.ndarray) -> tuple[int, int]:
    """One tick of a walk's targets, compiled (:meth:`Walk.before_substep`; the reference form is
    :meth:`Walk._tick_python`, the tick in numpy and Python, which tests compare with it).

    The plan's sample at ``t`` [s] into ``values`` / ``swing`` (:func:`controllers.dcm.sample_into`,
    the plan's ``sample_args`` after b), the DCM tracking law on the measured CoM (3,) [m] and velocity
    (3,) [m/s] (:func:`controllers.dcm_tracking_force`'s operations, its per-leg products in ``consts``)
    as the CoM acceleration feedforward, the walking frame (:func:`_walk_frame_into`) and each controller
    foot's part of the contact plan (:meth:`Walk._foot_target`; ``feet`` (3, k) int: the plan foot of
    each controller foot, landed, landed early; updated) into the targets buffer ``out``
    (:data:`WALK_OUT_FIELDS`), ``hands`` (h, 4, 4), the contact plan's ``rows``
    (:class:`controllers.ContactPlan`'s values, (k, PLAN_WIDTH)) and ``codes`` (k,) (the form of each
    foot's part, :data:`FOOT_SWING` ...).
    ``in_qp`` (k,) bool: the feet in the wrench distribution last tick.

    Returns:
        the touchdowns confirmed this tick, and of them those before the plan's swing end.
    """
    b = consts[_B]
    sample_into(t, b, lookup, table, index, values, swing)
    for a in range(3):  # dcm_tracking_force's operations in its order, then / mass - g
        xi = com[a] + b * com_vel[a]
        vrp_cmd = xi + consts[_DCM_FEEDBACK] * (xi - values[_S_DCM + a]) - b * values[_S_DCM_VEL + a]
        force = consts[_FORCE_GAIN] * (com[a] - vrp_cmd)
        if a == 2:
            force += consts[_MASS_G]
        out[6 + a] = force / consts[_MASS]
        out[a] = values[_S_COM + a]
        out[3 + a] = values[_S_COM_VEL + a]
    out[8] -= GRAVITY
    k = feet.shape[1]
    poses = values[_S_POSES : _S_POSES + 32].reshape(2, 4, 4)
    twists = values[_S_TWISTS : _S_TWISTS + 12].reshape(2, 6)
    rot0 = consts[_ROT0 : _ROT0 + 9].reshape(3, 3)
    _walk_frame_into(poses, twists, values[_S_COM : _S_COM + 3], consts[_YAW0], rot0, hands_rel,
                     out[9:18].reshape(3, 3), out[18:21], hands)
    touchdowns = early_touchdowns = 0
    for c in range(k):
        f = feet[0, c]
        row = rows[c]
        for j in range(16):
            row[PLAN_POSE + j] = values[_S_POSES + 16 * f + j]
        row[PLAN_HAS_POSE] = 1.0
        if swing[f]:
            for j in range(6):
                row[PLAN_TWIST + j] = values[_S_TWISTS + 6 * f + j]
            row[PLAN_HAS_TWIST] = 1.0
            if not (row[PLAN_TWIST + 2] < 0.0 and row[PLAN_POSE + 11] - consts[_FLOOR_Z] <= consts[_TOUCHDOWN_HEIGHT]):
                feet[1, c] = feet[2, c] = 0
                row[PLAN_SWING], row[PLAN_LOAD], row[PLAN_F_MIN] = 1.0, 0.0, consts[_F_MIN]
                codes[c] = FOOT_SWING
                continue
            if not feet[1, c] and in_qp[c]:
                feet[1, c] = feet[2, c] = 1
                touchdowns += 1
                early_touchdowns += 1
            row[PLAN_SWING], row[PLAN_LOAD], row[PLAN_F_MIN] = 0.0, consts[_LANDING_LOAD], 0.0
            if feet[1, c]:
                row[PLAN_HAS_TWIST] = 0.0
                for j in range(6):
                    row[PLAN_TWIST + j] = 0.0
                codes[c] = FOOT_LANDED
            else:
                codes[c] = FOOT_LANDING
            continue
        if not feet[1, c] and in_qp[c]:
            feet[1, c] = 1
            touchdowns += 1
        share = values[_S_SHARE + f]
        row[PLAN_F_MIN] = consts[_F_MIN] * min(1.0, 2.0 * share)
        if not feet[1, c]:
            row[PLAN_POSE + 11] -= consts[_LAND_DEPTH]
            share = max(share, consts[_LANDING_LOAD])
        elif feet[2, c]:
            feet[2, c] = share < consts[_LANDING_LOAD]
            share = max(share, consts[_LANDING_LOAD])
        row[PLAN_SWING], row[PLAN_LOAD], row[PLAN_HAS_TWIST] = 0.0, share, 0.0
        for j in range(6):
            row[PLAN_TWIST + j] = 0.0
        codes[c] = FOOT_STANCE
    return touchdowns, early_touchdowns


def _disc(centre: np.ndarray, radius: float, vertices: int) -> np.ndarray:
    """Vertices (V, 2) of the regular polygon circumscribing the disc of ``radius`` about ``centre[:2]``."""
    angles = np.linspace(0.0, 2 * np.pi, vertices, endpoint=False)
    return centre[:2] + radius / np.cos(np.pi / vertices) * np.stack([np.cos(angles), np.sin(angles)], axis=1)


def geom_floor_points(model: mujoco.MjModel, data: mujoco.MjData, geom: int, z_low: float,
                      z_high: float) -> np.ndarray | None:
    """Floor-plane points (N, 2) [m] whose convex hull covers the part of ``geom`` between the heights
    ``z_low`` and ``z_high`` [m] (world), or None when it lies wholly above or below them.

    Exact for boxes (their corners; a box that reaches into the band counts whole) and for upright
    cylinders; a capsule or sphere counts the discs of its segment's part within the band grown by
    its radius.

    Raises:
        ValueError: a geom type other than box, capsule, sphere or cylinder.
    """
    kind, size = int(model.geom_type[geom]), model.geom_size[geom]
    pos, rot = data.geom_xpos[geom], data.geom_xmat[geom].reshape(3, 3)
    if kind in (_CAPSULE, _SPHERE):
        r = float(size[0])
        half = float(size[1]) if kind == _CAPSULE else 0.0
        a, b = pos - half * rot[:, 2], pos + half * rot[:, 2]
        lo, hi = z_low - r, z_high + r
        if max(a[2], b[2]) < lo or min(a[2], b[2]) > hi:
            return None
        dz = b[2] - a[2]
        u = (0.0, 1.0) if abs(dz) < 1e-9 else sorted(((lo - a[2]) / dz, (hi - a[2]) / dz))
        u0, u1 = max(u[0], 0.0), min(u[1], 1.0)
        return np.concatenate([_disc(a + u0 * (b - a), r, DISC_VERTICES), _disc(a + u1 * (b - a), r, DISC_VERTICES)])
    if kind == _BOX:
        corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * size @ rot.T + pos
        return None if corners[:, 2].max() < z_low or corners[:, 2].min() > z_high else corners[:, :2]
    if kind == _CYLINDER:
        ends = pos[None] + np.array([[-1.0], [1.0]]) * float(size[1]) * rot[:, 2]
        if ends[:, 2].max() + float(size[0]) < z_low or ends[:, 2].min() - float(size[0]) > z_high:
            return None
        return np.concatenate([_disc(e, float(size[0]), ROUND_TABLE_VERTICES) for e in ends])
    raise _unknown_geom(model, geom)


def _unknown_geom(model: mujoco.MjModel, geom: int) -> ValueError:
    return ValueError(f"geom {model.geom(geom).name or geom} has type {int(model.geom_type[geom])}; the walk's "
                      "clearance check knows boxes, capsules, spheres and cylinders: give the collision geom one "
                      "of those types")


def _height_range(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> tuple[float, float]:
    """Lowest and highest world z [m] of a box, capsule, sphere or cylinder geom."""
    kind, size = int(model.geom_type[geom]), model.geom_size[geom]
    pos, rot = data.geom_xpos[geom], data.geom_xmat[geom].reshape(3, 3)
    if kind == _BOX:
        reach = float(np.abs(rot[2]) @ size)
    elif kind == _CYLINDER:
        reach = float(size[1]) * abs(rot[2, 2]) + float(size[0]) * np.sqrt(max(1.0 - rot[2, 2] ** 2, 0.0))
    elif kind in (_CAPSULE, _SPHERE):
        reach = (float(size[1]) * abs(rot[2, 2]) if kind == _CAPSULE else 0.0) + float(size[0])
    else:
        raise _unknown_geom(model, geom)
    return float(pos[2] - reach), float(pos[2] + reach)


def body_clearances(env: ToroEnv, frame: np.ndarray, clearance: float = BODY_CLEARANCE,
                    height_margin: float = BODY_HEIGHT_MARGIN) -> list[BodyClearance]:
    """The robot's body as the footstep planner keeps it clear of the scene's fixed geoms (the table's
    top and legs), one :class:`controllers.BodyClearance` per height range of those geoms.

    For each height range [z_low, z_high] of a fixed colliding geom other than the floor, the outline
    is the convex hull, in the walking frame ``frame`` (x, y, yaw) [m, m, rad], of every robot
    collision geom's part within [z_low - height_margin, z_high + height_margin] as the robot stands
    now (arms and hands at their current targets); the obstacles are those geoms' floor outlines.
    """
    m, d = env.model, env.data
    static = [g for g in range(m.ngeom) if m.body_weldid[m.geom_bodyid[g]] == 0 and g != env.floor_geom
              and (m.geom_contype[g] or m.geom_conaffinity[g])]
    robot = [g for g in env.robot_geoms if m.geom_contype[g] or m.geom_conaffinity[g]]
    bands: dict[tuple[float, float], list[int]] = {}
    for g in static:
        lo, hi = _height_range(m, d, g)
        bands.setdefault((round(lo, 3), round(hi, 3)), []).append(g)
    to_frame = np.linalg.inv(se2_to_matrix(*frame))
    out = []
    for (lo, hi), geoms in bands.items():
        parts = [p for p in (geom_floor_points(m, d, g, lo - height_margin, hi + height_margin) for g in robot)
                 if p is not None]
        if not parts:
            continue
        pts = np.concatenate(parts)
        local = pts @ to_frame[:2, :2].T + to_frame[:2, 3]
        names = ", ".join(sorted({m.geom(g).name or str(g) for g in geoms}))
        out.append(BodyClearance(local, [geom_floor_points(m, d, g, -np.inf, np.inf) for g in geoms], clearance,
                                 name=f"the body at the height of {names}"))
    return out


#: The prefix of a refusal from :meth:`Walk._start` / :meth:`Walk._plan_leg` (split off into ``refusal``).
_REFUSED = "refused: "


def table_footprints(scene: Any, margin: float) -> list[np.ndarray]:
    """The floor footprint of the scene's table (its top's outline grown by ``margin``) [m], (N, 2)
    polygons in world; empty without a table."""
    if scene.table is None:
        return []
    frame = scene.table_frame
    if scene.table.top_shape == "box":
        hx, hy = scene.table.top_size[0] / 2 + margin, scene.table.top_size[1] / 2 + margin
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    else:  # round: a polygon circumscribing the circle
        angles = np.linspace(0.0, 2 * np.pi, ROUND_TABLE_VERTICES, endpoint=False)
        r = (scene.table.top_size[0] + margin) / np.cos(np.pi / ROUND_TABLE_VERTICES)
        local = r * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return [local @ frame[:2, :2].T + frame[:2, 3]]


class Walk:
    """The ``walk`` mode: TORO walks to the goal under the balancing controller, across env steps.

    ``before_step`` with a goal plans the footsteps from the measured soles to the goal
    (:class:`controllers.FootstepPlanner`; obstacles: the table's footprint grown by
    ``obstacle_margin``) and times them as a DCM walk (:class:`controllers.WalkPlan`). Then every
    physics substep (:meth:`before_substep`) samples the plan and sets the controller's targets: the
    plan's CoM and velocity, a CoM acceleration feedforward from the DCM tracking law
    (:func:`controllers.dcm_tracking_force` on the measured CoM), the pelvis yaw between the planned
    feet, and per foot the planned swing flag, load bound (the plan's load share) and swing-foot pose
    and twist. A landing foot's target is pressed ``LAND_DEPTH`` below the floor until the controller
    confirms its touchdown (sole force and height); a swing foot on its way down within
    ``touchdown_height`` of the floor is a landing foot too, so that one that lands early is confirmed
    by the same test and enters the wrench distribution before the planned swing end (the touchdowns,
    and the early ones, are counted). The hand targets and the posture of each command keep applying:
    the hand targets (with ``free_hand`` both hands have a Cartesian task, :attr:`holds_free_hand`) are read
    at the env step's start in the frame at the planned CoM turned by the walking frame's yaw
    (:meth:`_hand_frame`) and move with it during the step.

    The whole body keeps clear, not only the soles: at the walk's start the robot's collision geoms
    as they stand (arms and hands at their current targets, which then move with the planned CoM)
    are measured at the height of each fixed geom of the scene (the table's top, its legs)
    (:func:`body_clearances`), and the planner keeps each outline ``body_clearance`` from those
    geoms at every walking-frame pose (:class:`controllers.BodyClearance`); a walk that starts at
    the table backs away before it turns.

    After the planned steps the robot stands until it has settled (at least ``settle_time``, until
    the pelvis moves slower than ``WALK_SETTLE_SPEED``, at most ``WALK_SETTLE_MAX``); if the pelvis
    is then farther than ``correct_tolerance`` from the goal, the steps are replanned from the
    measured feet to the goal and walked (``corrections`` times at most), and the robot settles
    again; :attr:`uncorrected_error` keeps the error before the correction. The walk is done when
    the robot has settled at its goal.

    Status (``info["relocation"]``): ``"walking"`` (``info["walk_progress"]`` in [0, 1]; 1 during
    a correction), ``"done"`` when the walk has ended, ``"refused"`` with the reason in
    ``info["relocation_refusal"]`` (goal beyond ``max_distance``, the soles or the body in or near
    an obstacle, no path; the robot stays), and ``"fell"`` when the env's fall check fires during a
    walk (the env then ends the episode as ``"fall_while_walking"``). A goal given while a walk is
    under way is ignored.

    Args:
        timing: the walk's timing (:class:`controllers.WalkTiming`); None: its defaults.
        planner: the footstep planner; None: :class:`controllers.FootstepPlanner` with forward steps
            of at most ``WALK_STEP_LENGTH``.
        max_distance: largest distance of the goal from the pelvis [m].
        obstacle_margin: margin around the table's footprint [m].
        dcm_gain: DCM feedback gain [1/s].
        land_depth: depth of a landing foot's target below the floor before touchdown [m].
        body_clearance: smallest distance of the body above the soles (its outline at each fixed
            geom's height, :func:`body_clearances`) to those geoms along the walk [m].
        one_step: a walk as one macro step: the env step of the request lasts until the walk ends
            (or the robot falls), so the next observation is at the goal.
        free_hand: the free hand's Cartesian task (:attr:`holds_free_hand`).
    """

    name = "walk"
    #: With ``free_hand=True`` the env's controller gives the free hand a Cartesian task
    #: (``toro_envs.wbc.default_config(free_hand=True)``, read when the env builds its controller at reset), held
    #: while walking in :meth:`_hand_frame` and standing at its anchor on the torso, taken at :meth:`reset`
    #: (:meth:`toro_envs.wbc.WholeBodyControl.free_hand_targets`). Off by default until a 100-episode
    #: GraspReposition-v1 table decides: re-anchored on the hand every env step (session 9) it gave 88 % against
    #: 94 % without the task: 5 grasps stopped short (none in 300 episodes without it), 3 of them followed by
    #: walks refused at their goal for the body's clearance (seed 33 with the anchor: for the right arm still out).
    holds_free_hand = False

    def __init__(self, timing: WalkTiming | None = None, planner: FootstepPlanner | None = None,
                 max_distance: float = WALK_MAX_DISTANCE, obstacle_margin: float = OBSTACLE_MARGIN,
                 dcm_gain: float = DCM_GAIN, land_depth: float = LAND_DEPTH, one_step: bool = False,
                 body_clearance: float = BODY_CLEARANCE, corrections: int = WALK_CORRECTIONS,
                 correct_tolerance: tuple[float, float] = CORRECT_TOLERANCE, settle_time: float = WALK_SETTLE,
                 free_hand: bool = False) -> None:
        for key, value in (("max_distance", max_distance), ("obstacle_margin", obstacle_margin),
                           ("dcm_gain", dcm_gain), ("land_depth", land_depth), ("body_clearance", body_clearance)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"Walk {key} must be finite and >= 0, got {value!r}")
        if dcm_gain <= 0:
            raise ValueError(f"Walk dcm_gain must be > 0 [1/s], got {dcm_gain!r}")
        self.timing = timing if timing is not None else WalkTiming()
        self.holds_free_hand = bool(free_hand)
        self.planner = planner if planner is not None else FootstepPlanner(StepLimits(forward=WALK_STEP_LENGTH))
        self.max_distance, self.obstacle_margin = float(max_distance), float(obstacle_margin)
        self.dcm_gain, self.land_depth = float(dcm_gain), float(land_depth)
        self.body_clearance = float(body_clearance)
        if int(corrections) != corrections or corrections < 0:
            raise ValueError(f"Walk corrections must be an integer >= 0, got {corrections!r}")
        if len(correct_tolerance) != 2 or not all(np.isfinite(v) and v >= 0 for v in correct_tolerance):
            raise ValueError(f"Walk correct_tolerance must be (position [m], yaw [rad]) >= 0, "
                             f"got {correct_tolerance!r}")
        if not (np.isfinite(settle_time) and settle_time >= 0):
            raise ValueError(f"Walk settle_time must be finite and >= 0 [s], got {settle_time!r}")
        self.corrections, self.correct_tolerance = int(corrections), tuple(float(v) for v in correct_tolerance)
        self.settle_time = float(settle_time)
        self.corrections_left = 0
        self.goal: np.ndarray | None = None
        #: The pose error (distance [m], yaw [rad]) after the planned walk, before a correction (None: none yet).
        self.uncorrected_error: tuple[float, float] | None = None
        #: The pose error (distance [m], yaw [rad]) of the last finished walk, measured when it was done
        #: (after its correction; None: no walk done yet). A measurement (ground truth), in ``info``.
        self.final_error: tuple[float, float] | None = None
        #: Why the last correction was refused ("" if none was).
        self.correction_refusal = ""
        #: Steps planned in this walk, the correction's included.
        self.planned_steps = 0
        self.one_step = bool(one_step)
        self.status: str | None = None
        #: Why the last request was refused ("" if it was not); ``refusal_kind``: one of
        #: :data:`REFUSAL_KINDS` then (:data:`BEYOND_RANGE` or the footstep plan's ``refusal_kind``).
        self.refusal = self.refusal_kind = self._leg_refusal_kind = ""
        self.count = 0
        self.relocated = False
        self.plan: WalkPlan | None = None
        self.touchdowns = 0
        #: Of those, the touchdowns confirmed before the plan's swing end (:meth:`_foot_target`).
        self.early_touchdowns = 0
        #: Set to a list to record every tick of a walk (:meth:`_record`; benchmarks); None: nothing.
        self.trace: list[dict[str, Any]] | None = None
        self._sample = WalkSample()

    @property
    def ready(self) -> bool:
        """Whether no walk is under way (a new goal would be taken)."""
        return self.status != "walking"

    @property
    def walking(self) -> bool:
        """Whether a walk is under way."""
        return self.status == "walking"

    @property
    def holds_step(self) -> bool:
        """Whether the env step goes on with more physics substeps (``one_step`` and walking)."""
        return self.one_step and self.walking

    def reset(self, env: ToroEnv) -> None:
        """A new episode: counters cleared, obstacles and the controller's foot order looked up."""
        self.status, self.count, self.relocated, self.plan, self.touchdowns = None, 0, False, None, 0
        self.early_touchdowns = 0
        self.refusal = self.refusal_kind = ""
        self.planned_steps, self.corrections_left, self.uncorrected_error, self.correction_refusal = 0, 0, None, ""
        self.final_error = None
        self._obstacles = table_footprints(env.episode.scene, self.obstacle_margin)
        feet = env.wbc.controller.config.feet
        # the plan's feet (controllers.swing.SIDES: left, right) in the controller's foot order
        self._plan_foot = np.array([SIDES.index("right" if f.startswith("r") else "left") for f in feet])
        self._root_dof = int(env.model.joint(env.model.body_jntadr[env._pelvis]).dofadr[0])
        self._soles = [env.data.site(f) for f in feet]
        env.wbc.anchor_free_hands()  # the free hand's standing anchor, once the episode has settled

    def before_step(self, env: ToroEnv, goal: np.ndarray | None) -> None:
        """Starts a walk to ``goal`` (x, y, yaw) [m, m, rad] unless one is under way; reads the hand
        targets of this step's command in the walking frame.

        Raises:
            ValueError: a goal that is not a finite (3,) pose.
            RuntimeError: a goal before the controller's first compute (an env reset with
                ``settle_time=0``, before its first step).
        """
        self.relocated = False
        if goal is not None and not self.walking:
            self.status = self._start(env, np.asarray(goal, dtype=float))
            self.refusal = self.refusal_kind = ""
            if self.status.startswith(_REFUSED):  # no walk, no progress; the reason goes to relocation_refusal
                self.status, self.refusal, self.plan = "refused", self.status[len(_REFUSED):], None
                self.refusal_kind = self._leg_refusal_kind
        if self.walking:
            frame = self._hand_frame()
            self._hands_rel = np.array([np.linalg.solve(frame, h) for h in env.targets.hands]).reshape(-1, 4, 4)

    def info(self) -> dict[str, Any]:
        progress = 0.0 if self.plan is None else min(self._t / self.plan.duration, 1.0)
        if self.plan is not None and self.corrections_left < self.corrections:
            progress = 1.0  # the correcting steps after the planned walk
        refused = self.status == "refused"
        return {"locomotion": self.name, "relocations": self.count, "relocation": self.status,
                "relocation_refusal": self.refusal if refused else "",
                "relocation_refusal_kind": self.refusal_kind if refused else "",
                "walk_progress": progress if self.status is not None else 0.0,
                "walk_error": None if self.final_error is None else [float(v) for v in self.final_error]}

    def fell(self) -> bool:
        """The env's fall check fired: a walk under way ends as ``"fell"``; whether one was."""
        if self.walking:
            self.status = "fell"
            return True
        return False

    # --- planning ---------------------------------------------------------------------------------
    def sole_poses(self) -> np.ndarray:
        """Measured planar sole poses (2, 3) in the plan's foot order (left, right)."""
        out = np.empty((2, 3))
        for c, site in enumerate(self._soles):
            rot = site.xmat.reshape(3, 3)
            out[self._plan_foot[c]] = site.xpos[0], site.xpos[1], np.arctan2(rot[1, 0], rot[0, 0])
        return out

    def _start(self, env: ToroEnv, goal: np.ndarray) -> str:
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"a walk's goal must be a finite pelvis pose (x, y, yaw), got {goal!r}")
        if env.wbc.controller.last_com is None:  # every tick tracks the CoM the controller last measured
            raise RuntimeError("a walk was asked for before the balancing controller's first compute (its ticks "
                               "track the CoM the controller measured last tick): run the controller first, e.g. "
                               "reset the env with settle_time > 0 or call env.wbc.step(env.targets) once")
        base = env.base_se2()
        dist = float(np.hypot(*(goal[:2] - base[:2])))
        if dist > self.max_distance:
            self._leg_refusal_kind = BEYOND_RANGE
            return f"refused: the goal is {dist:.2f} m away, beyond the allowed {self.max_distance:.2f} m"
        self.goal, self.corrections_left = goal.copy(), self.corrections
        self.uncorrected_error: tuple[float, float] | None = None
        self.touchdowns = self.planned_steps = self.early_touchdowns = 0
        return self._plan_leg(env)

    def pose_error(self, env: ToroEnv) -> tuple[float, float]:
        """The pelvis' distance [m] and absolute yaw difference [rad] to the walk's goal now."""
        base = env.base_se2()
        return float(np.hypot(*(base[:2] - self.goal[:2]))), abs(float(np.angle(np.exp(1j * (base[2] - self.goal[2])))))

    def plan_footsteps(self, env: ToroEnv, goal: np.ndarray) -> FootstepPlan:
        """The footsteps from the measured soles to the pelvis pose ``goal`` (x, y, yaw) [m, m, rad], as
        a walk would plan them now (the table's footprint and the body's outlines as obstacles);
        nothing is started. The same robot state and goal give the same plan (the planner is
        repeatable, :class:`controllers.FootstepPlanner`)."""
        base = env.base_se2()
        soles = self.sole_poses()
        # the goal is the pelvis pose; the planner's goal is the frame midway between the feet
        mid = se2_to_matrix(*soles[:, :2].mean(axis=0), base[2])
        offset = np.linalg.solve(se2_to_matrix(*base), mid)
        feet_goal = matrix_to_se2(se2_to_matrix(*goal) @ offset)
        bodies = body_clearances(env, mid_pose(soles), self.body_clearance)
        return self.planner.plan(soles[0], soles[1], feet_goal, self._obstacles, bodies)

    def _plan_leg(self, env: ToroEnv) -> str:
        """Plans footsteps from the measured soles to :attr:`goal` and starts them ("walking"), or why not."""
        steps = self.plan_footsteps(env, self.goal)
        self._leg_refusal_kind = steps.refusal_kind
        if not steps.ok:
            return f"refused: {steps.reason}"
        ctrl = env.wbc.controller
        floor_z = float(np.mean([s.xpos[2] for s in self._soles]))
        com = ctrl.last_com[0]  # not None: checked when the walk started
        self.plan = WalkPlan(steps, float(com[2] - floor_z), self.timing, com_xy=com[:2], floor_z=floor_z)
        self._t, self._ticks, self._dt = 0.0, 0, env.wbc.dt
        self._rot0, self._yaw0 = env.targets.base_rot.copy(), self._plan_yaw(self.plan.sample(0.0, self._sample))
        k = len(self._soles)
        # per controller foot: its plan foot, landed, landed before the plan's swing end with its share not
        # yet past LANDING_LOAD (ints, rewritten by the compiled tick)
        self._feet_state = np.zeros((3, k), dtype=np.int64)
        self._feet_state[0], self._feet_state[1] = self._plan_foot, 1
        self._landed, self._early = self._feet_state[1], self._feet_state[2]
        self._settle_ticks = 0
        # the targets' arrays of every tick of this leg (before_substep), new for each leg: targets held
        # from an earlier walk keep their values; views of one buffer, the compiled tick's output
        self._out = np.zeros(WALK_OUT_FIELDS["base_omega"][1])
        self._buffers = {name: self._out[a:b].reshape((3, 3) if name == "base_rot" else (b - a,))
                         for name, (a, b) in WALK_OUT_FIELDS.items()}
        self._buffers["base_rot"][:] = np.eye(3)
        self._buffers["hand_array"] = np.zeros((len(env.targets.hands), 4, 4))
        self._buffers["hands"] = tuple(self._buffers["hand_array"])  # one (4, 4) view per hand
        # the Python tick's (_tick_python) sole targets, controller order
        self._buffers["foot_poses"], self._buffers["foot_twists"] = np.zeros((k, 4, 4)), np.zeros((k, 6))
        # the compiled tick's contact plan, rewritten in place every tick
        self._contact_plan = ContactPlan(np.zeros((k, PLAN_WIDTH)))
        # the per-leg constants of the compiled tick (WALK_CONSTS): the tracking law's products as
        # dcm_tracking_force forms them, the landing test's heights, the walking frame's start
        cm, b = ctrl.config.contact, self.plan.b
        self._consts = np.zeros(WALK_CONSTS)
        self._consts[:_ROT0] = (ctrl.mass, ctrl.mass * GRAVITY, ctrl.mass / b**2, self.dcm_gain * b, b, self._yaw0,
                                self.land_depth, self.plan.floor_z, cm.touchdown_height, cm.f_min, LANDING_LOAD)
        self._consts[_ROT0:] = self._rot0.ravel()
        self._plan_args = self.plan.sample_args[1:]
        self._codes = np.full(k, -1, dtype=np.int64)
        self._targets = None  # the Targets this leg's compiled ticks set (updated in place while env.targets is it)
        self.planned_steps += len(steps.steps)
        return "walking"

    # --- every physics substep ----------------------------------------------------------------------
    @staticmethod
    def _plan_yaw(s: WalkSample) -> float:
        """Yaw of the walking frame: the mean heading of the planned feet [rad]."""
        a, b = (np.arctan2(p[1, 0], p[0, 0]) for p in s.foot_poses)
        return float(a + 0.5 * np.arctan2(np.sin(b - a), np.cos(b - a)))

    def _hand_frame(self) -> np.ndarray:
        """The frame the hand targets move with while walking (4, 4): at the planned CoM's floor point,
        turned by the planned feet's mean yaw. The pelvis follows the CoM, so a hand held in this frame
        stays where it was relative to the pelvis; in the frame midway between the planned feet (the
        footstep planner's walking frame), which moves at half the swing foot's speed, both hands swung
        up to 9.6 cm about their place relative to the pelvis on a 1 m walk."""
        s = self._sample
        return se2_to_matrix(s.com[0], s.com[1], self._plan_yaw(s))

    #: The walk's tick in numpy and Python (:meth:`_tick_python`, the reference form of the compiled
    #: :func:`_walk_tick`) instead of the compiled one: for tests and benchmarks/bench_controller_speed.py's A/B.
    python_tick = False

    def before_substep(self, env: ToroEnv) -> None:
        """Samples the plan and sets the controller's targets for this physics step.

        The targets' arrays are this walk's own buffers, rewritten in place every tick (the
        controller then reuses its checks of the last tick's arrays, and no arrays are allocated).
        One compiled call (:func:`_walk_tick`) computes them, the contact plan as this leg's
        :class:`controllers.ContactPlan` (rewritten in place, read by the controller's compiled
        contact plan); while ``env.targets`` is the :class:`controllers.Targets` that this leg's ticks
        set, nothing else changes, else it is replaced by one with the walk's arrays (the env's command
        set new targets: their hands and posture keep applying)."""
        if not self.walking:
            return
        if self.python_tick:
            self._tick_python(env)
        else:
            self._tick_compiled(env)
        if self.trace is not None:
            self._record(env)
        self._ticks += 1
        self._t = self._ticks * self._dt
        if self._t > self.plan.duration:
            self._end_of_leg(env)

    def _tick_compiled(self, env: ToroEnv) -> None:
        """This tick's targets by :func:`_walk_tick` (see :meth:`before_substep`)."""
        ctrl, s, buf = env.wbc.controller, self._sample, self._buffers
        com, com_vel = ctrl.last_com
        touchdowns, early = _walk_tick(self._t, *self._plan_args, s.values, s.swing, com, com_vel, ctrl.last_in_qp,
                                       self._consts, self._hands_rel, self._feet_state, self._out, buf["hand_array"],
                                       self._contact_plan.values, self._codes)
        if touchdowns:
            self.touchdowns += touchdowns
            self.early_touchdowns += early
        targets = env.targets
        if targets is not self._targets:
            env.targets = self._targets = replace(
                targets, com=buf["com"], com_vel=buf["com_vel"], com_acc=buf["com_acc"], base_rot=buf["base_rot"],
                base_omega=buf["base_omega"], hands=buf["hands"], feet=self._contact_plan)

    def _tick_python(self, env: ToroEnv) -> None:
        """This tick's targets in numpy and Python: the reference form of :meth:`_tick_compiled` (the
        plan's compiled sample, :func:`controllers.dcm_tracking_force`, :func:`_walk_frame_into`,
        :meth:`_foot_target`, a new :class:`controllers.Targets` each tick)."""
        plan, s, ctrl, buf = self.plan, self._sample, env.wbc.controller, self._buffers
        plan.sample(self._t, s)
        com, com_vel = ctrl.last_com
        force = dcm_tracking_force(com, com_vel, s.dcm, s.dcm_vel, plan.b, ctrl.mass, self.dcm_gain)
        acc = buf["com_acc"]
        np.divide(force, ctrl.mass, out=acc)
        acc[2] -= GRAVITY
        _walk_frame_into(s.foot_poses, s.foot_twists, s.com, self._yaw0, self._rot0, self._hands_rel, buf["base_rot"],
                         buf["base_omega"], buf["hand_array"])
        buf["com"][:], buf["com_vel"][:] = s.com, s.com_vel
        in_qp = ctrl.last_in_qp
        feet = tuple(self._foot_target(env, c, s, in_qp) for c in range(len(self._soles)))
        env.targets = replace(env.targets, com=buf["com"], com_vel=buf["com_vel"], com_acc=acc,
                              base_rot=buf["base_rot"], base_omega=buf["base_omega"], hands=buf["hands"], feet=feet)
        self._targets = None

    def _foot_target(self, env: ToroEnv, c: int, s: WalkSample, in_qp: np.ndarray) -> FootTarget:
        """Controller foot ``c``'s part of the contact plan now (``in_qp``: the feet in the wrench
        distribution last tick); counts a confirmed touchdown. The reference form of the contact plan
        in the compiled tick (:func:`_walk_tick`, its forms :data:`FOOT_SWING` ...).

        A swing foot whose planned sole is on its way down within the controller's
        ``touchdown_height`` of the planned floor is a landing foot (:meth:`_landing`): the controller
        confirms its touchdown by the same test as a late one (sole force and height), and a foot that
        lands before the planned swing end enters the wrench distribution there, bounded by
        ``LANDING_LOAD`` until the plan's double support ramps its share. The DCM plan keeps its clock:
        the early touchdowns measured were 20-30 ms (benchmarks/bench_walking.py)."""
        f = self._plan_foot[c]
        buf = self._buffers
        if s.swing[f]:
            pose, twist = buf["foot_poses"][c], buf["foot_twists"][c]
            pose[:], twist[:] = s.foot_poses[f], s.foot_twists[f]
            if not self._landing(env, pose, twist):
                self._landed[c] = self._early[c] = False
                return FootTarget(swing=True, load=0.0, pose=pose, twist=twist)
            if not self._landed[c] and in_qp[c]:
                self._landed[c] = True
                self.touchdowns += 1
                self.early_touchdowns += 1
                self._early[c] = True
            return FootTarget(load=LANDING_LOAD, f_min=0.0, pose=pose, twist=None if self._landed[c] else twist)
        if not self._landed[c] and in_qp[c]:
            self._landed[c] = True
            self.touchdowns += 1
        share = float(s.load_share[f])
        f_min = env.wbc.controller.config.contact.f_min * min(1.0, 2.0 * share)
        pose = buf["foot_poses"][c]
        pose[:] = s.foot_poses[f]
        if not self._landed[c]:
            pose[2, 3] -= self.land_depth  # pressed on until the controller confirms the touchdown
            share = max(share, LANDING_LOAD)
        elif self._early[c]:  # landed before the plan's swing end: held in the distribution until its share
            self._early[c] = share < LANDING_LOAD  # ramps past LANDING_LOAD
            share = max(share, LANDING_LOAD)
        return FootTarget(load=share, f_min=f_min, pose=pose)

    def _landing(self, env: ToroEnv, pose: np.ndarray, twist: np.ndarray) -> bool:
        """Whether a swing foot's planned sole (pose (4, 4), twist (6,)) is on its way down within the
        controller's ``touchdown_height`` [m] of the plan's floor: from there a touch may be its landing."""
        return twist[2] < 0.0 and pose[2, 3] - self.plan.floor_z <= env.wbc.controller.config.contact.touchdown_height

    def _record(self, env: ToroEnv) -> None:
        """Appends this tick to :attr:`trace`: the plan's DCM, CoM and VRP, the measured CoM and DCM
        (of the last physics step), the sole normal forces (controller foot order), the planned
        swing flags (plan order: left, right), the feet in the wrench distribution, the wrench
        distribution's method (``controllers.BalancingController.last_method``) and whether the torques
        hit their limits."""
        s, last = self._sample, env.wbc.controller.last
        self.trace.append(dict(t=self._t, dcm=s.dcm.copy(), com=s.com.copy(), vrp=s.vrp.copy(),
                               com_meas=last.com.copy(), dcm_meas=last.com + self.plan.b * last.com_vel,
                               forces=env.wbc.sole_forces(),
                               swing=s.swing.copy(), in_qp=last.in_qp.copy(), method=env.wbc.controller.last_method,
                               saturated=bool(last.saturated),
                               tau=env.wbc.last_tau.copy()))

    def _hold_final_stance(self, env: ToroEnv) -> None:
        """The controller holds the plan's final stance without a contact plan."""
        s = self.plan.sample(self.plan.duration, self._sample)
        env.targets = replace(env.targets, com=s.com.copy(), com_vel=np.zeros(3), com_acc=np.zeros(3),
                              base_omega=np.zeros(3), feet=None)

    def _end_of_leg(self, env: ToroEnv) -> None:
        """Past the plan's end: the robot stands until it has settled (:meth:`_settled`); then, with
        corrections left and the pelvis beyond ``correct_tolerance`` of the goal, the steps are
        replanned from the measured feet and walked; else (or the correction refused) the walk is done."""
        if self._settle_ticks == 0:
            self._hold_final_stance(env)
        self._settle_ticks += 1
        if not self._settled(env):
            return
        error = self.pose_error(env)
        if self.uncorrected_error is None:
            self.uncorrected_error = error
        if self.corrections_left > 0 and (error[0] > self.correct_tolerance[0] or error[1] > self.correct_tolerance[1]):
            self.corrections_left -= 1
            status = self._plan_leg(env)
            if status == "walking":
                return
            self.correction_refusal = status  # refused (e.g. too close to the table): the robot stays
        self._finish(env)

    def _settled(self, env: ToroEnv) -> bool:
        """Whether the robot has stood ``settle_time`` and its pelvis moves slower than
        ``WALK_SETTLE_SPEED`` (the upper body leans back over the feet for a second or two after the
        last step), or it has stood ``WALK_SETTLE_MAX``."""
        t = self._settle_ticks * self._dt
        speed = float(np.hypot(*env.data.qvel[self._root_dof : self._root_dof + 2]))
        return t >= self.settle_time and (speed < WALK_SETTLE_SPEED or t >= WALK_SETTLE_MAX)

    def _finish(self, env: ToroEnv) -> None:
        """The walk has ended: the controller holds the final stance without a contact plan."""
        self.final_error = self.pose_error(env)
        self._hold_final_stance(env)
        self.status = "done"
        self.count += 1
        self.relocated = True
