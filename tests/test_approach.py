"""TORO/ApproachGrasp-v0 (issue 15): the start away from the table, and the expert's search for its tag."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import toro_envs  # noqa: F401  (registers the ids)
from expert.config import ExpertConfig
from expert.policy import GraspExpert
from expert.stages import search
from toro_envs.envs.approach import HEADING_OFFSET, START_DISTANCE

#: Tolerance of the table frame found from afar against the truth [m], [deg] (the tag at 2-3 m:
#: bench_tags measured <= 17 mm at 2.5 m, 2-5 mm here).
POS_TOL, YAW_TOL_DEG = 0.03, 1.0
#: A start 2.0 m from the table, turned 43.5 deg from facing it: the head's first look misses it.
SEARCH_SEED = 9
#: A start 4.0 m from the table, turned 42 deg from facing it: the tag is seen only after both walks ahead.
FAR_SEED = 4
#: A start 2.0 m from the table facing it, the tag's near edge hidden behind the object.
OCCLUDED_SEED = 15


def _offset(info: dict) -> tuple[float, float]:
    """The start's distance from the table's centre [m] and its heading off facing it [rad]."""
    centre, base = info["table"]["frame"][:2, 3], info["base_se2"]
    to_table = centre - base[:2]
    return float(np.hypot(*to_table)), float(np.angle(np.exp(1j * (np.arctan2(to_table[1], to_table[0]) - base[2]))))


def test_start_is_away_from_the_table_facing_it() -> None:
    """Over many seeds the start lies START_DISTANCE from the table's centre, heading within
    HEADING_OFFSET of facing it, at bearings all around the table; the object rests on the top."""
    env = gym.make("TORO/ApproachGrasp-v0")
    dist, off, bearings = [], [], []
    for seed in range(16):
        _, info = env.reset(seed=seed)
        d, o = _offset(info)
        dist.append(d)
        off.append(o)
        centre = info["table"]["frame"][:2, 3]
        bearings.append(np.arctan2(*(info["base_se2"][:2] - centre)[::-1]))
        u = env.unwrapped
        assert u.data.xpos[u.object_body][2] > u.episode.scene.table_height
        assert abs(u.base_se2()[0] - info["base_se2"][0]) < 0.05  # standing where it started
    assert START_DISTANCE[0] - 0.01 <= min(dist) and max(dist) <= START_DISTANCE[1] + 0.01
    assert max(np.abs(off)) <= HEADING_OFFSET + 1e-6
    assert max(dist) - min(dist) > 1.0 and max(np.abs(off)) > np.radians(30)  # drawn, not fixed
    assert np.ptp(np.cos(bearings)) > 1.0 and np.ptp(np.sin(bearings)) > 1.0
    env.close()


def test_bad_arguments_give_clear_errors() -> None:
    with pytest.raises(ValueError, match="start_distance"):
        gym.make("TORO/ApproachGrasp-v0", start_distance=(0.5, 2.0))
    with pytest.raises(ValueError, match="heading_offset"):
        gym.make("TORO/ApproachGrasp-v0", heading_offset=-0.1)
    env = gym.make("TORO/ApproachGrasp-v0")
    with pytest.raises(ValueError, match="start_base"):
        env.reset(seed=0, options={"start_base": 0})
    env.close()


def test_search_finds_the_tag_from_afar() -> None:
    """From a start 2 m away and turned 43.5 deg, the head's search finds the tag in the real
    renderer and detector; the table frame is within tolerance of the truth, and the robot still
    stands away from the table (the walk comes after)."""
    env = gym.make("TORO/ApproachGrasp-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    ctx = GraspExpert(env, ExpertConfig()).start(SEARCH_SEED)
    assert ctx.table is not None and ctx.log.failure == "" and ctx.log.sightings >= 1
    truth = env.unwrapped.table_info()
    err = np.linalg.inv(truth["frame"]) @ ctx.table["frame"]
    assert np.linalg.norm(err[:2, 3]) < POS_TOL
    assert abs(np.degrees(np.arctan2(err[1, 0], err[0, 0]))) < YAW_TOL_DEG
    assert search.needs_approach(ctx)
    assert ctx.log.phase_sim_s["search"] > 0.1  # the neck turned to find it
    env.close()


def test_far_walk_is_a_turn_in_place_then_a_straight_walk() -> None:
    """A walk from afar is split into a turn in place toward the point STANDOFF_BACK before the
    goal, a straight walk to it, facing along the walk, and a turn there to the goal's heading;
    a goal within LEG_MIN gets no legs."""
    here, goal = np.array([0.5, -1.0, 0.3]), np.array([3.0, 1.5, np.pi / 2])
    turn, straight, to_goal = search.legs(here, goal)
    before = search.standoff_pose(goal)
    assert np.allclose(before[:2], goal[:2] - search.STANDOFF_BACK * np.array([0.0, 1.0]))
    assert np.allclose(turn[:2], here[:2])  # the turn stays where it stands
    assert np.allclose(straight[:2], before[:2]) and np.isclose(straight[2], turn[2])
    direction = before[:2] - here[:2]
    assert np.isclose(turn[2], np.arctan2(direction[1], direction[0]))  # faces along the straight walk
    assert np.allclose(to_goal, [*before[:2], goal[2]])  # then turns there to the goal's heading
    in_line = np.array([*(before[:2] - 2.0 * np.array([0.0, 1.0])), 0.0])
    assert len(search.legs(in_line, goal)) == 2  # already facing the goal's heading: no last turn
    near = np.array([*(before[:2] + 0.9 * search.LEG_MIN * np.array([np.cos(2.0), np.sin(2.0)])), 0.0])
    assert search.legs(near, goal) == []


def test_search_walks_closer_where_the_tag_is_too_far() -> None:
    """From 4 m, the table 42 deg off the heading (seed 4), the face-up tag is not found from the
    start (80 deg off its normal) nor after one 1.5 m walk ahead (3.0 m); the second walk ahead
    brings it into view (2.6 m) and the search finds it, the robot still away from the table."""
    env = gym.make("TORO/ApproachGrasp-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    start = env.reset(seed=FAR_SEED)[1]["base_se2"]
    ctx = GraspExpert(env, ExpertConfig()).start(FAR_SEED)
    assert ctx.table is not None and ctx.log.failure == ""
    truth = env.unwrapped.table_info()
    err = np.linalg.inv(truth["frame"]) @ ctx.table["frame"]
    assert np.linalg.norm(err[:2, 3]) < POS_TOL
    assert abs(np.degrees(np.arctan2(err[1, 0], err[0, 0]))) < YAW_TOL_DEG
    walked = np.linalg.norm(ctx.readout.base_se2()[:2] - start[:2])
    assert walked > 2.4  # both walks ahead (1.5 m + 1.0 m) before the tag was seen
    assert search.needs_approach(ctx)
    env.close()


def test_search_walks_nearer_where_the_walk_ahead_is_refused() -> None:
    """Seed 15: the table 2.0 m ahead, its tag's near edge hidden behind the object from there, the
    search's 1.5 m walk ahead refused (its goal in the table); the walk asked for again at half the
    distance brings the head where it sees the tag over the object."""
    env = gym.make("TORO/ApproachGrasp-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    start = env.reset(seed=OCCLUDED_SEED)[1]["base_se2"]
    ctx = GraspExpert(env, ExpertConfig()).start(OCCLUDED_SEED)
    assert ctx.table is not None and ctx.log.failure == ""
    assert len(ctx.log.walk_refusals) == 1  # the 1.5 m walk
    walked = np.linalg.norm(ctx.readout.base_se2()[:2] - start[:2])
    assert abs(walked - search.SEARCH_MOVES[0][0] / 2) < 0.05
    err = np.linalg.inv(env.unwrapped.table_info()["frame"]) @ ctx.table["frame"]
    assert np.linalg.norm(err[:2, 3]) < POS_TOL
    env.close()


def test_walk_refused_at_the_goal_is_asked_again_farther_back() -> None:
    """GraspReposition-v1 seed 0 with the hand 8 cm ahead of its start pose (as the free arm creeps
    forward over long walks): the walk to the nearest other base is refused for the body's clearance
    at the goal; ``reposition.relocate`` asks again with the goal moved back (``GOAL_BACK``), the
    robot walks there, and the base itself counts as refused."""
    from expert.stages import command, reposition
    from toro_envs.spatial import se2_to_matrix

    env = gym.make("TORO/GraspReposition-v1", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    ctx = GraspExpert(env, ExpertConfig(find_table=False)).start(0)
    ahead = ctx.readout.pelvis_pose() @ se2_to_matrix(0.08, 0.0, 0.0) @ ctx.home_hand
    assert command.cartesian(ctx, command.hand_target(ctx), ahead, ctx.home_q, 0.5, grip=0.0)
    here, bases = ctx.readout.base_se2(), np.asarray(ctx.table["base_candidates"])
    dist = np.linalg.norm(bases[:, :2] - here[:2], axis=1)
    base = bases[np.argsort(dist)[1]]
    assert reposition.relocate(ctx, base)
    assert ctx.info["relocation"] == "done", ctx.info.get("relocation_refusal")
    back = np.linalg.inv(se2_to_matrix(*base)) @ se2_to_matrix(*ctx.readout.base_se2())
    assert -max(reposition.GOAL_BACK) - 0.02 < back[0, 3] < -min(reposition.GOAL_BACK) + 0.02
    assert reposition.refused(ctx, base)
    env.close()


def test_walk_refused_for_its_goal_is_not_asked_again_from_elsewhere() -> None:
    """GraspReposition-v1 seed 0 with the hand 30 cm ahead of its start pose: the walk to the nearest
    other base is refused for the body's clearance at the goal, and so are both farther goals
    (``GOAL_BACK``). A refusal of the goal does not depend on the start, so ``reposition.relocate``
    ends there, refused, its kind in ``info``: the robot has not walked ``BACK_OFF`` back to ask again."""
    from expert.stages import command, reposition
    from toro_envs.locomotion import GOAL_BODY
    from toro_envs.spatial import se2_to_matrix

    env = gym.make("TORO/GraspReposition-v1", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    ctx = GraspExpert(env, ExpertConfig(find_table=False)).start(0)
    ahead = ctx.readout.pelvis_pose() @ se2_to_matrix(0.30, 0.0, 0.0) @ ctx.home_hand
    assert command.cartesian(ctx, command.hand_target(ctx), ahead, ctx.home_q, 0.5, grip=0.0)
    here, bases = ctx.readout.base_se2(), np.asarray(ctx.table["base_candidates"])
    base = bases[np.argsort(np.linalg.norm(bases[:, :2] - here[:2], axis=1))[1]]
    assert reposition.relocate(ctx, base)
    assert ctx.info["relocation"] == "refused" and ctx.info["relocation_refusal_kind"] == GOAL_BODY
    assert ctx.info["relocations"] == 0  # no walk: neither the farther goals nor a step back
    assert np.linalg.norm(ctx.readout.base_se2()[:2] - here[:2]) < 0.01
    env.close()
