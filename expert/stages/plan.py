"""PLAN: parametric grasps (:func:`expert.grasps.plan_grasps`, the narrow-face fallback, the thumb
shift), selection (collisions, the reachability map, 0.7 capability + 0.3 closeness), then for
the best grasps IK (:mod:`expert.ik`) at the pre-grasp and grasp poses and an RRT-Connect path to
the pre-grasp (:mod:`expert.planning`); the CoM of the planned motion is checked against the
support polygon (paper Sec. V-C: a motion that leaves it is not executed)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from expert.context import EpisodeContext, PlanningTools
from expert.grasps import GraspSet, plan_grasps, shift_grasps, thumb_shifts, with_narrow_fallback
from expert.ik import IKSolver
from expert.perception import ParsedScene, Primitive
from expert.planning import (
    ChainPlanner,
    PlannedMotion,
    SceneCollisionChecker,
    WholeBodyKinematics,
    cartesian_trajectory,
    check_com,
    time_parametrize,
)
from expert.selection import Selection, select_grasps
from expert.stages import command
from reachability import MANIPULATION_CHAIN
from toro_envs import constants as C
from toro_envs.readout import RobotReadout
from toro_envs.robot import Robot, joint_speed_limits

#: Safety distance of the planner's collision check [m].
PLANNER_CLEARANCE = 0.01
#: RRT-Connect's joint-space collision-check step [rad].
PLANNER_RESOLUTION = 0.03
#: Least distance of the open hand's sphere model from the target's perceived neighbours along a
#: transit [m] (less than the target's ``transit_clearance``: the hand goes between them).
NEIGHBOUR_CLEARANCE = 0.01


@dataclass
class GraspPlan:
    """An executable grasp: the motion to the pre-grasp and the joint angles at the grasp.

    Attributes:
        index: the grasp's index in its :class:`~expert.grasps.GraspSet`.
        motion: the planned transit to the pre-grasp (one sample per env step).
        q_pre, q_grasp: the chain's angles at the pre-grasp and at the grasp, (7,) [rad].
        grasp_pose, pre_pose: the TCP poses of the grasp and the pre-grasp, (4, 4) world.
    """

    index: int
    motion: PlannedMotion
    q_pre: np.ndarray
    q_grasp: np.ndarray
    grasp_pose: np.ndarray
    pre_pose: np.ndarray


def planning_tools(readout: RobotReadout) -> PlanningTools:
    """The planning structures for the readout's planning model (objects ignored by the checker:
    the target is checked against its perceived primitive instead, see :func:`path_clear_of`)."""
    planning = readout.planning_model()
    m = planning.model
    robot = Robot(m)
    checker = SceneCollisionChecker(m, MANIPULATION_CHAIN, clearance=PLANNER_CLEARANCE,
                                    ignore_bodies=planning.ignore_bodies)
    return PlanningTools(model=m, robot=robot, checker=checker,
                         rrt=ChainPlanner(checker, resolution=PLANNER_RESOLUTION),
                         kin=WholeBodyKinematics(robot, MANIPULATION_CHAIN),
                         ik=IKSolver(robot.pin_full, MANIPULATION_CHAIN.joints, MANIPULATION_CHAIN.tip, C.CHAIN_BASE),
                         vmax=joint_speed_limits(m, MANIPULATION_CHAIN.joints))


def candidate_grasps(ctx: EpisodeContext, primitive: Primitive, scene: ParsedScene) -> GraspSet:
    """The target's grasps: the hand's, the narrow-face fallback's on boxes, each moved so that
    the thumb lands on the object."""
    parts, spacing = ctx.parts, ctx.config.spacing
    grasps = plan_grasps(primitive, parts.hand, spacing=spacing, support_plane=scene.plane)
    grasps = with_narrow_fallback(grasps, primitive, parts.narrow_hand, spacing, scene.plane)
    return shift_grasps(grasps, thumb_shifts(grasps, primitive, parts.thumb_offset, parts.thumb_y))


def obstacles_apart_from(obstacles: np.ndarray, primitive: Primitive, margin: float = 0.03) -> np.ndarray:
    """Unmodelled points without those within ``margin`` [m] of the target: a single view leaves
    parts of the target unexplained (its far side fitted short), and they must not block its own
    grasps."""
    if obstacles is None or len(obstacles) == 0:
        return obstacles
    return obstacles[primitive.signed_distance(obstacles) > margin]


def select(ctx: EpisodeContext, grasps: GraspSet, primitive: Primitive, scene: ParsedScene) -> Selection:
    """Grasp selection from where the robot stands (collisions with the table, the target's
    neighbours and the unmodelled points; the map; the quality), and the counts in the log."""
    others = [o for o in scene.objects if o is not primitive]
    r = ctx.readout
    selection = select_grasps(grasps, ctx.parts.cmap, r.pelvis_pose(), r.tcp_pose(), ctx.parts.spheres,
                              plane=scene.plane, neighbours=others,
                              obstacles=obstacles_apart_from(scene.obstacles, primitive), weights=ctx.config.weights,
                              max_opening=ctx.parts.hand.max_opening)
    log = ctx.log
    log.grasps_generated = len(grasps)
    log.grasps_collision_free = int(selection.collision_free.sum())
    log.grasps_reachable = int((selection.collision_free & selection.reachable).sum())
    return selection


def path_clear_of(ctx: EpisodeContext, motion: PlannedMotion, primitive: Primitive) -> bool:
    """The hand along the whole transit keeps ``transit_clearance`` from the target (and
    :data:`NEIGHBOUR_CLEARANCE` from its neighbours, :func:`keep_out_objects`): the
    compliant hand lags its setpoints by up to 2-3 cm and 0.2 rad on a fast transit (10 cm
    from the TCP that is 2 cm), and the fitted primitive is off by about 1 cm."""
    spheres = ctx.parts.spheres
    centres = spheres.in_world(motion.hand).reshape(-1, 3)
    radii = np.tile(spheres.radii, len(motion.hand))
    return all(np.all(obj.signed_distance(centres) > radii + clearance)
               for obj, clearance in keep_out_objects(ctx, primitive))


def keep_out_objects(ctx: EpisodeContext, primitive: Primitive) -> list[tuple[Primitive, float]]:
    """What the hand keeps away from along a transit, with the distance [m]: the target
    (``transit_clearance``) and its perceived neighbours (:data:`NEIGHBOUR_CLEARANCE`)."""
    others = [] if ctx.scene is None else [o for o in ctx.scene.objects if o is not primitive]
    return [(primitive, ctx.config.transit_clearance)] + [(o, NEIGHBOUR_CLEARANCE) for o in others]


def hand_clear_of(ctx: EpisodeContext, primitive: Primitive) -> Callable:
    """The planner's extra validity test: the open hand keeps ``transit_clearance`` from the
    perceived target and :data:`NEIGHBOUR_CLEARANCE` from its perceived neighbours (the
    simulator's geoms of the objects are not the planner's to know)."""
    checker = ctx.tools.checker
    tcp = checker.model.site(C.CHAIN_TIP).id
    spheres = ctx.parts.spheres
    centers = spheres.centers
    objects = keep_out_objects(ctx, primitive)

    def keep_out(data) -> bool:
        world = centers @ data.site_xmat[tcp].reshape(3, 3).T + data.site_xpos[tcp]
        return all(np.all(obj.signed_distance(world) > spheres.radii + clearance) for obj, clearance in objects)

    return keep_out


def jump(a: np.ndarray, b: np.ndarray) -> float:
    """Largest joint angle difference between two chain configurations [rad]."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


def escape(ctx: EpisodeContext, q: np.ndarray, tries: int = 100) -> np.ndarray | None:
    """A valid chain configuration near ``q``, which is within the planner's clearance of the
    scene but not in it (after a relocation a thumb may stand 5 mm above the table top): the
    RRT starts there, behind a straight move that keeps every contact distance positive.
    None when ``q`` penetrates the scene or nothing valid is found nearby."""
    c = ctx.tools.checker
    if any(dist <= 0 for _, _, dist in c.collisions(q)):
        return None
    for scale in (0.03, 0.08, 0.15):
        for _ in range(tries):
            cand = np.clip(q + ctx.rng.normal(0.0, scale, q.shape), c.lower, c.upper)
            if not c.is_valid(cand):
                continue
            steps = np.linspace(0.0, 1.0, 8)[1:-1]
            if all(dist > 0 for s in steps for _, _, dist in c.collisions(q + s * (cand - q))):
                return cand
    return None


def _ik_pair(ctx: EpisodeContext, pre: np.ndarray, grasp: np.ndarray, q_now: np.ndarray, base: np.ndarray,
             ik_args: dict) -> tuple[np.ndarray, np.ndarray] | str:
    """IK at the pre-grasp and the grasp, in one branch: the chain's angles (pre, grasp), or why not."""
    ik, checker, cfg = ctx.tools.ik, ctx.tools.checker, ctx.config
    ik_pre = ik.solve(pre, q_now, base_pose=base, **ik_args)
    if not ik_pre.success:
        return "ik_pregrasp"
    if not checker.is_valid(ik_pre.q):
        return "pregrasp_collides"
    ik_g = ik.solve(grasp, ik_pre.q, base_pose=base, **ik_args)
    if not ik_g.success:
        return "ik_grasp"
    if jump(ik_g.q, ik_pre.q) > cfg.max_approach_jump:
        # Another IK branch (the seed's Newton ran into a joint limit, a restart won): the
        # straight 10 cm approach would swing the arm across and stop short. The pre-grasp in
        # the grasp's branch instead.
        again = ik.solve(pre, ik_g.q, base_pose=base, **ik_args)
        if not (again.success and jump(again.q, ik_g.q) <= cfg.max_approach_jump and checker.is_valid(again.q)):
            return "ik_branch"
        ik_pre = again
    return ik_pre.q, ik_g.q


def _transit(ctx: EpisodeContext, q_start: np.ndarray | None, q_now: np.ndarray, q_pre: np.ndarray,
             qpos: np.ndarray, corners: np.ndarray, primitive: Primitive) -> PlannedMotion | str:
    """The planned, timed transit to ``q_pre`` with its CoM and clearance checked, or why not."""
    tools, cfg = ctx.tools, ctx.config
    if q_start is None:
        return "start_collides"
    result = tools.rrt.plan(q_start, q_pre, iterations=cfg.plan_iterations)
    if not result.success:
        return "rrt"
    if q_start is not q_now:
        result = dataclasses.replace(result, path=np.vstack([q_now, result.path]))
    traj = time_parametrize(result.path, tools.vmax, dt=ctx.dt, speed_scale=cfg.transit_speed)
    motion = cartesian_trajectory(tools.kin, qpos, traj, path=result.path)
    if not check_com(motion.com, corners).valid:  # paper Sec. V-C: execution refused
        return "com_invalid"
    if not path_clear_of(ctx, motion, primitive):
        return "path_hits_object"
    return motion


def plan_grasp(ctx: EpisodeContext, grasps: GraspSet, selection: Selection,
               primitive: Primitive) -> GraspPlan | None:
    """IK and RRT for the best-ranked grasps not failed from here (at most ``candidates``); the
    first executable one, or None. Why the others are not is counted in ``ctx.plan_failures``."""
    tools, cfg, r = ctx.tools, ctx.config, ctx.readout
    base, qpos = r.pelvis_pose(), r.configuration()
    tools.checker.set_state(qpos)
    q_now = command.chain_q(ctx)
    tools.checker.keep_out = hand_clear_of(ctx, primitive)
    q_start = q_now if tools.checker.is_valid(q_now) else escape(ctx, q_now)
    corners = r.sole_corners_xy()
    t0 = time.perf_counter()
    ik_args = {"timeout": None, "max_iterations": cfg.ik_iterations, "rng": ctx.rng}
    found, tried = None, 0
    for idx in selection.order:
        if tried >= cfg.candidates:
            break
        if idx in ctx.failed:
            continue
        tried += 1
        pre, grasp = grasps.pregrasp_poses[idx], grasps.poses[idx]
        angles = _ik_pair(ctx, pre, grasp, q_now, base, ik_args)
        if isinstance(angles, str):
            ctx.plan_failures[angles] += 1
            continue
        motion = _transit(ctx, q_start, q_now, angles[0], qpos, corners, primitive)
        if isinstance(motion, str):
            ctx.plan_failures[motion] += 1
            continue
        found = GraspPlan(int(idx), motion, angles[0], angles[1], grasp, pre)
        break
    tools.checker.keep_out = None
    ctx.log.planning_s += time.perf_counter() - t0
    return found
