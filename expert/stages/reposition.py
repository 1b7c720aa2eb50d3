"""REPOSITION (no reachable or no executable grasp from here): rank the table's candidate hip
frames with Algorithm 1 (:func:`expert.base_placement.rank_bases`) over all non-colliding grasps,
or by a baseline's rule, and ask the env to relocate there."""

from __future__ import annotations

import time

import numpy as np

from expert.base_placement import hip_frames, rank_bases
from expert.config import BASELINES
from expert.context import EpisodeContext
from expert.grasps import GraspSet
from expert.selection import Selection
from expert.stages import command, localize
from expert.stages.perceive import work_point
from toro_envs.locomotion import GOAL_BODY, GOAL_REFUSALS
from toro_envs.spatial import matrix_to_se2, se2_to_matrix

#: A candidate base nearer than this to the robot's base is where it stands [m].
SAME_BASE_DISTANCE = 0.05
#: ... and so is one turned less than this from it, as 1 - cos(yaw difference) [1].
SAME_BASE_TURN = 0.01
#: A walk refused where the robot stands (no footsteps from there) is asked for again after a walk
#: this far back [m].
BACK_OFF = 0.3
#: A walk into a base refused for the body's clearance at the goal is asked for again with the goal
#: this much farther back along the base's heading, in turn [m]. The free left arm creeps forward
#: over long walks (TORO/ApproachGrasp-v0 seed 23: its palm's reach ahead of the pelvis at the table
#: top's height 0.178 m at the start, 0.21-0.27 m after 3-8 walks; the trunk's 0.15 m), and the walks
#: into the bases were refused with the body 0.005-0.039 m from the top (the trunk 0.10 m).
GOAL_BACK = (0.03, 0.06)


def choose_base(ctx: EpisodeContext, grasps: GraspSet, selection: Selection,
                rule: str | None = None) -> np.ndarray | None:
    """The candidate base of the table to go to, (x, y, yaw) world, by Algorithm 1 or a baseline's
    rule (``rule``, one of :data:`~expert.config.BASELINES` but ``"no_reposition"``; None: the
    configured one); None when no base other than the current one has a reachable grasp. Of the
    bases with reachable grasps the best from which no perceived object hides the table's tag is
    chosen, else the best (:func:`seeing_the_tag`; for ``nearest_base`` too)."""
    cfg, cmap = ctx.config, ctx.parts.cmap
    rule = cfg.baseline if rule is None else rule
    if rule not in BASELINES or rule == "no_reposition":
        valid = ", ".join(b for b in BASELINES if b != "no_reposition")
        raise ValueError(f"rule={rule!r} chooses no base; valid: {valid}")
    cands = np.asarray(ctx.table["base_candidates"])
    hips = hip_frames(cands, ctx.readout.pelvis_pose()[2, 3])
    free = grasps.poses[selection.collision_free]
    if len(free) == 0 or rule == "nearest_base":
        return nearest_base(ctx, cands)
    t0 = time.perf_counter()
    if rule == "single_grasp":
        # Inverse reachability for one grasp: the best single (grasp, base) pair by the map.
        in_base = np.einsum("mij,njk->mnik", np.linalg.inv(hips), free).reshape(-1, 4, 4)
        d = (cmap.is_reachable(in_base) * cmap.capability(in_base)).reshape(len(hips), len(free)).max(axis=1)
    else:
        cube = cmap.resolution if rule == "no_cube" else uncertainty_cube(ctx)
        d = rank_bases(cmap, free, hips, cube=cube)
    ctx.log.rank_bases_s += time.perf_counter() - t0
    here = ctx.readout.base_se2()
    # the best frames that are not where the robot already stands
    order = [j for j in np.argsort(-d) if d[j] > 0 and not same_base(cands[j], here) and not refused(ctx, cands[j])]
    return seeing_the_tag(ctx, cands, order)


def seeing_the_tag(ctx: EpisodeContext, cands: np.ndarray, order: list[int]) -> np.ndarray | None:
    """Of the candidate bases ``cands[order]`` (M, 3) (best first), the best one from which no perceived
    object hides the table's tag (:func:`expert.stages.localize.tag_hidden_from`; it is looked for
    again there), else the best; None when ``order`` is empty. Every rule chooses so: a rule that
    walks to where it cannot see the tag would fail for a reason that is not the rule's."""
    if not order:
        return None
    return cands[next((j for j in order if not localize.tag_hidden_from(ctx, cands[j])), order[0])]


def uncertainty_cube(ctx: EpisodeContext) -> float:
    """Side of Algorithm 1's grasping region [m]: ``walk_cube`` where the robot walks to its base
    (the env's locomotion mode ``"walk"``, v1: the error its walks measure), else ``cube``
    (``relocate``, v0: the positioning error the env draws)."""
    mode = getattr(ctx.env.unwrapped, "locomotion", None)
    return ctx.config.walk_cube if getattr(mode, "name", None) == "walk" else ctx.config.cube


def same_base(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two bases (x, y, yaw) are the same (:data:`SAME_BASE_DISTANCE`, :data:`SAME_BASE_TURN`)."""
    return bool(np.linalg.norm(a[:2] - b[:2]) <= SAME_BASE_DISTANCE and abs(np.cos(a[2] - b[2]) - 1) <= SAME_BASE_TURN)


def refused(ctx: EpisodeContext, base: np.ndarray) -> bool:
    """Whether a walk to ``base`` was refused in this episode."""
    return any(same_base(base, r) for r in ctx.refused_bases)


def nearest_base(ctx: EpisodeContext, cands: np.ndarray) -> np.ndarray | None:
    """The candidate base (not the current one) whose work area in front of the right hand is
    nearest the perceived target: the ``nearest_base`` rule, and every rule's move when no grasp
    is usable from here (a far, single view fits the object poorly), to look again closer. Of those
    nearest first, the first from which the tag is not hidden (:func:`seeing_the_tag`), as for
    every rule."""
    if ctx.target is None:
        return None
    here = ctx.readout.base_se2()
    gaze_xy = np.array(ctx.env.unwrapped.gaze_xy)
    work = np.array([se2_to_matrix(*c)[:2, :2] @ gaze_xy + c[:2] for c in cands])
    dist = np.linalg.norm(work - ctx.target.pose[:2, 3], axis=1)
    order = [j for j in np.argsort(dist)
             if np.linalg.norm(cands[j, :2] - here[:2]) > SAME_BASE_DISTANCE and not refused(ctx, cands[j])]
    return seeing_the_tag(ctx, cands, order)


def relocate(ctx: EpisodeContext, base: np.ndarray) -> bool:
    """Asks the env to relocate the base to ``base`` (x, y, yaw), holding the hand and the chain, and
    waits while it walks (``info["relocation"] == "walking"``, v1); False once the episode is over
    (``info["relocation"]`` says whether the env moved: ``"done"``, ``"refused..."``, ``"fell"``).
    A walk refused for the body's clearance at the goal (``info["relocation_refusal_kind"]``
    ``toro_envs.locomotion.GOAL_BODY``) is asked for with the goal moved back (:data:`GOAL_BACK`; the
    base then counts as refused: not asked for again). A walk refused from where the robot stands
    (v1; the reason in ``info["relocation_refusal"]``, its kind not one of
    ``toro_envs.locomotion.GOAL_REFUSALS``) is asked for again once after a walk of :data:`BACK_OFF`
    back; one refused for its goal (inside or too near the table, for the soles or the body, the
    farther goals included) is refused from anywhere, so it ends there, refused."""
    if not _move(ctx, base):
        return False
    for back in GOAL_BACK:
        if _refusal_kind(ctx) != GOAL_BODY:
            break
        if not _move(ctx, matrix_to_se2(se2_to_matrix(*base) @ se2_to_matrix(-back, 0.0, 0.0))):
            return False
        if ctx.info.get("relocation") == "done":
            ctx.refused_bases.append(np.asarray(base, float))  # the base itself stays refused
    if (ctx.info.get("relocation") == "refused" and _refusal_kind(ctx) not in GOAL_REFUSALS
            and not ctx.env.unwrapped.positioning_error > 0):
        # A walk refused at the table (no first step clear of it): step back from the table first,
        # then ask again from there (the footstep planner routes around the table).
        back = matrix_to_se2(se2_to_matrix(*ctx.readout.base_se2()) @ se2_to_matrix(-BACK_OFF, 0.0, 0.0))
        if not _move(ctx, back):
            return False
        if ctx.info.get("relocation") == "done" and not _move(ctx, base):
            return False
    return True


def _refusal_kind(ctx: EpisodeContext) -> str:
    """What the last relocation request refused (``toro_envs.locomotion.REFUSAL_KINDS``), "" if it
    was not refused."""
    return str(ctx.info.get("relocation_refusal_kind", "")) if ctx.info.get("relocation") == "refused" else ""


def _move(ctx: EpisodeContext, base: np.ndarray) -> bool:
    """One relocation request to ``base`` (x, y, yaw), waiting while it walks; False once the
    episode is over."""
    ctx.gaze = work_point(ctx)
    if not command.move_base(ctx, base):
        return False
    if ctx.info.get("relocation") == "done" and ctx.info.get("walk_error") is not None:
        ctx.log.walk_errors.append([round(v, 5) for v in ctx.info["walk_error"]])  # for the table only
    return True
