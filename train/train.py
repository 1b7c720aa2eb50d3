"""Train an SB3 agent on a TORO env (rl-baselines3-zoo conventions).

    python -m train.train --env TORO/Reach-v1 --algo ppo --seed 0 [--timesteps N]
        [--env-kwargs '{"obs_mode": "state"}'] [--out runs/train] [--eval-every 10000] [--eval-episodes 10]

Hyperparameters come from ``train/hyperparams/<algo>.yml`` keyed by env id (YAML, safe-loaded), in
rl_zoo3's format, so that ``python -m rl_zoo3.train --algo ppo --env TORO/Reach-v1 --gym-packages
toro_envs -conf train/hyperparams/ppo.yml`` trains from the same file. ``n_envs`` copies of the env
run in a ``DummyVecEnv`` (``--vec-env subproc``: one process each), ``normalize: true`` wraps them in
``VecNormalize`` (observations and rewards; its statistics are saved as ``vecnormalize.pkl``).
Every run saves its resolved config (``config.yml``) next to the model, evaluates the deterministic
policy every ``--eval-every`` steps on ``--eval-episodes`` episodes of a separately seeded env
(``EvalCallback``: ``evaluations.npz`` with the success flags, ``best_model.zip`` with its normalization
statistics ``best_model_vecnormalize.pkl``), checkpoints every
``--checkpoint-every`` steps (an interrupted run keeps them; ``--resume`` continues from the one with the most
steps, with its statistics and the evaluations so far, up to ``--timesteps`` in all, with the run's own env
arguments and hyperparameters; without it, a folder that holds a run is an error, not overwritten),
logs to TensorBoard (``tb/``), shows a progress bar (``--progress``) and saves the final model as
``model.zip``. Image and point-cloud observations need a custom feature extractor; these scripts use
the flat ``state`` observation.
"""

from __future__ import annotations

import argparse
import json
import os
import re
from importlib.resources import files
from pathlib import Path

import yaml

import toro_envs

ALGOS = ("ppo", "sac")


def load_hyperparams(algo: str, env_id: str) -> dict:
    """The hyperparameters of ``algo`` for ``env_id`` from the shipped YAML file."""
    if algo not in ALGOS:
        raise ValueError(f"algo={algo!r} is not valid; valid values: {', '.join(ALGOS)}")
    with open(str(files("train") / "hyperparams" / f"{algo}.yml")) as f:
        table = yaml.safe_load(f)
    if env_id not in table:
        raise ValueError(f"no {algo} hyperparameters for {env_id!r}; known ids: {', '.join(table)}")
    return dict(table[env_id])


#: Seed offset of the EvalCallback's env, so that its episodes differ from the training episodes.
EVAL_SEED_OFFSET = 10_000
#: torch threads of the learner: on this project's 2 shared cores, 2 threads spin-wait for each other (a
#: 256-sample update of a 256x256 MLP took over 2 s with 2 threads at nice 15, 0.15 s with 1).
TORCH_THREADS = 1
#: The YAML keys that configure the envs, not the algorithm (rl_zoo3's names).
ENV_KEYS = ("env_kwargs", "n_envs", "normalize", "n_timesteps", "policy")


def train(env_id: str, algo: str, seed: int, out: Path, timesteps: int | None = None,
          env_kwargs: dict | None = None, checkpoint_every: int = 50_000, resume: bool = False,
          eval_every: int = 10_000, eval_episodes: int = 10, vec_env: str = "dummy", progress: bool = False) -> Path:
    """Trains and returns the run folder (``out/<env>/<algo>_seed<seed>``)."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    torch.set_num_threads(TORCH_THREADS)
    hp = load_hyperparams(algo, env_id)
    kwargs = {**hp.get("env_kwargs", {}), **(env_kwargs or {})}
    kwargs.setdefault("obs_mode", "state")
    n_timesteps = int(timesteps if timesteps is not None else hp["n_timesteps"])
    n_envs, normalize, policy = int(hp.get("n_envs", 1)), bool(hp.get("normalize", False)), hp["policy"]
    algo_kwargs = {k: v for k, v in hp.items() if k not in ENV_KEYS}
    run = out / env_id.replace("/", "_") / f"{algo}_seed{seed}"
    config = {"env": env_id, "algo": algo, "seed": seed, "n_timesteps": n_timesteps, "policy": policy,
              "n_envs": n_envs, "normalize": normalize, "hyperparams": algo_kwargs, "env_kwargs": kwargs}
    if resume:
        check_same_config(run, config)
    else:
        check_no_run(run)
    checkpoint = newest_checkpoint(run, normalize) if resume else None  # before anything in run is written
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    vec_cls = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}[vec_env]
    env = make_vec_env(env_id, n_envs, seed=seed, monitor_dir=str(run / "monitor"), env_kwargs=kwargs,
                       vec_env_cls=vec_cls, monitor_kwargs={"override_existing": not resume})
    eval_env = make_vec_env(env_id, 1, seed=seed + EVAL_SEED_OFFSET, env_kwargs=kwargs)
    stats = run / "vecnormalize.pkl"
    if normalize:
        gamma = float(algo_kwargs.get("gamma", 0.99))  # the discount of the normalized returns
        env = VecNormalize.load(str(checkpoint[1]), env) if checkpoint else VecNormalize(env, gamma=gamma)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)  # EvalCallback syncs the statistics
    cls = {"ppo": PPO, "sac": SAC}[algo]
    if checkpoint:
        model = cls.load(checkpoint[0], env=env, device="cpu", tensorboard_log=str(run / "tb"))
    else:
        model = cls(policy, env, seed=seed, verbose=0, device="cpu", tensorboard_log=str(run / "tb"), **algo_kwargs)
    evaluation = EvalCallback(eval_env, n_eval_episodes=eval_episodes, eval_freq=max(eval_every // n_envs, 1),
                              log_path=str(run), best_model_save_path=str(run), verbose=0,
                              callback_on_new_best=_best_statistics_saver(run) if normalize else None)
    if checkpoint:
        _restore_evaluations(evaluation, run / "evaluations.npz", model.num_timesteps)
    callbacks = [CheckpointCallback(save_freq=max(checkpoint_every // n_envs, 1), save_path=str(run / "checkpoints"),
                                    name_prefix="model", save_vecnormalize=normalize), evaluation]
    # --timesteps is the run's total: a resumed run learns what its checkpoint lacks
    model.learn(total_timesteps=max(n_timesteps - model.num_timesteps, 0), callback=callbacks,
                reset_num_timesteps=not checkpoint, progress_bar=progress)
    model.save(run / "model.zip")
    if normalize:
        env.save(str(stats))
    env.close()
    eval_env.close()
    return run


def check_no_run(run: Path) -> None:
    """A new run must not write over an earlier one in its folder (its monitor rows, evaluations and
    checkpoints would be replaced as the new run goes).

    Raises:
        FileExistsError: ``run`` holds a trained model, checkpoints or evaluations.
    """
    found = [p.relative_to(run).as_posix() for p in (run / "model.zip", run / "evaluations.npz") if p.exists()]
    found += sorted(p.relative_to(run).as_posix() for p in (run / "checkpoints").glob("model_*_steps.zip"))[:1]
    if found:
        raise FileExistsError(f"{run} holds a run ({', '.join(found)}): pass --resume to continue it, or another "
                              "--seed or --out for a new run")


def check_same_config(run: Path, config: dict) -> None:
    """A resumed run continues the saved one: the same env, env arguments and hyperparameters (``config.yml``;
    only ``n_timesteps``, the run's total, may change). The checkpoint's model keeps its own hyperparameters,
    so a changed file would make ``config.yml`` describe another run than the one trained.

    Raises:
        ValueError: ``run/config.yml`` differs in another entry.
    """
    path = run / "config.yml"
    if not path.exists():
        return  # newest_checkpoint says what is missing
    saved = yaml.safe_load(path.read_text())
    changed = sorted(k for k in {*saved, *config} - {"n_timesteps"} if saved.get(k) != config.get(k))
    if changed:
        raise ValueError(f"--resume: {path} was trained with other {', '.join(changed)} "
                         f"({ {k: saved.get(k) for k in changed} }, now { {k: config.get(k) for k in changed} }); "
                         "resume with the run's own --env-kwargs and hyperparameters, or start a new run")


def newest_checkpoint(run: Path, normalize: bool) -> tuple[Path, Path | None]:
    """The checkpoint with the most steps in ``run/checkpoints`` and its VecNormalize statistics (``None``
    without normalization). A run to resume needs both: a model normalized with other statistics acts on
    observations it was not trained on."""
    steps = {int(m.group(1)): p for p in (run / "checkpoints").glob("model_*_steps.zip")
             if (m := re.fullmatch(r"model_(\d+)_steps\.zip", p.name))}
    if not steps:
        raise FileNotFoundError(f"--resume: no checkpoint (model_<steps>_steps.zip) in {run / 'checkpoints'}; "
                                "train without --resume to start this run")
    n = max(steps)
    if not normalize:
        return steps[n], None
    stats = run / "checkpoints" / f"model_vecnormalize_{n}_steps.pkl"
    if not stats.exists():
        raise FileNotFoundError(f"--resume: {stats.name} is missing beside {steps[n].name}; the run has "
                                "normalize: true, and its statistics at that step are needed to continue it")
    return steps[n], stats


def _restore_evaluations(evaluation, path: Path, up_to_steps: int) -> None:
    """Gives a resumed run's EvalCallback the evaluations made up to its checkpoint (``evaluations.npz``
    keeps the whole curve) and their best mean reward (``best_model.zip`` is replaced only by a better one)."""
    import numpy as np

    if not path.exists():
        return
    saved = np.load(path)
    keep = saved["timesteps"] <= up_to_steps
    evaluation.evaluations_timesteps = [int(t) for t in saved["timesteps"][keep]]
    evaluation.evaluations_results = [list(r) for r in saved["results"][keep]]
    evaluation.evaluations_length = [list(n) for n in saved["ep_lengths"][keep]]
    if "successes" in saved:
        evaluation.evaluations_successes = [list(s) for s in saved["successes"][keep]]
    if keep.any():
        evaluation.best_mean_reward = float(np.max(np.mean(saved["results"][keep], axis=1)))


def _best_statistics_saver(run: Path):
    """A callback for EvalCallback's new best model: saves the training env's VecNormalize statistics beside
    ``best_model.zip`` as ``best_model_vecnormalize.pkl`` (the final ``vecnormalize.pkl`` is another time's)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class SaveBestStatistics(BaseCallback):
        def _on_step(self) -> bool:
            self.model.get_vec_normalize_env().save(str(run / "best_model_vecnormalize.pkl"))
            return True

    return SaveBestStatistics()


def main(argv: list[str] | None = None) -> None:
    # Offscreen rendering without a display, unless the caller chose a backend. MuJoCo fixes its GL
    # backend when it is first imported, which happens in gym.make, after this line.
    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser(description="Train an SB3 agent on a TORO env.")
    ap.add_argument("--env", required=True, choices=list(toro_envs.ENV_IDS))
    ap.add_argument("--algo", default="ppo", choices=ALGOS)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timesteps", type=int, default=None, help="override n_timesteps of the YAML")
    ap.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON dict of env kwargs")
    ap.add_argument("--out", type=Path, default=Path("runs/train"))
    ap.add_argument("--checkpoint-every", type=int, default=50_000)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--eval-every", type=int, default=10_000, help="env steps between EvalCallback evaluations")
    ap.add_argument("--eval-episodes", type=int, default=10, help="episodes per EvalCallback evaluation")
    ap.add_argument("--vec-env", default="dummy", choices=("dummy", "subproc"))
    ap.add_argument("--progress", action="store_true", help="show a progress bar (tqdm and rich)")
    args = ap.parse_args(argv)
    run = train(args.env, args.algo, args.seed, args.out, args.timesteps, args.env_kwargs, args.checkpoint_every,
                args.resume, args.eval_every, args.eval_episodes, args.vec_env, args.progress)
    print(f"saved {run / 'model.zip'} and {run / 'config.yml'}")


if __name__ == "__main__":
    main()
