"""The GraspClutter-v0 episodes that ended "table not found", rerun with the expert as it is now.

Reads the seeds whose ``failure`` starts with ``"table not found"`` from an ``expert.evaluate``
result folder (default: ``benchmarks/results/grasp_weights_e2e/paper``, 200 episodes, seeds
300-499), reruns each with the same env and the ``full`` baseline (the paper's weights, the tag
found by the expert), prints one row per seed (before / after) and the counts, and writes them as
JSON.

Usage::

    MUJOCO_GL=egl python benchmarks/tag_clutter_seeds.py [--before benchmarks/results/grasp_weights_e2e/paper]
        [--out benchmarks/results/tag_clutter_seeds.json]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.evaluate import EpisodeRunner  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402

BEFORE = ROOT / "benchmarks/results/grasp_weights_e2e/paper"
NOT_FOUND = "table not found"


def failed_seeds(folder: Path) -> tuple[str, list[int]]:
    """The env id of a result folder and its seeds that ended "table not found"."""
    config = json.loads((folder / "run_config.json").read_text())
    with open(folder / "results.csv", newline="") as f:
        seeds = [int(r["seed"]) for r in csv.DictReader(f) if r["failure"].startswith(NOT_FOUND)]
    return config["env"], seeds


def outcome(row: dict) -> str:
    """``"success"`` or the failure (its reason shortened to the part before a colon)."""
    return "success" if row["success"] else str(row["failure"]).split(":")[0]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", type=Path, default=BEFORE)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/tag_clutter_seeds.json")
    args = ap.parse_args(argv)
    env_id, seeds = failed_seeds(args.before)
    runner = EpisodeRunner(env_id, {}, "full")
    rows = []
    print("| seed | before | after | relocations | sightings |\n|---|---|---|---|---|")
    for seed in seeds:
        row = runner(seed)
        rows.append({"seed": seed, "after": outcome(row), "failure": row["failure"],
                     "relocations": row["relocations"], "sightings": row["sightings"]})
        print(f"| {seed} | {NOT_FOUND} | {rows[-1]['after']} | {row['relocations']} | {row['sightings']} |", flush=True)
    runner.close()
    counts = Counter(r["after"] for r in rows)
    print(f"\n{len(rows)} seeds: " + ", ".join(f"{n} {k}" for k, n in counts.most_common()))
    before = args.before.resolve()
    before = before.relative_to(ROOT) if before.is_relative_to(ROOT) else before  # a folder outside the repo too
    args.out.write_text(json.dumps({"env": env_id, "before": str(before), "seeds": rows,
                                    "counts": dict(counts), "provenance": provenance()}, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
