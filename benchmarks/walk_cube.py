"""The expert's uncertainty cube for walking (v1) from the walks its episodes measured.

Reads the ``walk_errors`` column (each finished walk's final pelvis error against its goal,
distance [m] and |yaw| [rad], measured by the simulator: ``info["walk_error"]``) of
``expert.evaluate`` result folders, prints the errors' median / p95 / max and the cube that
:func:`expert.base_placement.cube_from_walk_errors` gives (``2 (p95 distance + 0.6 m x p95 yaw)``,
rounded up to 1 cm, at least one voxel of the shipped capability map), beside
``expert.config.WALK_CUBE`` in use, and writes them as JSON.

Usage::

    python benchmarks/walk_cube.py DIR [DIR ...] [--out benchmarks/results/walk_cube.json]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.base_placement import GRASP_LEVER, cube_from_walk_errors  # noqa: E402
from expert.config import WALK_CUBE  # noqa: E402
from reachability import CapabilityMap  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402


def load(dirs: list[Path]) -> tuple[np.ndarray, int]:
    """The walk errors (N, 2) of every episode in the folders' ``results.csv``, and the episode count."""
    rows, episodes = [], 0
    for d in dirs:
        path = d / "results.csv"
        if not path.is_file():
            raise ValueError(f"{d}: no results.csv (run python -m expert.evaluate --env TORO/GraspReposition-v1 "
                             f"--out {d} first)")
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                episodes += 1
                rows.extend(json.loads(row["walk_errors"] or "[]"))
    return np.array(rows, dtype=float).reshape(-1, 2), episodes


def summary(errors: np.ndarray, episodes: int, resolution: float) -> dict:
    """Median, p95 and max of the distance [cm] and yaw [deg], and the cube [m] (at least ``resolution``)."""
    d, yaw = errors[:, 0] * 100, np.degrees(errors[:, 1])
    stats = {name: {"median": float(np.median(v)), "p95": float(np.quantile(v, 0.95)), "max": float(v.max())}
             for name, v in (("distance_cm", d), ("yaw_deg", yaw))}
    return {"episodes": episodes, "walks": len(errors), **stats, "lever_m": GRASP_LEVER,
            "cube_before_voxel_m": cube_from_walk_errors(errors, resolution=0.0), "map_resolution_m": resolution,
            "cube_m": cube_from_walk_errors(errors, resolution), "walk_cube_in_use_m": WALK_CUBE}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/walk_cube.json")
    args = ap.parse_args(argv)
    errors, episodes = load(args.dirs)
    if not len(errors):
        ap.error("no finished walks in these results (walk_errors empty): run v1 episodes first")
    s = summary(errors, episodes, CapabilityMap.load().resolution)
    print("| measured | median | p95 | max |\n|---|---|---|---|")
    print(f"| final pelvis distance to the goal [cm] | {s['distance_cm']['median']:.2f} | "
          f"{s['distance_cm']['p95']:.2f} | {s['distance_cm']['max']:.2f} |")
    print(f"| final yaw error [deg] | {s['yaw_deg']['median']:.3f} | {s['yaw_deg']['p95']:.3f} | "
          f"{s['yaw_deg']['max']:.3f} |")
    print(f"{s['walks']} walks in {episodes} episodes; cube 2 (p95 distance + {GRASP_LEVER} m x p95 yaw), "
          f"rounded up to 1 cm: {s['cube_before_voxel_m']:.2f} m; at least one map voxel "
          f"({s['map_resolution_m']:.2f} m): {s['cube_m']:.2f} m (in use: WALK_CUBE = {WALK_CUBE:.2f} m)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"summary": s, "dirs": [str(d) for d in args.dirs], "provenance": provenance()},
                                   indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
