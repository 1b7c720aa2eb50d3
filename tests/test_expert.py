"""The scripted expert end to end (real MuJoCo, pinocchio, piqp, open3d, OMPL), and the evaluation CLI."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest

import toro_envs  # noqa: F401
from expert.config import WALK_CUBE, ExpertConfig
from expert.evaluate import main as evaluate_main
from expert.evaluate import run as evaluate_run
from expert.evaluate import wilson
from expert.policy import GraspExpert
from expert.stages import act, command, perceive, plan, reposition
from expert.stages.plan import GraspPlan

#: Env steps the end-to-end episode may take (10 s simulated at 20 ms; the episode takes about
#: 8 s: 7.96 s with the old IK race, 8.2 s with Newton alone).
STEP_BUDGET = 500


def test_expert_grasps_a_sphere_in_reach() -> None:
    """Seed 2 of TORO/Grasp-v0: an apple-like sphere on the rectangular table, within reach. The
    episode is bounded by an explicit step budget (10 s simulated), far below the env's limit."""
    env = gym.make("TORO/Grasp-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    expert = GraspExpert(env, ExpertConfig(max_steps=STEP_BUDGET))
    log = expert.run(2)
    u = env.unwrapped
    assert u.object_spec.kind == "sphere"
    assert log.success, (log.failure, log.outcomes, log.plan_failures)
    assert log.outcomes == ["success"] and log.attempts == 1 and log.failure == ""
    assert log.object_kind == "sphere" and log.relocations == 0
    assert log.grasps_generated > log.grasps_collision_free >= log.grasps_reachable > 0
    assert log.grasps_executable == 1 and not log.fell and log.termination == ""
    # The referee: the sphere is up in the hand, clear of the table top.
    lifted = u.data.xpos[u.object_body][2] - (u.episode.scene.table_height + u.object_spec.size[0])
    assert lifted > 0.05, lifted
    # The simulated time is the steps taken: the transit, approach, closure and lift take over 2 s.
    assert 2.0 < log.sim_s <= STEP_BUDGET * u.dt + 1e-9
    env.close()


def test_expert_step_budget_ends_the_episode() -> None:
    env = gym.make("TORO/Grasp-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    log = GraspExpert(env, ExpertConfig(max_steps=20)).run(2)
    assert not log.success and log.failure == "step budget" and log.sim_s == pytest.approx(20 * env.unwrapped.dt)
    with pytest.raises(ValueError, match="max_steps"):
        ExpertConfig(max_steps=0)
    env.close()


def test_expert_needs_the_setpoint_interface() -> None:
    env = gym.make("TORO/Grasp-v0")
    with pytest.raises(ValueError, match="wbc_setpoint"):
        GraspExpert(env)
    with pytest.raises(ValueError, match="baseline"):
        ExpertConfig(baseline="oracle")
    with pytest.raises(ValueError, match="ik_iterations"):
        ExpertConfig(ik_iterations=0)


def test_wilson_interval() -> None:
    lo, hi = wilson(9, 10)
    assert lo < 0.9 < hi and 0.55 < lo < 0.6 and hi > 0.98
    assert wilson(0, 0) == (0.0, 0.0)


def test_evaluate_cli_writes_tables_and_resumes(tmp_path) -> None:
    out = tmp_path / "eval"
    evaluate_main(["--env", "TORO/Grasp-v0", "--episodes", "1", "--seed", "3", "--out", str(out)])
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 1 and rows[0]["seed"] == "3" and rows[0]["baseline"] == "full"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["by_baseline"]["full"]["episodes"] == 1
    assert "| full |" in (out / "table.md").read_text()
    for table in (out / "table.md").read_text().split("\n\n"):  # every row as wide as its header (Markdown)
        widths = {line.count("|") for line in table.splitlines() if line.startswith("|")}
        assert len(widths) <= 1, table
    assert (out / "success_by_kind.png").stat().st_size > 1000
    # A second run with one more episode keeps the finished one and adds only the new seed.
    evaluate_main(["--env", "TORO/Grasp-v0", "--episodes", "2", "--seed", "3", "--out", str(out)])
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert [r["seed"] for r in rows] == ["3", "4"]
    assert np.isfinite(float(rows[1]["wall_s"]))
    # Each run into the folder leaves its provenance; the configuration stays the comparable part.
    config = json.loads((out / "run_config.json").read_text())
    assert {k: v for k, v in config.items() if k != "runs"} == {"env": "TORO/Grasp-v0", "env_kwargs": {},
                                                                 "find_table": True}
    assert len(config["runs"]) == 2 and all(r["packages"]["mujoco"] and r["date"] for r in config["runs"])
    # Another baseline run into the same folder joins the table instead of replacing it.
    evaluate_main(["--env", "TORO/Grasp-v0", "--episodes", "1", "--seed", "3", "--out", str(out),
                   "--baseline", "nearest_base"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["by_baseline"]["full"]["episodes"] == 2 and summary["by_baseline"]["nearest_base"]["episodes"] == 1
    # Episodes of another env configuration never mix into the same folder.
    with pytest.raises(ValueError, match="another configuration"):
        evaluate_main(["--env", "TORO/Grasp-v0", "--episodes", "2", "--seed", "3", "--out", str(out),
                       "--env-kwargs", '{"table_height": [0.9, 0.9]}'])


def test_evaluate_cli_rejects_bad_arguments_before_writing(tmp_path, capsys) -> None:
    """A bad --env-kwargs, --weights or --baseline is a usage error that names it, and the output folder
    stays unwritten (a run_config.json of a run that never started would refuse the corrected rerun)."""
    out = tmp_path / "eval"
    weights = tmp_path / "weights.json"
    weights.write_text('{"format": "something else"}')
    cases = [(["--env-kwargs", '{"not_an_argument": 1}'], "not_an_argument"),
             (["--env-kwargs", '{"obs_mode": "state"}'], "may not set obs_mode"),
             (["--env-kwargs", "[0.4]"], "JSON object"),
             (["--env-kwargs", '{"table": "kitchen"}'], "table='kitchen' is not valid"),
             (["--env-kwargs", '{"table_height": 0.9}'], r"table_height must be (min, max)"),
             (["--weights", str(tmp_path / "missing.json")], "no such file"),
             (["--weights", str(weights)], "not a weights file"),
             (["--baseline", "nonsense"], "invalid choice: 'nonsense'")]
    for args, message in cases:
        with pytest.raises(SystemExit):
            evaluate_main(["--env", "TORO/Grasp-v0", "--episodes", "1", "--out", str(out), *args])
        assert message in capsys.readouterr().err, args
    with pytest.raises(ValueError, match="not_an_argument"):
        evaluate_run("TORO/Grasp-v0", 1, 0, out, ["full"], False, {"not_an_argument": 1})
    assert not out.exists()


def test_the_uncertainty_cube_follows_the_locomotion() -> None:
    """Algorithm 1's cube: the paper's 20 cm where the robot is put at its base with that error (v0,
    ``relocate``), the walks' measured error where it walks (v1)."""
    for env_id, expected in (("TORO/GraspReposition-v0", 0.20), ("TORO/GraspReposition-v1", WALK_CUBE)):
        env = gym.make(env_id, obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
        ctx = GraspExpert(env, ExpertConfig(find_table=False)).start(0)
        assert reposition.uncertainty_cube(ctx) == pytest.approx(expected), env_id
        env.close()
    assert WALK_CUBE < 0.20
    with pytest.raises(ValueError, match="walk_cube must be positive"):
        ExpertConfig(walk_cube=0.0)


def test_stages_on_one_context() -> None:
    """Seed 2 of TORO/Grasp-v0, stage by stage on the episode's context: perception finds the
    sphere where it is (the referee's check), its grasps are counted in the log, and a top grasp
    is pressed down only as far as the hand stays clear of the table; a failed attempt is
    recovered from."""
    env = gym.make("TORO/Grasp-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    expert = GraspExpert(env)
    ctx = expert.start(2)
    assert ctx.readout is env.unwrapped.readout and ctx.table["base_candidates"] is not None
    primitive, scene = perceive.perceive(ctx)
    u = env.unwrapped
    assert primitive is not None and primitive.kind == "sphere" and ctx.steps == ctx.config.camera_settle + 2
    assert np.linalg.norm(primitive.pose[:3, 3] - u.data.xpos[u.object_body]) < 0.02
    ctx.scene, ctx.target = scene, primitive
    grasps = plan.candidate_grasps(ctx, primitive, scene)
    selection = plan.select(ctx, grasps, primitive, scene)
    assert ctx.log.grasps_generated == len(grasps) > ctx.log.grasps_collision_free > 0
    top = int(np.argmin(grasps.poses[:, 2, 2]))
    pose = act.pressed(ctx, grasps.poses[top])
    moved = (pose[:3, 3] - grasps.poses[top][:3, 3]) @ grasps.poses[top][:3, 2]
    assert 0.0 <= moved <= ctx.config.press + 1e-12
    side = grasps.poses[int(np.argmax(grasps.poses[:, 2, 2]))]
    np.testing.assert_array_equal(act.pressed(ctx, side), side)  # not from above: not pressed
    assert len(selection.order) == int((selection.collision_free & selection.reachable).sum())
    # Recovery after a failed attempt (nothing closed on): the open hand stays open, then backs off
    # to the pre-grasp in back_off_time.
    q, hand = command.chain_q(ctx), command.hand_target(ctx)
    pre = hand.copy()
    pre[2, 3] += 0.05
    failed = GraspPlan(index=0, motion=None, q_pre=q, q_grasp=q, grasp_pose=hand, pre_pose=pre)
    steps = ctx.steps
    assert act.recover(ctx, failed)
    cfg = ctx.config
    assert ctx.steps - steps == cfg.open_min_steps + 1 + round(cfg.back_off_time / ctx.dt)
    np.testing.assert_allclose(command.hand_target(ctx), pre, atol=1e-9)
    np.testing.assert_allclose(ctx.last_command["hand_pos"], pre[:3, 3], atol=1e-12)
    env.close()


def test_base_rules_choose_bases_the_object_is_reachable_from() -> None:
    """A sphere placed in the work area of the candidate base farthest from the start: the
    ``nearest_base`` rule goes there, and the rules that read the map go to a base from where
    the map has at least one of its grasps reachable."""
    from types import SimpleNamespace

    from expert.base_placement import hip_frames, rank_bases
    from expert.grasps import plan_grasps
    from expert.perception.primitives import Primitive
    from toro_envs.spatial import se2_to_matrix

    env = gym.make("TORO/GraspReposition-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    expert = GraspExpert(env)
    ctx = expert.start(0)
    cands = np.asarray(ctx.table["base_candidates"])
    far = int(np.argmax(np.linalg.norm(cands[:, :2] - ctx.readout.base_se2()[:2], axis=1)))
    pose = np.eye(4)
    pose[:2, 3] = se2_to_matrix(*cands[far])[:2, :2] @ np.array(env.unwrapped.gaze_xy) + cands[far, :2]
    height = ctx.table["height"]
    pose[2, 3] = height + 0.04
    sphere = Primitive(kind="sphere", pose=pose, size=np.array([0.04]))
    ctx.target = sphere
    grasps = plan_grasps(sphere, expert.parts.hand, support_plane=[0.0, 0.0, 1.0, -height])
    selection = SimpleNamespace(collision_free=np.ones(len(grasps), dtype=bool))
    np.testing.assert_allclose(reposition.choose_base(ctx, grasps, selection, rule="nearest_base"), cands[far])
    hips = hip_frames(cands, ctx.readout.pelvis_pose()[2, 3])
    cmap = expert.parts.cmap
    for rule in ("full", "single_grasp", "no_cube"):
        base = reposition.choose_base(ctx, grasps, selection, rule=rule)
        j = int(np.flatnonzero(np.all(np.isclose(cands, base), axis=1))[0])
        assert np.linalg.norm(cands[j, :2] - pose[:2, 3]) < 1.0, rule
        assert rank_bases(cmap, grasps.poses, hips[j : j + 1], cube=cmap.resolution)[0] > 0, rule
    assert ctx.log.rank_bases_s > 0
    with pytest.raises(ValueError, match="chooses no base"):
        reposition.choose_base(ctx, grasps, selection, rule="no_reposition")
    env.close()


def test_thumb_geometry_and_grasp_shifts() -> None:
    """The thumb closes beside the fingers (y_tcp < 0): narrow objects are grasped off the TCP so
    that it lands on them; tall faces and spheres as documented."""
    from expert.grasps import HandSpec, plan_grasps, shift_grasps, thumb_shifts
    from expert.hand import HandModel
    from expert.perception.primitives import Primitive

    thumb_y, offset = HandModel.from_mjcf().thumb_geometry()
    assert -0.04 < thumb_y < -0.025 and 0.01 < offset < 0.02
    hand = HandSpec.ilimb(safe_edge_distance=0.008)
    pose = np.eye(4)
    pose[2, 3] = 0.9 + 0.045
    box = Primitive(kind="box", pose=pose, size=np.array([0.046, 0.045, 0.09]))
    g = plan_grasps(box, hand, support_plane=[0, 0, 1, -0.9])
    shifts = thumb_shifts(g, box, offset, thumb_y)
    top = g.regions == "face_+z"
    assert top.any() and np.allclose(shifts[top], offset)  # 4.5 cm wide: the thumb needs the whole shift
    side = ~top
    down = g.poses[:, 2, 1] > 0.5  # y_tcp up: the thumb on the box's long lower part
    assert np.allclose(shifts[side & down], 0.0) and np.all(shifts >= 0) and np.all(shifts <= offset + 1e-12)
    moved = shift_grasps(g, shifts)
    np.testing.assert_allclose(moved.poses[:, :3, 3] - g.poses[:, :3, 3], shifts[:, None] * g.poses[:, :3, 1])
    np.testing.assert_allclose(moved.pregrasp_poses[:, :3, 3] - g.pregrasp_poses[:, :3, 3],
                               shifts[:, None] * g.poses[:, :3, 1])
    np.testing.assert_array_equal(moved.poses[:, :3, :3], g.poses[:, :3, :3])
    ball = Primitive(kind="sphere", pose=pose, size=np.array([0.035]))
    gb = plan_grasps(ball, hand)
    assert np.allclose(thumb_shifts(gb, ball, offset, thumb_y), offset)
