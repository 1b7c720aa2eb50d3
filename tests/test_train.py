"""SB3 training smoke tests with tiny budgets (the scripts run; they are not learning curves)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import toro_envs
from train.train import load_hyperparams, main

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_train_smoke(algo: str, tmp_path) -> None:
    main(["--env", "TORO/Reach-v0", "--algo", algo, "--timesteps", "64", "--out", str(tmp_path),
          "--checkpoint-every", "32", "--env-kwargs", '{"control_dt": 0.02}'])
    run = tmp_path / "TORO_Reach-v0" / f"{algo}_seed0"
    assert (run / "model.zip").stat().st_size > 1000
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config["n_timesteps"] == 64 and config["env_kwargs"]["obs_mode"] == "state"
    assert list((run / "checkpoints").glob("*.zip"))
    # The same command again does not write over the run; a resume with other env arguments is refused.
    before = {p: p.stat().st_mtime_ns for p in run.rglob("*") if p.is_file()}
    with pytest.raises(FileExistsError, match="--resume"):
        main(["--env", "TORO/Reach-v0", "--algo", algo, "--timesteps", "64", "--out", str(tmp_path)])
    with pytest.raises(ValueError, match="env_kwargs"):
        main(["--env", "TORO/Reach-v0", "--algo", algo, "--timesteps", "128", "--out", str(tmp_path), "--resume",
              "--env-kwargs", '{"control_dt": 0.04}'])
    assert {p: p.stat().st_mtime_ns for p in run.rglob("*") if p.is_file()} == before


def test_hyperparams_cover_every_env() -> None:
    for algo in ("ppo", "sac"):
        for env_id in toro_envs.ENV_IDS:
            assert "policy" in load_hyperparams(algo, env_id)
    with pytest.raises(ValueError, match="valid values"):
        load_hyperparams("dqn", "TORO/Reach-v0")


def test_evaluate_a_trained_run(tmp_path) -> None:
    """train.evaluate reads a run folder, rolls out the policy and writes eval.json and the curve."""
    import json

    from train.evaluate import main as evaluate_main

    main(["--env", "TORO/Reach-v0", "--algo", "ppo", "--timesteps", "64", "--out", str(tmp_path)])
    run = tmp_path / "TORO_Reach-v0" / "ppo_seed0"
    evaluate_main(["--run", str(run), "--episodes", "1"])
    summary = json.loads((run / "eval.json").read_text())
    assert summary["episodes"] == 1 and 0.0 <= summary["success_rate"] <= 1.0
    assert summary["mean_length"] > 0 and sum(summary["terminations"].values()) == 1
    with pytest.raises(FileNotFoundError, match="train.train"):
        evaluate_main(["--run", str(tmp_path / "nothing")])
    # no evaluation ran in 64 steps: no best_model.zip (SB3's error named best_model.zip.zip)
    with pytest.raises(FileNotFoundError, match=r"--model best_model.zip: no such file .*its models: model.zip"):
        evaluate_main(["--run", str(run), "--episodes", "1", "--model", "best_model.zip"])
    with pytest.raises(ValueError, match="spaces differ"):  # v1 observes the goal's error too
        evaluate_main(["--run", str(run), "--episodes", "1", "--env", "TORO/Reach-v1"])


def test_evaluate_a_run_on_another_id_with_its_spaces(tmp_path) -> None:
    """``train.evaluate --run RUN --env ID``: a Reach-v3 policy rolled out on Reach-v4's goals (the same spaces),
    written to eval_TORO_Reach-v4.json with the id it was trained on; the run's eval.json is not touched."""
    import json

    from train.evaluate import main as evaluate_main

    main(["--env", "TORO/Reach-v3", "--algo", "ppo", "--timesteps", "64", "--out", str(tmp_path),
          "--env-kwargs", '{"max_episode_steps": 8}'])
    run = tmp_path / "TORO_Reach-v3" / "ppo_seed0"
    evaluate_main(["--run", str(run), "--episodes", "2", "--env", "TORO/Reach-v4"])
    summary = json.loads((run / "eval_TORO_Reach-v4.json").read_text())
    assert summary["env"] == "TORO/Reach-v4" and summary["trained_on"] == "TORO/Reach-v3"
    assert summary["episodes"] == 2 and summary["mean_length"] == 8 and not (run / "eval.json").exists()


@pytest.mark.parametrize("module", ["train.train", "train.evaluate", "train.bc", "expert.record", "expert.evaluate",
                                    "expert.demo"])
def test_entry_points_choose_the_gl_backend_in_main_not_on_import(module: str) -> None:
    """Importing a program's module neither sets MUJOCO_GL nor imports MuJoCo (which fixes its GL
    backend on import), so that main() can choose the backend."""
    code = ("import importlib, os, sys; importlib.import_module(sys.argv[1]); "
            "print(os.environ.get('MUJOCO_GL'), 'mujoco' in sys.modules)")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", code, module], env=env, capture_output=True, text=True, check=True,
                         cwd=ROOT)
    assert out.stdout.split() == ["None", "False"], out.stderr


def test_train_vector_envs_normalization_and_evaluation(tmp_path) -> None:
    """Reach-v1's PPO entry: 4 envs in a vector env, VecNormalize saved and applied by train.evaluate,
    EvalCallback results with success flags, TensorBoard events, checkpoints with their statistics."""
    import json

    import numpy as np

    from train.evaluate import main as evaluate_main

    main(["--env", "TORO/Reach-v1", "--algo", "ppo", "--timesteps", "64", "--out", str(tmp_path), "--eval-every",
          "32", "--eval-episodes", "1", "--checkpoint-every", "32", "--env-kwargs", '{"max_episode_steps": 8}'])
    run = tmp_path / "TORO_Reach-v1" / "ppo_seed0"
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config["n_envs"] == 4 and config["normalize"] and "n_envs" not in config["hyperparams"]
    assert len(list((run / "monitor").glob("*.monitor.csv"))) == 4
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["successes"].shape[1] == 1 and (run / "best_model.zip").exists()
    assert list((run / "tb").rglob("events.out.tfevents.*"))
    assert list((run / "checkpoints").glob("model_vecnormalize_*_steps.pkl"))
    evaluate_main(["--run", str(run), "--episodes", "1"])
    assert json.loads((run / "eval.json").read_text())["mean_length"] == 8
    # the best model's statistics are those of its time (the first evaluation, 32 steps), not the final ones
    with (run / "best_model_vecnormalize.pkl").open("rb") as f, (run / "vecnormalize.pkl").open("rb") as g:
        best, final = pickle.load(f), pickle.load(g)
    assert best.obs_rms.count < final.obs_rms.count
    evaluate_main(["--run", str(run), "--episodes", "1", "--model", "best_model.zip"])
    (run / "vecnormalize.pkl").unlink()  # an interrupted run: its model.zip has no statistics
    with pytest.raises(FileNotFoundError, match="normalize: true"):
        evaluate_main(["--run", str(run), "--episodes", "1"])
    evaluate_main(["--curves", str(run), "--out", str(tmp_path / "curves.png")])
    assert (tmp_path / "curves.png").stat().st_size > 1000


def test_resume_continues_an_interrupted_run_to_its_total(tmp_path) -> None:
    """``--resume`` loads the checkpoint with the most steps and that step's VecNormalize statistics, learns
    up to ``--timesteps`` in all, and keeps the evaluations and monitor rows made before; a run without its
    checkpoint statistics is a clear error."""
    import numpy as np

    args = ["--env", "TORO/Reach-v1", "--algo", "ppo", "--out", str(tmp_path), "--eval-every", "32",
            "--eval-episodes", "1", "--checkpoint-every", "32", "--env-kwargs", '{"max_episode_steps": 8}']
    main([*args, "--timesteps", "512"])  # one PPO rollout: 4 envs x 128 steps
    run = tmp_path / "TORO_Reach-v1" / "ppo_seed0"
    (run / "vecnormalize.pkl").unlink()  # interrupted before the end: only the checkpoints' statistics
    rows_before = sum(len(f.read_text().splitlines()) for f in (run / "monitor").glob("*.monitor.csv"))
    main([*args, "--timesteps", "1024", "--resume"])
    steps = list(range(32, 1025, 32))
    assert sorted(int(p.name.split("_")[1]) for p in (run / "checkpoints").glob("model_*_steps.zip")) == steps
    assert list(np.load(run / "evaluations.npz")["timesteps"]) == steps
    rows_after = sum(len(f.read_text().splitlines()) for f in (run / "monitor").glob("*.monitor.csv"))
    assert rows_after > rows_before
    with (run / "checkpoints" / "model_vecnormalize_512_steps.pkl").open("rb") as f, \
            (run / "vecnormalize.pkl").open("rb") as g:
        at_checkpoint, final = pickle.load(f), pickle.load(g)
    assert final.obs_rms.count > 1.5 * at_checkpoint.obs_rms.count  # continued, not started afresh
    (run / "checkpoints" / "model_vecnormalize_1024_steps.pkl").unlink()
    with pytest.raises(FileNotFoundError, match="model_vecnormalize_1024_steps.pkl"):
        main([*args, "--timesteps", "1536", "--resume"])
    with pytest.raises(FileNotFoundError, match="without --resume"):
        main([*args, "--seed", "1", "--timesteps", "64", "--resume"])


def test_rl_zoo3_trains_from_our_yaml(tmp_path) -> None:
    """`python -m rl_zoo3.train --algo sac --env TORO/Reach-v1 --gym-packages toro_envs -conf
    train/hyperparams/sac.yml` reads our file as is and saves a model."""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", "TORO/Reach-v1", "--gym-packages",
           "toro_envs", "-conf", str(ROOT / "train" / "hyperparams" / "sac.yml"), "-n", "64", "-f", str(tmp_path),
           "--eval-freq", "-1", "--env-kwargs", "max_episode_steps:32"]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert list(tmp_path.rglob("TORO-Reach-v1.zip")) and list(tmp_path.rglob("vecnormalize.pkl"))


def test_baselines_roll_out_on_the_evaluation_seeds(tmp_path) -> None:
    """``train.evaluate --baseline``: the zero action and seeded random actions on the seeds a trained
    policy is evaluated on; the same seeds give the same summary, another seed another one."""
    import json

    from train.evaluate import baseline
    from train.evaluate import main as evaluate_main

    kwargs = {"env_id": "TORO/Reach-v2", "episodes": 1, "seed": 7}
    out = tmp_path / "zero.json"
    evaluate_main(["--baseline", "zero", "--env", "TORO/Reach-v2", "--episodes", "1", "--seed", "7",
                   "--out-json", str(out)])
    zero = json.loads(out.read_text())
    assert zero["algo"] == "baseline_zero" and zero["episodes"] == 1 and zero["seed"] == 7
    assert zero["mean_length"] > 0 and sum(zero["terminations"].values()) == 1
    assert [e["seed"] for e in zero["per_episode"]] == [7] and zero["per_episode"][0]["length"] == zero["mean_length"]
    first, again = baseline(policy="random", **kwargs), baseline(policy="random", **kwargs)
    assert first == again and first["mean_return"] != zero["mean_return"]
    with pytest.raises(ValueError, match="valid values"):
        baseline(policy="expert", **kwargs)
    with pytest.raises(SystemExit, match="--env"):
        evaluate_main(["--baseline", "zero"])


def test_balance_v1_pushes_make_the_zero_action_fall_and_v0_pushes_do_not() -> None:
    """Balance-v1's premise: one push of 40 N s (the top of the sweep, 16 of 16 falls) topples the
    zero action, one of 15 N s (v0's range; v1's bottom) does not, on the same seeds."""
    from train.balance_pushes import fall_rate

    assert fall_rate(40.0, episodes=2, seed=2000)["falls"] == 2
    assert fall_rate(15.0, episodes=2, seed=2000)["falls"] == 0
    assert gym.spec("TORO/Balance-v1").kwargs["push_impulse"] == (15.0, 30.0)


def test_a_fall_is_never_a_success() -> None:
    """A push that topples the zero action ends the episode with a fall and ``is_success`` False (the
    step's own check, upright with the CoM over the feet, read True at torso-tilt falls: 83 % "successes"
    for the zero action on Balance-v1 while 53 % of its episodes fell)."""
    env = gym.make("TORO/Balance-v0", push_impulse=(60.0, 60.0))
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(env.spec.max_episode_steps):
        _, _, terminated, truncated, info = env.step(zero)
        if terminated or truncated:
            break
    assert terminated and info["termination"].startswith("fall_") and not info["is_success"]
    env.close()


def test_compare_pairs_falls_by_seed() -> None:
    """train.compare: falls per policy with the paired difference to the reference over common seeds."""
    from train.compare import compare, table

    def summary(endings: list[str]) -> dict:
        return {"seed": 0, "mean_return": 1.0,
                "per_episode": [{"seed": s, "ending": e} for s, e in enumerate(endings)]}

    rows = compare({"zero": summary(["fall_torso_tilt", "fall_pelvis_height", "time_limit", "time_limit"]),
                    "ppo": summary(["time_limit", "fall_torso_tilt", "time_limit", "time_limit"])}, "zero")
    ppo = rows[1]
    assert ppo["falls"] == 1 and ppo["vs_reference"]["fall_difference"] == -0.25
    assert (ppo["vs_reference"]["falls_only_here"], ppo["vs_reference"]["falls_only_in_reference"]) == (0, 1)
    assert "| ppo | 4 | 1 | 25 %" in table(rows)
    with pytest.raises(ValueError, match="per_episode"):
        compare({"old": {"seed": 0, "mean_return": 0.0}}, "old")
    with pytest.raises(ValueError, match="reference"):
        compare({"zero": summary(["time_limit"])}, "random")
