"""Benchmark of the primitive shape fitting (expert.perception) beside pyransac3d.

A fixed set of tabletop scenes is rendered by ray casting from a head camera 1.05-1.2 m from the
table centre, with the Xtion noise model (``expert.perception.synthetic``): perfect spheres, boxes
and cylinders (upright and lying) and imperfect ones (ellipsoid-like fruit, slightly bent
cylinders, rounded boxes), one to three objects per scene. For each scene ``parse_scene`` runs on
the full 320x240 cloud; then pyransac3d fits sphere, cuboid and cylinder to the same pre-clusters
in the same process and keeps the shape with the most inliers (its own criterion).

Measured per object: the kind (right or not; a missed object counts as wrong) and the size error:
the largest absolute difference of the size vector to the nominal size of the generating shape
(sphere [r]; box extents with the footprint sorted; cylinder [r, height]). For pyransac3d, whose
cuboid axes have no order, box extents are compared sorted, and its (infinite) cylinder's height
is the extent of its inliers along the axis.

Time: ``parse_scene`` per scene, best of ``--repeats`` runs (the machine may be shared, and other
load only ever adds time); and the fitting time per scene of both methods on the same clusters,
each measured once, one after the other (ours: the "fit" stage of the first run, which includes
normals, all candidates and the plausibility checks). The speed-up is the ratio of the medians
over the scenes.

Usage:
    .venv/bin/python benchmarks/bench_perception.py [--scenes 60] [--out benchmarks/results/perception.json]
        [--figure benchmarks/results/perception_fig3.png] [--no-baseline] [--repeats 3]
        [--keep 1.0] [--description expert/perception/tabletop_sparse.yaml]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.perception import parse_scene  # noqa: E402
from expert.perception import synthetic as syn  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402

TABLE_Z = 0.75
SHAPE_CYCLE = ("sphere", "box", "cylinder", "ellipsoid", "bent_cylinder", "rounded_box")


def make_scenes(count: int, seed: int = 2024) -> list[syn.SyntheticScene]:
    """The fixed benchmark scenes: 1-3 separated objects, camera 1.05-1.2 m from the table centre."""
    rng = np.random.default_rng(seed)
    scenes = []
    for k in range(count):
        n_obj = int(rng.choice([1, 1, 2, 3]))
        objects: list[syn.SyntheticObject] = []
        tries = 0
        while len(objects) < n_obj and tries < 200:
            tries += 1
            shape = SHAPE_CYCLE[(k + len(objects)) % len(SHAPE_CYCLE)]
            xy = rng.uniform([-0.12, -0.22], [0.12, 0.22])
            obj = syn.random_object(rng, shape, xy, TABLE_Z)
            rad = (
                0.5 * np.linalg.norm(obj.truth().extents[:2])
                if obj.kind != "cylinder"
                else 0.5 * max(obj.truth().extents)
            )
            if all(np.linalg.norm(xy - o.pose[:2, 3]) > rad + _radius(o) + 0.05 for o in objects):
                objects.append(obj)
        # 1.05-1.2 m to the table centre keeps every object beyond the Xtion's 0.8 m minimum range
        cam = syn.head_camera(
            np.array([0.0, 0.0, TABLE_Z]),
            distance=rng.uniform(1.05, 1.2),
            pitch_deg=rng.uniform(45.0, 60.0),
            yaw_deg=rng.uniform(-30.0, 30.0),
        )
        scenes.append(syn.make_scene(objects, rng=int(rng.integers(1 << 31)), camera=cam, table_z=TABLE_Z))
    return scenes


def _radius(o: syn.SyntheticObject) -> float:
    e = o.truth().extents
    return 0.5 * max(e) if o.kind == "cylinder" else 0.5 * float(np.linalg.norm(e[:2]))


def size_error(kind: str, size: np.ndarray, truth: np.ndarray) -> float:
    """Largest absolute difference of comparable size vectors, [m]."""
    size, truth = np.asarray(size, float), np.asarray(truth, float)
    if kind == "box":
        size = np.concatenate([np.sort(size[:2]), size[2:]])
        truth = np.concatenate([np.sort(truth[:2]), truth[2:]])
    return float(np.max(np.abs(size - truth)))


def _match(objects, centers: np.ndarray, max_dist: float = 0.06) -> list[int | None]:
    """Index of the found object nearest to each true centre (greedy, closest pairs first)."""
    out: list[int | None] = [None] * len(objects)
    if len(centers) == 0:
        return out
    d = np.array([[np.linalg.norm(o.pose[:3, 3] - c) for c in centers] for o in objects])
    used = set()
    for flat in np.argsort(d, axis=None):
        i, j = np.unravel_index(flat, d.shape)
        if out[i] is None and j not in used and d[i, j] < max_dist:
            out[i] = int(j)
            used.add(int(j))
    return out


def pyransac_fit(points: np.ndarray, thresh: float, iterations: int) -> tuple[str, np.ndarray, np.ndarray]:
    """pyransac3d's best of sphere, cuboid, cylinder by inlier count: (kind, size, centre)."""
    import pyransac3d as pyrsc

    results = []
    try:
        c, r, inl = pyrsc.Sphere().fit(points, thresh=thresh, maxIteration=iterations)
        results.append((len(inl), "sphere", np.array([r]), np.asarray(c, float)))
    except (ValueError, np.linalg.LinAlgError):
        pass
    try:
        res = pyrsc.Cuboid().fit(points, thresh=thresh, maxIteration=iterations)
        ext = np.sort(np.asarray(res.extents, float))
        results.append((len(res.inliers), "box", ext, np.asarray(res.center, float)))
    except (ValueError, np.linalg.LinAlgError, IndexError):
        pass
    try:
        c, axis, r, inl = pyrsc.Cylinder().fit(points, thresh=thresh, maxIteration=iterations)
        axis = np.asarray(axis, float)
        if len(inl) > 1:
            along = points[inl] @ axis
            h = float(along.max() - along.min())
            center = (
                np.asarray(c, float)
                + (0.5 * (along.max() + along.min()) - np.asarray(c, float) @ axis) * axis
            )
            results.append((len(inl), "cylinder", np.array([r, h]), center))
    except (ValueError, np.linalg.LinAlgError, ZeroDivisionError):
        pass
    if not results:
        return "none", np.zeros(0), np.full(3, np.nan)
    _, kind, size, center = max(results, key=lambda t: t[0])
    return kind, size, center


def run(
    count: int,
    baseline: bool,
    iterations: int,
    repeats: int = 3,
    keep: float = 1.0,
    description: str | None = None,
) -> dict:
    scenes = make_scenes(count)
    if keep < 1.0:  # decimated clouds, like fixed-size observation clouds
        pick = np.random.default_rng(7)
        for sc in scenes:
            mask = pick.random(len(sc.points)) < keep
            sc.points, sc.labels = sc.points[mask], sc.labels[mask]
    parse_scene(scenes[0].points, viewpoint=scenes[0].camera.position)  # warm-up (imports, threads)
    rows = []
    for si, sc in enumerate(scenes):
        t0, c0 = time.perf_counter(), time.process_time()
        res = parse_scene(sc.points, description, viewpoint=sc.camera.position)
        t_scene, cpu_scene = time.perf_counter() - t0, time.process_time() - c0
        # best of a few runs: the machine is shared, and the others' load only ever adds time;
        # CPU time (all threads of this process) is less sensitive to it than wall time
        for _ in range(repeats - 1):
            t0, c0 = time.perf_counter(), time.process_time()
            parse_scene(sc.points, description, viewpoint=sc.camera.position)
            t_scene = min(t_scene, time.perf_counter() - t0)
            cpu_scene = min(cpu_scene, time.process_time() - c0)
        found = _match(sc.objects, np.array([o.center for o in res.objects]).reshape(-1, 3))
        base_time = 0.0
        base = [None] * len(sc.objects)
        if baseline:
            random.seed(si)
            fits = []
            t1 = time.perf_counter()
            with np.errstate(all="ignore"):  # its degenerate samples divide by zero; it copes
                for cl in res.clusters:
                    fits.append(pyransac_fit(cl, 0.006, iterations))
            base_time = time.perf_counter() - t1
            centers = np.array([cl.mean(axis=0) for cl in res.clusters]).reshape(-1, 3)
            for i, j in enumerate(_match(sc.objects, centers, max_dist=0.1)):
                base[i] = None if j is None else fits[j]
        for i, obj in enumerate(sc.objects):
            row = {
                "scene": si,
                "shape": obj.shape,
                "kind": obj.kind,
                "true_size": obj.size.tolist(),
                "points": int(np.sum(sc.labels == i)),
                "time_scene": t_scene,
                "cpu_time_scene": cpu_scene,
                "time_fit": res.timings.get("fit", 0.0),
                "n_objects": len(sc.objects),
                "n_found": len(res.objects),
                "time_baseline": base_time,
            }
            j = found[i]
            if j is None:
                row.update(found_kind=None, size_error=None)
            else:
                o = res.objects[j]
                row.update(
                    found_kind=o.kind,
                    size=o.size.tolist(),
                    size_error=size_error(o.kind, o.size, obj.size) if o.kind == obj.kind else None,
                )
            if baseline:
                b = base[i]
                if b is None:
                    row.update(base_kind=None, base_size_error=None)
                else:
                    kind, size, _ = b
                    err = None
                    if kind == obj.kind:
                        tr = np.sort(obj.truth().extents) if kind == "box" else obj.size
                        err = float(np.max(np.abs(size - tr)))
                    row.update(base_kind=kind, base_size_error=err)
            rows.append(row)
    return summarize(rows, scenes, baseline, iterations)


def _stats(values: list[float]) -> dict:
    v = np.array([x for x in values if x is not None], float)
    if len(v) == 0:
        return {"n": 0}
    return {
        "n": int(len(v)),
        "median": float(np.median(v)),
        "p90": float(np.quantile(v, 0.9)),
        "max": float(v.max()),
        "mean": float(v.mean()),
    }


def summarize(rows: list[dict], scenes, baseline: bool, iterations: int) -> dict:
    per_scene = {r["scene"]: r for r in rows}.values()
    out = {
        "command": "benchmarks/bench_perception.py",
        "provenance": provenance(),
        "scenes": len(scenes),
        "objects": len(rows),
        "camera": "320x240, 58x45 deg, 1.05-1.2 m to table centre, pitch 45-60 deg, Xtion noise",
        "ours": {
            "kind_accuracy": float(np.mean([r["found_kind"] == r["kind"] for r in rows])),
            "size_error_m": _stats([r["size_error"] for r in rows]),
            "time_scene_s": _stats([r["time_scene"] for r in per_scene]),
            "cpu_time_scene_s": _stats([r["cpu_time_scene"] for r in per_scene]),
            "time_fit_s": _stats([r["time_fit"] for r in per_scene]),
            "false_positives": int(sum(max(0, r["n_found"] - r["n_objects"]) for r in per_scene)),
        },
        "by_shape": {},
        "rows": rows,
    }
    for shape in SHAPE_CYCLE:
        sub = [r for r in rows if r["shape"] == shape]
        if sub:
            entry = {
                "n": len(sub),
                "kind_accuracy": float(np.mean([r["found_kind"] == r["kind"] for r in sub])),
                "size_error_m": _stats([r["size_error"] for r in sub]),
            }
            if baseline:
                entry["pyransac3d_kind_accuracy"] = float(np.mean([r["base_kind"] == r["kind"] for r in sub]))
                entry["pyransac3d_size_error_m"] = _stats([r["base_size_error"] for r in sub])
            out["by_shape"][shape] = entry
    if baseline:
        t_base = np.array([r["time_baseline"] for r in per_scene])
        t_fit = np.array([r["time_fit"] for r in per_scene])
        out["pyransac3d"] = {
            "iterations": iterations,
            "thresh_m": 0.006,
            "kind_accuracy": float(np.mean([r["base_kind"] == r["kind"] for r in rows])),
            "size_error_m": _stats([r["base_size_error"] for r in rows]),
            "time_fit_s": _stats(list(t_base)),
        }
        out["speedup_fit_median"] = float(np.median(t_base) / np.median(t_fit))
        out["speedup_fit_total"] = float(t_base.sum() / t_fit.sum())
    ours = out["ours"]
    goals = {
        "kinds >= 95 %": ours["kind_accuracy"] >= 0.95,
        "median size error <= 3 mm": ours["size_error_m"].get("median", np.inf) <= 0.003,
        "median time per scene <= 100 ms": ours["time_scene_s"]["median"] <= 0.1,
        "p90 time per scene <= 100 ms": ours["time_scene_s"]["p90"] <= 0.1,
    }
    if baseline:
        goals[">= 10x faster than pyransac3d"] = out["speedup_fit_median"] >= 10.0
        goals["smaller median size error than pyransac3d"] = ours["size_error_m"].get("median", np.inf) < out[
            "pyransac3d"
        ]["size_error_m"].get("median", np.inf)
    out["goals"] = {k: bool(v) for k, v in goals.items()}
    return out


def print_table(res: dict) -> None:
    o = res["ours"]
    print(f"{res['scenes']} scenes, {res['objects']} objects ({res['camera']})")
    hdr = f"{'shape':14s} {'n':>3s} {'kind ok':>8s} {'med err mm':>10s} {'p90 mm':>7s}"
    if "pyransac3d" in res:
        hdr += f" | {'pyrsc ok':>8s} {'med mm':>7s}"
    print(hdr)

    def mm(s):
        return f"{1000 * s['median']:.2f}" if s.get("n") else "-"

    def mm90(s):
        return f"{1000 * s['p90']:.2f}" if s.get("n") else "-"

    for shape, e in res["by_shape"].items():
        line = (
            f"{shape:14s} {e['n']:3d} {100 * e['kind_accuracy']:7.1f}% {mm(e['size_error_m']):>10s} "
            f"{mm90(e['size_error_m']):>7s}"
        )
        if "pyransac3d" in res:
            line += f" | {100 * e['pyransac3d_kind_accuracy']:7.1f}% {mm(e['pyransac3d_size_error_m']):>7s}"
        print(line)
    line = (
        f"{'all':14s} {res['objects']:3d} {100 * o['kind_accuracy']:7.1f}% {mm(o['size_error_m']):>10s} "
        f"{mm90(o['size_error_m']):>7s}"
    )
    if "pyransac3d" in res:
        b = res["pyransac3d"]
        line += f" | {100 * b['kind_accuracy']:7.1f}% {mm(b['size_error_m']):>7s}"
    print(line)
    print(
        f"parse_scene per scene: median {1000 * o['time_scene_s']['median']:.1f} ms, "
        f"p90 {1000 * o['time_scene_s']['p90']:.1f} ms, max {1000 * o['time_scene_s']['max']:.1f} ms; "
        f"false positives {o['false_positives']}"
    )
    print(
        "parse_scene CPU time per scene (all threads): "
        f"median {1000 * o['cpu_time_scene_s']['median']:.1f} ms, "
        f"p90 {1000 * o['cpu_time_scene_s']['p90']:.1f} ms"
    )
    if "pyransac3d" in res:
        print(
            f"fitting per scene, same clusters: ours median {1000 * o['time_fit_s']['median']:.1f} ms, "
            f"pyransac3d ({res['pyransac3d']['iterations']} iterations per shape) median "
            f"{1000 * res['pyransac3d']['time_fit_s']['median']:.1f} ms; speed-up median "
            f"{res['speedup_fit_median']:.1f}x, total {res['speedup_fit_total']:.1f}x"
        )


def print_goals(res: dict) -> None:
    print("goals: " + "; ".join(f"{k}: {'met' if v else 'NOT met'}" for k, v in res["goals"].items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--out", default="benchmarks/results/perception.json")
    ap.add_argument("--figure", default="benchmarks/results/perception_fig3.png")
    ap.add_argument("--iterations", type=int, default=1000, help="pyransac3d RANSAC iterations per shape")
    ap.add_argument("--no-baseline", action="store_true", help="skip pyransac3d")
    ap.add_argument("--repeats", type=int, default=3, help="parse_scene runs per scene; the best is kept")
    ap.add_argument(
        "--keep", type=float, default=1.0, help="fraction of each cloud's points kept (decimation)"
    )
    ap.add_argument("--description", default=None, help="scene description YAML (default: tabletop.yaml)")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    res = run(
        args.scenes, not args.no_baseline, args.iterations, max(1, args.repeats), args.keep, args.description
    )
    res["keep"], res["description"] = args.keep, args.description or "tabletop.yaml"
    res["load_average_1min"] = [load_before, os.getloadavg()[0]]
    print_table(res)
    print_goals(res)
    print(
        f"machine load (1-min average, {os.cpu_count()} CPUs) before/after: "
        f"{res['load_average_1min'][0]:.1f}/{res['load_average_1min'][1]:.1f}"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    print(f"wrote {out}")
    if args.figure:
        from expert.perception.plot import figure3

        path = figure3(args.figure)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
