"""Evaluate a trained SB3 policy and plot its learning curve.

    python -m train.evaluate --run runs/train/TORO_Reach-v1/sac_seed0 [--episodes 20] [--seed 1000]
        [--model model.zip] [--stochastic]
    python -m train.evaluate --curves runs/train/TORO_Reach-v1/sac_seed* --out curves.png
    python -m train.evaluate --baseline zero --env TORO/Balance-v0 [--episodes 20] [--seed 1000] [--out-json F]
    python -m train.evaluate --run runs/train/TORO_Reach-v3/ppo_seed0 --env TORO/Reach-v4   # another id's episodes

Reads the run folder that :mod:`train.train` wrote (``config.yml``, ``model.zip``, the Monitor
files, the observation statistics saved with the model, which it applies), runs ``--episodes`` seeded
episodes (seeds ``seed, seed + 1, ...``; keep them apart from the training seed) with the
deterministic policy unless ``--stochastic``, and writes into the run folder:

- ``eval.json``: success rate (``info["is_success"]`` at the episode's last step) with its 95 %
  Wilson interval, mean return and length, fall rate (terminations whose reason starts with
  ``fall``), and the termination reasons;
- ``learning_curve.png``: the training episodes' return per step and length against the
  environment steps (from the Monitor files).

``--baseline zero|random`` rolls out the zero action or uniform random actions (seeded by ``--seed``)
in ``--env`` on the same seeds instead, the untrained references of a table (paired seeds), and writes
``--out-json`` (default ``runs/baselines/<env>_<baseline>.json``).

``--curves`` plots the EvalCallback's success rate (``evaluations.npz``) of several runs, their
mean and the spread, against the environment steps.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import pickle
import re
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

import toro_envs  # noqa: F401


def evaluate(run: Path, episodes: int = 20, seed: int = 1000, model_file: str = "model.zip",
             deterministic: bool = True, env_id: str | None = None) -> dict:
    """Rolls out the run's policy for ``episodes`` seeded episodes; returns the summary of eval.json.
    ``env_id``: in that id instead of the run's (with the run's env arguments), whose spaces must be the run's."""
    from stable_baselines3 import PPO, SAC

    config_path = run / "config.yml"
    if not config_path.exists():
        raise FileNotFoundError(f"{config_path} not found: --run must be a folder written by train.train")
    config = yaml.safe_load(config_path.read_text())
    cls = {"ppo": PPO, "sac": SAC}[config["algo"]]
    if not (run / model_file).is_file():  # SB3's own error names the path with a second .zip appended
        saved = sorted(p.relative_to(run).as_posix() for p in (*run.glob("*.zip"), *run.glob("checkpoints/*.zip")))
        raise FileNotFoundError(f"--model {model_file}: no such file in {run}; its models: "
                                f"{', '.join(saved) or 'none'}")
    model = cls.load(run / model_file, device="cpu")
    normalize = _normalization(run, model_file, trained_normalized=bool(config.get("normalize", False)))
    env = gym.make(env_id or config["env"], **config["env_kwargs"])
    if env.observation_space != model.observation_space or env.action_space != model.action_space:
        env.close()
        raise ValueError(f"--env {env_id}: its spaces differ from those {config['env']} trained the policy on; "
                         "give an id with the same observation and action spaces")

    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs if normalize is None else normalize(obs), deterministic=deterministic)[0]

    summary = rollouts(env, act, episodes, seed)
    env.close()
    return {"env": env_id or config["env"], "trained_on": config["env"], "algo": config["algo"],
            "train_seed": config["seed"],
            "n_timesteps": config["n_timesteps"], "model": model_file, "model_steps": _checkpoint_steps(model_file),
            "deterministic": deterministic, **summary}


def _checkpoint_steps(model_file: str) -> int | None:
    """The env steps of a checkpoint ``checkpoints/model_N_steps.zip`` (N), None for other model files."""
    match = re.fullmatch(r"model_(\d+)_steps\.zip", Path(model_file).name)
    return int(match.group(1)) if match else None


#: The last step's task errors kept per episode where the env's info has them (Reach: the TCP's distance [m] and
#: angle [rad] to the goal), so that a success rate can be read against how far the misses ended.
FINAL_ERRORS = ("distance", "angle")


def rollouts(env: gym.Env, act, episodes: int, seed: int) -> dict:
    """``episodes`` episodes of ``act(obs) -> action`` on seeds ``seed, seed + 1, ...``: success rate
    (``info["is_success"]`` at the last step) with its 95 % Wilson interval, mean return and length, falls
    (terminations whose reason starts with ``fall``) with their rate and its Wilson interval, the termination
    reasons, and per episode its seed, return, length, ending and success (for paired comparisons) and the last
    step's :data:`FINAL_ERRORS` where the info has them (with their medians)."""
    from expert.evaluate import wilson  # the suite's one Wilson interval (imports MuJoCo: not at import time)

    returns, lengths, successes, reasons, per_episode = [], [], 0, Counter(), []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, n, info = 0.0, 0, {}
        while True:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            n += 1
            if terminated or truncated:
                ending = info.get("termination") if terminated else "time_limit"
                reasons[ending] += 1
                break
        successes += bool(info.get("is_success", False))
        returns.append(total)
        lengths.append(n)
        row = {"seed": seed + k, "return": total, "length": n, "ending": ending,
               "success": bool(info.get("is_success", False))}
        row.update({f"final_{key}": float(info[key]) for key in FINAL_ERRORS if key in info})
        per_episode.append(row)
    low, high = wilson(successes, episodes)
    finals = {f"median_final_{key}": float(np.median([r[f"final_{key}"] for r in per_episode]))
              for key in FINAL_ERRORS if all(f"final_{key}" in r for r in per_episode)}
    falls = sum(v for k, v in reasons.items() if str(k).startswith("fall"))
    return {"episodes": episodes, "seed": seed, "success_rate": successes / episodes, "success_ci95": [low, high],
            "mean_return": float(np.mean(returns)), "mean_length": float(np.mean(lengths)),
            "falls": falls, "fall_rate": falls / episodes, "fall_ci95": list(wilson(falls, episodes)),
            "terminations": dict(reasons), **finals, "per_episode": per_episode}


#: The untrained reference policies of ``--baseline``.
BASELINES = ("zero", "random")


def baseline(env_id: str, policy: str, episodes: int, seed: int) -> dict:
    """The zero action or seeded uniform random actions (``policy``) in ``env_id`` (Box actions)."""
    if policy not in BASELINES:
        raise ValueError(f"baseline {policy!r} is not valid; valid values: {', '.join(BASELINES)}")
    env = gym.make(env_id)
    space = env.action_space
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"{env_id}'s action space is {type(space).__name__}; --baseline needs a Box")
    space.seed(seed)

    def act(_obs: np.ndarray) -> np.ndarray:
        return np.zeros(space.shape, dtype=space.dtype) if policy == "zero" else space.sample()

    summary = rollouts(env, act, episodes, seed)
    env.close()
    return {"env": env_id, "algo": f"baseline_{policy}", **summary}


def _normalization(run: Path, model_file: str, trained_normalized: bool = True):
    """The observation normalization of the model (VecNormalize statistics saved with it), or None for a run
    trained without it.

    A checkpoint ``checkpoints/model_N_steps.zip`` has its own ``model_vecnormalize_N_steps.pkl``,
    ``best_model.zip`` its ``best_model_vecnormalize.pkl`` (saved with it by :mod:`train.train`), ``model.zip``
    the final ``vecnormalize.pkl``. A normalized run without its model's statistics is an error: another
    time's statistics (or none) feed the policy inputs it was never trained on (an interrupted run's
    ``best_model.zip`` without them scored 0 % where its checkpoints score 75 %)."""
    model = run / model_file
    if model.parent.name == "checkpoints":
        stats = model.with_name(model.name.replace("model_", "model_vecnormalize_").replace(".zip", ".pkl"))
    else:
        stats = run / ("best_model_vecnormalize.pkl" if model.name == "best_model.zip" else "vecnormalize.pkl")
    if not trained_normalized:
        return None
    if not stats.exists():
        raise FileNotFoundError(f"{stats} not found: {run} was trained with normalize: true and {model_file} needs "
                                "the observation statistics saved with it; evaluate a checkpoint "
                                "(--model checkpoints/model_N_steps.zip, saved with its statistics) or the final "
                                "model.zip of a run that finished")
    with stats.open("rb") as f:
        vec_normalize = pickle.load(f)  # written by train.train (VecNormalize.save)
    return vec_normalize.normalize_obs


def _monitor_rows(run: Path) -> list[tuple[float, float, int]]:
    """(wall time, return, length) of every training episode of the run's Monitor files, in time order."""
    rows = []
    for path in sorted(run.glob("monitor/*.monitor.csv")) + sorted(run.glob("monitor.monitor.csv")):
        with path.open() as f:
            rows += [(float(r[2]), float(r[0]), int(r[1]))
                     for r in list(csv.reader(line for line in f if not line.startswith("#")))[1:]]
    return sorted(rows)


def learning_curve(run: Path, out: Path, window: int = 40) -> Path | None:
    """Plots the Monitor episodes (return per step, length) against environment steps."""
    rows = _monitor_rows(run)
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ret = np.array([r[1] for r in rows])
    length = np.array([r[2] for r in rows])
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


def success_curves(runs: list[Path], out: Path) -> Path:
    """Plots the EvalCallback success rate of each run and their mean against environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    curves = []
    for run in runs:
        path = run / "evaluations.npz"
        if not path.exists():
            raise FileNotFoundError(f"{path} not found: --curves takes run folders written by train.train")
        data = np.load(path)
        success = data["successes"].mean(axis=1)
        ax.plot(data["timesteps"] / 1000.0, 100 * success, alpha=0.4, label=run.name)
        curves.append((data["timesteps"], success))
    n = min(len(t) for t, _ in curves)
    mean = np.mean([s[:n] for _, s in curves], axis=0)
    ax.plot(curves[0][0][:n] / 1000.0, 100 * mean, "k", lw=2, label=f"mean of {len(curves)}")
    ax.set(xlabel="environment steps [thousands]", ylabel="evaluation success [%]", ylim=(-2, 102))
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering without a display, unless chosen
    ap = argparse.ArgumentParser(description="Evaluate a trained SB3 policy of a TORO env.")
    ap.add_argument("--run", type=Path, help="run folder written by train.train")
    ap.add_argument("--curves", type=Path, nargs="+", help="run folders: plot their evaluation success instead")
    ap.add_argument("--out", type=Path, default=Path("success_curves.png"), help="figure of --curves")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1000, help="first episode seed (keep apart from training)")
    ap.add_argument("--model", default="model.zip", help="model file in the run folder (or checkpoints/...)")
    ap.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    ap.add_argument("--baseline", choices=BASELINES, help="roll out this untrained policy in --env instead")
    ap.add_argument("--env", help="env id of --baseline; with --run: roll the policy out in this id instead of its "
                    "own (the same spaces; writes eval_<id>.json)")
    ap.add_argument("--out-json", type=Path, help="summary file of --baseline or of --run with --env")
    args = ap.parse_args(argv)
    if args.baseline:
        if args.env is None:
            raise SystemExit("--baseline needs --env ENV_ID")
        summary = baseline(args.env, args.baseline, args.episodes, args.seed)
        out = args.out_json or Path("runs/baselines") / f"{args.env.replace('/', '_')}_{args.baseline}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(summary, indent=2))
        print(f"{args.env} {args.baseline}: success {100 * summary['success_rate']:.0f} % (95 % CI "
              f"{100 * summary['success_ci95'][0]:.0f}-{100 * summary['success_ci95'][1]:.0f} %) over "
              f"{args.episodes} episodes, mean return {summary['mean_return']:.1f}, falls "
              f"{100 * summary['fall_rate']:.0f} % {summary['terminations']}; wrote {out}")
        return
    if args.curves:
        print(f"wrote {success_curves(args.curves, args.out)}")
        return
    if args.run is None:
        raise SystemExit("give --run RUN_FOLDER (or --curves RUN_FOLDER ...)")
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    summary = evaluate(args.run, args.episodes, args.seed, args.model, not args.stochastic, args.env)
    out = args.out_json or args.run / ("eval.json" if args.env is None else f"eval_{args.env.replace('/', '_')}.json")
    out.write_text(json.dumps(summary, indent=2))
    curve = learning_curve(args.run, args.run / "learning_curve.png")
    low, high = summary["success_ci95"]
    steps = summary["model_steps"] or summary["n_timesteps"]
    print(f"{summary['env']} {summary['algo']} ({args.model}, {steps} steps): success "
          f"{100 * summary['success_rate']:.0f} % (95 % CI {100 * low:.0f}-{100 * high:.0f} %) over "
          f"{summary['episodes']} episodes, mean return {summary['mean_return']:.1f}, "
          f"falls {100 * summary['fall_rate']:.0f} %")
    print(f"wrote {out}" + (f" and {curve}" if curve else ""))


if __name__ == "__main__":
    main()
