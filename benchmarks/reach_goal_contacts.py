"""Which Reach goals the controller can hold: the scripted ``target`` policy (the hand target moved straight to
the goal, ``train.diagnose_reach``) on seeded episodes, with the right forearm's contact force on the torso at
the last step and the goal in the base frame.

Prints success, the misses' final errors, the forearm-on-torso force at the end of each miss and of the
successes, and the goals' lateral position y; writes the rows as JSON. A goal that this policy misses with the
forearm pressed on the torso is one the arm cannot reach with a palm-down hand (Reach-v4 keeps its goals out of
that region).

Usage::

    python benchmarks/reach_goal_contacts.py --env TORO/Reach-v3 --episodes 100 --seed 1000 \\
        --out benchmarks/results/train_reach_v3/goal_contacts_v3.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: The two bodies whose contact stops the arm [MuJoCo body names].
FOREARM, TORSO = "r_forearm_rot_link", "torso"
#: A contact this strong at the last step counts as the forearm pressed on the torso [N].
PRESSED = 1.0


def forearm_on_torso(model, data) -> float:
    """The normal force between the right forearm and the torso now [N] (0 without contact)."""
    import mujoco

    force, wrench = 0.0, np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        bodies = {model.body(int(model.geom_bodyid[g])).name for g in (c.geom1, c.geom2)}
        if bodies == {FOREARM, TORSO}:
            mujoco.mj_contactForce(model, data, i, wrench)
            force += abs(wrench[0])
    return force


def run(env_id: str, episodes: int, seed: int) -> list[dict]:
    import gymnasium as gym

    import toro_envs  # noqa: F401
    from toro_envs.spatial import se2_to_matrix
    from train.diagnose_reach import target_action

    env = gym.make(env_id)
    rows = []
    for s in range(seed, seed + episodes):
        env.reset(seed=s)
        u = env.unwrapped
        goal = (np.linalg.inv(se2_to_matrix(*u.episode.base_se2)) @ u.goal)[:3, 3]
        while True:
            _, _, terminated, truncated, info = env.step(target_action(env))
            if terminated or truncated:
                break
        rows.append({"seed": s, "success": bool(info["is_success"]), "distance": float(info["distance"]),
                     "angle": float(info["angle"]), "forearm_on_torso": float(forearm_on_torso(u.model, u.data)),
                     "goal_x": float(goal[0]), "goal_y": float(goal[1]), "fall": info["termination"]})
    env.close()
    return rows


def summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["success"]]
    miss = [r for r in rows if not r["success"]]
    pressed = [r for r in miss if r["forearm_on_torso"] > PRESSED]
    force = [r["forearm_on_torso"] for r in pressed]
    return {"episodes": len(rows), "success": len(ok), "misses": len(miss), "misses_forearm_pressed": len(pressed),
            "pressed_force_range": [round(min(force), 1), round(max(force), 1)] if force else None,
            "successes_forearm_pressed": int(sum(r["forearm_on_torso"] > PRESSED for r in ok)),
            "misses_goal_y_max": round(max(r["goal_y"] for r in miss), 3) if miss else None,
            "misses_goal_y_min": round(min(r["goal_y"] for r in miss), 3) if miss else None}


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="TORO/Reach-v3")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/reach_goal_contacts.json"))
    args = ap.parse_args(argv)
    from toro_envs.provenance import provenance

    rows = run(args.env, args.episodes, args.seed)
    result = {"env": args.env, "seed": args.seed, "pressed_threshold_n": PRESSED, **summary(rows), "rows": rows,
              "provenance": provenance()}
    print(f"{args.env}, target policy, seeds {args.seed}-{args.seed + args.episodes - 1}: "
          f"{result['success']} of {result['episodes']} succeed; {result['misses']} misses, "
          f"{result['misses_forearm_pressed']} with the forearm on the torso ({result['pressed_force_range']} N), "
          f"goal y of the misses {result['misses_goal_y_min']} .. {result['misses_goal_y_max']} m; "
          f"successes with the forearm pressed: {result['successes_forearm_pressed']}")
    for r in rows:
        if not r["success"]:
            print(f"  miss seed {r['seed']}: {100 * r['distance']:.1f} cm / {r['angle']:.3f} rad, forearm on torso "
                  f"{r['forearm_on_torso']:.1f} N, goal ({r['goal_x']:.3f}, {r['goal_y']:.3f}) m")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
