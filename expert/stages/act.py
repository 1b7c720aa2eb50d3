"""ACT: follow the planned motion to the pre-grasp, move in, close the hand (one synchronized
closure), lift, hold. Failed grasps are detected from proprioception: a hand that stops short of
the grasp pose is not closed; a hand that closes on nothing is seen from the finger angles; an
object lifted but not held (the env counts a grasp only with the thumb on it) is put back down
before the hand opens; the hand opens fully before it backs off; with ``retreat``, the arm then
goes back to its start posture, out of the head camera's view."""

from __future__ import annotations

import numpy as np

from expert.context import EpisodeContext
from expert.planning import cartesian_trajectory, time_parametrize
from expert.selection import hand_collisions
from expert.stages import command
from expert.stages.plan import GraspPlan

#: Outcomes of :func:`execute`.
OUTCOMES = ("success", "not_reached", "empty_grasp", "dropped", "not_lifted", "ended")
#: A grasp whose approach axis z_tcp has a world z component below this comes from above [1].
TOP_GRASP_Z = -0.7


def _hand_off(ctx: EpisodeContext, pose: np.ndarray) -> float:
    """Distance of the TCP from ``pose``'s position [m]."""
    return float(np.linalg.norm(ctx.readout.tcp_pose()[:3, 3] - pose[:3, 3]))


def _approach(ctx: EpisodeContext, plan: GraspPlan) -> str | None:
    """Transit to the pre-grasp and the straight move in: None when the hand got to the grasp
    pose, else the outcome ("ended", "not_reached")."""
    cfg = ctx.config
    if not command.follow(ctx, plan.motion):
        return "ended"
    if not command.cartesian(ctx, command.hand_target(ctx), plan.grasp_pose, plan.q_grasp, cfg.approach_time,
                             grip=0.0):
        return "ended"
    for _ in range(cfg.reach_wait_steps):  # a lagging hand gets a little more time to get there
        if _hand_off(ctx, plan.grasp_pose) <= cfg.reach_tolerance:
            break
        if not command.step(ctx, command.setpoint(ctx, plan.grasp_pose, plan.q_grasp, grip=0.0)):
            return "ended"
    if _hand_off(ctx, plan.grasp_pose) > cfg.reach_tolerance:
        # The hand stopped short (it ends within 1 cm where it can get there): closing here
        # would only push the object away.
        return "not_reached"
    return None


def execute(ctx: EpisodeContext, plan: GraspPlan) -> str:
    """Transit, approach, close, lift, hold; one of :data:`OUTCOMES`. Sets ``ctx.closed_at``
    once the hand closes."""
    cfg = ctx.config
    ctx.closed_at = None
    ctx.gaze = plan.grasp_pose[:3, 3].copy()
    short = _approach(ctx, plan)
    if short is not None:
        return short
    hand = pressed(ctx, plan.grasp_pose)
    if not command.cartesian(ctx, command.hand_target(ctx), hand, plan.q_grasp, cfg.press_time, grip=0.0):
        return "ended"
    if cfg.settle_steps and not command.hold(ctx, cfg.settle_steps):
        return "ended"
    ctx.closed_at = hand.copy()
    for _ in range(int(round(cfg.close_time / ctx.dt))):
        if not command.step(ctx, command.setpoint(ctx, hand, plan.q_grasp, grip=1.0)):
            return "ended"
    if ctx.readout.finger_closure() > cfg.grip_closed:
        return "empty_grasp"
    lifted = hand.copy()
    lifted[2, 3] += cfg.lift
    if not command.cartesian(ctx, hand, lifted, plan.q_grasp, cfg.lift_time, grip=1.0):
        return "ended" if not ctx.info.get("termination") == "object_dropped" else "dropped"
    for _ in range(int(round(cfg.hold_time / ctx.dt))):
        if not command.step(ctx, command.setpoint(ctx, lifted, plan.q_grasp, grip=1.0)):
            break
        if ctx.info.get("is_success"):
            return "success"
    if ctx.info.get("is_success"):
        return "success"
    return "dropped" if ctx.readout.finger_closure() > cfg.grip_closed else "not_lifted"


def pressed(ctx: EpisodeContext, grasp: np.ndarray) -> np.ndarray:
    """The grasp pose moved up to ``press`` further along a downward approach, as far as the
    hand stays clear of the table plane (or raised to ``min_tcp_height`` above it)."""
    cfg, plane, target = ctx.config, ctx.plane, ctx.target
    if grasp[2, 2] > TOP_GRASP_Z or plane is None:  # not a top grasp: pressing would push it away
        return grasp
    height = float(plane.height(grasp[:3, 3][None])[0])
    # Flat-sided boxes stay held when grasped above their middle; round objects squeeze out.
    if target is not None and target.kind == "box" and height < cfg.min_tcp_height:
        pose = grasp.copy()
        pose[:3, 3] -= (cfg.min_tcp_height - height) * grasp[:3, 2]
        return pose
    for press in np.linspace(cfg.press, 0.0, 4):
        pose = grasp.copy()
        pose[:3, 3] += press * grasp[:3, 2]
        if not hand_collisions(ctx.parts.spheres, pose[None], plane=plane)["table"][0]:
            return pose
    return grasp


def recover(ctx: EpisodeContext, plan: GraspPlan) -> bool:
    """Puts a held object back down (the hand goes back to where it closed when it holds
    something), opens the hand, backs off to the pre-grasp, and (``retreat``) takes the arm back
    to where it started, out of the camera's view, before the next look; False once the episode
    is over."""
    cfg = ctx.config
    if ctx.closed_at is not None and ctx.readout.finger_closure() <= cfg.grip_closed:
        # Opened up in the air, a held object would fall from the lift height and roll or tip.
        if not command.cartesian(ctx, command.hand_target(ctx), ctx.closed_at, plan.q_grasp, cfg.lift_time,
                                 grip=1.0):
            return False
    # Open fully before backing off: half-closed fingers that pull out sweep the object away.
    for k in range(int(round(cfg.open_time * cfg.close_time / ctx.dt))):
        if not command.step(ctx, command.setpoint(ctx, command.hand_target(ctx), plan.q_grasp, grip=0.0)):
            return False
        if k >= cfg.open_min_steps and ctx.readout.finger_closure() < cfg.grip_open:
            break
    if not command.cartesian(ctx, command.hand_target(ctx), plan.pre_pose, plan.q_pre, cfg.back_off_time, grip=0.0):
        return False
    return retreat(ctx) if cfg.retreat else True


def retreat(ctx: EpisodeContext) -> bool:
    """Takes the arm back to its start posture (RRT-Connect), out of the camera's view; False
    once the episode is over (True, without moving, when no path is found)."""
    tools, cfg = ctx.tools, ctx.config
    tools.checker.set_state(ctx.readout.configuration())
    q = command.chain_q(ctx)
    back = tools.rrt.plan(q, ctx.home_q, iterations=cfg.plan_iterations) if tools.checker.is_valid(q) else None
    if back is None or not back.success:
        return True
    traj = time_parametrize(back.path, tools.vmax, dt=ctx.dt, speed_scale=cfg.transit_speed)
    return command.follow(ctx, cartesian_trajectory(tools.kin, ctx.readout.configuration(), traj, path=back.path))
