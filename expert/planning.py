"""Motion planning for the manipulation chain (paper Sec. V-C).

The planner-controller interface of the paper: with the pelvis assumed stationary, a bidirectional
RRT (OMPL's RRT-Connect) plans in the 7-D joint space of the chain (waist + right arm) around the
scene; the path is simplified, timed within the joint speed limits, and mapped through forward
kinematics to the hand and CoM trajectories that parametrize the controller's Cartesian
compliances, while the joint path itself is the null-space target. Before execution the CoM of
every sample is checked against the support polygon; execution is refused if any fails.

Pieces, each usable alone:

* :class:`SceneCollisionChecker`: MuJoCo's own collision detection on a scratch copy of the
  scene's model and data (the simulation is never touched).
* :class:`ChainPlanner`: RRT-Connect + OMPL's path simplifier in the chain's joint box; repeatable:
  each plan's random numbers are seeded from its inputs and its budget is iterations, not time
  (:mod:`controllers.ompl_seeding`), so the same plan comes out the same in any process, after
  any other episodes, under any load.
* :func:`time_parametrize`: a quintic smoothstep per segment, stretched so that no joint
  exceeds its speed limit.
* :func:`cartesian_trajectory`: hand poses and CoM positions along a joint trajectory
  (pinocchio, pelvis fixed).
* :func:`check_com`: the CoM validity check before execution (a motion whose check is not
  ``valid`` is refused).
* :class:`MotionPlanner`: all of the above for one robot state.
"""

from __future__ import annotations

import copy
import math
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from controllers import com_is_valid, support_margin, support_polygon
from controllers.ompl_seeding import IterationBudget, input_seed, seed_plan
from reachability import MANIPULATION_CHAIN, Chain
from toro_envs.readout import SOLE_CORNER_SITES
from toro_envs.robot import Robot, joint_speed_limits

# Collision bit added to the scratch model so that arm/hand geoms collide with the robot's other
# geoms. The robot's own geoms are contype 2 / conaffinity 1 (they never collide with each other in
# the simulation); the world's are 1 / 1. With arm geoms at contype 2|4 and the other robot geoms at
# conaffinity 1|4, exactly the pairs arm-vs-body gain a contact, arm-vs-arm and body-vs-body stay
# off, and nothing changes against the world.
_SELF_BIT = 4


def _subtree_bodies(model: mujoco.MjModel, root: int) -> np.ndarray:
    """Boolean mask (nbody,) of ``root`` and all its descendants."""
    mask = np.zeros(model.nbody, dtype=bool)
    mask[root] = True
    for b in range(root + 1, model.nbody):  # MuJoCo orders bodies so that parents come first
        mask[b] = mask[model.body_parentid[b]]
    return mask


# ====================================================================== collision checking
class SceneCollisionChecker:
    """Whether chain configurations collide with the scene or with the robot's own body.

    Works on a scratch copy of the model (collision bits and margins changed, see ``_SELF_BIT``)
    and its own ``MjData``: each check writes the chain angles into a copy of the current
    ``qpos``, runs ``mj_kinematics`` + ``mj_collision`` (nothing else of ``mj_forward`` is needed
    for contacts) and looks up every contact in a precomputed table of forbidden geom pairs:

    * a geom moved by the chain (the subtree of the first chain joint: the waist moves the whole
      upper body) against any geom that is not the robot's (floor, table, objects);
    * an arm/hand geom (subtree of the second chain joint) against the robot's other geoms.

    Contacts that the chain cannot change (feet on the floor, objects on the table) are ignored.

    Attributes:
        arm_geoms: mask (ngeom,) of the arm/hand collision geoms.
        body_geoms: mask (ngeom,) of the robot's other collision geoms.
        forbidden: (ngeom, ngeom) table of the geom pairs that count as a collision.
        checks: number of configurations checked so far.

    Args:
        mj_model: compiled scene model that contains TORO.
        chain: the chain (joints, base, tip).
        clearance: safety distance [m]: a forbidden pair closer than this counts as a collision
            (applied as the geom margin of the chain's geoms in the scratch model).
        ignore_bodies: names of bodies whose geoms never count (e.g. an object held in the hand).

    Raises:
        ValueError: unknown joint or body names, negative clearance.
    """

    def __init__(self, mj_model: mujoco.MjModel, chain: Chain = MANIPULATION_CHAIN, clearance: float = 0.0,
                 ignore_bodies: Sequence[str] = ()) -> None:
        if not (clearance >= 0 and math.isfinite(clearance)):
            raise ValueError(f"clearance must be >= 0, got {clearance!r}")
        m = copy.deepcopy(mj_model)
        self.model = m
        self.data = mujoco.MjData(m)
        self.chain = chain
        self.clearance = float(clearance)
        joints = [m.joint(j) for j in chain.joints]
        self.qpos_adr = np.array([int(j.qposadr[0]) for j in joints], dtype=np.intp)
        self.lower = np.array([j.range[0] for j in joints])
        self.upper = np.array([j.range[1] for j in joints])
        robot = _subtree_bodies(m, m.body(chain.base).id)
        moving = _subtree_bodies(m, int(joints[0].bodyid[0]))
        arm = _subtree_bodies(m, int(joints[1].bodyid[0]))
        ignored = np.zeros(m.nbody, dtype=bool)
        for name in ignore_bodies:
            ignored |= _subtree_bodies(m, m.body(name).id)
        gb = m.geom_bodyid
        collides = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        g_robot, g_moving, g_arm = robot[gb] & collides, moving[gb] & collides, arm[gb] & collides
        g_body = g_robot & ~g_arm
        m.geom_contype[g_arm] |= _SELF_BIT
        m.geom_conaffinity[g_body] |= _SELF_BIT
        # The broad phase filters body pairs first, by the OR of their geoms' bits, compiled into
        # body_contype / body_conaffinity: those must follow, or the new pairs never get there.
        for b in range(m.nbody):
            geoms = gb == b
            m.body_contype[b] = np.bitwise_or.reduce(m.geom_contype[geoms], initial=0)
            m.body_conaffinity[b] = np.bitwise_or.reduce(m.geom_conaffinity[geoms], initial=0)
        # Margin on the chain's geoms only: MuJoCo takes the larger margin of a pair, so every pair
        # that involves them reports contacts closer than the clearance.
        m.geom_margin[g_moving] = np.maximum(m.geom_margin[g_moving], self.clearance)
        m.geom_gap[g_moving] = 0.0
        self.arm_geoms, self.body_geoms = g_arm, g_body
        world_side = collides & ~g_robot & ~ignored[gb]
        forbid = (g_moving[:, None] & world_side[None, :]) | (g_arm[:, None] & g_body[None, :])
        self.forbidden = forbid | forbid.T
        self._base_qpos = self.data.qpos.copy()
        self.checks = 0
        #: An extra test of a configuration, called with the checker's ``MjData`` after the
        #: kinematics (e.g. the hand against a perceived object the simulator's geoms do not know):
        #: False makes the configuration invalid. None: no extra test.
        self.keep_out: Callable[[mujoco.MjData], bool] | None = None

    def set_state(self, qpos: np.ndarray) -> None:
        """The current configuration (nq_mj,): everything but the chain stays at it."""
        qpos = np.asarray(qpos, dtype=float)
        if qpos.shape != (self.model.nq,) or not np.all(np.isfinite(qpos)):
            raise ValueError(f"qpos must be finite with shape ({self.model.nq},)")
        self._base_qpos = qpos.copy()

    @property
    def configuration(self) -> np.ndarray:
        """The configuration of :meth:`set_state` (nq_mj,), a copy."""
        return self._base_qpos.copy()

    def _collide(self, q: np.ndarray) -> None:
        d = self.data
        d.qpos[:] = self._base_qpos
        d.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        self.checks += 1

    def is_valid(self, q: np.ndarray) -> bool:
        """Whether chain angles ``q`` (7,) [rad] are inside the limits and free of collision."""
        if np.any(q < self.lower) or np.any(q > self.upper):
            return False
        self._collide(q)
        if self.keep_out is not None and not self.keep_out(self.data):
            return False
        n = self.data.ncon
        if n == 0:
            return True
        con = self.data.contact
        g = con.geom[:n]
        bad = self.forbidden[g[:, 0], g[:, 1]] & (con.dist[:n] < self.clearance)
        return not bool(bad.any())

    def collisions(self, q: np.ndarray) -> list[tuple[str, str, float]]:
        """The forbidden contacts at ``q``: (geom name, geom name, distance [m]), for diagnostics."""
        self._collide(np.asarray(q, dtype=float))
        out = []
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            if self.forbidden[c.geom[0], c.geom[1]] and c.dist < self.clearance:
                out.append((self.model.geom(c.geom[0]).name, self.model.geom(c.geom[1]).name, float(c.dist)))
        return out

    def first_invalid(self, path: np.ndarray, step: float) -> int | None:
        """Checks a piecewise-linear joint path (K, 7) at joint-space steps of at most ``step``
        [rad, Euclidean]; returns the index of the segment with the first invalid state, or None."""
        path = np.asarray(path, dtype=float)
        if not self.is_valid(path[0]):
            return 0
        for i in range(len(path) - 1):
            a, b = path[i], path[i + 1]
            n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
            for s in np.arange(1, n + 1) / n:
                if not self.is_valid(a + s * (b - a)):
                    return i
        return None


# ====================================================================== sampling-based planning
#: RRT-Connect's budget per plan [iterations]: one sample, one extension and one connection attempt
#: each (:meth:`ChainPlanner.plan`). In 16 episodes of GraspReposition-v0 (seeds 0-15) the plans
#: that succeeded within the former 1 s wall-clock budget took 1-83 iterations, and an iteration
#: took 8-140 ms under a load of 12 on the 2-core machine; 200 leaves room for the harder ones.
RRT_ITERATIONS = 200


@dataclass(frozen=True)
class PlanResult:
    """Result of one joint-space plan.

    Attributes:
        success: whether an exact, valid path was found.
        path: waypoints after simplification, (K, 7) [rad] (start and goal included); (0, 7) on failure.
        raw_path: the planner's waypoints before simplification, (K0, 7).
        planning_time: time in RRT-Connect [s].
        simplify_time: time in the path simplifier [s].
        status: OMPL's planner status as text, or the reason of the failure.
        iterations: RRT-Connect iterations run (0 when start or goal are invalid).
        seed: the OMPL seed of this plan (from its inputs, :func:`controllers.ompl_seeding.input_seed`).
    """

    success: bool
    path: np.ndarray
    raw_path: np.ndarray
    planning_time: float
    simplify_time: float
    status: str
    iterations: int = 0
    seed: int = 0


class ChainPlanner:
    """OMPL RRT-Connect in the chain's joint box, with a :class:`SceneCollisionChecker`.

    Args:
        checker: the collision checker (its state is the robot's current configuration).
        resolution: largest joint-space step between two collision checks along a motion
            [rad, Euclidean norm over the 7 joints]; OMPL takes it as a fraction of the space's
            extent.
        planner_range: RRT-Connect's maximum extension per step [rad]; None lets OMPL choose.
    """

    def __init__(self, checker: SceneCollisionChecker, resolution: float = 0.02,
                 planner_range: float | None = None) -> None:
        if not (resolution > 0 and math.isfinite(resolution)):
            raise ValueError(f"resolution must be positive, got {resolution!r}")
        ou.setLogLevel(ou.LogLevel.LOG_WARN)  # OMPL's per-solve info lines are noise here (process-wide)
        self.checker = checker
        self.n = len(checker.qpos_adr)
        self.space = ob.RealVectorStateSpace(self.n)
        bounds = ob.RealVectorBounds(self.n)
        for i in range(self.n):
            bounds.setLow(i, float(checker.lower[i]))
            bounds.setHigh(i, float(checker.upper[i]))
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        # The checker callback reaches the planner through a weak reference: a bound method would
        # make a cycle through OMPL's C++ objects that Python's collector cannot see (it leaks).
        self_ref = weakref.ref(self)
        self.si.setStateValidityChecker(lambda state: self_ref()._valid(state))
        self.resolution = float(resolution)
        self.si.setStateValidityCheckingResolution(min(1.0, self.resolution / self.space.getMaximumExtent()))
        self.si.setup()
        self.planner_range = planner_range
        self._buf = np.empty(self.n)

    def _valid(self, state: ob.State) -> bool:
        buf = self._buf
        for i in range(self.n):
            buf[i] = state[i]
        return self.checker.is_valid(buf)

    def _state(self, q: np.ndarray) -> ob.State:
        s = self.space.allocState()
        for i in range(self.n):
            s[i] = float(q[i])
        return s

    def _to_array(self, path: og.PathGeometric) -> np.ndarray:
        k = path.getStateCount()
        out = np.empty((k, self.n))
        for j in range(k):
            s = path.getState(j)
            for i in range(self.n):
                out[j, i] = s[i]
        return out

    def plan(self, q_start: np.ndarray, q_goal: np.ndarray, iterations: int = RRT_ITERATIONS,
             simplify: bool = True, timeout: float | None = None) -> PlanResult:
        """A collision-free joint path from ``q_start`` to ``q_goal`` (7,) [rad].

        Repeatable: OMPL is seeded from the start, the goal and the checker's robot state
        (:func:`~controllers.ompl_seeding.seed_plan`), and the search ends after ``iterations``;
        the same call gives the same path in any process and under any load (with ``timeout``
        left at None).

        Args:
            q_start: start angles of the chain.
            q_goal: goal angles of the chain (e.g. from IK).
            iterations: RRT-Connect's budget [iterations].
            simplify: run OMPL's ``PathSimplifier.simplifyMax`` (shortcutting, vertex reduction,
                B-spline smoothing, all collision-checked; its random numbers are seeded too).
            timeout: an extra wall-time cap on RRT-Connect [s] (simplification comes on top);
                None: none. A cap that ends a search makes the plan depend on the machine's load.

        Returns:
            The :class:`PlanResult`; ``success`` is False when the budget ran out or only an
            approximate path was found, or when start or goal are invalid (``status`` says which).

        Raises:
            ValueError: NaN or wrong shapes, a budget < 1.
        """
        q_start = np.asarray(q_start, dtype=float)
        q_goal = np.asarray(q_goal, dtype=float)
        for name, q in (("q_start", q_start), ("q_goal", q_goal)):
            if q.shape != (self.n,) or not np.all(np.isfinite(q)):
                raise ValueError(f"{name} must be finite (no NaN or inf) with shape ({self.n},)")
        budget = IterationBudget(iterations)
        empty = np.zeros((0, self.n))
        for name, q in (("start", q_start), ("goal", q_goal)):
            if not self.checker.is_valid(q):
                return PlanResult(False, empty, empty, 0.0, 0.0, f"invalid {name}: {self.checker.collisions(q)}")
        seed = input_seed(q_start, q_goal, self.checker.configuration)
        seed_plan(seed)  # before the planner, its sampler and the simplifier are constructed
        pdef = ob.ProblemDefinition(self.si)
        pdef.setStartAndGoalStates(self._state(q_start), self._state(q_goal))
        planner = og.RRTConnect(self.si)
        if self.planner_range is not None:
            planner.setRange(float(self.planner_range))
        planner.setProblemDefinition(pdef)
        planner.setup()
        stop = budget.condition if timeout is None else ob.plannerOrTerminationCondition(
            budget.condition, ob.timedPlannerTerminationCondition(float(timeout)))
        t0 = time.perf_counter()
        status = planner.solve(stop)
        t_plan = time.perf_counter() - t0
        if not pdef.hasExactSolution():
            return PlanResult(False, empty, empty, t_plan, 0.0, status.asString(), budget.used, seed)
        path = pdef.getSolutionPath()
        raw = self._to_array(path)
        t1 = time.perf_counter()
        if simplify:
            og.PathSimplifier(self.si).simplifyMax(path)
        t_simp = time.perf_counter() - t1
        return PlanResult(True, self._to_array(path), raw, t_plan, t_simp, status.asString(), budget.used, seed)


# ====================================================================== time parametrization
@dataclass(frozen=True)
class JointTrajectory:
    """A timed joint path of the chain.

    Attributes:
        t: sample times from 0, (N,) [s].
        q: joint angles, (N, n) [rad].
        qd: joint velocities, (N, n) [rad/s].
        waypoint_times: times at which the path's waypoints are reached, (K,) [s].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    waypoint_times: np.ndarray

    @property
    def duration(self) -> float:
        """Total time [s]."""
        return float(self.t[-1])


def time_parametrize(path: np.ndarray, vmax: np.ndarray, dt: float = 0.02, speed_scale: float = 0.8) -> JointTrajectory:
    """Times a piecewise-linear joint path within joint speed limits.

    Each segment follows the quintic smoothstep ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``, which
    starts and ends at rest with zero acceleration (the path's corners are then safe to take);
    its peak speed is ``15/8`` times the mean, so a segment with joint increments ``dq`` lasts
    ``T = max_j 15/8 |dq_j| / (speed_scale vmax_j)``: the slowest joint reaches its (scaled)
    limit, none exceeds it.

    Args:
        path: waypoints, (K, n) [rad], K >= 1.
        vmax: joint speed limits, (n,) [rad/s].
        dt: sample period [s] (the env step for the ``wbc_setpoint`` interface).
        speed_scale: fraction of the speed limits to use, in (0, 1].

    Returns:
        The :class:`JointTrajectory`, sampled every ``dt`` and at the end.

    Raises:
        ValueError: bad shapes, NaN, non-positive limits, ``dt`` or ``speed_scale`` out of range.
    """
    path = np.asarray(path, dtype=float)
    vmax = np.asarray(vmax, dtype=float)
    if path.ndim != 2 or len(path) < 1 or not np.all(np.isfinite(path)):
        raise ValueError("path must be a finite (K, n) array with K >= 1")
    if vmax.shape != (path.shape[1],) or not np.all(vmax > 0):
        raise ValueError(f"vmax must be positive with shape ({path.shape[1]},)")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be positive, got {dt!r}")
    if not (0 < speed_scale <= 1):
        raise ValueError(f"speed_scale must lie in (0, 1], got {speed_scale!r}")
    deltas = np.diff(path, axis=0)
    durations = (15.0 / 8.0) * np.max(np.abs(deltas) / (speed_scale * vmax), axis=1, initial=0.0)
    keep = durations > 0  # repeated waypoints take no time
    starts, deltas, durations = path[:-1][keep], deltas[keep], durations[keep]
    waypoint_times = np.concatenate([[0.0], np.cumsum(durations)])
    total = float(waypoint_times[-1])
    t = np.arange(0.0, total, dt)
    t = np.append(t, total) if (len(t) == 0 or total - t[-1] > 1e-12) else t
    q = np.empty((len(t), path.shape[1]))
    qd = np.zeros_like(q)
    q[:] = path[-1]
    if len(durations):
        seg = np.clip(np.searchsorted(waypoint_times, t, side="right") - 1, 0, len(durations) - 1)
        tau = np.clip((t - waypoint_times[seg]) / durations[seg], 0.0, 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / durations[seg]
        q = starts[seg] + s[:, None] * deltas[seg]
        qd = ds[:, None] * deltas[seg]
    return JointTrajectory(t=t, q=q, qd=qd, waypoint_times=waypoint_times)


# ====================================================================== Cartesian trajectories
@dataclass(frozen=True)
class PlannedMotion:
    """Everything the controller needs to execute a plan (the ``wbc_setpoint`` interface, Sec. V-C).

    Attributes:
        joints: names of the chain joints, (n,).
        t: sample times, (N,) [s].
        q: null-space target of the chain, (N, n) [rad].
        qd: its velocity, (N, n) [rad/s].
        hand: tip (TCP) poses in world, (N, 4, 4).
        com: CoM positions in world, (N, 3) [m], with the pelvis held at ``pelvis``.
        pelvis: the stationary pelvis pose in world, (4, 4); the CoM frame has its orientation.
        path: the joint waypoints the trajectory was timed from, (K, n) [rad].
    """

    joints: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    hand: np.ndarray
    com: np.ndarray
    pelvis: np.ndarray
    path: np.ndarray


class WholeBodyKinematics:
    """Forward kinematics of the whole robot with the pelvis fixed: hand pose and CoM per chain q.

    Args:
        robot: the robot description (its MuJoCo model is the scene's).
        chain: the chain.
    """

    def __init__(self, robot: Robot, chain: Chain = MANIPULATION_CHAIN) -> None:
        # The full model, fingers included, so that the CoM matches the simulation with the hand
        # closed too (the finger angles come from qpos like every other non-chain joint).
        self.model = robot.pin_full
        self.data = self.model.createData()
        self.smap = robot.state_map(self.model)
        self.chain = chain
        self.q_idx = np.array([self.model.joints[self.model.getJointId(j)].idx_q for j in chain.joints])
        self.tip_id = self.model.getFrameId(chain.tip)

    def evaluate(self, qpos: np.ndarray, q_chain: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hand poses (N, 4, 4), CoM positions (N, 3) and the pelvis pose (4, 4), all in world, for
        chain angles (N, n) and the other joints and the floating base at MuJoCo ``qpos``."""
        q_full = self.smap.q_from_mj(np.asarray(qpos, dtype=float))
        q_chain = np.atleast_2d(q_chain)
        hand = np.empty((len(q_chain), 4, 4))
        com = np.empty((len(q_chain), 3))
        for k, qc in enumerate(q_chain):
            q_full[self.q_idx] = qc
            # centerOfMass runs the forward kinematics itself; the tip frame then needs only its
            # placement update.
            com[k] = pin.centerOfMass(self.model, self.data, q_full)
            hand[k] = pin.updateFramePlacement(self.model, self.data, self.tip_id).homogeneous
        pelvis = pin.XYZQUATToSE3(q_full[:7]).homogeneous
        return hand, com, pelvis


def cartesian_trajectory(kin: WholeBodyKinematics, qpos: np.ndarray, traj: JointTrajectory,
                         path: np.ndarray | None = None) -> PlannedMotion:
    """The :class:`PlannedMotion` of a timed joint trajectory from the robot state ``qpos``."""
    hand, com, pelvis = kin.evaluate(qpos, traj.q)
    return PlannedMotion(joints=tuple(kin.chain.joints), t=traj.t, q=traj.q, qd=traj.qd, hand=hand, com=com,
                         pelvis=pelvis, path=traj.q[[0, -1]] if path is None else np.asarray(path))


# ====================================================================== CoM validity
@dataclass(frozen=True)
class ComCheck:
    """Result of the CoM validity check.

    Attributes:
        valid: whether every CoM lies inside the support polygon by at least the margin.
        margins: signed distance of each CoM's floor projection to the polygon edges, (N,) [m], > 0 inside.
        first_invalid: index of the first invalid sample, or None.
    """

    valid: bool
    margins: np.ndarray
    first_invalid: int | None


def sole_corners_xy(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Floor projections of the sole corner sites of both feet, (8, 2) [m], from ``data.site_xpos``
    (call after ``mj_kinematics`` or ``mj_forward``)."""
    return np.array([data.site(s).xpos[:2] for s in SOLE_CORNER_SITES])


def check_com(com: np.ndarray, corners_xy: np.ndarray, margin: float = 0.02) -> ComCheck:
    """Checks CoM positions (N, 3) or (N, 2) [m] against the support polygon of ``corners_xy`` (M, 2).

    Uses ``controllers.com_is_valid`` (the planner-controller interface's check, Sec. V-C).
    """
    com = np.atleast_2d(np.asarray(com, dtype=float))
    if com.shape[1] not in (2, 3) or not np.all(np.isfinite(com)):
        raise ValueError("com must be a finite (N, 3) or (N, 2) array")
    xy = com[:, :2]
    ok = np.atleast_1d(com_is_valid(xy, corners_xy, margin=margin))
    margins = np.atleast_1d(support_margin(xy, support_polygon(corners_xy)))
    bad = np.flatnonzero(~ok)
    return ComCheck(valid=bool(ok.all()), margins=margins, first_invalid=int(bad[0]) if len(bad) else None)


# ====================================================================== all together
class MotionPlanner:
    """Plan, time and map a chain motion for one robot state (paper Sec. V-C).

    Args:
        robot: the robot description built on the scene's MuJoCo model.
        chain: the chain.
        clearance: safety distance of the collision check while planning [m].
        resolution: joint-space collision-check step [rad] (see :class:`ChainPlanner`).
        speed_scale: fraction of the joint speed limits used by the timing.
        dt: sample period of the trajectory [s].
    """

    def __init__(self, robot: Robot, chain: Chain = MANIPULATION_CHAIN, clearance: float = 0.01,
                 resolution: float = 0.02, speed_scale: float = 0.8, dt: float = 0.02) -> None:
        self.robot = robot
        self.chain = chain
        self.checker = SceneCollisionChecker(robot.mj_model, chain, clearance=clearance)
        self.planner = ChainPlanner(self.checker, resolution=resolution)
        self.kinematics = WholeBodyKinematics(robot, chain)
        self.vmax = joint_speed_limits(robot.mj_model, chain.joints)
        self.speed_scale = speed_scale
        self.dt = dt
        self._qpos = robot.stand_qpos()

    def set_state(self, qpos: np.ndarray) -> None:
        """The robot's current MuJoCo ``qpos`` (nq,): pelvis pose and all non-chain joints stay there."""
        self.checker.set_state(qpos)
        self._qpos = np.asarray(qpos, dtype=float).copy()

    def current_chain(self) -> np.ndarray:
        """Chain angles (n,) [rad] in the current state."""
        return self._qpos[self.checker.qpos_adr].copy()

    def plan(self, q_goal: np.ndarray, q_start: np.ndarray | None = None, iterations: int = RRT_ITERATIONS,
             timeout: float | None = None) -> tuple[PlanResult, PlannedMotion | None]:
        """Plans to ``q_goal`` (n,) [rad] from ``q_start`` (default: the current chain angles);
        ``iterations`` and ``timeout`` as in :meth:`ChainPlanner.plan`.

        Returns:
            The :class:`PlanResult` and, on success, the :class:`PlannedMotion` (else None). The
            motion is not yet CoM-checked: execute it only if :func:`check_com` finds it valid.
        """
        q_start = self.current_chain() if q_start is None else np.asarray(q_start, dtype=float)
        result = self.planner.plan(q_start, q_goal, iterations=iterations, timeout=timeout)
        if not result.success:
            return result, None
        traj = time_parametrize(result.path, self.vmax, dt=self.dt, speed_scale=self.speed_scale)
        return result, cartesian_trajectory(self.kinematics, self._qpos, traj, path=result.path)
