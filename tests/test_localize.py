"""The expert finds the table by its AprilTag (issue 15): in the real renderer and detector, never
from the env's true table frame; a tag it cannot see gives "table not found" with the reason."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import mujoco
import numpy as np

import toro_envs  # noqa: F401  (registers the ids)
from expert.config import ExpertConfig
from expert.policy import GraspExpert
from toro_envs.envs.base import TableSemantics
from toro_envs.spatial import matrix_to_se2, se2_to_matrix

#: Tolerance of the localized table frame against the truth [m], [deg] (bench_tags: <= 2 mm at 1.5 m).
POS_TOL, YAW_TOL_DEG = 0.01, 1.0
#: The fallback detector's table frame near the tag (GraspClutter-v0 seed 402, 0.8-1.2 m) [m]
#: (bench_tags: opencv's at most 3.5 mm at 0.8 m).
FALLBACK_POS_TOL = 0.005
#: A table frame taken from a partly hidden tag is at least this far off [m] (seed 392: centimetres).
HIDDEN_TAG_POS_ERROR = 0.02
#: Timing columns of a log (they differ between runs).
TIMES = ("perception_s", "planning_s", "rank_bases_s", "localize_s", "wall_s")


def _make() -> gym.Env:
    return gym.make("TORO/GraspReposition-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)


class _MovedTable(gym.Wrapper):
    """Reports a table frame (and bases, marker) 0.5 m and 0.3 rad away from the truth in ``info``."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        t = dict(info["table"])
        off = se2_to_matrix(0.5, -0.3, 0.3)
        t["frame"], t["marker"] = off @ t["frame"], off @ t["marker"]
        t["base_candidates"] = np.array([matrix_to_se2(off @ se2_to_matrix(*b)) for b in t["base_candidates"]])
        return obs, {**info, "table": TableSemantics(**t)}


class _HiddenTag(gym.Wrapper):
    """The table's tag sunk under the table top after every reset (nothing of it can be seen)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        u = self.env.unwrapped
        u.model.geom_pos[u.model.geom("table_tag").id, 2] -= 0.2
        mujoco.mj_forward(u.model, u.data)
        return obs, info


def test_expert_finds_the_table_by_its_tag() -> None:
    """The table frame and candidate bases from the tag in the 640 x 480 head image lie within
    POS_TOL / YAW_TOL_DEG of the truth."""
    env = _make()
    ctx = GraspExpert(env, ExpertConfig(find_table=True)).start(4)
    truth = env.unwrapped.table_info()
    assert ctx.table is not None and ctx.log.sightings == 1
    err = np.linalg.inv(truth["frame"]) @ ctx.table["frame"]
    assert np.linalg.norm(err[:3, 3]) < POS_TOL
    assert abs(np.degrees(np.arctan2(err[1, 0], err[0, 0]))) < YAW_TOL_DEG
    assert np.allclose(ctx.table["base_candidates"][:, :2], truth["base_candidates"][:, :2], atol=POS_TOL)
    assert abs(ctx.table["height"] - truth["height"]) < POS_TOL
    assert env.unwrapped.head_rgb().shape == (480, 640, 3)  # the Xtion's colour resolution
    env.close()


def test_expert_uses_no_true_table_pose() -> None:
    """With the true table pose in ``info`` moved far away, the expert's episode (bounded) is the
    same, row for row: it reads only the table's name."""
    logs = []
    for env in (_make(), _MovedTable(_make())):
        logs.append(dataclasses.asdict(GraspExpert(env, ExpertConfig(max_steps=150, find_table=True)).run(4)))
        env.close()
    for log in logs:
        for k in TIMES:
            log.pop(k)
    assert logs[0] == logs[1]
    assert logs[0]["sightings"] >= 1


def test_hidden_tag_gives_table_not_found() -> None:
    """A tag that cannot be seen: the head searches, then the episode ends with the reason."""
    env = _HiddenTag(_make())
    log = GraspExpert(env, ExpertConfig(find_table=True)).run(4)
    assert not log.success and log.sightings == 0 and log.attempts == 0
    assert log.failure == "table not found: no tag36h11 tag in the image", log.failure
    env.close()


def _clutter_start(seed: int, backend: str):
    """GraspClutter-v0 at ``seed``: the expert's start (the search for the tag) with the ``backend``
    detector; its context and the true table frame."""
    from expert.perception.tags import TagDetector

    env = gym.make("TORO/GraspClutter-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    try:
        expert = GraspExpert(env, ExpertConfig(find_table=True))
        expert.parts = dataclasses.replace(expert.parts, tags=TagDetector(backend))
        return expert.start(seed), env.unwrapped.table_info()["frame"]
    finally:
        env.close()


def test_tag_beside_an_object_is_found_by_the_second_detector() -> None:
    """GraspClutter-v0 seed 402: from the start, an object stands at the tag's outline in the image;
    pupil finds no tag (the episode failed "table not found"), opencv on the same images does, and
    the table frame is within 5 mm."""
    ctx, _ = _clutter_start(402, "pupil")
    assert ctx.table is None and ctx.log.failure.startswith("table not found")
    ctx, truth = _clutter_start(402, "pupil+opencv")
    assert ctx.table is not None, ctx.log.failure
    assert np.linalg.norm(ctx.table["frame"][:3, 3] - truth[:3, 3]) < FALLBACK_POS_TOL


def test_partly_hidden_tag_is_not_used(monkeypatch) -> None:
    """GraspClutter-v0 seed 392: at the search's 9th look a sphere hides a corner of the tag; opencv
    decodes it, but its quad closes along the sphere. Without the face-up fit's residual check the
    table frame is taken from it, centimetres off; with it that sighting is rejected (no other look
    of the search sees the tag whole: "table not found")."""
    from expert.perception import tags

    ctx, truth = _clutter_start(392, "pupil+opencv")
    assert ctx.table is None and ctx.log.failure.startswith("table not found"), ctx.log.failure
    monkeypatch.setattr(tags, "MAX_REPROJECTION_PX", np.inf)
    ctx, truth = _clutter_start(392, "pupil+opencv")
    assert ctx.table is not None
    assert np.linalg.norm(ctx.table["frame"][:3, 3] - truth[:3, 3]) > HIDDEN_TAG_POS_ERROR


def test_tag_hidden_from_a_base_behind_a_perceived_object() -> None:
    """GraspClutter-v0 seed 362: seen from the start, a bottle (cylinder 0.20 m tall) stands 0.15 m
    from the tag toward the base at the table's other side (y = +0.65 m); from there the bottle
    hides the tag (the episode failed "table not found" there), from the bases at the table's end
    x = -0.55 m it does not; the ``nearest_base`` rule keeps off the hidden base."""
    from expert.stages import localize, perceive, reposition

    env = gym.make("TORO/GraspClutter-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    try:
        ctx = GraspExpert(env, ExpertConfig(find_table=True)).start(362)
        assert ctx.table is not None, ctx.log.failure
        ctx.target, ctx.scene = perceive.perceive(ctx)
        assert ctx.scene is not None and any(o.kind == "cylinder" for o in ctx.scene.objects)
        bases = np.asarray(ctx.table["base_candidates"])
        here = ctx.readout.base_se2()
        far = bases[np.argmax(np.linalg.norm(bases[:, :2] - here[:2], axis=1))]  # across the table
        assert localize.tag_hidden_from(ctx, far)
        ends = bases[bases[:, 0] - ctx.table["frame"][0, 3] < -0.4]
        assert len(ends) and not any(localize.tag_hidden_from(ctx, b) for b in ends)
        # nor from the table's other end (x = +0.55 m, facing back): the camera placed where it sits now
        # (looking at the work area) passed 8 mm from the bottle, under SIGHT_MARGIN; turned to the
        # tag from there, as the neck is when it looks for it, 20 mm
        others = bases[bases[:, 0] - ctx.table["frame"][0, 3] > 0.4]
        assert len(others) and not any(localize.tag_hidden_from(ctx, b) for b in others)
        def as_now(base: np.ndarray) -> float:  # the sight clearance with the camera as it sits now
            move = se2_to_matrix(*base) @ np.linalg.inv(se2_to_matrix(*here))
            return localize.sight_clearance(ctx, base, camera=(move @ ctx.readout.camera_pose())[:3, 3])

        nearest = min(others, key=as_now)
        assert as_now(nearest) < localize.SIGHT_MARGIN < localize.sight_clearance(ctx, nearest) - 0.005
        # the nearest_base rule keeps off a base where the tag would be hidden, as every rule: with the
        # target placed at the far base's work area (nearest there), it chooses the end's base
        work = se2_to_matrix(*far)[:2, :2] @ np.array(env.unwrapped.gaze_xy) + far[:2]
        pose = ctx.target.pose.copy()
        pose[:2, 3] = work
        ctx.target = dataclasses.replace(ctx.target, pose=pose)
        np.testing.assert_array_equal(reposition.nearest_base(ctx, np.stack([far, ends[0]])), ends[0])
        ctx.scene = None  # nothing perceived: nothing known to hide it
        assert not localize.tag_hidden_from(ctx, far)
    finally:
        env.close()
