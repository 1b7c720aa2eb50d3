"""Learned grasp-selection weights (issue 16 item 3): recorded outcomes replay exactly, the score of a
weight vector on a hand-made record, Optuna on it, ``TORO/GraspWeights-v0`` through ``gymnasium.make``,
and the shipped weights files."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import toro_envs  # noqa: F401 - registers the ids
from expert.outcomes import (
    SceneRecord,
    execute_candidate,
    execute_forked,
    fork_run,
    interleaved,
    load_records,
    physics_state,
    save_records,
    state_sha,
)
from expert.selection import FEATURES, SelectionWeights
from expert.tune_weights import best_weights, outcome_spread, scene_score, score, tune_optuna
from expert.weights_env import weights_from_action

ROOT = Path(__file__).resolve().parents[1]
#: A scene of GraspClutter-v0 whose decision comes within seconds (no relocation needed).
REPLAY_SEED = 100


def _record(seed: int, features, executable, success, status: str = "decided") -> SceneRecord:
    n = len(executable)
    return SceneRecord(seed, status, np.arange(n), np.asarray(features, float), np.asarray(executable, np.int8),
                       np.asarray(success, np.int8), np.array([""] * n, "<U64"), np.array([""] * n, "<U128"),
                       np.zeros(3), 1.0)


def _feature_rows(*rows: dict) -> np.ndarray:
    return np.array([[r.get(f, 0.0) for f in FEATURES] for r in rows])


def _step_reward(env, action) -> dict:
    _, reward, _, _, info = env.step(action)
    return {"reward": reward, "outcome": info["outcome"]}


def test_a_saved_decision_replays_a_grasp_outcome_exactly() -> None:
    """Two forked executions of the same grasp from the decision, and the execution in this process
    after them, give the same outcome and the same final object poses to the bit; each child
    started from the decision's physics state (``mj_getState``). The decision is reached by
    ``TORO/GraspWeights-v0`` in ``mode="simulate"``, whose step with the paper's weights (in a third
    child) executes that grasp with the same outcome."""
    env = gym.make("TORO/GraspWeights-v0", mode="simulate", seeds=[REPLAY_SEED])
    _, info = env.reset(seed=0)
    decision, ctx = env.unwrapped.decision
    assert info == {"scene_seed": REPLAY_SEED, "decided": True}, ctx.log.failure
    clutter = ctx.env
    before = physics_state(clutter)
    first = execute_forked(ctx, decision.chosen)
    second = execute_forked(ctx, decision.chosen)
    stepped = fork_run(lambda: _step_reward(env, np.zeros(len(FEATURES))))
    assert np.array_equal(physics_state(clutter), before)  # the children changed nothing here
    here = execute_candidate(ctx, decision.chosen)
    env.close()
    assert first.start_state_sha == second.start_state_sha == here.start_state_sha == state_sha(before)
    assert first.outcome == second.outcome == here.outcome
    assert first.object_qpos == second.object_qpos == here.object_qpos
    assert first.sim_s == here.sim_s > 1.0
    assert stepped == {"reward": float(first.success), "outcome": first.outcome}


def test_scene_score_ranks_passes_over_and_breaks_ties() -> None:
    feats = _feature_rows({"capability": 0.9}, {"capability": 0.5, "closeness": 1.0}, {"closeness": 0.2})
    rec = _record(0, feats, executable=[1, 1, 1], success=[0, 1, 1])
    paper = SelectionWeights()  # 0.63, 0.65, 0.06: grasp 1 first
    assert scene_score(rec, paper) == (1.0, True)
    cap = SelectionWeights.from_vector(np.eye(len(FEATURES))[0])  # grasp 0 first: it failed
    assert scene_score(rec, cap) == (0.0, True)
    # grasp 0 planned and not executable: passed over, the next (grasp 1) counts
    assert scene_score(_record(0, feats, [0, 1, 1], [-1, 1, 1]), cap) == (1.0, True)
    # grasp 0 never tried: not known, so the first executed (grasp 1) counts, but not covered
    assert scene_score(_record(0, feats, [-1, 1, 1], [-1, 1, 1]), cap) == (1.0, False)
    # ties: the lower grasp index first
    tie = _record(0, _feature_rows({"height": 1.0}, {"height": 1.0}), [1, 1], [0, 1])
    assert scene_score(tie, SelectionWeights.from_vector(np.eye(len(FEATURES))[3]))[0] == 0.0
    # no decision, or nothing executed: 0 for every weight vector
    assert scene_score(_record(0, np.zeros((0, len(FEATURES))), [], [], status="perception: x"), paper) == (0.0, True)
    assert scene_score(_record(0, feats, [0, 0, 0], [-1, -1, -1]), paper) == (0.0, True)


def test_score_spread_and_optuna_on_a_handmade_record() -> None:
    """Scenes where the paper's weights pick a grasp that fails and ``clearance`` tells the one that
    works: Optuna finds weights that beat the paper's on them."""
    good, bad = {"clearance": 1.0, "capability": 0.3}, {"clearance": 0.0, "capability": 0.9, "closeness": 0.8}
    recs = [_record(s, _feature_rows(bad, good), [1, 1], [0, 1]) for s in range(4)]
    recs.append(_record(9, _feature_rows(good), [1], [1]))
    assert score(recs, SelectionWeights()) == {"score": 0.2, "covered": 1.0, "scenes": 5, "successes": 1}
    spread = outcome_spread(recs)
    assert spread["outcomes_differ"] == 4 and spread["oracle_successes"] == 5 and spread["paper_successes"] == 1
    study = tune_optuna(recs, trials=25, sampler="tpe", seed=0)
    assert study.trials[0].value == pytest.approx(0.2)  # the first trial: the paper's weights
    assert study.best_value == 1.0
    best, number = best_weights(study)
    assert best.clearance > 0 and study.trials[number].value == 1.0


def test_records_round_trip_and_a_bad_file_is_named(tmp_path: Path) -> None:
    feats = _feature_rows({"capability": 0.9}, {"closeness": 1.0})
    recs = [_record(3, feats, [1, 0], [1, -1]), _record(4, np.zeros((0, len(FEATURES))), [], [], "perception: no")]
    path = tmp_path / "o.npz"
    save_records(path, recs, {"command": "test"})
    back, made_by = load_records(path)
    assert made_by == {"command": "test"} and [r.seed for r in back] == [3, 4] and back[1].status == "perception: no"
    np.testing.assert_array_equal(back[0].features, feats)
    np.testing.assert_array_equal(back[0].executable, [1, 0])
    with pytest.raises(ValueError, match="no such file.*python -m expert.record_outcomes"):
        load_records(tmp_path / "none.npz")
    unsorted = _record(5, feats, [1, 1], [1, 0])
    unsorted.grasp_index = np.array([4, 2])
    save_records(tmp_path / "unsorted.npz", [unsorted], {"command": "test"})
    with pytest.raises(ValueError, match="grasp indices of seed 5 are not ascending"):
        load_records(tmp_path / "unsorted.npz")
    np.savez(tmp_path / "bad.npz", a=np.zeros(1))
    with pytest.raises(ValueError, match="bad.npz.*not a grasp-outcomes file"):
        load_records(tmp_path / "bad.npz")
    (tmp_path / "text.npz").write_text("not an npz")  # np.load's own error named neither the file nor the fix
    with pytest.raises(ValueError, match="text.npz.*not a grasp-outcomes file.*python -m expert.record_outcomes"):
        load_records(tmp_path / "text.npz")
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(ValueError, match="array.npy.*one array"):
        load_records(tmp_path / "array.npy")


def test_grasp_weights_env_through_gymnasium_make(tmp_path: Path) -> None:
    feats = _feature_rows({"capability": 0.9}, {"capability": 0.2, "clearance": 1.0})
    path = tmp_path / "o.npz"
    save_records(path, [_record(7, feats, [1, 1], [0, 1])], {"command": "test"})
    env = gym.make("TORO/GraspWeights-v0", outcomes=str(path))
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and info["scene_seed"] == 7
    _, reward, terminated, truncated, info = env.step(np.zeros(len(FEATURES), np.float32))
    assert (reward, terminated, truncated) == (0.0, True, False)  # the paper's weights: grasp 0, failed
    np.testing.assert_allclose(info["weights"], SelectionWeights().vector())
    env.reset()
    clearance_up = np.zeros(len(FEATURES), np.float32)
    clearance_up[FEATURES.index("clearance")] = 1.0
    assert env.step(clearance_up)[1] == 1.0
    env.close()
    with pytest.raises(ValueError, match="mode"):
        gym.make("TORO/GraspWeights-v0", mode="guess", outcomes=str(path))
    save_records(tmp_path / "empty.npz", [], {"command": "test"})
    with pytest.raises(ValueError, match="empty.npz' holds no scenes"):
        gym.make("TORO/GraspWeights-v0", outcomes=str(tmp_path / "empty.npz"))


def test_weights_from_action_and_the_shipped_weights_files() -> None:
    assert weights_from_action(np.zeros(len(FEATURES))) == SelectionWeights()
    assert weights_from_action(-np.ones(len(FEATURES))) == SelectionWeights()  # all zero: the paper's
    w = weights_from_action([0.5, -1, 0.2, 0, 0, 0])
    np.testing.assert_allclose(w.vector(), [1.2, 0.0, 0.2, 0, 0, 0])
    with pytest.raises(ValueError, match="one entry per feature"):
        weights_from_action(np.zeros(3))
    with pytest.raises(ValueError, match="NaN or inf"):  # it read as the paper's weights
        weights_from_action([np.nan, 0, 0, 0, 0, 0])
    files = sorted((ROOT / "expert" / "weights").glob("*.json"))
    assert files
    for f in files:
        SelectionWeights.load(f)  # every shipped file is valid


def test_interleaved_takes_each_rankings_best_first() -> None:
    assert interleaved([np.array([2, 0, 1]), np.array([2, 1]), np.array([0])]) == [2, 0, 1]
    assert interleaved([np.array([3, 1]), np.array([1, 3])]) == [3, 1]


def test_both_tuners_write_weights_files_from_a_record(tmp_path: Path) -> None:
    """``expert.tune_weights`` and ``train.train_grasp_weights`` on a hand-made record write weights
    files that load, with the run that made them and the same episode budget."""
    from expert.tune_weights import main as optuna_main
    from train.train_grasp_weights import main as ppo_main

    good, bad = {"clearance": 1.0, "capability": 0.3}, {"capability": 0.9, "closeness": 0.8}
    path = tmp_path / "o.npz"
    save_records(path, [_record(s, _feature_rows(bad, good), [1, 1], [0, 1]) for s in range(4)], {"command": "t"})
    optuna_main(["--train", str(path), "--episodes", "64", "--out", str(tmp_path / "tpe.json")])
    ppo_main(["--train", str(path), "--episodes", "64", "--out", str(tmp_path / "ppo.json")])
    for name in ("tpe", "ppo"):
        SelectionWeights.load(tmp_path / f"{name}.json")
        made_by = json.loads((tmp_path / f"{name}.json").read_text())["made_by"]
        assert made_by["result"]["episodes"] == 64 and made_by["result"]["train_paper"]["score"] == 0.0
    tpe = json.loads((tmp_path / "tpe.json").read_text())["made_by"]["result"]
    assert tpe["train"]["score"] == 1.0  # 16 trials find that clearance decides
