"""How often the zero action falls against the push strength of TORO/Balance (issue 17).

    python -m train.balance_pushes [--impulses 20 30 40] [--episodes 16] [--seed 2000]
        [--out benchmarks/results/train_balance/push_sweep.json]

Each episode is one push of a fixed impulse (N s, 0.1 s long, random horizontal direction) at the
pelvis ``PUSH_AT`` s after the reset, watched for ``WATCH`` s; the table gives the share of episodes
that fall (the env's own termination: pelvis low or a body other than the feet on the floor) with
its 95 % Wilson interval. This picks the pushes of an env in which the zero action falls in a
sizeable share of episodes, so that a learned policy can show that it falls less often.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np

import toro_envs  # noqa: F401

#: Time of the one push after the reset [s] (the env's push interval: the next would come as long after).
PUSH_AT = 1.5
#: Time watched after the push starts [s], less than ``PUSH_AT`` so that no second push comes.
WATCH = 1.4
#: Env step [s] of Balance's default control rate.
CONTROL_DT = 0.02


def fall_rate(impulse: float, episodes: int, seed: int, env_id: str = "TORO/Balance-v1") -> dict:
    """The zero action against one push of ``impulse`` N s on seeds ``seed, seed + 1, ...``."""
    from train.evaluate import rollouts

    steps = int(round((PUSH_AT + WATCH) / CONTROL_DT))
    env = gym.make(env_id, push_impulse=(impulse, impulse), push_interval=(PUSH_AT, PUSH_AT),
                   max_episode_steps=steps)
    summary = rollouts(env, lambda _obs: np.zeros(3, dtype=np.float32), episodes, seed)
    env.close()
    from expert.evaluate import wilson

    falls = int(round(summary["fall_rate"] * episodes))
    return {"impulse_Ns": impulse, "episodes": episodes, "seed": seed, "falls": falls,
            "fall_rate": summary["fall_rate"], "fall_ci95": list(wilson(falls, episodes)),
            "terminations": summary["terminations"]}


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser(description="Zero-action fall rate of TORO/Balance against the push impulse.")
    ap.add_argument("--impulses", type=float, nargs="+", default=[20.0, 25.0, 30.0, 35.0, 40.0, 50.0])
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/train_balance/push_sweep.json"))
    args = ap.parse_args(argv)
    if args.episodes < 1 or min(args.impulses) < 0:
        raise SystemExit("--episodes must be >= 1 and --impulses >= 0 N s")
    rows = []
    print("| impulse [N s] | falls | fall rate (95 % CI) |\n|---|---|---|")
    for impulse in args.impulses:
        row = fall_rate(impulse, args.episodes, args.seed)
        rows.append(row)
        low, high = row["fall_ci95"]
        print(f"| {impulse:g} | {row['falls']}/{row['episodes']} | {100 * row['fall_rate']:.0f} % "
              f"({100 * low:.0f}-{100 * high:.0f} %) |", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"push_at_s": PUSH_AT, "watch_s": WATCH, "push_duration_s": 0.1,
                                    "rows": rows}, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
