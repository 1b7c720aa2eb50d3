"""Evaluate a trained SB3 policy and plot its learning curve.

    python -m train.evaluate --run runs/train/TORO_Reach-v0/ppo_seed0 [--episodes 20] [--seed 1000]
        [--model model.zip] [--stochastic]

Reads the run folder that :mod:`train.train` wrote (``config.yml``, ``model.zip``, the Monitor
file), runs ``--episodes`` seeded episodes (seeds ``seed, seed + 1, ...``; keep them apart from
the training seed) with the deterministic policy unless ``--stochastic``, and writes into the run
folder:

- ``eval.json``: success rate (``info["is_success"]`` at the episode's last step) with its 95 %
  Wilson interval, mean return and length, fall rate (terminations whose reason starts with
  ``fall``), and the termination reasons;
- ``learning_curve.png``: the training episodes' return per step and length against the
  environment steps (from ``monitor.monitor.csv``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

import toro_envs  # noqa: F401


def evaluate(run: Path, episodes: int = 20, seed: int = 1000, model_file: str = "model.zip",
             deterministic: bool = True) -> dict:
    """Rolls out the run's policy for ``episodes`` seeded episodes; returns the summary of eval.json."""
    from stable_baselines3 import PPO, SAC

    # The one Wilson interval of the suite; imported here because expert.evaluate imports MuJoCo,
    # whose GL backend main() chooses first.
    from expert.evaluate import wilson

    config_path = run / "config.yml"
    if not config_path.exists():
        raise FileNotFoundError(f"{config_path} not found: --run must be a folder written by train.train")
    config = yaml.safe_load(config_path.read_text())
    cls = {"ppo": PPO, "sac": SAC}[config["algo"]]
    model = cls.load(run / model_file, device="cpu")
    env = gym.make(config["env"], **config["env_kwargs"])
    returns, lengths, successes, reasons = [], [], 0, Counter()
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, n, info = 0.0, 0, {}
        while True:
            action, _ = model.predict(obs, deterministic=deterministic)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            n += 1
            if terminated or truncated:
                reasons[info.get("termination") if terminated else "time_limit"] += 1
                break
        successes += bool(info.get("is_success", False))
        returns.append(total)
        lengths.append(n)
    env.close()
    low, high = wilson(successes, episodes)
    falls = sum(v for k, v in reasons.items() if str(k).startswith("fall"))
    return {"env": config["env"], "algo": config["algo"], "train_seed": config["seed"],
            "n_timesteps": config["n_timesteps"], "model": model_file, "episodes": episodes, "seed": seed,
            "deterministic": deterministic, "success_rate": successes / episodes, "success_ci95": [low, high],
            "mean_return": float(np.mean(returns)), "mean_length": float(np.mean(lengths)),
            "fall_rate": falls / episodes, "terminations": dict(reasons)}


def learning_curve(run: Path, out: Path, window: int = 40) -> Path | None:
    """Plots the Monitor episodes (return per step, length) against environment steps."""
    monitor = run / "monitor.monitor.csv"
    if not monitor.exists():
        return None
    with monitor.open() as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))[1:]
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ret = np.array([float(r[0]) for r in rows])
    length = np.array([int(r[1]) for r in rows])
    steps = np.cumsum(length) / 1000.0
    kernel = np.ones(min(window, len(rows))) / min(window, len(rows))
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    axes[0].plot(steps, ret / length, ".", ms=2, alpha=0.3)
    axes[0].plot(steps[len(kernel) - 1 :], np.convolve(ret / length, kernel, "valid"))
    axes[0].set(xlabel="environment steps [thousands]", ylabel="return per step", title="training episodes")
    axes[1].plot(steps, length, ".", ms=2, alpha=0.3)
    axes[1].plot(steps[len(kernel) - 1 :], np.convolve(length, kernel, "valid"))
    axes[1].set(xlabel="environment steps [thousands]", ylabel="episode length [steps]")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering without a display, unless chosen
    ap = argparse.ArgumentParser(description="Evaluate a trained SB3 policy of a TORO env.")
    ap.add_argument("--run", type=Path, required=True, help="run folder written by train.train")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1000, help="first episode seed (keep apart from training)")
    ap.add_argument("--model", default="model.zip", help="model file in the run folder (or checkpoints/...)")
    ap.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    summary = evaluate(args.run, args.episodes, args.seed, args.model, not args.stochastic)
    (args.run / "eval.json").write_text(json.dumps(summary, indent=2))
    curve = learning_curve(args.run, args.run / "learning_curve.png")
    low, high = summary["success_ci95"]
    print(f"{summary['env']} {summary['algo']} ({summary['n_timesteps']} steps): success "
          f"{100 * summary['success_rate']:.0f} % (95 % CI {100 * low:.0f}-{100 * high:.0f} %) over "
          f"{summary['episodes']} episodes, mean return {summary['mean_return']:.1f}, "
          f"falls {100 * summary['fall_rate']:.0f} %")
    print(f"wrote {args.run / 'eval.json'}" + (f" and {curve}" if curve else ""))


if __name__ == "__main__":
    main()
