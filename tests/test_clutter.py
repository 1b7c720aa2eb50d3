"""TORO/GraspClutter-v0: the target named among neighbours, neighbours knocked off the table."""

from __future__ import annotations

import colorsys

import gymnasium as gym
import numpy as np
import pytest

import toro_envs  # noqa: F401  (registers the ids)
from toro_envs.envs.clutter import COLOURS, NEAR_GAP
from toro_envs.scene import CLUTTER_TABLES, OBJECT_COLOURS, OBJECT_KINDS, TAG_CLEARANCE


@pytest.fixture(scope="module")
def env():
    e = gym.make("TORO/GraspClutter-v0", obs_mode="pointcloud", pointcloud_size=2048)
    yield e
    e.close()


def test_reset_names_the_target_among_neighbours(env) -> None:
    u = env.unwrapped
    seen_tables, near = set(), 0
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        target, others = u.object_spec, u.neighbour_specs
        assert 1 <= len(others) <= 4
        assert info["task"]["kind"] == target.kind and info["task"]["colour"] == target.colour
        assert info["task"]["text"] == f"the {target.colour} {target.kind}"
        assert info["task"]["description"] == {"target": {"kind": target.kind, "colour": target.colour}}
        pairs = [(o.kind, o.colour) for o in (target, *others)]
        assert len(set(pairs)) == len(pairs)  # the name is unique in the scene
        goal = obs["state"][-8:]
        assert goal[OBJECT_KINDS.index(target.kind)] == 1 and goal[3 + COLOURS.index(target.colour)] == 1
        assert goal.sum() == 2
        # every object rests on the top, inside its contour
        table = u.episode.scene
        inv = np.linalg.inv(table.table_frame)
        xy = np.array([(inv @ o.pose)[:2, 3] for o in (target, *others)])
        assert table.table.contains_xy(xy).all()
        # ... and off the table's tag, so that the head camera sees it (seed 3 put one on it before)
        radii = np.array([o.footprint_radius for o in (target, *others)])
        assert table.table.clear_of_tag(xy, radii).all()
        assert (table.table.tag_gap(xy) >= radii + TAG_CLEARANCE).all()
        d = u.data
        for body in (u.object_body, *u.neighbour_bodies):
            assert d.xpos[body][2] > table.table_height  # resting on it after the settle
        gaps = [np.linalg.norm(x - xy[0]) - target.footprint_radius - o.footprint_radius
                for x, o in zip(xy[1:], others, strict=True)]
        near += sum(g <= NEAR_GAP[1] + 1e-9 for g in gaps)
        seen_tables.add(info["table"]["name"])
        assert obs["colors"].shape == (2048, 3) and obs["colors"].dtype == np.uint8
        _, _, terminated, _, step_info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert step_info["neighbours_dropped"] == 0
    assert seen_tables <= set(CLUTTER_TABLES) and len(seen_tables) >= 2
    assert near >= 3  # neighbours stand beside the target, blocking some sides


def test_coloured_cloud_shows_the_target_in_its_colour(env) -> None:
    """The points on the target have its named hue (the camera renders the geoms' colours)."""
    u = env.unwrapped
    env.reset(seed=1, options={"table": "cafe_table", "object": {"kind": "box", "size": [0.06, 0.06, 0.08],
                                                                  "xy": [-0.15, 0.0], "colour": "blue"},
                               "neighbours": [{"kind": "sphere", "size": [0.04], "xy": [-0.15, 0.15],
                                               "colour": "yellow"}], "start_base": 0})
    pts, cols, mask = u.head_pointcloud_colours(None)
    assert mask.all() and len(pts) == len(cols)
    on = np.linalg.norm(pts[:, :2] - u.data.xpos[u.object_body][:2], axis=1) < 0.025
    on &= pts[:, 2] > u.episode.scene.table_height + 0.01
    assert on.sum() > 20
    hue = colorsys.rgb_to_hsv(*(np.median(cols[on], axis=0) / 255.0))[0]
    want = colorsys.rgb_to_hsv(*OBJECT_COLOURS["blue"])[0]
    assert abs(hue - want) < 0.05


def test_neighbour_pushed_off_the_table_ends_the_episode(env) -> None:
    """A neighbour at the edge, pushed outward in the simulator, falls: ``neighbour_dropped``."""
    u = env.unwrapped
    obs, _ = env.reset(seed=2, options={
        "table": "cafe_table", "object": {"kind": "box", "size": [0.05, 0.05, 0.08], "xy": [-0.1, 0.0]},
        "neighbours": [{"kind": "box", "size": [0.05, 0.05, 0.06], "xy": [0.22, 0.0], "colour": "green"}]})
    body = u.neighbour_bodies[0]
    dof = u.model.body_dofadr[body]
    u.data.qvel[dof] = 1.5  # +x, toward the far edge 0.08 m away [m/s]
    hold = np.zeros(env.action_space.shape, np.float32)  # stand still, no relocation
    reason = None
    for _ in range(40):
        _, _, terminated, _, info = env.step(hold)
        if terminated:
            reason = info["termination"]
            break
    assert reason == "neighbour_dropped"
    assert info["neighbours_dropped"] == 1
    assert u.data.xpos[u.object_body][2] > u.episode.scene.table_height  # the target stayed


def test_bad_neighbour_options_raise() -> None:
    with pytest.raises(ValueError, match="neighbours must be a range"):
        gym.make("TORO/GraspClutter-v0", neighbours=(3, 1))
    e = gym.make("TORO/GraspClutter-v0")
    with pytest.raises(ValueError, match="misses keys"):
        e.reset(seed=0, options={"neighbours": [{"kind": "box"}]})
    with pytest.raises(ValueError, match="unknown object colour"):
        e.reset(seed=0, options={"neighbours": [{"kind": "box", "size": [0.05] * 3, "xy": [0, 0], "colour": "teal"}]})
    e.close()


def test_v1_is_v0_with_walking() -> None:
    """GraspClutter-v1: v0's scenes for the same seeds, 3000 steps, and its relocation requests go to the walk
    (a goal in the table's top is refused by the walk's planner, as in GraspReposition-v1)."""
    from toro_envs.locomotion import GOAL_INSIDE
    from toro_envs.spatial import quat_wxyz

    v0 = gym.make("TORO/GraspClutter-v0", action_mode="wbc_setpoint")
    v1 = gym.make("TORO/GraspClutter-v1", action_mode="wbc_setpoint")
    _, info0 = v0.reset(seed=7)
    _, info1 = v1.reset(seed=7)
    assert info1["task"] == info0["task"] and v1.spec.max_episode_steps == 3000
    np.testing.assert_array_equal(v1.unwrapped.data.qpos, v0.unwrapped.data.qpos)
    u = v1.unwrapped
    assert u.locomotion.name == "walk" and v0.unwrapped.locomotion.name == "relocate"
    targets, hand = u.targets, u.targets.hands[0]
    action = {"com": targets.com.copy(), "com_quat": quat_wxyz(targets.base_rot), "hand_pos": hand[:3, 3].copy(),
              "hand_quat": quat_wxyz(hand[:3, :3]), "hand_vel": np.zeros(6), "posture": targets.posture[u._chain_idx],
              "grip": np.zeros(1), "gaze": u.gaze_point(), "relocate": np.ones(1),
              "base_pose": np.array([*info1["table"]["frame"][:2, 3], 0.0])}  # the table's centre
    _, _, terminated, _, info = v1.step(action)
    assert info["locomotion"] == "walk" and info["relocation"] == "refused" and not terminated
    assert info["relocation_refusal_kind"] == GOAL_INSIDE
    v0.close()
    v1.close()
