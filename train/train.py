"""Train an SB3 agent on a TORO env (rl-baselines3-zoo conventions).

    python -m train.train --env TORO/Reach-v0 --algo ppo --seed 0 [--timesteps N]
        [--env-kwargs '{"obs_mode": "state"}'] [--out runs/train]

Hyperparameters come from ``train/hyperparams/<algo>.yml`` keyed by env id (YAML, safe-loaded);
every run saves its resolved config (``config.yml``) next to the model, checkpoints every
``--checkpoint-every`` steps (an interrupted run keeps them; ``--resume`` continues from the
newest), and the final model as ``model.zip``. Image and point-cloud observations need a custom
feature extractor; these scripts use the flat ``state`` observation.
"""

from __future__ import annotations

import argparse
import json
import os
from importlib.resources import files
from pathlib import Path

import gymnasium as gym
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


def train(env_id: str, algo: str, seed: int, out: Path, timesteps: int | None = None,
          env_kwargs: dict | None = None, checkpoint_every: int = 50_000, resume: bool = False) -> Path:
    """Trains and returns the run folder (``out/<env>/<algo>_seed<seed>``)."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.monitor import Monitor

    hp = load_hyperparams(algo, env_id)
    kwargs = {**hp.pop("env_kwargs", {}), **(env_kwargs or {})}
    kwargs.setdefault("obs_mode", "state")
    n_timesteps = int(timesteps if timesteps is not None else hp.pop("n_timesteps"))
    hp.pop("n_timesteps", None)
    policy = hp.pop("policy")
    run = out / env_id.replace("/", "_") / f"{algo}_seed{seed}"
    run.mkdir(parents=True, exist_ok=True)
    config = {"env": env_id, "algo": algo, "seed": seed, "n_timesteps": n_timesteps, "policy": policy,
              "hyperparams": hp, "env_kwargs": kwargs}
    (run / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    env = Monitor(gym.make(env_id, **kwargs), str(run / "monitor"))
    cls = {"ppo": PPO, "sac": SAC}[algo]
    checkpoints = sorted((run / "checkpoints").glob("*.zip"), key=lambda p: p.stat().st_mtime)
    if resume and checkpoints:
        model = cls.load(checkpoints[-1], env=env)
    else:
        model = cls(policy, env, seed=seed, verbose=0, device="cpu", **hp)
    callback = CheckpointCallback(save_freq=max(checkpoint_every, 1), save_path=str(run / "checkpoints"),
                                  name_prefix="model")
    model.learn(total_timesteps=n_timesteps, callback=callback, reset_num_timesteps=not resume)
    model.save(run / "model.zip")
    env.close()
    return run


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
    args = ap.parse_args(argv)
    run = train(args.env, args.algo, args.seed, args.out, args.timesteps, args.env_kwargs, args.checkpoint_every,
                args.resume)
    print(f"saved {run / 'model.zip'} and {run / 'config.yml'}")


if __name__ == "__main__":
    main()
