"""The expert on the cluttered task: the named target found among neighbours by kind and colour,
grasp-selection features and weights files."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import toro_envs  # noqa: F401  (registers the ids)
from expert.perception import load_description, parse_scene
from expert.perception.colour import colour_name
from expert.selection import FEATURES, SelectionWeights

SCENE = {"table": "cafe_table", "start_base": 0,
         "object": {"kind": "box", "size": [0.05, 0.06, 0.08], "xy": [-0.12, -0.02], "colour": "blue"},
         "neighbours": [{"kind": "box", "size": [0.06, 0.05, 0.10], "xy": [-0.13, 0.11], "colour": "yellow"},
                        {"kind": "sphere", "size": [0.04], "xy": [-0.01, -0.05], "colour": "blue"},
                        {"kind": "cylinder", "size": [0.03, 0.12], "xy": [-0.14, -0.15], "colour": "red"}]}


@pytest.fixture(scope="module")
def env():
    e = gym.make("TORO/GraspClutter-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    yield e
    e.close()


def test_colour_names() -> None:
    assert colour_name([200, 30, 30]) == "red"
    assert colour_name([40, 80, 210]) == "blue"
    assert colour_name([128, 128, 128]) is None  # grey
    assert colour_name([168, 128, 90]) is None  # the tables' wood: orange, between red and yellow
    assert colour_name([5, 5, 20]) is None  # too dark


def test_description_names_the_target_and_rejects_bad_ones() -> None:
    d = load_description({"target": {"kind": "box", "colour": "blue"}})
    assert (d.target_kind, d.target_colour) == ("box", "blue")
    assert load_description(None).target_kind is None
    with pytest.raises(ValueError, match="target.kind"):
        load_description({"target": {"kind": "mug"}})
    with pytest.raises(ValueError, match="target.colour"):
        load_description({"target": {"kind": "box", "colour": "teal"}})
    with pytest.raises(ValueError, match="unknown key"):
        load_description({"target": {"kind": "box", "size": 3}})


def test_parse_scene_finds_the_named_target_among_neighbours(env) -> None:
    """Rendered cloud and colours: the blue box, not the yellow box beside it nor the blue sphere."""
    _, info = env.reset(seed=0, options=SCENE)
    u = env.unwrapped
    pts, cols, _ = u.head_pointcloud_colours(None)
    scene = parse_scene(pts, info["task"]["description"], viewpoint=u.readout.camera_pose()[:3, 3], colours=cols)
    assert scene.target is not None, scene.target_reason
    assert scene.target.kind == "box" and scene.target.colour == "blue"
    assert np.linalg.norm(scene.target.pose[:2, 3] - u.data.xpos[u.object_body][:2]) < 0.03
    assert {o.colour for o in scene.objects} >= {"blue", "yellow"}
    # asking for what is not there says so and names what was seen
    missing = parse_scene(pts, {"target": {"kind": "sphere", "colour": "green"}}, colours=cols)
    assert missing.target is None and "no green sphere" in missing.target_reason
    with pytest.raises(ValueError, match="one RGB per point"):
        parse_scene(pts, colours=cols[:-1])


def test_expert_perceives_the_named_target(env) -> None:
    """The expert's PERCEIVE stage makes the named object its target, its neighbours obstacles."""
    from expert.policy import GraspExpert
    from expert.stages import perceive, plan

    opts = {**SCENE, "object": {**SCENE["object"], "colour": "yellow", "xy": [-0.13, 0.11]},
            "neighbours": [{**SCENE["neighbours"][0], "colour": "blue", "xy": [-0.12, -0.02]}]}

    class Fixed(gym.Wrapper):
        def reset(self, *, seed=None, options=None):
            return self.env.reset(seed=seed, options=opts)

    # the fixed objects stand at the edge of the tag's plate and hide it: the table's frame from info
    from expert.config import ExpertConfig

    ctx = GraspExpert(Fixed(env), ExpertConfig(find_table=False)).start(3)
    assert ctx.task["text"] == "the yellow box"
    target, scene = perceive.perceive(ctx)
    u = env.unwrapped
    assert target is not None and target.colour == "yellow"
    assert np.linalg.norm(target.pose[:2, 3] - u.data.xpos[u.object_body][:2]) < 0.03
    ctx.scene, ctx.target = scene, target
    others = [o for o, _ in plan.keep_out_objects(ctx, target)[1:]]
    assert any(np.linalg.norm(o.pose[:2, 3] - u.data.xpos[u.neighbour_bodies[0]][:2]) < 0.03 for o in others)


# --- weights ------------------------------------------------------------------------------------
def test_weights_file_round_trip_and_validation(tmp_path) -> None:
    w = SelectionWeights(capability=0.5, closeness=0.2, clearance=0.3)
    path = tmp_path / "w.json"
    w.save(path, made_by={"command": "test", "episodes": 0})
    assert SelectionWeights.load(path) == w
    np.testing.assert_array_equal(SelectionWeights.from_vector(w.vector()).vector(), w.vector())
    data = json.loads(path.read_text())

    def bad(patch: dict, match: str) -> None:
        p = tmp_path / "bad.json"
        p.write_text(json.dumps({**data, **patch}))
        with pytest.raises(ValueError, match=match) as err:
            SelectionWeights.load(p)
        assert "bad.json" in str(err.value)

    bad({"weights": {"capability": 1.0, "grip": 2.0}}, "unknown features")
    bad({"weights": {"capability": -1.0}}, ">= 0")
    bad({"weights": {"capability": "high"}}, "must be a number")
    bad({"format": "something else"}, "not a weights file")
    bad({"made_by": None}, "made_by")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        SelectionWeights.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="no such file"):
        SelectionWeights.load(tmp_path / "none.json")


def test_evaluate_rejects_a_bad_weights_file(tmp_path, capsys) -> None:
    """A weights file that is not one is a usage error naming it, before anything is written into --out."""
    from expert.evaluate import main

    p = tmp_path / "weights.json"
    p.write_text("[1, 2]")
    out = tmp_path / "out"
    with pytest.raises(SystemExit):
        main(["--env", "TORO/GraspClutter-v0", "--episodes", "1", "--weights", str(p), "--out", str(out)])
    assert "weights.json" in capsys.readouterr().err and not out.exists()


def test_features_and_quality(env) -> None:
    """The paper's weights give exactly 0.7 capability + 0.3 closeness; a feature weight changes the
    ranking toward what the feature measures; every feature lies in [0, 1]."""
    from expert.grasps import HandSpec, plan_grasps
    from expert.hand import HandModel
    from expert.perception import Primitive
    from expert.selection import HandSpheres, grasp_features

    hand = HandModel.from_mjcf()
    spec = HandSpec.from_hand(hand)
    plane = None
    at = np.eye(4)
    at[:3, 3] = [0.5, 0.0, 0.94]
    box = Primitive("box", at, [0.05, 0.06, 0.08])
    beside = at.copy()
    beside[1, 3] = 0.09
    neighbour = Primitive("sphere", beside, [0.04])
    grasps = plan_grasps(box, spec)
    spheres = HandSpheres.from_model(hand)
    feats = grasp_features(grasps, ("clearance", "opening_margin"), spheres, plane, [neighbour], None,
                           spec.max_opening)
    for name, f in feats.items():
        assert f.shape == (len(grasps),) and np.all((f >= 0) & (f <= 1)), name
    assert feats["clearance"].min() < feats["clearance"].max()  # the side toward the sphere is tighter
    with pytest.raises(ValueError, match="support plane"):
        grasp_features(grasps, ("top_down",), spheres)
    base = {"capability": np.linspace(0, 1, len(grasps)), "closeness": np.linspace(1, 0, len(grasps)), **feats}
    paper = SelectionWeights()
    np.testing.assert_array_equal(paper.quality(base), 0.7 * base["capability"] + 0.3 * base["closeness"])
    tilted = SelectionWeights(capability=0.0, closeness=0.0, clearance=1.0)
    assert np.argmax(tilted.quality(base)) == np.argmax(feats["clearance"])
    assert set(FEATURES) == {"capability", "closeness", *paper.used(), "top_down", "height", "clearance",
                             "opening_margin"}


def test_shipped_paper_weights_file_is_the_default() -> None:
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "expert" / "weights" / "paper.json"
    assert SelectionWeights.load(path) == SelectionWeights()
