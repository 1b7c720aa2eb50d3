"""Commands to the robot: ``wbc_setpoint`` actions built from the readout, sent one per env step.

Every stage moves the robot through these functions only; each keeps the context's ``obs``,
``info``, ``done``, ``steps``, ``sim_time`` and ``last_command`` up to date.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from expert.context import EpisodeContext
from expert.planning import PlannedMotion
from reachability import MANIPULATION_CHAIN
from toro_envs.spatial import quat_wxyz


def chain_q(ctx: EpisodeContext) -> np.ndarray:
    """The manipulation chain's angles (waist + right arm), (7,) [rad]."""
    return ctx.readout.joint_positions(MANIPULATION_CHAIN.joints)


def hand_target(ctx: EpisodeContext) -> np.ndarray:
    """The right hand's pose target in force, (4, 4) world (a copy)."""
    return ctx.readout.setpoints().hands[0]


def has_relocation(ctx: EpisodeContext) -> bool:
    """Whether the env's action space has the base relocation request."""
    return "base_pose" in ctx.env.action_space.spaces


def setpoint(ctx: EpisodeContext, hand: np.ndarray, posture: np.ndarray, com: np.ndarray | None = None,
             grip: float = 0.0, gaze: np.ndarray | None = None, hand_vel: np.ndarray | None = None,
             relocate: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """A ``wbc_setpoint`` action: the hand at ``hand`` (4, 4), the chain's null-space ``posture``
    (7,) [rad], the CoM target (None: the one in force), ``grip`` in [0, 1], the gaze point (None:
    the context's), a feed-forward hand twist (6,) and, with ``relocate`` (x, y, yaw), a request to
    relocate the base there."""
    t = ctx.readout.setpoints()
    a = {"com": (t.com if com is None else com).copy(), "com_quat": quat_wxyz(t.base_rot),
         "hand_pos": hand[:3, 3].copy(), "hand_quat": quat_wxyz(hand[:3, :3]),
         "hand_vel": np.zeros(6) if hand_vel is None else hand_vel, "posture": np.asarray(posture, float),
         "grip": np.array([grip]), "gaze": ctx.gaze if gaze is None else gaze}
    if has_relocation(ctx):
        a["base_pose"] = ctx.readout.base_se2() if relocate is None else relocate
        a["relocate"] = np.array([0.0 if relocate is None else 1.0])
    return a


def step(ctx: EpisodeContext, action: dict) -> bool:
    """One env step; False once the episode is over (the env ended it or the step budget ran out)."""
    ctx.obs, _, terminated, truncated, ctx.info = ctx.env.step(action)
    ctx.last_command = action
    ctx.sim_time += ctx.dt
    if ctx.info.get("relocation") == "done" and action.get("relocate", [0])[0] > 0.5:
        ctx.sim_time += ctx.env.unwrapped.relocate_settle
    ctx.steps += 1
    budget = ctx.config.max_steps
    ctx.out_of_steps = budget is not None and ctx.steps >= budget
    ctx.done = terminated or truncated or ctx.out_of_steps
    return not ctx.done


def hold(ctx: EpisodeContext, steps: int, grip: float = 0.0) -> bool:
    """Holds the hand target and the chain posture for ``steps`` env steps; False once over."""
    hand, posture = hand_target(ctx), chain_q(ctx)
    for _ in range(steps):
        if not step(ctx, setpoint(ctx, hand, posture, grip=grip)):
            return False
    return True


def move_base(ctx: EpisodeContext, goal: np.ndarray) -> bool:
    """Asks the env to move the base to ``goal`` (x, y, yaw) holding the hand target and the chain
    posture, and waits while it walks; False once the episode is over. ``ctx.info["relocation"]``
    then says how it ended (``"done"``, ``"refused"`` with ``"relocation_refusal"``)."""
    hand, posture = hand_target(ctx), chain_q(ctx)
    if not step(ctx, setpoint(ctx, hand, posture, relocate=np.asarray(goal, float))):
        return False
    while ctx.info.get("relocation") == "walking":
        if not hold(ctx, 1):
            return False
    return True


def follow(ctx: EpisodeContext, motion: PlannedMotion, grip: float = 0.0) -> bool:
    """Streams a planned motion, one setpoint per env step (its dt is the env step)."""
    hand = motion.hand
    vel = np.zeros((len(hand), 6))
    dt = max(float(motion.t[1] - motion.t[0]), 1e-6) if len(motion.t) > 1 else 1.0
    vel[1:, :3] = np.diff(hand[:, :3, 3], axis=0) / dt
    for k in range(len(motion.t)):
        if not step(ctx, setpoint(ctx, hand[k], motion.q[k], com=motion.com[k], grip=grip, hand_vel=vel[k])):
            return False
    return True


def cartesian(ctx: EpisodeContext, start: np.ndarray, goal: np.ndarray, q_goal: np.ndarray, duration: float,
              grip: float) -> bool:
    """A straight hand motion ``start`` -> ``goal`` (4, 4) in ``duration`` [s] (smoothstep), the
    posture blending from the current chain angles to ``q_goal``; False once the episode is over."""
    steps = max(int(round(duration / ctx.dt)), 1)
    q0 = chain_q(ctx)
    r0, r1 = start[:3, :3], goal[:3, :3]
    rel = pin.log3(r0.T @ r1)
    for k in range(1, steps + 1):
        s = k / steps
        s = s * s * (3 - 2 * s)
        pose = np.eye(4)
        pose[:3, 3] = start[:3, 3] + s * (goal[:3, 3] - start[:3, 3])
        pose[:3, :3] = r0 @ pin.exp3(s * rel)
        if not step(ctx, setpoint(ctx, pose, q0 + s * (q_goal - q0), grip=grip)):
            return False
    return True
