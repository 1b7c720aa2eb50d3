"""Reachability / capability map benchmark (issue 7): build time, file size, query rates, accuracy.

Measured in one run, each vectorized query beside a plain per-query Python loop:

* build: the shipped map's settings rebuilt into a temporary file (goal <= 5 min on 2 cores),
  and whether the result is bit-identical to the shipped map (the build is deterministic);
* file size of the shipped map (goal <= 20 MB);
* single-pose reachability (goal >= 20,000 queries per ms; the paper reports about 2,000), for
  random poses in the workspace's bounding box (cache-unfriendly) and for grasp-like poses in a
  20 cm region, vectorized vs. ``is_reachable`` called once per pose;
* capability per point, vectorized vs. looped;
* the same two queries by their numpy reference paths (``is_reachable_numpy``,
  ``capability_numpy``; the default paths are compiled with numba), and whether the compiled
  verdicts equal the reference's on the timed poses;
* the cube query of base placement (20 cm cube), vectorized vs. looped;
* accuracy: coverage (fresh FK poses reported reachable, goal >= 99 %) and agreement with
  pinocchio IK on 1000 random poses in the workspace's bounding box (goal >= 96 %, issue 16 item 5);
* the Fig. 6-like pictures;
* a last table of every number against its goal (:data:`GOALS`), also in the JSON.

Usage: ``python benchmarks/bench_reachability.py [--out benchmarks/results/reachability.json]
[--skip-build] [--skip-accuracy] [--ik-poses 1000]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.evaluate import wilson  # noqa: E402
from reachability import BatchChainFK, CapabilityMap, ChainIK, body_model_from_mjcf  # noqa: E402
from reachability.build import TORO_LINKS, TORO_OBSTACLES, BuildSettings, build_map  # noqa: E402
from reachability.maps import MANIPULATION_CHAIN, random_poses, shipped_map_path, toro_model_path  # noqa: E402
from reachability.plots import write_figures  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402

#: Goals of issue 16 item 5: name -> (bound, "min" or "max", unit).
GOALS = {
    "agreement_with_ik": (0.96, "min", "fraction"),
    "fk_reported_reachable": (0.99, "min", "fraction"),
    "build_seconds_idle_cores": (300.0, "max", "s on 2 idle cores, from the build's CPU times"),
    "file_mb": (20.0, "max", "MB"),
    "is_reachable_per_ms_cpu": (20_000.0, "min", "queries/ms of CPU time, random poses, 1 M vectorized"),
}


def goal_rows(result: dict) -> list[dict]:
    """Each measured number of :data:`GOALS` beside its goal and whether it is met (a number not
    measured in this run, e.g. the build time of a map built before builds recorded their CPU
    times: ``value`` and ``met`` None)."""
    values = {
        "agreement_with_ik": result.get("accuracy", {}).get("agreement_with_ik"),
        "fk_reported_reachable": result.get("accuracy", {}).get("fk_reported_reachable"),
        # The timed build's, or (--skip-build) the shipped map's own build record.
        "build_seconds_idle_cores": (result["build"]["seconds_idle_cores"] if "build" in result
                                     else result["map"]["build_info"].get("build_seconds_idle_cores")),
        "file_mb": result["map"]["bytes"] / 1e6,
        # By CPU time: on a loaded machine the wall-clock rate measures the other processes too (both
        # are in the query table above).
        "is_reachable_per_ms_cpu": result["queries"][0]["vectorized_per_ms_cpu"],
    }
    rows = []
    for name, (bound, kind, unit) in GOALS.items():
        v = values[name]
        met = None if v is None else bool(v >= bound if kind == "min" else v <= bound)
        rows.append({"name": name, "value": v, "goal": f"{'>=' if kind == 'min' else '<='} {bound:g}", "unit": unit,
                     "met": met})
    return rows


def best_of(fn, repeats: int = 5) -> tuple[float, float]:
    """Shortest wall time and shortest CPU time of ``repeats`` calls, [s].

    The minimum is the run least disturbed by other processes; CPU time (this process only)
    discounts the time the scheduler gave to others on a shared machine.
    """
    wall = cpu = float("inf")
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    return wall, cpu


def rate_pair(name: str, vectorized, looped, n_vec: int, n_loop: int) -> dict:
    """Queries per ms of a vectorized call over n_vec items and of a loop over n_loop items."""
    w_vec, c_vec = best_of(vectorized)
    w_loop, c_loop = best_of(looped, repeats=2)
    row = {
        "query": name,
        "vectorized_per_ms": n_vec / w_vec / 1e3,
        "vectorized_per_ms_cpu": n_vec / c_vec / 1e3,
        "loop_per_ms": n_loop / w_loop / 1e3,
        "loop_per_ms_cpu": n_loop / c_loop / 1e3,
        "vectorized_n": n_vec,
        "loop_n": n_loop,
    }
    row["speedup"] = row["vectorized_per_ms"] / row["loop_per_ms"]
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "reachability.json")
    p.add_argument("--figures", type=Path, default=ROOT / "benchmarks" / "results", help="folder for the PNGs")
    p.add_argument("--skip-build", action="store_true", help="do not time the map build")
    p.add_argument("--workers", type=int, default=2, help="processes for the timed build")
    p.add_argument("--skip-accuracy", action="store_true", help="do not measure FK coverage and IK agreement")
    p.add_argument("--ik-poses", type=int, default=1000)
    p.add_argument("--seed", type=int, default=2024)
    args = p.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    result: dict = {"provenance": provenance()}

    cmap = CapabilityMap.load()
    shipped = shipped_map_path()
    result["map"] = {
        "file": str(shipped.relative_to(ROOT)) if shipped.is_relative_to(ROOT) else str(shipped),
        "bytes": shipped.stat().st_size,
        "grid": list(cmap.shape),
        "resolution_m": cmap.resolution,
        "orientations": cmap.orientations.size,
        "occupied_voxels": int((cmap.capability_grid() > 0).sum()),
        "build_info": cmap.build_info,
    }

    # ---------------------------------------------------------------- build
    model_path = toro_model_path()
    model = pin.buildModelFromMJCF(str(model_path))
    if not args.skip_build:
        settings = BuildSettings(**cmap.build_info["settings"])
        t = time.perf_counter()
        built = build_map(model, MANIPULATION_CHAIN, model_path, TORO_LINKS, TORO_OBSTACLES, settings,
                          workers=args.workers, progress=False)
        seconds = time.perf_counter() - t
        with tempfile.TemporaryDirectory() as tmp:
            size = built.save(Path(tmp) / "m.npz").stat().st_size
        same = built.shape == cmap.shape and np.array_equal(built.bits(), cmap.bits())
        result["build"] = {"seconds": seconds, "workers": args.workers, "samples": built.build_info["samples"],
                           "bytes": size, "identical_to_shipped": bool(same), "goal_seconds": GOALS["build_seconds"][0],
                           "load_average_after": os.getloadavg()[0],
                           "cpu_seconds": built.build_info["build_cpu_seconds"],
                           "seconds_idle_cores": built.build_info["build_seconds_idle_cores"],
                           "coverage": built.build_info["coverage"]}
        del built

    # ---------------------------------------------------------------- query rates
    lo, hi = cmap.workspace_bounds()
    n = 1_000_000
    poses = random_poses(rng, n, lo, hi)
    centre = np.array([0.45, -0.25, 0.05])
    local = random_poses(rng, n, centre - 0.10, centre + 0.10)
    loop_n = 20_000
    load_before = f"{os.getloadavg()[0]:.2f}"
    rows = [
        rate_pair("is_reachable, random poses in workspace box",
                  lambda: cmap.is_reachable(poses), lambda: [cmap.is_reachable(q) for q in poses[:loop_n]], n, loop_n),
        rate_pair("is_reachable, grasp-like poses in a 20 cm region",
                  lambda: cmap.is_reachable(local), lambda: [cmap.is_reachable(q) for q in local[:loop_n]], n, loop_n),
        rate_pair("capability, random points in workspace box",
                  lambda: cmap.capability(poses[:, :3, 3]),
                  lambda: [cmap.capability(q[:3, 3]) for q in poses[:loop_n]], n, loop_n),
    ]
    # The numpy reference paths (is_reachable_numpy, capability_numpy) in the same run, for comparison.
    numpy_rows = [
        rate_pair("is_reachable_numpy, random poses in workspace box", lambda: cmap.is_reachable_numpy(poses),
                  lambda: [cmap.is_reachable_numpy(q) for q in poses[:loop_n]], n, loop_n),
        rate_pair("is_reachable_numpy, grasp-like poses in a 20 cm region", lambda: cmap.is_reachable_numpy(local),
                  lambda: [cmap.is_reachable_numpy(q) for q in local[:loop_n]], n, loop_n),
        rate_pair("capability_numpy, random points in workspace box",
                  lambda: cmap.capability_numpy(poses[:, :3, 3]),
                  lambda: [cmap.capability_numpy(q[:3, 3]) for q in poses[:loop_n]], n, loop_n),
    ]
    same = bool(np.array_equal(cmap.is_reachable(poses), cmap.is_reachable_numpy(poses))
                and np.array_equal(cmap.is_reachable(local), cmap.is_reachable_numpy(local)))
    m = 20_000
    targets = local[:m]
    rows.append(rate_pair("cube_query (20 cm cube), grasp targets",
                          lambda: cmap.cube_query(targets, 0.20),
                          lambda: [cmap.cube_query(t, 0.20) for t in targets[:5000]], m, 5000))
    result["queries"] = rows
    result["queries_numpy_reference"] = numpy_rows
    result["compiled_equals_numpy"] = same
    result["load_average_during_queries"] = [float(load_before), os.getloadavg()[0]]
    result["query_goal_per_ms"] = 20_000
    result["paper_per_ms"] = 2_000

    # ---------------------------------------------------------------- accuracy
    if not args.skip_accuracy:
        kin = BatchChainFK(model, MANIPULATION_CHAIN)
        body = body_model_from_mjcf(str(model_path), model, kin, TORO_LINKS, TORO_OBSTACLES)
        q = kin.sample(rng, 400_000)
        q = q[~body.collides(kin.joint_frames(q))][:200_000]
        fk_cov = float(cmap.is_reachable(kin.fk(q)).mean())
        ik = ChainIK(model, kin, body)
        ik_poses = random_poses(rng, args.ik_poses, lo, hi)
        t = time.perf_counter()
        ik_ok = ik.reachable(ik_poses, rng)
        ik_seconds = time.perf_counter() - t
        map_ok = cmap.is_reachable(ik_poses)
        agree = int(np.sum(ik_ok == map_ok))
        result["accuracy"] = {
            "fk_poses": len(q),
            "fk_reported_reachable": fk_cov,
            "ik_poses": args.ik_poses,
            "ik_settings": ik.settings.__dict__,
            "ik_seconds": ik_seconds,
            "agreement_with_ik": agree / args.ik_poses,
            "agreement_with_ik_95ci": list(wilson(agree, args.ik_poses)),
            "ik_reachable": int(ik_ok.sum()),
            "map_reachable": int(map_ok.sum()),
            "both_reachable": int((ik_ok & map_ok).sum()),
            "map_only": int((map_ok & ~ik_ok).sum()),
            "ik_only": int((ik_ok & ~map_ok).sum()),
        }

        figures = write_figures(cmap, args.figures / "reachability_fig6")
        result["figures"] = [str(f.relative_to(ROOT)) if f.is_relative_to(ROOT) else str(f) for f in figures]

    # ---------------------------------------------------------------- report
    print(f"shipped map: {result['map']['file']}, {result['map']['bytes'] / 1e6:.2f} MB, grid {cmap.shape}, "
          f"{cmap.orientations.size} orientations, {result['map']['occupied_voxels']} occupied voxels")
    if "build" in result:
        b = result["build"]
        print(f"build: {b['seconds']:.1f} s with {b['workers']} workers for {b['samples'] / 1e6:.0f} M samples "
              f"under a load of {b['load_average_after']:.1f} ({b['seconds_idle_cores']:.0f} s on idle cores by "
              f"its CPU times; goal <= 300 s), identical to shipped: {b['identical_to_shipped']}")
    print(f"\nload average before/after the query timing: {load_before} / {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} CPUs (wall-clock rates suffer when other processes run; CPU-time rates less)")
    print(f"{'query':58s} {'vectorized/ms':>14s} {'(CPU time)':>11s} {'loop/ms':>9s} {'speedup':>8s}")
    for r in rows + numpy_rows:
        print(f"{r['query']:58s} {r['vectorized_per_ms']:14,.0f} {r['vectorized_per_ms_cpu']:11,.0f} "
              f"{r['loop_per_ms']:9,.1f} {r['speedup']:7,.0f}x")
    print(f"compiled verdicts equal the numpy reference's on both pose sets: {same}")
    a = result.get("accuracy")
    if a is not None:
        print(f"\nfresh FK poses reported reachable: {a['fk_reported_reachable']:.4f} of {a['fk_poses']}")
        print(f"agreement with pinocchio IK on {a['ik_poses']} random poses: {a['agreement_with_ik']:.4f} "
              f"(95 % interval {a['agreement_with_ik_95ci'][0]:.3f}-{a['agreement_with_ik_95ci'][1]:.3f}) "
              f"(IK {a['ik_reachable']}, map {a['map_reachable']}, both {a['both_reachable']}; "
              f"{a['ik_seconds']:.0f} s)")
    result["goals"] = goal_rows(result)
    print(f"\n{'number':24s} {'value':>12s} {'goal':>10s}  met  unit")
    for g in result["goals"]:
        v = "not measured" if g["value"] is None else f"{g['value']:12,.4g}"
        met = "-  " if g["value"] is None else ("yes" if g["met"] else "NO ")
        print(f"{g['name']:24s} {v:>12s} {g['goal']:>10s}  {met}  {g['unit']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2, default=float) + "\n")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
