"""Episodes per hour of the expert in one process and on two Ray actors, and whether they give the
same rows (``expert.evaluate --workers``, :mod:`expert.parallel`).

The machine is shared, so the runs are interleaved in the same minutes: each round runs the same
seeds once in this process (1 worker) and once on two Ray actors (``ray.init(num_cpus=2)``, started
and stopped within the run: Ray's start, the actors' imports and their experts' construction count
against it, as they do for a user). Reported per run: wall time, episodes per hour, the time to
the first row, the 1-minute load average before and after; per round the ratio of the rates.
Beside the whole runs, the steady rate leaves out Ray's start: workers / mean wall time of an
episode (the ``wall_s`` column, measured inside each episode, so it counts the CPU the workers
share with each other and with the machine's other load).
Repeatability: every run's rows (all columns but the timing ones, ``expert.evaluate.TIMING_COLUMNS``)
are compared with the first run's, and once more with the seeds run in reverse order in this
process (so that every episode but one plans after other episodes than before).

Usage::

    MUJOCO_GL=egl python benchmarks/bench_parallel.py [--env TORO/GraspReposition-v0] [--seed 30]
        [--episodes 8] [--rounds 2] [--workers 2] [--out benchmarks/results/parallel.json]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

os.environ.setdefault("MUJOCO_GL", "egl")

from expert.evaluate import TIMING_COLUMNS, make_runner  # noqa: E402
from expert.parallel import run_jobs  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402

#: Goal of issue 16: episodes per hour with 2 workers over 1 worker on the 2-core machine.
GOAL_SPEEDUP = 1.8


def timed_run(env_id: str, seeds: list[int], workers: int) -> dict:
    """Runs the seeds (in the given order) with ``workers``; rows by seed, wall time and load."""
    make = functools.partial(make_runner, env_id, {}, None)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    rows, arrivals = {}, []
    for row in run_jobs(make, [("full", s) for s in seeds], workers):
        arrivals.append(time.perf_counter() - t0)
        rows[row["seed"]] = row
    wall = time.perf_counter() - t0
    episode_s = sum(r["wall_s"] for r in rows.values()) / len(rows)
    return {"workers": workers, "order": seeds, "wall_s": wall, "episodes_per_hour": 3600 * len(seeds) / wall,
            "episode_wall_s": episode_s, "steady_episodes_per_hour": 3600 * workers / episode_s,
            "first_row_s": arrivals[0], "load_before": load0, "load_after": os.getloadavg()[0], "rows": rows}


def untimed(rows: dict) -> dict:
    return {s: {k: v for k, v in r.items() if k not in TIMING_COLUMNS} for s, r in rows.items()}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="TORO/GraspReposition-v0")
    ap.add_argument("--seed", type=int, default=30)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/parallel.json")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.rounds < 1 or args.workers < 2:
        raise SystemExit("--episodes and --rounds must be >= 1, --workers >= 2")
    seeds = list(range(args.seed, args.seed + args.episodes))
    runs = []
    for r in range(args.rounds):
        for workers in (1, args.workers):
            runs.append(timed_run(args.env, seeds, workers) | {"round": r})
            print(f"round {r}, {workers} worker(s): {runs[-1]['wall_s']:.0f} s, "
                  f"{runs[-1]['episodes_per_hour']:.0f} episodes/h, load {runs[-1]['load_before']:.1f}", flush=True)
    runs.append(timed_run(args.env, seeds[::-1], 1) | {"round": "reverse"})
    reference = untimed(runs[0]["rows"])
    for run in runs:
        run["rows_equal_first"] = untimed(run["rows"]) == reference
        run["rows_differing"] = sorted(s for s in reference if untimed(run["rows"]).get(s) != reference[s])
    def ratios_of(key: str) -> list[float]:
        return [runs[2 * r + 1][key] / runs[2 * r][key] for r in range(args.rounds)]

    ratios, steady = ratios_of("episodes_per_hour"), ratios_of("steady_episodes_per_hour")
    result = {"env": args.env, "seeds": seeds, "workers": args.workers, "goal_speedup": GOAL_SPEEDUP,
              "speedup_per_round": ratios, "steady_speedup_per_round": steady,
              "all_rows_equal": all(run["rows_equal_first"] for run in runs),
              "cpus": os.cpu_count(), "runs": [{k: v for k, v in run.items() if k != "rows"} for run in runs],
              "rows": {str(s): r for s, r in runs[0]["rows"].items()},
              "args": vars(args) | {"out": str(args.out)}, "provenance": provenance()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1, default=str))
    print("\n| run | workers | wall [s] | episodes/h | first row [s] | episode [s] | steady episodes/h | "
          "load 1 min | rows = first run |\n|---|---|---|---|---|---|---|---|---|")
    for run in runs:
        print(f"| {run['round']} | {run['workers']} | {run['wall_s']:.0f} | {run['episodes_per_hour']:.0f} | "
              f"{run['first_row_s']:.0f} | {run['episode_wall_s']:.1f} | {run['steady_episodes_per_hour']:.0f} | "
              f"{run['load_before']:.1f}-{run['load_after']:.1f} | {run['rows_equal_first']} |")
    print(f"speedup {args.workers} vs 1 worker per round, whole runs: {', '.join(f'{x:.2f}' for x in ratios)}; "
          f"steady (workers / mean episode wall time): {', '.join(f'{x:.2f}' for x in steady)} "
          f"(goal >= {GOAL_SPEEDUP}); all rows equal: {result['all_rows_equal']}; wrote {args.out}")


if __name__ == "__main__":
    main()
