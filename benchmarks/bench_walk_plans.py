"""Walk plans without walking (issue 14): the footsteps the ``walk`` mode plans in GraspReposition-v1 scenes.

For each scene (``--seeds``) the robot stands where the episode starts, and the walk mode plans
(:meth:`toro_envs.locomotion.Walk.plan_footsteps`; no simulation) the walk to every candidate base
of the table: what the expert asks for when it repositions. Each plan is made twice, the second
time with the scenes in reverse order (after different plans in the process), and the two must give
the same footsteps (the OMPL path is seeded from its inputs with an iteration budget,
:mod:`controllers.ompl_seeding`). Prints a table (plans, refusals, stage / OMPL plans, steps,
planning time, repeated plans equal) and writes ``walk_plans.json`` with every plan's digest, so
that two commits' plans can be compared.

Usage::

    python benchmarks/bench_walk_plans.py [--seeds 4] [--out benchmarks/results]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402

import toro_envs  # noqa: E402, F401
from toro_envs.provenance import provenance  # noqa: E402


def scene_plans(env, seed: int) -> list[dict]:
    """The plans from the start of scene ``seed`` to each candidate base, one row each."""
    _, info = env.reset(seed=seed)
    rows = []
    for j, base in enumerate(np.asarray(info["table"]["base_candidates"], dtype=float)):
        t0 = time.perf_counter()
        plan = env.locomotion.plan_footsteps(env, base)
        row = {"seed": seed, "base": j, "ok": plan.ok, "plan_s": time.perf_counter() - t0}
        if plan.ok:
            poses = np.array([[s.foot, *s.pose] for s in plan.steps])
            row |= {"steps": len(plan.steps), "planner": plan.planner,
                    "digest": hashlib.blake2b(poses.tobytes(), digest_size=8).hexdigest()}
        else:
            row["reason"] = plan.reason
        rows.append(row)
    return rows


def _outcome(row: dict) -> str:
    """What a plan gave: its footsteps' digest, or its refusal."""
    return row["digest"] if row["ok"] else row["reason"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=4, help="scenes (episode seeds 0 ... N-1)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error("--seeds must be >= 1")
    env = gym.make("TORO/GraspReposition-v1").unwrapped
    t0 = time.perf_counter()
    first = [r for s in range(args.seeds) for r in scene_plans(env, s)]
    again = {(r["seed"], r["base"]): r for s in reversed(range(args.seeds)) for r in scene_plans(env, s)}
    equal = sum(_outcome(r) == _outcome(again[r["seed"], r["base"]]) for r in first)
    ok = [r for r in first if r["ok"]]
    summary = {
        "plans": len(first), "refused": len(first) - len(ok),
        "by_planner": {p: sum(r["planner"] == p for r in ok) for p in ("stages", "ompl")},
        "steps_median": float(np.median([r["steps"] for r in ok])) if ok else None,
        "steps_max": max((r["steps"] for r in ok), default=None),
        "plan_s_median": float(np.median([r["plan_s"] for r in first])), "plan_s_max": max(r["plan_s"] for r in first),
        "repeated_equal": equal, "wall_s": time.perf_counter() - t0,
        "rows": first, "args": vars(args) | {"out": str(args.out)}, "provenance": provenance(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "walk_plans.json").write_text(json.dumps(summary, indent=1))
    print(f"| measured | value |\n|---|---|\n| plans (scenes x candidate bases) | {summary['plans']} |")
    print(f"| refused | {summary['refused']} |\n| stages / OMPL | {summary['by_planner']} |")
    print(f"| steps median / max | {summary['steps_median']} / {summary['steps_max']} |")
    print(f"| planning time median / max | {summary['plan_s_median']:.2f} / {summary['plan_s_max']:.2f} s |")
    print(f"| repeated in reverse scene order, equal | {equal} of {len(first)} |")
    print(f"wrote {args.out / 'walk_plans.json'}")


if __name__ == "__main__":
    main()
