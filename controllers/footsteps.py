"""Footstep planner: from the current feet to a goal pelvis pose on the floor, around obstacles.

The paper's step planner (Sec. II) moves toward the goal in two stages: it approaches an
intermediate pose while reaching the goal orientation, then walks a straight line to the goal
keeping that orientation. Here:

- The intermediate pose lies ``approach`` behind the goal along its heading (closer when the walk
  starts closer). Stage 1 faces its direction of travel while the intermediate pose is farther
  than ``omni_distance`` and than the distance needed to turn to the goal orientation, then turns
  toward the goal orientation while it keeps moving (side or back steps). It is planned twice more,
  heading for a point behind the intermediate pose (half its distance, so that the walk curves in
  behind it) and turning to the goal orientation at once (side or back steps all the way), and
  the plan with the fewest steps is kept. A goal without translation is a turn in place.
- Where these straight stages would put a sole or a swing too close to an obstacle, OMPL plans a
  path for the pelvis point to the intermediate pose (the shortest of a few RRT-Connect paths, each
  shortcut and smoothed by OMPL's simplifier, on the plane, keeping a disc of radius
  ``body_radius`` clear: the feet turn about the pelvis, so position alone decides), and the steps
  follow it facing along it (aiming a look-ahead further on) before stage 2. The path is
  repeatable: OMPL is seeded from the path's inputs and each run has an iteration budget
  (:mod:`controllers.ompl_seeding`), so the same feet, goal and obstacles give the same footsteps.
- Each step moves a *walking frame* (a virtual pelvis) toward its target within the step limits and
  puts the swing foot at its nominal place beside that frame; steps alternate feet and the walk
  ends with a closing step that sets both feet side by side about the goal.

Every landing sole and every swing footprint is checked against the obstacles (``clearance``), and
every landing against the stance sole (the step limits and the sole-to-sole gap, whatever the
yaw). Refusals (goal in an obstacle, too many steps, no path) come back as a :class:`FootstepPlan`
with ``ok`` False, a ``reason`` for people and a ``refusal_kind`` for programs (:data:`REFUSAL_KINDS`);
malformed input raises ``ValueError``.

The defaults are estimates for TORO, not measured limits (TORO_SPEC.md, Walking).
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from controllers.footprints import (
    SOLE_SIZE,
    ConvexSet,
    clearance,
    convex_polygon,
    point_polygon_distance,
    polygon_distance,
    rectangle_corners,
    wrap_angle,
)
from controllers.ompl_seeding import IterationBudget, input_seed, seed_plan
from controllers.swing import SIDES, SWING_FOOTPRINT_SAMPLES, swing_footprint, swing_path_se2

_TOL = 1e-9
"""Slack on the exact step-limit comparisons (floating point) [m or rad]."""

#: A plan's ``refusal_kind`` (:class:`FootstepPlan`): the goal's pelvis point is inside an obstacle;
GOAL_INSIDE = "goal_inside_obstacle"
#: a sole of the goal stance is nearer than ``clearance`` to an obstacle;
GOAL_SOLE = "goal_sole_clearance"
#: a body (:class:`BodyClearance`) at the goal is nearer than its clearance to its obstacles;
GOAL_BODY = "goal_body_clearance"
#: no footsteps from this start (straight stages and OMPL blocked, no path, more than ``max_steps``).
NO_PATH = "no_path"
#: The refusals of the goal itself: they do not depend on the start (asking again from elsewhere is
#: refused the same way; a body's outline is the robot's as it stands, carried with the walking frame).
GOAL_REFUSALS = (GOAL_INSIDE, GOAL_SOLE, GOAL_BODY)
#: Every ``refusal_kind`` of a plan ("" when it is ``ok``).
REFUSAL_KINDS = (*GOAL_REFUSALS, NO_PATH)

_PATH_RESOLUTION = 0.02
"""Spacing of the OMPL path's validity checks along a motion [m] (the disc keeps a margin anyway)."""

_CURVE = 0.5
"""Stage 1's curving variant heads this fraction of its distance behind the intermediate pose."""

_PATH_ATTEMPTS = 3
"""RRT-Connect runs (each simplified) of which the shortest path is kept (RRT-Connect is random)."""

PATH_ITERATIONS = 2000
"""RRT-Connect's budget per run of the OMPL path [iterations] (``FootstepPlanner(path_iterations=...)``):
a budget of work, not of time, so that a walk plan does not depend on the machine's load. The paths
around the GraspReposition tables and the tests' boxes took 1-44 iterations, 0.1-1 ms each on the
2-core machine (the former 1 s wall-clock budget was about 1000-5000 of them)."""

BODY_SWEEP_SAMPLES = 3
"""Walking-frame poses checked between a step's start and end for :class:`BodyClearance`."""

_RETREAT_STEPS = 8
"""Most steps of the retreat that backs a walk's body away from an obstacle before it turns."""

_BODY_PATH_MARGIN = 0.05
"""Added to the bodies' turning disc (radius plus clearance) on the OMPL path, at the retreat's end and
at an intermediate pose moved back for the bodies [m]: the steps cut the path's curves."""

_APPROACH_EXTRA = 0.6
_APPROACH_STEP = 0.1
"""How much farther than ``approach`` behind the goal the intermediate pose may lie, and in what steps [m]."""

_APPROACH_SHARES = (1.0, 0.5, 0.0)
"""Shares of the approach distance tried for the intermediate pose until it is clear."""

_SHRINK = 0.8
_SHRINK_TRIES = 12
"""A step that breaks a limit is shortened by this factor up to this many times."""


@dataclass(frozen=True)
class StepLimits:
    """Limits of one step: the landing sole relative to the stance sole, in the stance sole's frame.

    The defaults are estimates for TORO (step length at most 0.2 m, TORO_SPEC.md Walking).

    Attributes:
        forward: largest step ahead of the stance foot (landing sole x) [m].
        backward: largest step behind the stance foot [m].
        lateral: largest outward step beyond the nominal separation (landing sole |y|) [m].
        inward: how much closer than the nominal separation the landing sole may come (the feet of a
            turn in place come 7 mm closer at 0.35 rad) [m].
        yaw: largest relative yaw of the landing sole to the stance sole [rad] of a step that moves
            the walking frame (see :meth:`max_yaw`).
        turn_yaw: largest relative yaw of a step that turns in place (the walking frame moves at most
            ``turn_reach``) [rad]: a turn by an angle ``a`` in place takes ``ceil(|a| / turn_yaw) + 1``
            steps (the last one closes the feet), 7 for 180 deg at 0.53 rad. The planner turns this
            far only where the body's turning disc is clear of obstacles; next to a table a wide
            first turn leaves the other foot no place to land (it keeps ``yaw`` there).
        turn_reach: largest move of the walking frame (the mid-point between the soles, see
            :meth:`max_yaw`) of a step that counts as turning in place [m].
        separation: nominal distance between the sole centres, feet side by side [m].
        min_gap: smallest distance between the two sole rectangles, whatever their yaw [m].
        max_steps: most steps of one plan.
        sole_size: length and width of the sole rectangle [m].
    """

    forward: float = 0.20
    backward: float = 0.10
    lateral: float = 0.10
    inward: float = 0.02
    yaw: float = 0.35
    turn_yaw: float = 0.53
    turn_reach: float = 0.03
    separation: float = 0.226
    min_gap: float = 0.03
    max_steps: int = 40
    sole_size: tuple[float, float] = SOLE_SIZE

    def __post_init__(self) -> None:
        for name in ("forward", "backward", "lateral", "inward", "yaw", "turn_yaw", "turn_reach", "separation",
                     "min_gap"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"StepLimits.{name} must be finite and >= 0, got {value!r}")
        if self.forward <= 0.0 or self.yaw <= 0.0:
            raise ValueError("StepLimits.forward and StepLimits.yaw must be positive to make progress")
        if self.yaw >= math.pi / 2:
            raise ValueError(f"StepLimits.yaw must be below pi/2 rad, got {self.yaw!r}")
        if not self.yaw <= self.turn_yaw < math.pi / 2:
            raise ValueError(f"StepLimits.turn_yaw must lie in [yaw, pi/2) rad, got {self.turn_yaw!r} "
                             f"(yaw {self.yaw!r})")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise ValueError(f"StepLimits.max_steps must be an int >= 1, got {self.max_steps!r}")
        if len(self.sole_size) != 2 or min(self.sole_size) <= 0.0:
            raise ValueError(f"StepLimits.sole_size must be (length, width) > 0 [m], got {self.sole_size!r}")
        if self.separation - self.inward <= self.sole_size[1] + self.min_gap:
            raise ValueError("StepLimits.separation - inward must exceed the sole width plus min_gap "
                             "(the feet would touch side by side)")

    def max_yaw(self, frame_move: float) -> float:
        """Largest relative yaw [rad] of a step whose walking frame moves ``frame_move`` [m]: ``turn_yaw``
        for a turn in place (at most ``turn_reach``), else ``yaw``.

        The walking frame of a step is the stance sole's nominal partner place before it and the
        landing sole's after it (:func:`step_frame_move`)."""
        return self.turn_yaw if frame_move <= self.turn_reach + _TOL else self.yaw


def step_frame_move(stance: np.ndarray, landing: np.ndarray, side: str, separation: float) -> float:
    """How far [m] a step of foot ``side`` from beside ``stance`` to ``landing`` (both (3,) sole poses)
    moves the walking frame: from ``separation / 2`` beside the stance sole (toward the swing side)
    to ``separation / 2`` beside the landing sole (toward the stance side)."""
    half = np.array([0.0, _side_sign(side) * 0.5 * separation, 0.0])
    before = _compose(stance, half)
    after = _compose(landing, -half)
    return math.hypot(after[0] - before[0], after[1] - before[1])


@dataclass(frozen=True)
class Footstep:
    """One step: which foot swings and where its sole lands.

    Attributes:
        side: ``"left"`` or ``"right"``.
        pose: landing pose of the sole centre, (3,) = (x, y, yaw) [m, m, rad].
    """

    side: str
    pose: np.ndarray

    @property
    def foot(self) -> int:
        """Index of the foot in :data:`controllers.swing.SIDES` order (0 left, 1 right)."""
        return SIDES.index(self.side)


@dataclass(frozen=True)
class FootstepPlan:
    """The answer of :meth:`FootstepPlanner.plan`.

    Attributes:
        ok: whether the steps reach the goal within all limits and clear of all obstacles.
        reason: why not (empty when ``ok``).
        steps: the footsteps in order, alternating feet; empty when refused.
        start: the feet before the first step, (2, 3) in ``SIDES`` order (left, right).
        goal: the goal pelvis pose, (3,) [m, m, rad].
        path: floor points the walking frame was steered through, (K, 2) [m] (start, any OMPL
            waypoints, intermediate pose, goal).
        planner: ``"stages"`` (the paper's straight stages) or ``"ompl"`` (around obstacles).
        plan_s: wall time spent planning [s].
        refusal_kind: what was refused, one of :data:`REFUSAL_KINDS` (empty when ``ok``): for programs,
            ``reason`` is for people.
    """

    ok: bool
    reason: str
    steps: tuple[Footstep, ...]
    start: np.ndarray
    goal: np.ndarray
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    planner: str = "stages"
    plan_s: float = 0.0
    refusal_kind: str = ""

    def feet(self) -> np.ndarray:
        """Poses of both feet after each step, (len(steps) + 1, 2, 3); row 0 is ``start``."""
        out = np.empty((len(self.steps) + 1, 2, 3))
        out[0] = self.start
        for k, step in enumerate(self.steps):
            out[k + 1] = out[k]
            out[k + 1, step.foot] = step.pose
        return out


class BodyClearance:
    """The robot's body above the soles as the planner keeps it clear of obstacles at one height band.

    While walking, the upper body keeps its hand and posture targets in the walking frame, so the
    planar outline of the robot's parts at an obstacle's height moves rigidly with that frame. The
    planner places ``outline`` at every walking-frame pose along the walk (each step's start, end
    and ``BODY_SWEEP_SAMPLES`` poses between) and keeps it ``clearance`` from ``obstacles``. A walk
    that starts closer (a robot standing at a table with its hands near the top) may only move
    away until it is clear: no step brings the outline closer while it is inside the clearance.

    Args:
        outline: convex polygon (V, 2) [m] in the walking frame (the frame midway between the soles,
            x along their mean heading), e.g. the hull of the robot's geoms at a table top's height.
        obstacles: convex polygons (N_i, 2) [m] in world that the outline keeps clear of.
        clearance: smallest distance of the outline to the obstacles [m].
        name: what the outline is, for refusal reasons (e.g. ``"the body at the table top"``).
    """

    def __init__(self, outline: np.ndarray, obstacles: Sequence[np.ndarray], clearance: float,
                 name: str = "the body") -> None:
        if not (math.isfinite(clearance) and clearance >= 0.0):
            raise ValueError(f"BodyClearance clearance must be finite and >= 0 [m], got {clearance!r}")
        self.outline = convex_polygon(outline, f"{name} outline")
        self.obstacles = ConvexSet([convex_polygon(o, f"{name} obstacle {i}") for i, o in enumerate(obstacles)])
        self.clearance = float(clearance)
        self.name = name
        #: Largest distance of the outline from the walking frame's origin [m] (its turning radius).
        self.radius = float(np.linalg.norm(self.outline, axis=1).max())

    def gap(self, frame: np.ndarray) -> float:
        """Distance [m] of the outline placed at the walking frame ``frame`` (x, y, yaw) to the obstacles:
        exact below ``clearance``, above it possibly a lower bound (the frame's distance less
        :attr:`radius`)."""
        bound = self.obstacles.point_distance(frame[:2]) - self.radius
        if bound >= self.clearance:
            return bound
        c, s = math.cos(frame[2]), math.sin(frame[2])
        return self.obstacles.polygon_distance(self.outline @ np.array([[c, s], [-s, c]]) + frame[:2])

    def sweep_gap(self, start: np.ndarray, end: np.ndarray) -> float:
        """Smallest :meth:`gap` [m] along the walking frame's move from ``start`` to ``end`` (both (3,));
        a lower bound where the whole move stays beyond ``clearance``."""
        move = math.hypot(end[0] - start[0], end[1] - start[1])
        bound = self.obstacles.point_distance(start[:2]) - self.radius - move
        if bound >= self.clearance:
            return bound
        turn = float(wrap_angle(end[2] - start[2]))
        return min(self.gap(np.array([start[0] + u * (end[0] - start[0]), start[1] + u * (end[1] - start[1]),
                                      start[2] + u * turn]))
                   for u in np.linspace(0.0, 1.0, BODY_SWEEP_SAMPLES + 2)[1:])


def _compose(frame: np.ndarray, local: np.ndarray) -> np.ndarray:
    """The planar pose ``frame`` (+) ``local`` (3,)."""
    c, s = math.cos(frame[2]), math.sin(frame[2])
    return np.array([frame[0] + c * local[0] - s * local[1], frame[1] + s * local[0] + c * local[1],
                     float(wrap_angle(frame[2] + local[2]))])


def _relative(frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``pose`` expressed in ``frame``, (3,)."""
    c, s = math.cos(frame[2]), math.sin(frame[2])
    dx, dy = pose[0] - frame[0], pose[1] - frame[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(pose[2] - frame[2]))])


def _side_sign(side: str) -> float:
    """+1 for the left foot (it sits at +y of the walking frame), -1 for the right."""
    return 1.0 if side == "left" else -1.0


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


class FootstepPlanner:
    """Plans footsteps to a goal pelvis pose (module docstring) under :class:`StepLimits`.

    Args:
        limits: the step limits.
        clearance: smallest distance of any landing sole or swing footprint to an obstacle [m].
        approach: length of the straight stage 2 in front of the goal [m].
        omni_distance: below this distance to its target, stage 1 keeps the goal orientation and
            steps sideways or back instead of turning to face its way [m].
        body_radius: radius of the disc about the pelvis point that the OMPL path keeps clear of
            obstacles (the feet and their swings about the walking frame) [m].
        path_iterations: budget of each RRT-Connect run of the OMPL path [iterations]
            (:data:`PATH_ITERATIONS`). With the OMPL seed taken from the path's inputs
            (:mod:`controllers.ompl_seeding`), the same inputs give the same footsteps in any
            process, after any other plans and under any load.
    """

    def __init__(self, limits: StepLimits | None = None, clearance: float = 0.03, approach: float = 0.30,
                 omni_distance: float = 0.50, body_radius: float = 0.32,
                 path_iterations: int = PATH_ITERATIONS) -> None:
        self.limits = limits if limits is not None else StepLimits()
        for name, value in (("clearance", clearance), ("approach", approach), ("omni_distance", omni_distance),
                            ("body_radius", body_radius)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"FootstepPlanner {name} must be finite and >= 0, got {value!r}")
        if not (isinstance(path_iterations, int) and path_iterations >= 1):
            raise ValueError(f"FootstepPlanner path_iterations must be an integer >= 1, got {path_iterations!r}")
        self.clearance = float(clearance)
        self.approach = float(approach)
        self.omni_distance = float(omni_distance)
        self.body_radius = float(body_radius)
        self.path_iterations = path_iterations

    # ------------------------------------------------------------------ public
    def plan(self, left: np.ndarray, right: np.ndarray, goal: np.ndarray,
             obstacles: Sequence[np.ndarray] = (), bodies: Sequence[BodyClearance] = ()) -> FootstepPlan:
        """Footsteps from the current soles to both feet side by side about the goal pelvis pose.

        Args:
            left, right: current planar sole poses (x, y, yaw), (3,) [m, m, rad].
            goal: goal pelvis pose (x, y, yaw) on the floor, (3,); the feet end at
                ``goal (+) (0, +-separation / 2, 0)``.
            obstacles: convex obstacle footprints, each (N_i, 2) [m] (any vertex order; the margin
                of the caller's own choice already added, ``clearance`` comes on top).
            bodies: the robot's body above the soles (:class:`BodyClearance`), each kept clear of
                its own obstacles at every walking-frame pose; the goal is refused if it is not.

        Returns:
            A :class:`FootstepPlan`; ``ok`` False with a ``reason`` when the goal is inside or too
            close to an obstacle, when it needs more than ``limits.max_steps`` steps, or when no
            path around the obstacles was found.

        Raises:
            ValueError: a pose that is not finite (3,), or an obstacle that is not a polygon.
        """
        t0 = time.perf_counter()
        start = np.stack([_planar_pose(left, "left"), _planar_pose(right, "right")])
        goal = _planar_pose(goal, "goal")
        obstacles = ConvexSet([convex_polygon(o, f"obstacle {i}") for i, o in enumerate(obstacles)])
        plan = self._plan(start, goal, obstacles, tuple(bodies))
        return FootstepPlan(plan.ok, plan.reason, plan.steps, start, goal, plan.path, plan.planner,
                            time.perf_counter() - t0, refusal_kind=plan.kind)

    def goal_feet(self, goal: np.ndarray) -> np.ndarray:
        """Sole poses (2, 3) of both feet side by side about a pelvis pose (3,), ``SIDES`` order."""
        half = 0.5 * self.limits.separation
        return np.stack([_compose(goal, np.array([0.0, half, 0.0])), _compose(goal, np.array([0.0, -half, 0.0]))])

    def step_violation(self, stance: np.ndarray, landing: np.ndarray, side: str) -> str:
        """Which step limit a landing of foot ``side`` relative to the stance sole breaks ("" if none)."""
        lim = self.limits
        rel = _relative(stance, landing)
        lateral = _side_sign(side) * rel[1]
        if rel[0] > lim.forward + _TOL or rel[0] < -lim.backward - _TOL:
            return f"step length {rel[0]:.3f} m outside [-{lim.backward}, {lim.forward}]"
        if lateral > lim.separation + lim.lateral + _TOL or lateral < lim.separation - lim.inward - _TOL:
            return (f"lateral distance {lateral:.3f} m outside [{lim.separation - lim.inward:.3f}, "
                    f"{lim.separation + lim.lateral:.3f}] (crossing or too wide)")
        yaw = lim.max_yaw(step_frame_move(stance, landing, side, lim.separation))
        if abs(rel[2]) > yaw + _TOL:
            return f"relative yaw {rel[2]:.3f} rad beyond {yaw}"
        gap = polygon_distance(rectangle_corners(stance, lim.sole_size), rectangle_corners(landing, lim.sole_size))
        if gap < lim.min_gap - _TOL:
            return f"soles {gap:.3f} m apart, below min_gap {lim.min_gap}"
        return ""

    def swing_violation(self, stance: np.ndarray, swing_start: np.ndarray, landing: np.ndarray) -> str:
        """Whether the swinging sole passes the stance sole closer than ``min_gap / 2`` ("" if not).

        Checked on the sole poses sampled along the swing's floor path (its height is ignored).
        """
        lim = self.limits
        stance_sole = ConvexSet([rectangle_corners(stance, lim.sole_size)])
        for pose in swing_path_se2(swing_start, landing, np.linspace(0.0, 1.0, SWING_FOOTPRINT_SAMPLES)):
            gap = stance_sole.polygon_distance(rectangle_corners(pose, lim.sole_size))
            if gap < 0.5 * lim.min_gap - _TOL:
                return f"the swing passes {gap:.3f} m from the stance sole, below min_gap / 2"
        return ""

    def obstacle_violation(self, swing_start: np.ndarray, landing: np.ndarray,
                           obstacles: ConvexSet, start_clearance: float = math.inf) -> str:
        """Which obstacle a landing sole or its swing footprint comes too close to ("" if none).

        A swing that leaves a sole already closer than ``clearance`` (``start_clearance``) needs only
        that much, so that a robot standing at a table can step away from it.
        """
        size = self.limits.sole_size
        landing_gap = clearance(rectangle_corners(landing, size), obstacles)
        if landing_gap < self.clearance:
            return f"landing sole at ({landing[0]:.2f}, {landing[1]:.2f}) {landing_gap:.3f} m from an obstacle"
        swing_gap = clearance(swing_footprint(swing_start, landing, size), obstacles)
        if swing_gap < min(self.clearance, start_clearance) - _TOL:
            return f"swing to ({landing[0]:.2f}, {landing[1]:.2f}) passes {swing_gap:.3f} m from an obstacle"
        return ""

    # ------------------------------------------------------------------ stages
    def _plan(self, start: np.ndarray, goal: np.ndarray, obstacles: ConvexSet,
              bodies: tuple[BodyClearance, ...]) -> _Draft:
        kind, refusal = self._goal_refusal(goal, obstacles, bodies)
        if refusal:
            return _Draft.refused(refusal, kind=kind)
        intermediate = self._intermediate(start, goal, obstacles, bodies)
        variants = ((self.omni_distance, 0.0), (self.omni_distance, _CURVE), (math.inf, 0.0))
        first = last = None
        # straight stages, then an OMPL path; then both again after a retreat of the body from the
        # obstacles (a body that starts near one cannot turn there)
        for retreat in (False, True) if bodies else (False,):
            drafts = [self._steps_through(start, intermediate, goal, obstacles, bodies, omni, curve, retreat=retreat)
                      for omni, curve in variants]
            done = [d for d in drafts if d.ok]
            if done:
                return min(done, key=lambda d: len(d.steps))  # the first on a tie
            first = first or drafts[0]
            if drafts[0].blocked_by != "obstacle":
                break
            last = self._steps_through(start, intermediate, goal, obstacles, bodies, self.omni_distance,
                                       retreat=retreat, ompl=True)
            if last.ok:
                return last
        if last is None:
            return first
        return _Draft.refused(f"straight stages blocked ({first.reason}); {last.reason}", planner="ompl")

    def _goal_refusal(self, goal: np.ndarray, obstacles: ConvexSet,
                      bodies: tuple[BodyClearance, ...] = ()) -> tuple[str, str]:
        """Why the goal cannot be a stance: (kind, one of :data:`GOAL_REFUSALS`; reason), ("", "") if it can."""
        for i, obs in enumerate(obstacles.polygons):
            if point_polygon_distance(goal[:2], obs) == 0.0:
                return GOAL_INSIDE, f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is inside obstacle {i}"
        for side, sole in zip(SIDES, self.goal_feet(goal), strict=True):
            gap = clearance(rectangle_corners(sole, self.limits.sole_size), obstacles)
            if gap < self.clearance:
                return GOAL_SOLE, (f"goal {side} sole is {gap:.3f} m from an obstacle, below the clearance "
                                   f"{self.clearance} m; move the goal away from it")
        for body in bodies:
            gap = body.gap(goal)
            if gap < body.clearance:
                return GOAL_BODY, (f"at the goal {body.name} is {gap:.3f} m from an obstacle, below its clearance "
                                   f"{body.clearance} m; move the goal away from it (or the hands closer to the body)")
        return "", ""

    def _intermediate(self, start: np.ndarray, goal: np.ndarray, obstacles: ConvexSet,
                      bodies: tuple[BodyClearance, ...] = ()) -> np.ndarray:
        """Stage 1's target: ``approach`` behind the goal, or level with the start if that is closer.

        A walk that turns by more than one step's yaw to a goal where a body could not turn in place
        (:func:`_turn_clear`) has it ``approach`` or farther behind the goal (in ``_APPROACH_STEP``
        up to ``_APPROACH_EXTRA`` more) where the bodies can turn, whatever the start, so that they
        turn to the goal orientation there and walk straight in; else it lies closer to the goal (half,
        then none of ``approach``) where the feet or a body would not be clear (a goal that faces
        away from an obstacle has it behind).
        """
        turn = abs(float(wrap_angle(goal[2] - mid_pose(start)[2])))
        if bodies and turn > self.limits.yaw and not _turn_clear(goal, bodies):
            for extra in np.arange(0.0, _APPROACH_EXTRA + 1e-9, _APPROACH_STEP):
                pose = _compose(goal, np.array([-(self.approach + extra), 0.0, 0.0]))
                if _turn_clear(pose, bodies):
                    return pose
        behind = min(self.approach, max(-_relative(goal, mid_pose(start))[0], 0.0))
        for share in _APPROACH_SHARES:
            pose = _compose(goal, np.array([-share * behind, 0.0, 0.0]))
            if not self._goal_refusal(pose, obstacles, bodies)[1]:
                break
        return pose

    def _steps_through(self, start: np.ndarray, intermediate: np.ndarray, goal: np.ndarray, obstacles: ConvexSet,
                       bodies: tuple[BodyClearance, ...], omni_distance: float, curve: float = 0.0,
                       retreat: bool = False, ompl: bool = False) -> _Draft:
        """Steps (after a retreat of the body from obstacles, if ``retreat``) along an OMPL path to the
        intermediate pose (if ``ompl``), to the intermediate pose (stage 1), straight to the goal
        (stage 2), and the closing step."""
        planner = "ompl" if ompl else "stages"
        route = None
        if ompl and not retreat:
            route, reason = self._ompl_path(start.mean(axis=0)[:2], intermediate[:2], obstacles, bodies)
            if reason:
                return _Draft.refused(reason, planner)
        walk = _Walk(self, start, obstacles, bodies, first_target=intermediate[:2] if route is None else route[1],
                     first_yaw=goal[2], omni_distance=omni_distance, curve=curve)
        path = [start.mean(axis=0)[:2]]
        if retreat:
            reason = walk.retreat()
            path.append(walk.frame[:2].copy())
            if reason:
                return walk.draft(reason, path, planner)
            if ompl:
                route, reason = self._ompl_path(walk.frame[:2].copy(), intermediate[:2], obstacles, bodies)
                if reason:
                    return walk.draft(reason, path, planner)
        if route is not None:
            path.extend(route[1:-1])
            reason = walk.follow(route)
            if reason:
                return walk.draft(reason, path, planner)
        reason = walk.to(intermediate[:2], goal[2], line=goal)
        path.append(intermediate[:2])
        if reason:
            return walk.draft(reason, path, planner)
        reason = walk.to(goal[:2], goal[2], keep_yaw=True)  # stage 2: straight, keeping the orientation
        path.append(goal[:2])
        return walk.draft(reason or walk.close(goal), path, planner)

    # ------------------------------------------------------------------ OMPL
    def _ompl_path(self, start_xy: np.ndarray, goal_xy: np.ndarray, obstacles: ConvexSet,
                   bodies: tuple[BodyClearance, ...] = ()) -> tuple[np.ndarray, str]:
        """A polyline (K, 2) for the pelvis point from start to goal keeping discs clear; (path, reason).

        The soles' disc of ``body_radius`` keeps clear of ``obstacles``, and a disc of the bodies'
        largest turning radius plus clearance plus ``_BODY_PATH_MARGIN`` keeps clear of all the
        bodies' obstacles (the steps turn to face along the path); within a radius of the start and
        the goal a disc shrinks to what they leave.
        """
        sets = [(obstacles, self.body_radius)]
        if bodies:  # one disc for all bodies: their turning radius plus clearance from all their obstacles
            sets.append((ConvexSet([p for b in bodies for p in b.obstacles.polygons]),
                         max(b.radius + b.clearance for b in bodies) + _BODY_PATH_MARGIN))
        checks = []
        for obs, radius in sets:
            if not len(obs):
                continue
            # the walk may start (and stage 2 begins) nearer to an obstacle than the radius: within the
            # radius of those ends the disc shrinks to what they leave
            near = min(radius, *(0.999 * obs.point_distance(point) for point in (start_xy, goal_xy)))
            if near <= 0.0:
                return np.zeros((0, 2)), "the walk starts or its intermediate pose lies inside an obstacle"
            checks.append(_DiscChecker(obs, radius, near, (start_xy, goal_xy)))
        if not checks:
            return np.array([start_xy, goal_xy]), ""
        checker = _AllChecker(checks)
        pts = np.concatenate([np.stack([start_xy, goal_xy]), *obstacles.polygons,
                              *(p for b in bodies for p in b.obstacles.polygons)])
        margin = 2.0 * max([self.body_radius] + [b.radius + b.clearance for b in bodies]) + 1.0
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        for i in range(2):
            bounds.setLow(i, float(pts[:, i].min() - margin))
            bounds.setHigh(i, float(pts[:, i].max() + margin))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        checker_ref = weakref.ref(checker)  # no reference cycle through OMPL's C++ objects
        si.setStateValidityChecker(lambda state: checker_ref().valid(state[0], state[1]))
        si.setStateValidityCheckingResolution(min(1.0, _PATH_RESOLUTION / space.getMaximumExtent()))
        si.setup()
        ou.setLogLevel(ou.LogLevel.LOG_WARN)  # RRT-Connect's per-solve info lines are noise here
        # repeatable: the random numbers of the runs below (planners, samplers, simplifiers, made in
        # this order) come from the path's inputs, and each run ends after an iteration budget
        seed_plan(input_seed(start_xy, goal_xy, *(c.radius for c in checks), *(c.near for c in checks),
                             *(p for obs, _ in sets for p in obs.polygons)))
        best, status = None, "no attempt"
        for _ in range(_PATH_ATTEMPTS):
            pdef = ob.ProblemDefinition(si)
            pdef.setStartAndGoalStates(_ompl_state(space, start_xy), _ompl_state(space, goal_xy))
            planner = og.RRTConnect(si)
            planner.setProblemDefinition(pdef)
            planner.setup()
            status = planner.solve(IterationBudget(self.path_iterations).condition).asString()
            if not pdef.hasExactSolution():
                break  # a run that used the whole budget: the others would too (and cost as much)
            path = pdef.getSolutionPath()
            og.PathSimplifier(si).simplifyMax(path)  # shortcuts, vertex reduction, B-spline smoothing
            points = np.array([[path.getState(j)[0], path.getState(j)[1]] for j in range(path.getStateCount())])
            if best is None or _length(points) < _length(best):
                best = points
        if best is None:
            return np.zeros((0, 2)), f"OMPL found no path around the obstacles ({status})"
        return _drop_collinear(best), ""


# ====================================================================== stepping
@dataclass
class _Draft:
    """Steps made so far and why they stopped."""

    ok: bool
    reason: str
    steps: tuple[Footstep, ...]
    path: np.ndarray
    planner: str = "stages"
    blocked_by: str = ""
    kind: str = ""  # FootstepPlan.refusal_kind

    @classmethod
    def refused(cls, reason: str, planner: str = "stages", kind: str = NO_PATH) -> _Draft:
        return cls(False, reason, (), np.zeros((0, 2)), planner, kind=kind)


class _Walk:
    """The stepping state: both soles, the walking frame, whose turn it is, and the steps so far."""

    def __init__(self, planner: FootstepPlanner, start: np.ndarray, obstacles: ConvexSet,
                 bodies: tuple[BodyClearance, ...], first_target: np.ndarray, first_yaw: float,
                 omni_distance: float, curve: float) -> None:
        self.p = planner
        self.bodies = bodies
        self.omni_distance = omni_distance
        self.curve = curve
        self.lim = planner.limits
        self.obstacles = obstacles
        self.feet = {side: start[i].copy() for i, side in enumerate(SIDES)}
        self.start_clearance = {side: clearance(rectangle_corners(self.feet[side], self.lim.sole_size), obstacles)
                                for side in SIDES}
        self.steps: list[Footstep] = []
        self.blocked_by = ""
        self.side = self._first_side(mid_pose(start), first_target, first_yaw)
        # the walking frame puts the stance (non-swinging) sole at its nominal place
        half = _side_sign(self.side) * 0.5 * self.lim.separation
        self.frame = _compose(self.feet[_other(self.side)], np.array([0.0, half, 0.0]))
        self.body_gaps = [b.gap(self.frame) for b in bodies]

    def _first_side(self, mid: np.ndarray, target: np.ndarray, yaw: float) -> str:
        """The foot on the side of the first turn, else of the first lateral motion; else the right."""
        turn = float(wrap_angle(yaw - mid[2]))
        local = _relative(mid, np.array([target[0], target[1], yaw]))
        if abs(turn) > 0.5 * self.lim.yaw and np.hypot(local[0], local[1]) < self.omni_distance:
            return "left" if turn > 0 else "right"
        if abs(local[1]) > 0.02:
            return "left" if local[1] > 0 else "right"
        if abs(turn) > 0.05:
            return "left" if turn > 0 else "right"
        return "right"

    def draft(self, reason: str, path: list[np.ndarray], planner: str = "stages") -> _Draft:
        return _Draft(not reason, reason, tuple(self.steps) if not reason else (), np.array(path), planner,
                      blocked_by=self.blocked_by, kind=NO_PATH if reason else "")

    def body_violation(self, frame: np.ndarray, stance: np.ndarray, landing: np.ndarray) -> str:
        """Which body the walking frame's move to ``frame`` brings too close to its obstacles ("" if none):
        below its clearance, or closer than it already was when it started inside it. Checked along
        the frame's move and at the pose midway between the soles after the step (``stance``,
        ``landing``; where the pelvis stands in the double support that follows)."""
        between = mid_pose(np.array([stance, landing]))
        for body, now in zip(self.bodies, self.body_gaps, strict=True):
            gap = min(body.sweep_gap(self.frame, frame), body.gap(between))
            if gap < min(body.clearance, now) - _TOL:
                return f"{body.name} would pass {gap:.3f} m from an obstacle (clearance {body.clearance} m)"
        return ""

    def retreat(self) -> str:
        """Back straight away from the bodies' obstacles (no turn) until each body could turn in place
        clear of them (its turning radius plus clearance plus ``_BODY_PATH_MARGIN`` from the
        obstacles); "" or why not."""
        for _ in range(_RETREAT_STEPS):
            away = self._away_direction()
            if away is None:
                return ""
            local = _relative(self.frame, np.array([*(self.frame[:2] + away), 0.0]))[:2]
            move, _ = self._frame_step(self.frame[:2] + away * (self.lim.forward + self.lim.backward), 0.0)
            if not np.any(np.abs(move[:2]) > 1e-9) or local @ move[:2] <= 0.0:
                return "the retreat from an obstacle makes no progress"
            reason, _ = self._place(move)
            if reason:
                return f"retreat: {reason}"
        return ""

    def _away_direction(self) -> np.ndarray | None:
        """Unit direction (2,) from the nearest too-near body obstacle's centroid to the frame, or None
        when every body has its turning radius plus clearance free around the frame."""
        for body in self.bodies:
            if _turn_clear(self.frame, (body,)):
                continue
            polygons = body.obstacles.polygons
            nearest = polygons[int(np.argmin([point_polygon_distance(self.frame[:2], p) for p in polygons]))]
            d = self.frame[:2] - nearest.mean(axis=0)
            return d / max(float(np.hypot(*d)), 1e-9)
        return None

    def _carrot(self, target: np.ndarray, final_yaw: float | None, keep_yaw: bool) -> np.ndarray:
        """Where stage 1 heads: far from its target, a point ``curve`` x the distance behind it along the
        goal heading, so that walking forward toward it curves in behind the target; else the target."""
        dist = float(np.hypot(*(target - self.frame[:2])))
        if final_yaw is None or keep_yaw or self.curve <= 0.0 or dist <= self.omni_distance:
            return target
        return target - self.curve * dist * np.array([math.cos(final_yaw), math.sin(final_yaw)])

    def _yaw_target(self, target: np.ndarray, final_yaw: float | None, keep_yaw: bool) -> float:
        """Heading the frame turns toward on this step [rad]."""
        d = target - self.frame[:2]
        dist = float(np.hypot(d[0], d[1]))
        if keep_yaw and final_yaw is not None:
            return final_yaw
        travel = math.atan2(d[1], d[0]) if dist > 1e-6 else self.frame[2]
        if final_yaw is None:
            return travel
        turn_steps = abs(float(wrap_angle(final_yaw - travel))) / self.lim.yaw
        if dist > self.omni_distance and dist > turn_steps * self.lim.forward:
            return travel
        return final_yaw

    def _frame_step(self, target: np.ndarray, dyaw: float) -> tuple[np.ndarray, bool]:
        """The walking frame's move (3,) in its own frame toward ``target`` within the step box; reached?

        The translation keeps its direction (the frame stays on its line), scaled into
        [-backward, forward] x [-lateral, lateral]; toward the stance foot's side the swing foot may
        come only ``inward / 2`` closer, so such a step is short and the sideways part waits for the
        other foot.
        """
        lim = self.lim
        local = _relative(self.frame, np.array([target[0], target[1], 0.0]))[:2]
        limit_x = lim.forward if local[0] > 0.0 else lim.backward
        limit_y = lim.lateral if _side_sign(self.side) * local[1] >= 0.0 else 0.5 * lim.inward
        scale = 1.0
        if abs(local[0]) > limit_x:
            scale = limit_x / abs(local[0])
        if abs(local[1]) > limit_y:
            scale = min(scale, limit_y / abs(local[1]))
        move = local * scale
        return np.array([move[0], move[1], dyaw]), scale == 1.0

    def to(self, target: np.ndarray, final_yaw: float | None, keep_yaw: bool = False,
           line: np.ndarray | None = None) -> str:
        """Step until the walking frame is at ``target`` (and at ``final_yaw`` if given); "" or why not.

        With ``line`` (the goal pose), stage 1 also ends as soon as the frame stands on the goal's
        straight approach line with the goal's orientation: stage 2 takes over without a short step.
        """
        while True:
            if line is not None and self._on_approach_line(line):
                return ""
            if len(self.steps) >= self.lim.max_steps:
                return f"the walk needs more than max_steps = {self.lim.max_steps} steps"
            aim_at = self._carrot(target, final_yaw, keep_yaw)
            move, reached = self._frame_step(aim_at, 0.0)
            most = self._yaw_limit(move) if reached else self.lim.yaw
            move[2] = dyaw = float(np.clip(wrap_angle(self._yaw_target(aim_at, final_yaw, keep_yaw) - self.frame[2]),
                                           -most, most))
            reached = reached and aim_at is target
            yaw_left = 0.0 if final_yaw is None else abs(float(wrap_angle(final_yaw - self.frame[2] - dyaw)))
            if reached and not np.any(np.abs(move) > 1e-9):
                return ""
            reason, shortened = self._place(move)
            if reason:
                return reason
            if reached and not shortened and yaw_left < 1e-9:
                return ""

    def _yaw_limit(self, move: np.ndarray) -> float:
        """Largest turn [rad] of the walking frame's ``move`` (3,) that reaches its target:
        :meth:`StepLimits.max_yaw` of its translation (``turn_yaw`` for a turn in place) where the
        frame's disc of ``body_radius`` is clear of the obstacles and every body could turn in place
        (:func:`_turn_clear`), else ``yaw``. (Steps still on their way keep ``yaw``: where the
        inward limit shortens them they would turn ahead of their travel.)"""
        clear = (self.obstacles.point_distance(self.frame[:2]) >= self.p.body_radius
                 and _turn_clear(self.frame, self.bodies))
        return self.lim.max_yaw(float(np.hypot(move[0], move[1]))) if clear else self.lim.yaw

    def follow(self, route: np.ndarray) -> str:
        """Step along a polyline (K, 2) facing along it, until its end is one look-ahead away; "" or why not.

        Each step aims at the point ``lookahead`` further along the route than the walking frame's
        closest point (searched forward only), so corners are rounded and no step is cut short at
        a vertex.
        """
        lookahead = self.lim.forward + 0.5 * self.lim.separation
        seg = np.diff(route, axis=0)
        length = np.linalg.norm(seg, axis=1)
        arc = np.concatenate([[0.0], np.cumsum(length)])
        along = 0.0
        while arc[-1] - along > lookahead:
            if len(self.steps) >= self.lim.max_steps:
                return f"the walk needs more than max_steps = {self.lim.max_steps} steps"
            along = _project(route, arc, seg, length, self.frame[:2], along)
            target = _point_at(route, arc, seg, length, min(along + lookahead, arc[-1]))
            d = target - self.frame[:2]
            aim = math.atan2(d[1], d[0])
            dyaw = float(np.clip(wrap_angle(aim - self.frame[2]), -self.lim.yaw, self.lim.yaw))
            move, _ = self._frame_step(target, dyaw)
            reason, _ = self._place(move)
            if reason:
                return reason
            along = _project(route, arc, seg, length, self.frame[:2], along)
        return ""

    def _on_approach_line(self, goal: np.ndarray) -> bool:
        """Whether the frame has the goal's yaw and lies on the line behind the goal along its heading."""
        rel = _relative(goal, self.frame)
        return abs(rel[1]) < 1e-9 and abs(rel[2]) < 1e-9 and rel[0] <= 1e-9

    def _place(self, move: np.ndarray) -> tuple[str, bool]:
        """Put the swing foot beside the moved frame, shortening the move until the limits hold.

        The translation is shortened first; if no length clears the limits and the obstacles, the
        turn is halved and then dropped (a sole turning close to an obstacle sweeps its corners
        toward it).

        Returns:
            Why no step could be placed ("" if one was) and whether the move was shortened.
        """
        sign = _side_sign(self.side)
        stance = self.feet[_other(self.side)]
        offset = np.array([0.0, sign * 0.5 * self.lim.separation, 0.0])
        why, hit = "", False
        for turn in (1.0, 0.5, 0.0) if move[2] else (1.0,):
            for k in range(_SHRINK_TRIES + 1):
                factor = _SHRINK**k if k else 1.0
                frame = _compose(self.frame, move * np.array([factor, factor, turn]))
                landing = _compose(frame, offset)
                why = self.p.step_violation(stance, landing, self.side) or self.p.swing_violation(
                    stance, self.feet[self.side], landing)
                if why:
                    continue
                why = (self.p.obstacle_violation(self.feet[self.side], landing, self.obstacles,
                                                 self.start_clearance[self.side])
                       or self.body_violation(frame, stance, landing))
                if why:
                    hit = True
                    continue
                self._commit(frame, landing)
                return "", k > 0 or turn < 1.0
        self.blocked_by = "obstacle" if hit else "limits"
        return f"no step from {np.round(self.frame, 3).tolist()} within the limits and clear: {why}", True

    def _commit(self, frame: np.ndarray, landing: np.ndarray) -> None:
        self.steps.append(Footstep(self.side, landing))
        self.feet[self.side] = landing
        self.start_clearance[self.side] = math.inf
        self.body_gaps = [b.gap(frame) for b in self.bodies]
        self.frame = frame
        self.side = _other(self.side)

    def close(self, goal: np.ndarray) -> str:
        """The closing step(s): both soles at their nominal places about the goal; "" or why not."""
        targets = dict(zip(SIDES, self.p.goal_feet(goal), strict=True))
        for _ in range(2):
            if all(np.allclose(self.feet[s], targets[s], atol=1e-9) for s in SIDES):
                break
            if np.allclose(self.feet[self.side], targets[self.side], atol=1e-9):
                return "internal: the closing foot is already in place but the other is not"
            landing = targets[self.side]
            stance = self.feet[_other(self.side)]
            why = self.p.step_violation(stance, landing, self.side)
            why = why or self.p.swing_violation(stance, self.feet[self.side], landing)
            why = why or self.p.obstacle_violation(self.feet[self.side], landing, self.obstacles,
                                                   self.start_clearance[self.side])
            if why:
                return f"closing step: {why}"
            self._commit(self.frame, landing)
        if len(self.steps) > self.lim.max_steps:
            return f"the walk needs {len(self.steps)} steps, more than max_steps = {self.lim.max_steps}"
        return ""


class _DiscChecker:
    """OMPL validity: the disc about the pelvis point keeps ``radius`` from every obstacle, and
    ``near`` (<= ``radius``) within ``radius`` of the path's ``ends``."""

    def __init__(self, obstacles: ConvexSet, radius: float, near: float | None = None,
                 ends: Sequence[np.ndarray] = ()) -> None:
        self.obstacles = obstacles
        self.radius = radius
        self.near = radius if near is None else near
        self.ends = [(float(e[0]), float(e[1])) for e in ends]
        self._point = np.empty(2)

    def valid(self, x: float, y: float) -> bool:
        self._point[0] = x
        self._point[1] = y
        dist = self.obstacles.point_distance(self._point)
        if dist >= self.radius:
            return True
        return dist >= self.near and any(math.hypot(x - ex, y - ey) < self.radius for ex, ey in self.ends)


class _AllChecker:
    """OMPL validity: every disc checker holds."""

    def __init__(self, checkers: list[_DiscChecker]) -> None:
        self.checkers = checkers

    def valid(self, x: float, y: float) -> bool:
        return all(c.valid(x, y) for c in self.checkers)


def _turn_clear(frame: np.ndarray, bodies: Sequence[BodyClearance]) -> bool:
    """Whether every body could turn in place at ``frame`` (3,): its turning radius plus clearance plus
    ``_BODY_PATH_MARGIN`` free of its obstacles."""
    return all(b.obstacles.point_distance(frame[:2]) >= b.radius + b.clearance + _BODY_PATH_MARGIN for b in bodies)


def _ompl_state(space: ob.StateSpace, xy: np.ndarray) -> ob.State:
    state = space.allocState()
    state[0] = float(xy[0])
    state[1] = float(xy[1])
    return state


def _planar_pose(pose: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(pose, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite planar pose (x, y, yaw) of shape (3,), got {pose!r}")
    return arr.copy()


def _project(route: np.ndarray, arc: np.ndarray, seg: np.ndarray, length: np.ndarray, point: np.ndarray,
             since: float) -> float:
    """Arc length (>= ``since``) of the route's point closest to ``point`` [m]."""
    u = np.clip(np.einsum("sk,sk->s", point - route[:-1], seg) / np.maximum(length**2, 1e-18), 0.0, 1.0)
    foot = route[:-1] + u[:, None] * seg
    s = arc[:-1] + u * length
    dist = np.linalg.norm(foot - point, axis=1)
    dist[s < since] = np.inf
    best = int(np.argmin(dist))
    return max(float(s[best]), since) if np.isfinite(dist[best]) else since


def _point_at(route: np.ndarray, arc: np.ndarray, seg: np.ndarray, length: np.ndarray, s: float) -> np.ndarray:
    """The route's point at arc length ``s`` [m], (2,)."""
    i = min(int(np.searchsorted(arc, s, side="right")) - 1, len(seg) - 1)
    return route[i] + seg[i] * ((s - arc[i]) / max(length[i], 1e-18))


def _length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _drop_collinear(points: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """The polyline (K, 2) without interior vertices where it runs straight on (turn below ``tol`` rad)."""
    keep = [points[0]]
    for k in range(1, len(points) - 1):
        a, b = points[k] - keep[-1], points[k + 1] - points[k]
        if abs(math.atan2(a[0] * b[1] - a[1] * b[0], a @ b)) > tol:
            keep.append(points[k])
    return np.array([*keep, points[-1]])


def mid_pose(feet: np.ndarray) -> np.ndarray:
    """The pelvis pose between two soles (2, 3): mid-point, mean yaw."""
    yaw = feet[1, 2] + 0.5 * float(wrap_angle(feet[0, 2] - feet[1, 2]))
    return np.array([0.5 * (feet[0, 0] + feet[1, 0]), 0.5 * (feet[0, 1] + feet[1, 1]), float(wrap_angle(yaw))])

