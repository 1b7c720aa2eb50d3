"""Footstep planner (controllers.footsteps): step limits, feet never crossing or touching, goals
reached, obstacles walked around (OMPL), refusals with reasons; and the floor geometry it uses."""

import math

import numpy as np
import pytest

from controllers.footprints import (
    SOLE_SIZE,
    clearance,
    convex_polygon,
    point_polygon_distance,
    polygon_distance,
    rectangle_corners,
)
from controllers.footsteps import (
    GOAL_BODY,
    GOAL_INSIDE,
    GOAL_SOLE,
    NO_PATH,
    REFUSAL_KINDS,
    FootstepPlanner,
    StepLimits,
)
from controllers.swing import swing_footprint

LEFT = np.array([0.0, 0.113, 0.0])
RIGHT = np.array([0.0, -0.113, 0.0])
TABLE_TOP = np.array([[1.0, -0.5], [1.8, -0.5], [1.8, 0.5], [1.0, 0.5]])  # 0.8 x 1.0 m, projected to the floor


def _relative(frame, pose):
    c, s = math.cos(frame[2]), math.sin(frame[2])
    d = pose[:2] - frame[:2]
    yaw = (pose[2] - frame[2] + math.pi) % (2 * math.pi) - math.pi
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], yaw])


def _check_walk(planner: FootstepPlanner, plan, obstacles=()):
    """Every invariant of an ok plan, computed here independently of the planner's own checks."""
    lim = planner.limits
    assert plan.ok, plan.reason
    assert len(plan.steps) <= lim.max_steps
    feet = plan.feet()
    for k, step in enumerate(plan.steps):
        if k:
            assert step.side != plan.steps[k - 1].side, "steps must alternate feet"
        before = feet[k]
        stance = before[1 - step.foot]
        rel = _relative(stance, step.pose)
        outward = rel[1] if step.side == "left" else -rel[1]
        assert -lim.backward - 1e-9 <= rel[0] <= lim.forward + 1e-9, (k, rel)
        assert lim.separation - lim.inward - 1e-9 <= outward <= lim.separation + lim.lateral + 1e-9, (k, rel)
        # a turn in place (the mid-point between the soles moves at most turn_reach) may turn turn_yaw
        c, s = math.cos(stance[2]), math.sin(stance[2])
        sign = 1.0 if step.side == "left" else -1.0
        frame_before = stance[:2] + sign * 0.5 * lim.separation * np.array([-s, c])
        c, s = math.cos(step.pose[2]), math.sin(step.pose[2])
        frame_after = step.pose[:2] - sign * 0.5 * lim.separation * np.array([-s, c])
        in_place = np.hypot(*(frame_after - frame_before)) <= lim.turn_reach + 1e-9
        assert abs(rel[2]) <= (lim.turn_yaw if in_place else lim.yaw) + 1e-9, (k, rel)
        soles = [rectangle_corners(stance, lim.sole_size), rectangle_corners(step.pose, lim.sole_size)]
        assert polygon_distance(*soles) >= lim.min_gap - 1e-9, f"step {k}: soles too close"
        lift = before[step.foot]
        turn = _relative(lift, step.pose)[2]
        for u in np.linspace(0.0, 1.0, 21):  # the swinging sole never brushes the stance sole
            pose = np.array([*(lift[:2] + u * (step.pose[:2] - lift[:2])), lift[2] + u * turn])
            gap = polygon_distance(soles[0], rectangle_corners(pose, lim.sole_size))
            assert gap >= 0.5 * lim.min_gap - 2e-3, (k, u)  # 9 samples in the planner, 21 here
        for obstacle in obstacles:
            assert polygon_distance(soles[1], convex_polygon(obstacle)) >= planner.clearance - 1e-9, k
            swept = swing_footprint(before[step.foot], step.pose, lim.sole_size)
            start_gap = polygon_distance(rectangle_corners(before[step.foot], lim.sole_size), convex_polygon(obstacle))
            assert polygon_distance(swept, convex_polygon(obstacle)) >= min(planner.clearance, start_gap) - 1e-9, k
    np.testing.assert_allclose(feet[-1], planner.goal_feet(plan.goal), atol=1e-9)


# ---------------------------------------------------------------------- geometry
def _boundary(polygon, per_edge=400):
    """Points densely along a polygon's edges, (V * per_edge, 2)."""
    u = np.linspace(0, 1, per_edge)[:, None]
    return np.concatenate([a + u * (b - a) for a, b in zip(polygon, np.roll(polygon, -1, 0), strict=True)])


def test_polygon_distance_matches_dense_sampling():
    rng = np.random.default_rng(0)
    for _ in range(30):
        p = rectangle_corners(rng.uniform([-0.5, -0.5, -np.pi], [0.5, 0.5, np.pi]), SOLE_SIZE)
        q = convex_polygon(rng.uniform(-0.4, 0.4, (6, 2)) + rng.uniform(-0.3, 0.3, 2))
        # the distance between boundaries, sampled densely, bounds the exact value from above
        dense = np.linalg.norm(_boundary(p)[:, None] - _boundary(q)[None], axis=2).min()
        exact = polygon_distance(p, q)
        inside = any(point_polygon_distance(v, q) == 0.0 for v in p) or any(
            point_polygon_distance(v, p) == 0.0 for v in q)
        if exact > 0.0:
            assert not inside
            assert exact <= dense + 1e-12 and dense - exact < 2e-3
        else:
            assert inside or dense < 2e-3  # overlapping (or edges crossing)


def test_point_distance_and_clearance_of_a_square():
    square = convex_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]))
    assert point_polygon_distance(np.array([0.5, 0.5]), square) == 0.0
    assert point_polygon_distance(np.array([2.0, 0.5]), square) == pytest.approx(1.0)
    assert point_polygon_distance(np.array([2.0, 2.0]), square) == pytest.approx(math.sqrt(2))
    sole = rectangle_corners(np.array([1.3, 0.5, math.pi / 2]), SOLE_SIZE)  # 0.10 wide along x now
    assert clearance(sole, [square]) == pytest.approx(0.25)
    assert clearance(sole, []) == math.inf
    with pytest.raises(ValueError, match="no area"):
        convex_polygon(np.array([[0, 0], [1, 1], [2, 2.0]]))


# ---------------------------------------------------------------------- limits and invariants
def test_step_limits_are_validated():
    with pytest.raises(ValueError, match="forward"):
        StepLimits(forward=-0.1)
    with pytest.raises(ValueError, match="sole width"):
        StepLimits(separation=0.12)
    with pytest.raises(ValueError, match="max_steps"):
        StepLimits(max_steps=0)
    with pytest.raises(ValueError, match="turn_yaw"):
        StepLimits(yaw=0.4, turn_yaw=0.3)
    with pytest.raises(ValueError, match="finite planar pose"):
        FootstepPlanner().plan(LEFT, RIGHT, np.array([1.0, np.nan, 0.0]))


def test_random_goals_keep_every_invariant():
    planner = FootstepPlanner()
    rng = np.random.default_rng(7)
    for _ in range(40):
        goal = rng.uniform([-2.0, -2.0, -np.pi], [2.0, 2.0, np.pi])
        _check_walk(planner, planner.plan(LEFT, RIGHT, goal))


def test_random_goals_from_uneven_feet():
    """Start feet apart, ahead of each other and turned; the first step must still be within limits."""
    planner = FootstepPlanner()
    rng = np.random.default_rng(8)
    for _ in range(20):
        base = rng.uniform([-1, -1, -np.pi], [1, 1, np.pi])
        c, s = math.cos(base[2]), math.sin(base[2])
        left = base + np.array([-s * 0.12 + c * 0.05, c * 0.12 + s * 0.05, 0.1])
        right = base + np.array([s * 0.12, -c * 0.12, -0.05])
        goal = rng.uniform([-2.0, -2.0, -np.pi], [2.0, 2.0, np.pi])
        _check_walk(planner, planner.plan(left, right, goal))


def test_first_swing_foot_is_on_the_side_of_the_motion():
    planner = FootstepPlanner()
    assert planner.plan(LEFT, RIGHT, np.array([0.0, 0.0, 1.0])).steps[0].side == "left"
    assert planner.plan(LEFT, RIGHT, np.array([0.0, 0.0, -1.0])).steps[0].side == "right"
    assert planner.plan(LEFT, RIGHT, np.array([0.0, 0.4, 0.0])).steps[0].side == "left"
    assert planner.plan(LEFT, RIGHT, np.array([0.0, -0.4, 0.0])).steps[0].side == "right"


def test_turn_in_place_takes_the_fewest_steps_the_yaw_limit_allows():
    """180 deg in place: ceil(pi / turn_yaw) frames of turn plus one closing step, never more (the
    issue's goal: at most 8; the default 0.53 rad gives 7)."""
    for turn_yaw in (0.35, math.pi / 7 + 1e-6, StepLimits().turn_yaw):
        planner = FootstepPlanner(StepLimits(yaw=min(0.35, turn_yaw), turn_yaw=turn_yaw))
        for goal_yaw in (math.pi, -math.pi + 1e-3):
            plan = planner.plan(LEFT, RIGHT, np.array([0.0, 0.0, goal_yaw]))
            _check_walk(planner, plan)
            assert len(plan.steps) == math.ceil(abs(goal_yaw) / turn_yaw) + 1
            mids = plan.feet()[:, :, :2].mean(axis=1)
            assert np.abs(mids).max() < 0.03  # it turns on the spot (the soles' mean yaw differs by a step's turn)
    assert len(plan.steps) <= 8


def _step_turns(plan) -> np.ndarray:
    """Relative yaw [rad] of each step's landing sole to its stance sole."""
    feet = plan.feet()
    return np.array([abs(math.remainder(s.pose[2] - feet[k, 1 - s.foot, 2], 2 * math.pi))
                     for k, s in enumerate(plan.steps)])


def test_turns_on_the_way_and_near_a_table_keep_the_walking_yaw_limit():
    """Only a turn in place in the open takes the in-place limit: turning while walking keeps ``yaw``,
    and so does every step whose walking frame starts within the body's disc of a table (standing
    2 cm from its edge a wide first turn leaves the other foot no place to land)."""
    planner = FootstepPlanner()
    lim = planner.limits
    walking = planner.plan(LEFT, RIGHT, np.array([2.0, 0.5, math.pi]))
    _check_walk(planner, walking)
    assert lim.yaw - 1e-9 <= _step_turns(walking).max() <= lim.yaw + 1e-9
    left, right = np.array([0.88, 0.113, 0.0]), np.array([0.88, -0.113, 0.0])
    plan = planner.plan(left, right, np.array([0.3, 0.0, math.pi]), [TABLE_TOP])
    _check_walk(planner, plan, [TABLE_TOP])
    feet, turns = plan.feet(), _step_turns(plan)
    near = []
    for k, step in enumerate(plan.steps):
        stance = feet[k, 1 - step.foot]
        sign = 1.0 if step.side == "left" else -1.0
        frame = stance[:2] + sign * 0.5 * lim.separation * np.array([-math.sin(stance[2]), math.cos(stance[2])])
        near.append(point_polygon_distance(frame, convex_polygon(TABLE_TOP)) < planner.body_radius)
    near = np.array(near)
    assert near.any() and turns[near].max() <= lim.yaw + 1e-9
    assert turns[~near].max() > lim.yaw + 0.1  # and it turns faster once clear of the table


def test_straight_walk_reaches_a_quarter_metre_per_second():
    from controllers.dcm import WalkTiming

    planner = FootstepPlanner()
    plan = planner.plan(LEFT, RIGHT, np.array([3.0, 0.0, 0.0]))
    _check_walk(planner, plan)
    xs = np.array([s.pose[0] for s in plan.steps])
    lengths = np.diff(np.concatenate([[0.0], xs]))
    speed = lengths.max() / WalkTiming().step_time
    assert speed >= 0.25 - 1e-12
    assert np.median(lengths) == pytest.approx(0.2)
    assert len(plan.steps) == 16  # 15 steps of 0.2 m plus the closing step


def test_too_many_steps_is_refused_with_a_reason():
    planner = FootstepPlanner(StepLimits(max_steps=10))
    plan = planner.plan(LEFT, RIGHT, np.array([3.0, 0.0, 0.0]))
    assert not plan.ok and "max_steps" in plan.reason and plan.steps == ()
    assert plan.refusal_kind == NO_PATH  # from this start: not the goal's fault
    assert planner.plan(LEFT, RIGHT, np.array([1.0, 0.0, 0.0])).refusal_kind == ""  # ok


# ---------------------------------------------------------------------- obstacles
def test_a_table_between_start_and_goal_is_walked_around():
    planner = FootstepPlanner()
    legs = [np.array([[x - 0.03, y - 0.03], [x + 0.03, y - 0.03], [x + 0.03, y + 0.03], [x - 0.03, y + 0.03]])
            for x in (1.05, 1.75) for y in (-0.45, 0.45)]
    obstacles = [TABLE_TOP, *legs]
    plan = planner.plan(LEFT, RIGHT, np.array([3.0, 0.0, 0.0]), obstacles)
    _check_walk(planner, plan, obstacles)
    assert plan.planner == "ompl"
    feet = plan.feet()
    # it went round one side of the table (every sole stayed clear of the top, checked above)
    assert np.abs(feet[:, :, 1]).max() > 0.5


def test_random_goals_around_random_boxes_stay_clear():
    planner = FootstepPlanner()
    rng = np.random.default_rng(3)
    done = 0
    for _ in range(12):
        centre = rng.uniform([0.8, -0.5], [1.6, 0.5])
        half = rng.uniform(0.1, 0.35, 2)
        box = centre + half * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1.0]])
        goal = rng.uniform([2.2, -1.0, -np.pi], [3.0, 1.0, np.pi])
        plan = planner.plan(LEFT, RIGHT, goal, [box])
        if plan.ok:
            _check_walk(planner, plan, [box])
            done += 1
        else:
            assert plan.reason
    assert done >= 10


def test_goal_inside_a_table_is_refused_with_a_reason():
    planner = FootstepPlanner()
    plan = planner.plan(LEFT, RIGHT, np.array([1.4, 0.0, 0.0]), [TABLE_TOP])
    assert not plan.ok and plan.steps == ()
    assert "inside obstacle 0" in plan.reason and plan.refusal_kind == GOAL_INSIDE
    close = planner.plan(LEFT, RIGHT, np.array([0.95, 0.0, 0.0]), [TABLE_TOP])
    assert not close.ok and "from an obstacle" in close.reason and close.refusal_kind == GOAL_SOLE


def test_a_walk_can_start_next_to_a_table():
    """Standing 2 cm from the table (closer than the clearance), the robot can still step away."""
    planner = FootstepPlanner()
    left, right = np.array([0.88, 0.113, 0.0]), np.array([0.88, -0.113, 0.0])
    plan = planner.plan(left, right, np.array([0.0, 1.0, math.pi / 2]), [TABLE_TOP])
    _check_walk(planner, plan, [TABLE_TOP])


def test_chained_goals_stop_and_go():
    """Each walk starts from the feet where the last one stopped (replanning from the measured feet):
    to the table, round it to its far side, back, and home."""
    planner = FootstepPlanner()
    feet = np.stack([LEFT, RIGHT])
    goals = [np.array([0.7, 0.0, 0.0]), np.array([2.1, 0.2, math.pi]), np.array([0.7, -0.2, 0.0]), np.zeros(3)]
    planners = []
    for goal in goals:
        plan = planner.plan(feet[0], feet[1], goal, [TABLE_TOP])
        _check_walk(planner, plan, [TABLE_TOP])
        planners.append(plan.planner)
        feet = plan.feet()[-1]
    assert planners == ["stages", "ompl", "ompl", "stages"]


def test_walk_back_steps_backward_when_that_is_shorter():
    """2 m straight back: 20 back steps of 0.1 m and the closing step (21), where turning round to
    face the way, walking and turning back takes 26."""
    planner = FootstepPlanner()
    plan = planner.plan(LEFT, RIGHT, np.array([-2.0, 0.0, 0.0]))
    _check_walk(planner, plan)
    assert len(plan.steps) == 21
    assert max(abs(s.pose[2]) for s in plan.steps) < 1e-9


def _frames(plan) -> list[np.ndarray]:
    """The walking frame (mid-point of the soles, mean yaw) after each step and at the start."""
    out = []
    for feet in plan.feet():
        yaw = feet[1, 2] + 0.5 * math.remainder(feet[0, 2] - feet[1, 2], 2 * math.pi)
        out.append(np.array([*feet[:, :2].mean(axis=0), yaw]))
    return out


#: The body at a table top's height in the walking frame [m]: 0.3 m ahead (forearms and hands held
#: forward), 0.45 m to each side, 0.15 m behind.
ARMS_FORWARD = np.array([[0.30, 0.45], [-0.15, 0.45], [-0.15, -0.45], [0.30, -0.45]])


def test_the_body_at_table_height_keeps_its_clearance():
    """A robot standing at a table with its arms held forward (BodyClearance): walking to the other
    side of the table, the body's outline keeps its clearance from the top at every stance (checked
    here from the feet; the plan without the body sweeps the arms into it), and a goal
    where the arms would reach into the top is refused with a reason naming the body."""
    from controllers.footsteps import BodyClearance

    planner = FootstepPlanner()
    top = TABLE_TOP
    body = BodyClearance(ARMS_FORWARD, [top], clearance=0.05, name="the arms")
    start_pose = np.array([0.60, 0.0, 0.0])  # 0.4 m before the top's edge: the arms 0.1 m from it
    assert body.gap(start_pose) == pytest.approx(0.10, abs=1e-9)
    left, right = planner.goal_feet(start_pose)
    goal = np.array([2.2, 0.0, math.pi])  # the other side, facing the table
    plan = planner.plan(left, right, goal, [top], bodies=[body])
    _check_walk(planner, plan, [top])
    frames = _frames(plan)
    assert np.allclose(frames[-1][:2], goal[:2], atol=1e-6)
    assert abs(math.remainder(frames[-1][2] - goal[2], 2 * math.pi)) < 1e-6
    gaps = [polygon_distance(convex_polygon(ARMS_FORWARD @ np.array([[math.cos(f[2]), math.sin(f[2])],
                                                                     [-math.sin(f[2]), math.cos(f[2])]]) + f[:2]),
                             convex_polygon(top)) for f in frames]
    assert min(gaps) >= 0.05 - 1e-6, np.round(gaps, 3)
    # the same walk without the body turns at once near the table, sweeping the arms through the top
    bare = planner.plan(left, right, goal, [top])
    assert bare.ok and min(body.gap(f) for f in _frames(bare)) < 0.05
    too_close = planner.plan(left, right, np.array([0.75, 0.0, 0.0]), [top], bodies=[body])
    assert not too_close.ok and "the arms" in too_close.reason and "goal" in too_close.reason
    assert too_close.refusal_kind == GOAL_BODY and set(REFUSAL_KINDS) >= {GOAL_BODY, GOAL_INSIDE, GOAL_SOLE, NO_PATH}


# ---------------------------------------------------------------------- repeatability
def _ompl_walks():
    """Two walks that need the OMPL path: round the table with its legs, and round a box to a turned goal."""
    legs = [np.array([[x - 0.03, y - 0.03], [x + 0.03, y - 0.03], [x + 0.03, y + 0.03], [x - 0.03, y + 0.03]])
            for x in (1.05, 1.75) for y in (-0.45, 0.45)]
    box = np.array([[1.5, 0.3], [0.9, 0.3], [0.9, -0.4], [1.5, -0.4]])
    return [(LEFT, RIGHT, np.array([3.0, 0.0, 0.0]), [TABLE_TOP, *legs]),
            (LEFT, RIGHT, np.array([2.6, 0.5, 2.0]), [box])]


def _steps(plan) -> np.ndarray:
    assert plan.ok and plan.planner == "ompl", plan.reason
    return np.array([[s.foot, *s.pose] for s in plan.steps])


def test_walk_plans_are_repeatable_in_any_call_order():
    """The same inputs give the same footsteps (OMPL seeded from the path's inputs, an iteration
    budget): twice in a row, after other plans, and with the planner's other walks in between."""
    planner = FootstepPlanner()
    walks = _ompl_walks()
    first = [_steps(planner.plan(*w)) for w in walks]
    again = [_steps(planner.plan(*w)) for w in walks]
    reverse = [_steps(planner.plan(*w)) for w in reversed(walks)][::-1]
    other = FootstepPlanner()
    other.plan(LEFT, RIGHT, np.array([2.2, -0.9, 1.0]), [TABLE_TOP])  # an unrelated plan in between
    fresh = [_steps(other.plan(*w)) for w in walks]
    for k, steps in enumerate(first):
        for name, repeat in (("again", again[k]), ("reverse", reverse[k]), ("fresh", fresh[k])):
            assert steps.shape == repeat.shape and np.array_equal(steps, repeat), (k, name)


def test_path_iterations_are_validated():
    with pytest.raises(ValueError, match="path_iterations"):
        FootstepPlanner(path_iterations=0)
