"""SB3 PPO fine-tunes the grasp-selection weights in ``TORO/GraspWeights-v0``, from the paper's.

    python -m train.train_grasp_weights --train TRAIN.npz --heldout HELDOUT.npz --episodes 2000 \\
        --seed 0 --out expert/weights/ppo.json [--mode simulate --seeds 100:150]

Each episode of the env is one grasp decision (one step); ``--episodes`` is PPO's total
timesteps, the same budget of scene evaluations as ``expert.tune_weights --episodes``. The policy's
mean action starts at zero, which is the paper's weights (:func:`expert.weights_env.weights_from_action`);
the learned weights are the policy's deterministic action at the end (the observation is constant),
written as a weights file with the run that made them and its scores on the recorded scenes
(:func:`expert.tune_weights.score`). ``--mode simulate`` takes the reward from executing the grasp in
the full simulation (one expert decision per episode: minutes each on this machine) instead of the record.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

#: PPO's settings: a rollout of 64 one-step episodes per update, a small initial spread of the
#: weights around the paper's (std exp(-1) = 0.37 per weight).
PPO_KWARGS = {"n_steps": 64, "batch_size": 64, "n_epochs": 10, "learning_rate": 3e-3, "gamma": 0.0,
              "gae_lambda": 1.0, "ent_coef": 0.0, "policy_kwargs": {"net_arch": [16], "log_std_init": -1.0}}


def seed_range(text: str) -> list[int]:
    """``"A:B"`` -> A..B-1."""
    lo, hi = (int(v) for v in text.split(":"))
    return list(range(lo, hi))


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser(description="PPO on TORO/GraspWeights-v0 from the paper's weights.")
    ap.add_argument("--train", type=Path, required=True, help="training outcomes (.npz, expert.record_outcomes)")
    ap.add_argument("--heldout", type=Path, default=None, help="held-out outcomes, scored (not trained on)")
    ap.add_argument("--episodes", type=int, default=2000, help="env episodes (PPO timesteps)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mode", choices=("record", "simulate"), default="record")
    ap.add_argument("--seeds", type=seed_range, default=None, help="scene seeds of --mode simulate, A:B")
    ap.add_argument("--out", type=Path, required=True, help="the weights file written (JSON)")
    args = ap.parse_args(argv)

    import gymnasium as gym
    from stable_baselines3 import PPO

    import toro_envs  # noqa: F401 - registers the ids
    from expert.outcomes import load_records
    from expert.selection import SelectionWeights
    from expert.tune_weights import score
    from expert.weights_env import weights_from_action
    from toro_envs.provenance import provenance

    kwargs = {"outcomes": str(args.train)} if args.mode == "record" else {"mode": "simulate", "seeds": args.seeds}
    env = gym.make("TORO/GraspWeights-v0", **kwargs)
    model = PPO("MlpPolicy", env, seed=args.seed, verbose=0, device="cpu", **PPO_KWARGS)
    model.learn(total_timesteps=args.episodes)
    action, _ = model.predict(np.zeros(1, np.float32), deterministic=True)
    weights = weights_from_action(action)
    train = load_records(args.train)[0]
    result = {"train": score(train, weights), "train_paper": score(train, SelectionWeights()),
              "episodes": int(model.num_timesteps), "mode": args.mode}
    if args.heldout:
        heldout = load_records(args.heldout)[0]
        result.update(heldout=score(heldout, weights), heldout_paper=score(heldout, SelectionWeights()))
    weights.save(args.out, {"command": " ".join(["python -m train.train_grasp_weights", *sys.argv[1:]]),
                            "tuner": "sb3 ppo", "ppo": PPO_KWARGS, "train": str(args.train),
                            "train_seeds": [r.seed for r in train], "result": result, "provenance": provenance()})
    env.close()
    print(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
