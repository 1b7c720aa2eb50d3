"""Experiment I of the paper (Sec. VI-A, Fig. 6): a box on the round table, base repositioning.

A box (5 x 6 x 8 cm by default) stands at one fixed place near the rim of the round table; the
robot starts at each of the table's 16 candidate bases in turn (the sweep of the start angle
around the table, reset option ``start_base``) and the full scripted expert
(:class:`expert.policy.GraspExpert`, perceive-plan-reposition-act) runs a few seeded episodes
from each. The table gives per start angle: success, relocations, the base Algorithm 1 chose
(``rank_bases``), the base the robot ended at, and the time of ``rank_bases`` inside the
episodes. The referee (this script, not the expert) also reports from which candidates the true
box's grasps are reachable by the map, so the table shows which starts needed repositioning.

``rank_bases`` is also timed directly: the grasp set the expert perceived at the Fig. 6 start
base (its non-colliding grasps) against the 16 hip frames, median of many calls (paper: about
100 ms; goal <= 5 ms).

Fig. 6 analogue (PNG): for the start base and bases 45 and 67.5 deg further around the table
toward the optimum, plus the optimum, the voxels of the grasping regions (the cube c the expert used, 0.20 m in v0,
around each non-colliding perceived grasp) in the hip frame, coloured by capability (left) and those
reachable with the grasp's orientation (right). The voxels are enumerated here and queried with
``CapabilityMap.capability`` / ``is_reachable``; their counts are checked against
``CapabilityMap.cube_query`` (what Algorithm 1 uses).

``--env TORO/GraspReposition-v1`` runs the same with walking: every relocation is a walk under the
balancing controller, the cube is the walks' (``ExpertConfig.walk_cube``; the paper's 20 cm with
``relocate``, v0, the default).

Usage::

    MUJOCO_GL=egl python benchmarks/bench_experiment1.py [--seeds 3] [--starts 0 1 ...]
        [--out benchmarks/results/experiment1.json] [--fig6-start 6] [--timing-calls 2000]
        [--env TORO/GraspReposition-v1]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from types import SimpleNamespace

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import toro_envs  # noqa: E402, F401
from expert.base_placement import hip_frames, rank_bases  # noqa: E402
from expert.config import ExpertConfig  # noqa: E402
from expert.grasps import HandSpec, plan_grasps  # noqa: E402
from expert.policy import GraspExpert  # noqa: E402
from expert.stages.reposition import uncertainty_cube  # noqa: E402
from reachability import CapabilityMap  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402

ENV_ID = "TORO/GraspReposition-v0"
#: The walking version (``--env``).
WALK_ENV_ID = "TORO/GraspReposition-v1"
PAPER_RANK_BASES_MS = 100.0
GOAL_RANK_BASES_MS = 5.0


class FixedOptions(gym.Wrapper):
    """Passes fixed reset options (the expert calls ``reset(seed=...)`` only)."""

    def __init__(self, env: gym.Env, options: dict) -> None:
        super().__init__(env)
        self.options = options

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed, options=self.options if options is None else options)


def nearest_candidate(cands: np.ndarray, se2: np.ndarray) -> int:
    """Index of the candidate base (M, 3) nearest to an SE(2) pose (position, then yaw)."""
    cost = np.linalg.norm(cands[:, :2] - se2[:2], axis=1) + 0.1 * (1 - np.cos(cands[:, 2] - se2[2]))
    return int(np.argmin(cost))


def table_angles_deg(cands: np.ndarray, table_frame: np.ndarray) -> np.ndarray:
    """Angle of each candidate base around the table centre (table frame), [deg] in [0, 360)."""
    local = (cands[:, :2] - table_frame[:2, 3]) @ table_frame[:2, :2]
    return np.degrees(np.arctan2(local[:, 1], local[:, 0])) % 360.0


def instrument(expert: GraspExpert, record: dict) -> None:
    """Wraps ``expert.choose_base`` to record what Algorithm 1 saw and chose (per call)."""
    original = expert.choose_base

    def choose_base(ctx, grasps, selection, rule=None):
        cands = np.asarray(ctx.table["base_candidates"])
        hips = hip_frames(cands, ctx.readout.pelvis_pose()[2, 3])
        free = grasps.poses[selection.collision_free]
        here = nearest_candidate(cands, ctx.readout.base_se2())
        base = original(ctx, grasps, selection, rule=rule)
        cube = uncertainty_cube(ctx)
        d = rank_bases(ctx.parts.cmap, free, hips, cube=cube) if len(free) else np.zeros(len(hips))
        record["cube"] = cube
        record.setdefault("calls", []).append({
            "from_base": here, "chosen": None if base is None else nearest_candidate(cands, base),
            "d": d.tolist(), "n_grasps": len(grasps), "n_free": int(len(free)),
            "free_poses": free, "hips": hips, "top_free": int((free[:, 2, 2] < -0.7).sum()) if len(free) else 0})
        return base

    expert.choose_base = choose_base


def referee_reachability(env, options: dict, cmap: CapabilityMap) -> dict:
    """From which candidates the TRUE box's grasps are reachable by the map (the referee's view)."""
    _, info = env.reset(seed=0, options={**options, "start_base": 0})
    u = env.unwrapped
    spec = u.object_spec
    prim = SimpleNamespace(kind=spec.kind, pose=np.asarray(spec.pose), size=np.asarray(spec.size, float))
    grasps = plan_grasps(prim, HandSpec.ilimb())
    cands = np.asarray(info["table"]["base_candidates"])
    hips = hip_frames(cands, u.data.xpos[u.model.body("pelvis").id][2])
    reach = [int(cmap.is_reachable(np.einsum("ij,njk->nik", np.linalg.inv(h), grasps.poses)).sum()) for h in hips]
    d = rank_bases(cmap, grasps.poses, hips)
    return {"n_grasps": len(grasps), "reachable_grasps": reach, "d": d.tolist(), "best": int(np.argmax(d)),
            "object_pose": np.asarray(spec.pose).tolist(), "table_frame": np.asarray(info["table"]["frame"]).tolist(),
            "candidates": cands.tolist()}


def time_rank_bases(cmap: CapabilityMap, free: np.ndarray, hips: np.ndarray, calls: int) -> dict:
    """Median (and spread) of direct ``rank_bases`` calls, wall and CPU time [ms]."""
    rank_bases(cmap, free, hips)  # warm up
    wall, cpu = np.empty(calls), np.empty(calls)
    for k in range(calls):
        t, c = time.perf_counter(), time.process_time()
        rank_bases(cmap, free, hips)
        wall[k], cpu[k] = time.perf_counter() - t, time.process_time() - c
    q = cmap.cube_query(np.einsum("mij,njk->mnik", np.linalg.inv(hips), free).reshape(-1, 4, 4))
    return {"calls": calls, "n_grasps": int(len(free)), "n_hips": int(len(hips)),
            "voxel_queries": int(q.voxels.sum()),
            "median_ms": 1e3 * float(np.median(wall)), "p10_ms": 1e3 * float(np.percentile(wall, 10)),
            "p90_ms": 1e3 * float(np.percentile(wall, 90)), "min_ms": 1e3 * float(wall.min()),
            "median_cpu_ms": 1e3 * float(np.median(cpu)), "paper_ms": PAPER_RANK_BASES_MS,
            "goal_ms": GOAL_RANK_BASES_MS, "goal_met": bool(np.median(wall) * 1e3 <= GOAL_RANK_BASES_MS)}


def region_voxels(cmap: CapabilityMap, pose_in_hip: np.ndarray,
                  cube: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voxel centres (K, 3) of the cube around a grasp (hip frame), their capability and whether the
    grasp's orientation is reachable there (the enumeration ``cube_query`` does, done explicitly)."""
    res = cmap.resolution
    rel = (pose_in_hip[:3, 3] - cmap.origin) / res - 0.5
    half = 0.5 * cube / res
    lo, hi = np.ceil(rel - half - 1e-9).astype(int), np.floor(rel + half + 1e-9).astype(int)
    axes = [np.arange(lo[a], hi[a] + 1) for a in range(3)]
    idx = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    centres = cmap.origin + (idx + 0.5) * res
    cap = cmap.capability(centres)
    poses = np.repeat(pose_in_hip[None], len(centres), axis=0)
    poses[:, :3, 3] = centres
    return centres, cap, cmap.is_reachable(poses)


def fig6_rows(cmap: CapabilityMap, free: np.ndarray, hips: np.ndarray, bases: list[int], cube: float) -> list[dict]:
    rows = []
    for j in bases:
        in_hip = np.einsum("ij,njk->nik", np.linalg.inv(hips[j]), free)
        q = cmap.cube_query(in_hip, cube=cube)
        per = [region_voxels(cmap, p, cube) for p in in_hip]
        r = np.array([int(x[2].sum()) for x in per])
        c = np.array([float(x[1].mean()) for x in per])  # voxels outside the grid count as 0, as in cube_query
        rows.append({"base": j, "grasps_in_hip": in_hip, "voxels": per, "r": r, "c": c, "d": float((r * c).sum()),
                     "check_r_equal": bool(np.array_equal(r, q.reachable)),
                     "check_c_close": bool(np.allclose(c, q.capability, atol=1e-6)),
                     "rank_bases_d": float(rank_bases(cmap, free, hips[j : j + 1], cube=cube)[0])})
    return rows


def plot_fig6(rows: list[dict], angles: np.ndarray, start: int, path: Path, cube: float = 0.20) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cmax = max(float(np.concatenate([v[1] for row in rows for v in row["voxels"]]).max()), 1e-6)
    everything = np.concatenate([v[0] for row in rows for v in row["voxels"]] + [np.zeros((1, 3))])
    lo, hi = everything.min(axis=0) - 0.03, everything.max(axis=0) + 0.03  # one view for all rows
    fig = plt.figure(figsize=(10, 4.2 * len(rows)))
    sc = None
    for i, row in enumerate(rows):
        pts = np.concatenate([v[0] for v in row["voxels"]])
        cap = np.concatenate([v[1] for v in row["voxels"]])
        reach = np.concatenate([v[2] for v in row["voxels"]])
        grasp = row["grasps_in_hip"][:, :3, 3]
        dang = (angles[row["base"]] - angles[start] + 180) % 360 - 180
        label = (f"base {row['base']} ({dang:+.1f} deg from the start): d = {row['d']:.1f}, "
                 f"sum r = {int(row['r'].sum())}, mean c = {row['c'].mean():.3f}")
        for k in range(2):
            ax = fig.add_subplot(len(rows), 2, 2 * i + k + 1, projection="3d")
            if k == 0:
                sc = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=cap, cmap="jet_r", vmin=0.0, vmax=cmax, s=14,
                                alpha=0.55, depthshade=False)
                ax.set_title("capability\n" + label, fontsize=8)
            else:
                ax.scatter(*pts[~reach].T, color="0.8", s=5, alpha=0.25, depthshade=False)
                ax.scatter(*pts[reach].T, color="tab:blue", s=16, alpha=0.8, depthshade=False)
                ax.set_title(f"reachable with the grasp orientation ({int(reach.sum())} of {len(reach)} voxels)",
                             fontsize=8)
            ax.scatter(*grasp.T, color="k", marker="x", s=30)
            ax.scatter([0], [0], [0], color="tab:red", marker="^", s=40)
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_zlim(lo[2], hi[2])
            ax.set_xlabel("x [m]", fontsize=7)
            ax.set_ylabel("y [m]", fontsize=7)
            ax.set_zlabel("z [m]", fontsize=7)
            ax.tick_params(labelsize=6)
            ax.view_init(elev=25, azim=-120)
    fig.suptitle(f"Experiment I analogue (Fig. 6): grasping regions ({100 * cube:.0f} cm cubes) of the perceived "
                 "non-colliding grasps in the hip frame\n(x: grasp positions, red triangle: hip origin)", fontsize=9)
    fig.subplots_adjust(right=0.9, top=0.95, hspace=0.25)
    if sc is not None:
        fig.colorbar(sc, cax=fig.add_axes([0.93, 0.35, 0.015, 0.3]), label="capability")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_sweep(per_start: list[dict], angles: np.ndarray, ref: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.8))
    a = np.array([angles[p["start"]] for p in per_start])
    ax.bar(a, [p["success_rate"] for p in per_start], width=15, color="tab:green", alpha=0.7, label="success rate")
    ax.plot(a, [p["mean_relocations"] for p in per_start], "ko-", label="mean relocations")
    reach = np.array(ref["reachable_grasps"])
    ax.plot(angles, reach / max(reach.max(), 1), "b^", label="true-box grasps reachable (referee, normalized)")
    ax.set_xlabel("start angle around the table [deg] (table frame)")
    ax.set_ylim(0, max(2.2, max(p["mean_relocations"] for p in per_start) + 0.2))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Experiment I analogue: start-angle sweep around the round table")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "experiment1.json")
    parser.add_argument("--seeds", type=int, default=3, help="episodes (seeds 0..S-1) per start base")
    parser.add_argument("--starts", type=int, nargs="*", default=None, help="start bases (default: all 16)")
    parser.add_argument("--xy", type=float, nargs=2, default=(-0.328, -0.088), help="box position, table frame [m]")
    parser.add_argument("--size", type=float, nargs=3, default=(0.05, 0.06, 0.08), help="box extents [m]")
    parser.add_argument("--yaw", type=float, default=0.0, help="box yaw in the table frame [rad]")
    parser.add_argument("--table-height", type=float, default=0.9)
    parser.add_argument("--fig6-start", type=int, default=6, help="start base of the Fig. 6 analogue")
    parser.add_argument("--timing-calls", type=int, default=2000)
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--env", choices=(ENV_ID, WALK_ENV_ID), default=ENV_ID,
                        help="v0: relocation by relocate (the default); v1: by walking")
    args = parser.parse_args()

    t_all = time.perf_counter()
    options = {"table": "round_table", "table_height": args.table_height,
               "object": {"kind": "box", "size": tuple(args.size), "xy": tuple(args.xy), "yaw": args.yaw}}
    env = gym.make(args.env, obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    cmap = CapabilityMap.load()
    ref = referee_reachability(env, options, cmap)
    cands = np.asarray(ref["candidates"])
    angles = table_angles_deg(cands, np.asarray(ref["table_frame"]))
    starts = list(range(len(cands))) if args.starts is None else args.starts
    if args.fig6_start not in starts:
        starts = [args.fig6_start] + starts
    wrapped = FixedOptions(env, options)
    expert = GraspExpert(wrapped, ExpertConfig(), cmap=cmap)
    episodes, fig6_call, cube = [], None, ExpertConfig().cube
    # The Fig. 6 start first, so the grasp set it perceived is at hand whatever else happens.
    for start in [args.fig6_start] + [s for s in starts if s != args.fig6_start]:
        for seed in range(args.seeds):
            wrapped.options = {**options, "start_base": start}
            record: dict = {}
            instrument(expert, record)
            try:
                log = expert.run(seed)
                err = ""
            except Exception as exc:  # a crash is a result of the benchmark, not its end
                log, err = None, f"{type(exc).__name__}: {exc}"
            final = env.unwrapped.readout.base_se2()
            calls = record.get("calls", [])
            cube = record.get("cube", cube)
            if start == args.fig6_start and fig6_call is None and calls and calls[0]["n_free"]:
                fig6_call = calls[0]
            final_idx = nearest_candidate(cands, final)
            u = env.unwrapped
            box = u.data.xpos[u.object_body] - np.asarray(u.object_spec.pose)[:3, 3]  # referee: where the box went
            tilt = float(np.degrees(np.arccos(np.clip(u.data.xmat[u.object_body].reshape(3, 3)[2, 2], -1, 1))))
            ep = {"start": start, "seed": seed, "error": err,
                  "success": bool(log.success) if log else False, "failure": log.failure if log else err,
                  "relocations": log.relocations if log else 0, "attempts": log.attempts if log else 0,
                  "outcomes": list(log.outcomes) if log else [],
                  "plan_failures": dict(log.plan_failures) if log else {},
                  "box_displacement_xy_m": float(np.linalg.norm(box[:2])), "box_tilt_deg": tilt,
                  "chosen_bases": [c["chosen"] for c in calls], "final_base": final_idx,
                  "final_base_error_m": float(np.linalg.norm(final[:2] - cands[final_idx, :2])),
                  "rank_bases_s": log.rank_bases_s if log else 0.0, "wall_s": log.wall_s if log else 0.0,
                  "sim_s": log.sim_s if log else 0.0, "fell": bool(log.fell) if log else False,
                  "grasps_generated": log.grasps_generated if log else 0,
                  "grasps_collision_free_first": calls[0]["n_free"] if calls else None,
                  "top_grasps_free_first": calls[0]["top_free"] if calls else None,
                  "grasps_reachable_last": log.grasps_reachable if log else 0}
            episodes.append(ep)
            print(f"start {start:2d} ({angles[start]:5.1f} deg) seed {seed}: success={ep['success']} "
                  f"reloc={ep['relocations']} chosen={ep['chosen_bases']} final={final_idx} "
                  f"rank_bases={1e3 * ep['rank_bases_s']:.2f} ms wall={ep['wall_s']:.1f} s outcomes={ep['outcomes']} "
                  f"box moved {100 * ep['box_displacement_xy_m']:.1f} cm tilt {tilt:.0f} deg {ep['failure']}",
                  flush=True)
    env.close()

    per_start = []
    for s in sorted(starts):
        eps = [e for e in episodes if e["start"] == s]
        rb = [e["rank_bases_s"] / max(len(e["chosen_bases"]), 1) for e in eps if e["chosen_bases"]]
        per_start.append({"start": s, "angle_deg": float(angles[s]), "episodes": len(eps),
                          "successes": int(sum(e["success"] for e in eps)),
                          "success_rate": float(np.mean([e["success"] for e in eps])),
                          "mean_relocations": float(np.mean([e["relocations"] for e in eps])),
                          "chosen_bases": [e["chosen_bases"] for e in eps],
                          "final_bases": [e["final_base"] for e in eps],
                          "referee_reachable_grasps": ref["reachable_grasps"][s],
                          "rank_bases_ms_per_call": 1e3 * float(np.mean(rb)) if rb else None,
                          "mean_wall_s": float(np.mean([e["wall_s"] for e in eps])),
                          "failures": [e["failure"] for e in eps if not e["success"]]})

    timing, fig6 = None, None
    if fig6_call is not None:
        timing = time_rank_bases(cmap, fig6_call["free_poses"], fig6_call["hips"], args.timing_calls)
        d = np.asarray(fig6_call["d"])
        best = int(np.argmax(d))
        s = args.fig6_start
        step = 1 if ((angles[best] - angles[s]) % 360) < 180 else -1  # go around toward the optimum
        order = np.argsort(angles)
        pos = int(np.flatnonzero(order == s)[0])
        n = len(cands)
        bases = [s, int(order[(pos + 2 * step) % n]), int(order[(pos + 3 * step) % n])]  # +45 and +67.5 deg
        if best not in bases:
            bases.append(best)
        rows = fig6_rows(cmap, fig6_call["free_poses"], fig6_call["hips"], bases, cube)
        fig6 = {"start_base": s, "n_grasps_perceived": fig6_call["n_grasps"], "n_free": fig6_call["n_free"],
                "top_free": fig6_call["top_free"], "algorithm1_best": best,
                "rows": [{"base": r["base"], "angle_from_start_deg": float((angles[r["base"]] - angles[s] + 180) % 360
                                                                           - 180),
                          "r_per_grasp": r["r"].tolist(), "c_per_grasp": np.round(r["c"], 4).tolist(), "d": r["d"],
                          "rank_bases_d": r["rank_bases_d"], "matches_cube_query": r["check_r_equal"]
                          and r["check_c_close"]} for r in rows]}
        if not args.no_figures:
            path = args.out.with_name(args.out.stem + "_fig6_regions.png")
            args.out.parent.mkdir(parents=True, exist_ok=True)
            plot_fig6(rows, angles, s, path, cube)
            fig6["figure"] = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)

    in_episode = [e["rank_bases_s"] / len(e["chosen_bases"]) for e in episodes if e["chosen_bases"]]
    res = {"setting": {"env": args.env, "table": "round_table", "table_height": args.table_height,
                       "box_size_m": list(args.size), "box_xy_table_m": list(args.xy), "box_yaw": args.yaw,
                       "seeds_per_start": args.seeds, "cube_m": cube,
                       "voxel_m": cmap.resolution},
           "referee": {k: v for k, v in ref.items() if k not in ("object_pose", "table_frame")},
           "summary": {"episodes": len(episodes), "successes": int(sum(e["success"] for e in episodes)),
                       "success_rate": float(np.mean([e["success"] for e in episodes])),
                       "episodes_with_relocation": int(sum(e["relocations"] > 0 for e in episodes)),
                       "success_with_relocation": int(sum(e["success"] and e["relocations"] > 0 for e in episodes)),
                       "falls": int(sum(e["fell"] for e in episodes)),
                       "rank_bases_in_episode_ms_median": 1e3 * float(np.median(in_episode)) if in_episode else None,
                       "wall_s_total": time.perf_counter() - t_all},
           "rank_bases_timing": timing, "per_start": per_start, "fig6": fig6, "episodes": episodes,
           "provenance": provenance()}

    print(f"\nExperiment I analogue: box {args.size} m at table xy {args.xy}, {args.seeds} seed(s) per start base")
    print(f"{'start':>5} {'angle':>6} {'ref.reach':>9} {'success':>8} {'reloc':>6} {'chosen (per episode)':<24} "
          f"{'final':<12} {'rank_bases ms':>13}")
    for p in per_start:
        ch = "; ".join(",".join(str(c) for c in x) or "-" for x in p["chosen_bases"])
        rb = f"{p['rank_bases_ms_per_call']:.2f}" if p["rank_bases_ms_per_call"] is not None else "-"
        print(f"{p['start']:>5} {p['angle_deg']:>6.1f} {p['referee_reachable_grasps']:>9} "
              f"{p['successes']:>3}/{p['episodes']:<4} {p['mean_relocations']:>6.2f} {ch:<24} "
              f"{','.join(map(str, p['final_bases'])):<12} {rb:>13}")
    s = res["summary"]
    print(f"total: {s['successes']}/{s['episodes']} successes, {s['episodes_with_relocation']} episodes relocated "
          f"({s['success_with_relocation']} of them succeeded), {s['falls']} falls; referee's best base for the true "
          f"box: {ref['best']}")
    if timing:
        print(f"rank_bases direct ({timing['n_grasps']} perceived non-colliding grasps x {timing['n_hips']} hip "
              f"frames, "
              f"{timing['voxel_queries']} voxel lookups): median {timing['median_ms']:.3f} ms (p10 "
              f"{timing['p10_ms']:.3f}, p90 {timing['p90_ms']:.3f}, CPU {timing['median_cpu_ms']:.3f}) over "
              f"{timing['calls']} calls; paper ~{PAPER_RANK_BASES_MS:.0f} ms, goal <= {GOAL_RANK_BASES_MS:.0f} ms")
    if s["rank_bases_in_episode_ms_median"] is not None:
        print(f"rank_bases inside the episodes (choose_base, per call): median "
              f"{s['rank_bases_in_episode_ms_median']:.3f} ms")
    if fig6:
        print(f"Fig. 6 analogue from start base {fig6['start_base']}: {fig6['n_free']} of {fig6['n_grasps_perceived']} "
              f"perceived grasps non-colliding ({fig6['top_free']} top); Algorithm 1 best {fig6['algorithm1_best']}")
        for r in fig6["rows"]:
            print(f"  base {r['base']:2d} ({r['angle_from_start_deg']:+6.1f} deg): sum r = {sum(r['r_per_grasp'])}, "
                  f"mean c = {np.mean(r['c_per_grasp']):.3f}, d = {r['d']:.2f} (rank_bases {r['rank_bases_d']:.2f}, "
                  f"matches cube_query: {r['matches_cube_query']})")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not args.no_figures:
        path = args.out.with_name(args.out.stem + "_sweep.png")
        plot_sweep(per_start, angles, ref, path)
        res["sweep_figure"] = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
    res["summary"]["wall_s_total"] = time.perf_counter() - t_all
    args.out.write_text(json.dumps(res, indent=2))
    print(f"wrote {args.out} (wall {res['summary']['wall_s_total']:.0f} s)")


if __name__ == "__main__":
    main()
