"""SEARCH and APPROACH (the paper's Sec. II and Fig. 7 (i), a task started away from the table,
``TORO/ApproachGrasp-v0``): find the table's tag from afar, then walk to the table.

SEARCH, at the start: the head looks where it looks, then far (:data:`FAR_BEARINGS` at
:data:`FAR_DISTANCE`: the tag lies face up on the table and is found to about 3 m), then near
(:data:`expert.stages.localize.SCAN_POINTS`); where it still sees none the robot moves
(:data:`SEARCH_MOVES`: two walks toward where it faces, then turns in place) and looks far again.
Still not seen: ``"table not found: <the detector's reason>"``.

APPROACH, once the table is known and the robot stands farther than :data:`AT_TABLE` from every
candidate base: it walks to the table's stand-off pose (the paper's predefined location relative to
the tag: :data:`STANDOFF_BACK` behind the candidate base nearest the robot, facing the table, from
where the head camera sees the top; the walk to a base from there is a short one along the table's
side), the head on the tag, and localizes again there; perceive and
reposition (Algorithm 1 over the candidate bases) follow. A walk the env refuses
(``info["relocation_refusal"]``, kept in ``ctx.log.walk_refusals``) is asked for the nearest
candidate bases instead, up to :data:`APPROACH_TRIES` of them.
"""

from __future__ import annotations

import numpy as np

from expert.context import EpisodeContext
from expert.stages import command, localize
from toro_envs.spatial import matrix_to_se2, se2_to_matrix

#: Bearings of the far search's gaze points from the robot's heading [rad] (the head camera sees
#: 58 deg across, the neck turns +-90 deg).
FAR_BEARINGS = np.radians((0.0, -25.0, 25.0, -50.0, 50.0, -75.0, 75.0))
#: Distance of the far search's gaze points from the pelvis [m], at :data:`localize.SCAN_HEIGHT`:
#: the image then spans the floor from about 1.5 m to the horizon.
FAR_DISTANCE = 2.5
#: The search's moves where the head sees no tag, in turn: (ahead [m], turn [rad]) from where the
#: robot stands (it starts facing roughly toward the table: first closer, then turns). The face-up
#: tag seen from the head (1.6 m) is found to about 3 m (2.85 m, 76 deg off its normal: found; 3.15 m,
#: 78.4 deg: not, seed 4); from 4 m at 45 deg off the heading 1.5 m ahead leaves it 3.1 m away, 2.5 m
#: ahead 2.85 m. An unseen tag is over 3 m away, its table's edge over 2.3 m: the walks keep clear.
SEARCH_MOVES = ((1.5, 0.0), (1.0, 0.0), (0.0, np.pi / 2), (0.0, np.pi))
#: A refused walk ahead of the search is asked for again at half the distance, not below this [m].
SEARCH_MIN_AHEAD = 0.5
#: The stand-off pose lies this far behind the candidate base nearest the robot, facing the table
#: [m] (0.75 m from the table's edge: clear of it for walking, near enough to see the top).
STANDOFF_BACK = 0.5
#: A robot nearer than this to a candidate base stands at the table (no approach walk) [m].
AT_TABLE = 0.3
#: A goal nearer than this is walked to in one walk, farther ones in legs (:func:`walk_in_legs`) [m].
LEG_MIN = 1.0
#: The far walk turns in place to the goal's heading before its last leg where they differ by more than this [rad].
LEG_TURN_MIN = np.radians(10.0)
#: Before the last walk into a base the hand moves this much nearer the body than its start pose [m]
#: (the walk keeps the body's outline 5 cm from the table at the goal; from the start pose it was
#: 3.6-4.4 cm at the round table's bases, seed 0, and every walk in was refused).
TUCK_BACK = 0.04
#: Duration of the arm's move back to its start posture after the approach walk [s].
ARM_HOME_TIME = 0.5
#: Candidate bases asked for, nearest first, where the walk to the stand-off pose was refused.
APPROACH_TRIES = 3


def far_gazes(ctx: EpisodeContext) -> list[np.ndarray]:
    """The far search's gaze points in world (:data:`FAR_BEARINGS`, :data:`FAR_DISTANCE`)."""
    base = se2_to_matrix(*ctx.readout.base_se2())
    ahead = [np.array([np.cos(b), np.sin(b), 0.0]) * FAR_DISTANCE for b in FAR_BEARINGS]
    return [base[:3, :3] @ p + base[:3, 3] * (1, 1, 0) + (0, 0, localize.SCAN_HEIGHT) for p in ahead]


def walk(ctx: EpisodeContext, goal: np.ndarray) -> bool:
    """Asks the env to walk to ``goal`` (x, y, yaw) holding the hand, the chain and the gaze, and
    waits while it walks; False once the episode is over. A refusal's reason goes to
    ``ctx.log.walk_refusals`` (``info["relocation"]`` then says ``"refused"``)."""
    if not command.move_base(ctx, goal):
        return False
    if ctx.info.get("relocation") == "refused":
        ctx.log.walk_refusals.append(str(ctx.info.get("relocation_refusal", "")))
    return True


def search_move(ctx: EpisodeContext, ahead: float, turn: float) -> bool:
    """One of :data:`SEARCH_MOVES`, the head looking ahead; a walk ahead that is refused (the
    table is near: the goal in it) is asked for again at half the distance, down to
    :data:`SEARCH_MIN_AHEAD` (seed 15: the table 2.0 m ahead, its tag's near edge hidden by the
    object from there, the 1.5 m walk refused; from nearer the tag is seen over the object). False
    once the episode is over."""
    while True:
        goal = matrix_to_se2(se2_to_matrix(*ctx.readout.base_se2()) @ se2_to_matrix(ahead, 0.0, turn))
        ctx.gaze = far_gazes(ctx)[0]
        if not walk(ctx, goal):
            return False
        if ctx.info.get("relocation") != "refused" or ahead / 2 < SEARCH_MIN_AHEAD:
            return True
        ahead /= 2


def search(ctx: EpisodeContext) -> bool:
    """Looks far, then moves and looks again (:data:`SEARCH_MOVES`), until the tag is found.

    Returns:
        True when found (``ctx.table`` set); False when not (``ctx.log.failure`` says why) or the
        episode is over.
    """
    near = localize.search_gazes(ctx)
    gazes = [near[0], *far_gazes(ctx), *near[1:]]
    for move in (None, *SEARCH_MOVES):
        if move is not None:
            if not search_move(ctx, *move):
                return False
            gazes = far_gazes(ctx)
        if localize.localize(ctx, gazes):
            ctx.log.failure = ""
            return True
        if ctx.done:
            return False
    return False


def needs_approach(ctx: EpisodeContext) -> bool:
    """Whether the robot stands farther than :data:`AT_TABLE` from every candidate base."""
    here = ctx.readout.base_se2()
    return bool(np.min(np.linalg.norm(ctx.table["base_candidates"][:, :2] - here[:2], axis=1)) > AT_TABLE)


def tag_position(ctx: EpisodeContext) -> np.ndarray:
    """Where the table's tag is, (3,) world, by the last sighting."""
    return (ctx.table["frame"] @ ctx.table_estimate.stored.marker_in_table)[:3, 3].copy()


def standoff_pose(base: np.ndarray) -> np.ndarray:
    """The stand-off pose (x, y, yaw) of a candidate base (x, y, yaw): :data:`STANDOFF_BACK` behind it."""
    return matrix_to_se2(se2_to_matrix(*base) @ se2_to_matrix(-STANDOFF_BACK, 0.0, 0.0))


def home_arm(ctx: EpisodeContext, back: float = 0.0) -> bool:
    """Moves the hand back to its start pose relative to the pelvis, ``back`` [m] nearer the body
    along the pelvis' x, and the chain to its start angles (a long walk lets them drift: the next
    walk's body clearance is measured with them, and the candidate bases leave the start posture
    about 6 cm); False once the episode is over."""
    goal = ctx.readout.pelvis_pose() @ se2_to_matrix(-back, 0.0, 0.0) @ ctx.home_hand
    return command.cartesian(ctx, command.hand_target(ctx), goal, ctx.home_q, ARM_HOME_TIME, grip=0.0)


def legs(here: np.ndarray, goal: np.ndarray) -> list[np.ndarray]:
    """The legs (x, y, yaw) of a far walk from ``here`` toward ``goal`` (both x, y, yaw), as the
    paper's step planner walks: a turn in place toward the point :data:`STANDOFF_BACK` before the
    goal, straight ahead to it, and a turn in place there to the goal's heading where it differs by
    more than :data:`LEG_TURN_MIN` (the last leg, straight ahead to the goal, is the caller's); none
    where that point is nearer than :data:`LEG_MIN`."""
    here, goal = np.asarray(here, float), np.asarray(goal, float)
    before = standoff_pose(goal)[:2]
    if np.linalg.norm(before - here[:2]) < LEG_MIN:
        return []
    heading = float(np.arctan2(*(before - here[:2])[::-1]))
    out = [np.array([*here[:2], heading]), np.array([*before, heading])]
    if abs(np.angle(np.exp(1j * (goal[2] - heading)))) > LEG_TURN_MIN:
        out.append(np.array([*before, goal[2]]))
    return out


def walk_in_legs(ctx: EpisodeContext, goal: np.ndarray) -> bool:
    """Walks the :func:`legs` toward ``goal`` (x, y, yaw), then moves the arm home
    (:func:`home_arm`); False once the episode is over. A leg that is refused (the reason is
    logged) ends the legs: the caller's walk tries from there. (One walk of 2-4 m with a turn of
    90 deg along it fell in 3 of the first 7 episodes: ``fall_torso_tilt`` a few steps in. Without
    the turn to the goal's heading and the arm's move home, the last walk, a turn of up to 180 deg
    to a base at the table, was refused where the arm had drifted on the way, seeds 19, 27: "at the
    goal the body ... is 0.019 m from an obstacle".)"""
    todo = legs(ctx.readout.base_se2(), goal)
    for leg in todo:
        if not walk(ctx, leg):
            return False
        if ctx.info.get("relocation") != "done":
            return True
    return home_arm(ctx, TUCK_BACK) if todo else True


def approach(ctx: EpisodeContext) -> bool:
    """Walks to the stand-off pose (where refused: to the nearest candidate bases,
    :data:`APPROACH_TRIES`) and localizes the table again there; False when the episode ends here
    (``ctx.log.failure`` says why)."""
    here = ctx.readout.base_se2()
    bases = np.asarray(ctx.table["base_candidates"])
    nearest = bases[np.argsort(np.linalg.norm(bases[:, :2] - here[:2], axis=1))[:APPROACH_TRIES]]
    for goal in (standoff_pose(nearest[0]), *nearest):
        ctx.gaze = tag_position(ctx)  # the head on the tag
        if not (walk_in_legs(ctx, goal) and walk(ctx, goal)):
            return False
        if ctx.info.get("relocation") == "done":
            return home_arm(ctx) and localize.localize(ctx)
        if ctx.info.get("relocation") != "refused":
            ctx.log.failure = f"approach walk {ctx.info.get('relocation')}"
            return False
    ctx.log.failure = f"approach refused: {ctx.log.walk_refusals[-1]}"
    return False
