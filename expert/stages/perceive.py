"""PERCEIVE: look at the table's work area (then around the table top if nothing is found), fit
primitives to the head camera's cloud (:func:`expert.perception.parse_scene`) with the robot's
own body filtered out; the target is the one the task names (``info["task"]``: its kind and
colour, through the scene description, from the coloured cloud), else the object nearest the
right hand's work area."""

from __future__ import annotations

import time

import numpy as np

from expert.context import EpisodeContext
from expert.perception import ParsedScene, Primitive, parse_scene
from expert.stages import command
from toro_envs.spatial import se2_to_matrix

#: Points closer than this to one of the robot's own collision spheres are the robot [m].
SELF_FILTER_MARGIN = 0.03


def work_point(ctx: EpisodeContext) -> np.ndarray:
    """The table top in front of the right hand (the env's ``gaze_xy`` in the pelvis frame, at the
    height of the localized table's top)."""
    base = se2_to_matrix(*ctx.readout.base_se2())
    point = base[:3, :3] @ np.array([*ctx.env.unwrapped.gaze_xy, 0.0]) + base[:3, 3]
    point[2] = ctx.table["height"]
    return point


def gaze_points(ctx: EpisodeContext) -> list[np.ndarray]:
    """The work area, then the table centre and six points around the table top."""
    t = ctx.table
    centre = t["frame"][:3, 3]
    pts = [work_point(ctx), centre.copy()]
    r = 0.5 * (min(t["top_size"]) if t["top_shape"] == "box" else t["top_size"][0])
    for a in np.linspace(0, 2 * np.pi, 6, endpoint=False):
        pts.append(centre + t["frame"][:3, :3] @ np.array([r * np.cos(a), r * np.sin(a), 0.0]))
    return pts


def self_mask(ctx: EpisodeContext, points: np.ndarray, margin: float = SELF_FILTER_MARGIN) -> np.ndarray:
    """(N,) True where ``points`` are not on the robot's own body (its collision geoms' bounding
    spheres from the readout, plus ``margin`` [m])."""
    keep = np.ones(len(points), dtype=bool)
    for centre, radius in zip(*ctx.readout.self_spheres(), strict=True):
        keep &= np.linalg.norm(points - centre, axis=1) > radius + margin
    return keep


def self_filter(ctx: EpisodeContext, points: np.ndarray, margin: float = SELF_FILTER_MARGIN) -> np.ndarray:
    """``points`` without those on the robot's own body (:func:`self_mask`)."""
    return points[self_mask(ctx, points, margin)]


def observe(ctx: EpisodeContext) -> tuple[np.ndarray, np.ndarray | None]:
    """The head camera's full cloud (M, 3) [m], and the RGB of its points (M, 3) when the task
    names its target (``head_pointcloud_colours`` of the env), else None."""
    u = ctx.env.unwrapped
    if ctx.task is None:
        return u.head_pointcloud(None)[0], None
    points, colours, _ = u.head_pointcloud_colours(None)
    return points, colours


def parse_view(ctx: EpisodeContext) -> ParsedScene:
    """The parsed scene of one view, the robot's body filtered out; with the task's description
    (its ``target`` section) when the task names the target."""
    points, colours = observe(ctx)
    keep = self_mask(ctx, points)
    description = None if ctx.task is None else ctx.task["description"]
    return parse_scene(points[keep], description, viewpoint=ctx.readout.camera_pose()[:3, 3],
                       colours=None if colours is None else colours[keep])


def perceive(ctx: EpisodeContext) -> tuple[Primitive | None, ParsedScene | None]:
    """Looks at each gaze point in turn until the cloud has an object (the named one when the task
    names its target): (the target, its parsed
    scene), or (None, the last parsed scene) when none has one, (None, None) once the episode is
    over. The caller makes the target the context's."""
    res = None
    for gaze in gaze_points(ctx):
        ctx.gaze = gaze
        if not command.hold(ctx, ctx.config.camera_settle + 2):
            return None, None
        t0 = time.perf_counter()
        res = parse_view(ctx)
        ctx.log.perception_s += time.perf_counter() - t0
        if ctx.task is not None:
            if res.target is not None:
                return res.target, res
            res.reason = res.reason or res.target_reason  # the episode's failure if no view has it
            continue
        if res.objects:
            work = work_point(ctx)
            return min(res.objects, key=lambda o: np.linalg.norm(o.pose[:2, 3] - work[:2])), res
    return None, res

