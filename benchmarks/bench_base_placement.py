"""Base placement under the positioning error: Algorithm 1 against the baselines, judged by IK.

The end-to-end table of ``expert.evaluate`` cannot tell the base rules apart (its success rates
are within a few points and its 95 % intervals are about +-5 points wide). This benchmark measures
the decision itself, paired and with many landings per scene:

1. For each of ``--scenes`` seeded scenes of ``TORO/GraspReposition-v0`` the full expert runs
   until its first repositioning decision (it has looked from the start base, planned grasps and
   found none executable). Scenes where no perceived grasp is collision-free (every rule then
   moves closer to look again, the same move) are counted and left out.
2. Every rule chooses its base from the same perceived grasps (``GraspExpert.choose_base``):
   ``full`` (Algorithm 1, cube c = E), ``single_grasp``, ``no_cube``, ``nearest_base``.
3. ``--landings`` landing errors per scene are drawn as the env's ``relocate`` mode draws them
   (:func:`toro_envs.locomotion.draw_positioning_error`); every base gets the same ones.
4. The judge is IK, not the map: at each landing, the pre-grasp and the grasp of every
   collision-free perceived grasp are solved from the landed pelvis (``IKSolver``, the TRAC-IK
   protocol: 1e-5 and 5 ms, seeded; the 5 ms as a budget of 625 attempt-iterations, 8 us each,
   so that the result does not depend on the machine's load). A target outside the chain's
   reach ball is infeasible without a solve. A landing is *good* when at least one grasp is feasible at both poses.

Every candidate base within ``--radius`` of the perceived object is judged the same way, which
gives two references: ``best candidate`` (per scene, the candidate with the most good landings,
picked in hindsight on the same landings: a ceiling, optimistic by construction) and ``random
candidate`` (the mean over those candidates: a base picked without any rule).

Per rule: P(good landing) (mean over scenes of the fraction of good landings) with a bootstrap
95 % interval over scenes, mean feasible grasps per landing, the share of scenes where it picks
the base ``full`` picks, and the paired difference from ``full`` with its bootstrap interval.

Usage::

    MUJOCO_GL=egl python benchmarks/bench_base_placement.py [--scenes 80] [--seed 1000]
        [--landings 12] [--positioning-error 0.2] [--workers 2] [--env TORO/GraspReposition-v0]
        [--out benchmarks/results/base_placement.json]

``--env TORO/GraspClutter-v0`` judges the cluttered task (its grasps collision-free also against
the target's perceived neighbours).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import toro_envs  # noqa: E402, F401
from expert.config import BASELINES, ExpertConfig  # noqa: E402
from expert.policy import GraspExpert  # noqa: E402
from expert.stages import command  # noqa: E402
from reachability import MANIPULATION_CHAIN  # noqa: E402
from reachability.kinematics import BatchChainFK  # noqa: E402
from toro_envs.locomotion import draw_positioning_error  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.robot import TORO_XML, Robot  # noqa: E402
from toro_envs.spatial import se2_to_matrix  # noqa: E402

ENV_ID = "TORO/GraspReposition-v0"
RULES = tuple(b for b in BASELINES if b != "no_reposition")
IK_TOL, IK_ITERATIONS = 1e-5, 625  # the TRAC-IK 5 ms at 8 us per attempt-iteration


class DecisionProbe(GraspExpert):
    """The full expert, stopped at its first base decision, which it records for every rule (it
    then chooses no base, which ends the episode)."""

    def choose_base(self, ctx, grasps, selection, rule=None):
        if rule is not None:
            return super().choose_base(ctx, grasps, selection, rule=rule)
        free = np.flatnonzero(selection.collision_free)
        choose = super().choose_base  # zero-argument super() does not work inside a comprehension (Python 3.11)
        bases = {r: choose(ctx, grasps, selection, rule=r) for r in RULES}
        self.decision = {"grasps": grasps, "free": free, "bases": bases, "pelvis": ctx.readout.pelvis_pose(),
                         "q": command.chain_q(ctx), "target": ctx.target, "table": ctx.table, "ik": ctx.tools.ik}
        return None


_worker: dict = {}


def reach_ball() -> tuple[np.ndarray, float]:
    """A ball in the pelvis frame that holds every TCP position of the chain: centre (3,), radius [m]."""
    robot = Robot(mujoco.MjModel.from_xml_path(str(TORO_XML)))
    return BatchChainFK(robot.pin_full, MANIPULATION_CHAIN).reach_bound()


def _init(positioning_error: float, yaw_error: float, ball: tuple[np.ndarray, float], env_id: str = ENV_ID) -> None:
    env = gym.make(env_id, obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None,
                   positioning_error=positioning_error, yaw_error=yaw_error)
    expert = DecisionProbe(env, ExpertConfig(cube=positioning_error))
    _worker.update(env=env, expert=expert, ball=ball, error=(positioning_error, yaw_error))


def _feasible(ik, ball, grasps, free: np.ndarray, pelvis: np.ndarray, q0: np.ndarray,
              rng: np.random.Generator) -> int:
    """Number of grasps ``free`` with IK solutions at the pre-grasp and the grasp from ``pelvis``."""
    centre, radius = ball
    inv = np.linalg.inv(pelvis)
    n = 0
    for i in free:
        pre, grasp = grasps.pregrasp_poses[i], grasps.poses[i]
        if any(np.linalg.norm((inv @ t)[:3, 3] - centre) > radius for t in (pre, grasp)):
            continue
        a = ik.solve(pre, q0, tol=IK_TOL, timeout=None, max_iterations=IK_ITERATIONS, rng=rng, base_pose=pelvis)
        if a.success and ik.solve(grasp, a.q, tol=IK_TOL, timeout=None, max_iterations=IK_ITERATIONS, rng=rng,
                                  base_pose=pelvis).success:
            n += 1
    return n


def judge_scene(args: tuple[int, int, float]) -> dict:
    """One scene: the rules' bases and the feasible grasps after each landing at every nearby base."""
    seed, landings, radius = args
    expert, env, ball = _worker["expert"], _worker["env"], _worker["ball"]
    expert.decision = None
    expert.run(seed)
    dec = expert.decision
    row: dict = {"seed": seed, "kind": env.unwrapped.object_spec.kind}
    if dec is None:
        row["skipped"] = "no repositioning decision"
        return row
    row["collision_free_grasps"] = int(len(dec["free"]))
    if len(dec["free"]) == 0:
        row["skipped"] = "no collision-free grasp (every rule moves closer to look)"
        return row
    cands = np.asarray(dec["table"]["base_candidates"], dtype=float)
    obj = dec["target"].pose[:2, 3]
    index = {}
    for rule, base in dec["bases"].items():
        match = np.flatnonzero(np.all(np.isclose(cands, base), axis=1)) if base is not None else []
        index[rule] = int(match[0]) if len(match) else None
    near = set(np.flatnonzero(np.linalg.norm(cands[:, :2] - obj, axis=1) < radius).tolist())
    judged = sorted(near | {j for j in index.values() if j is not None})
    err_rng = np.random.default_rng([seed, 1])
    errors = [draw_positioning_error(err_rng, *_worker["error"]) for _ in range(landings)]
    z = dec["pelvis"][2, 3]
    feasible = {}
    for j in judged:
        ik_rng = np.random.default_rng([seed, 2, j])
        feasible[j] = [_feasible(dec["ik"], ball, dec["grasps"], dec["free"], se2_to_matrix(*(cands[j] + e), z=z),
                                 dec["q"], ik_rng) for e in errors]
    row.update(rule_base=index, near=sorted(near), feasible={str(j): v for j, v in feasible.items()})
    return row


def _bootstrap(values: np.ndarray, rng: np.random.Generator, n: int = 4000) -> list[float]:
    idx = rng.integers(0, len(values), (n, len(values)))
    means = values[idx].mean(axis=1)
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def summarize(rows: list[dict]) -> dict:
    used = [r for r in rows if "feasible" in r]
    rng = np.random.default_rng(0)

    def good(r: dict, j: int | None) -> float:
        return float(np.mean(np.array(r["feasible"][str(j)]) > 0)) if j is not None else 0.0

    def count(r: dict, j: int | None) -> float:
        return float(np.mean(r["feasible"][str(j)])) if j is not None else 0.0

    full = np.array([good(r, r["rule_base"]["full"]) for r in used])
    table = {}
    for rule in RULES:
        g = np.array([good(r, r["rule_base"][rule]) for r in used])
        table[rule] = {"p_good_landing": float(g.mean()), "ci95": _bootstrap(g, rng),
                       "feasible_grasps": float(np.mean([count(r, r["rule_base"][rule]) for r in used])),
                       "same_base_as_full": float(np.mean([r["rule_base"][rule] == r["rule_base"]["full"]
                                                           for r in used])),
                       "minus_full": float((g - full).mean()), "minus_full_ci95": _bootstrap(g - full, rng)}
    best = np.array([max(good(r, int(j)) for j in r["near"]) if r["near"] else 0.0 for r in used])
    rand = np.array([np.mean([good(r, int(j)) for j in r["near"]]) if r["near"] else 0.0 for r in used])
    for name, g in (("best candidate (hindsight)", best), ("random candidate", rand)):
        table[name] = {"p_good_landing": float(g.mean()), "ci95": _bootstrap(g, rng),
                       "minus_full": float((g - full).mean()), "minus_full_ci95": _bootstrap(g - full, rng)}
    skipped: dict[str, int] = {}
    for r in rows:
        if "skipped" in r:
            skipped[r["skipped"]] = skipped.get(r["skipped"], 0) + 1
    return {"scenes": len(rows), "scenes_judged": len(used), "skipped": skipped, "table": table}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=80)
    ap.add_argument("--seed", type=int, default=1000, help="first scene seed")
    ap.add_argument("--landings", type=int, default=12, help="landing errors per scene")
    ap.add_argument("--positioning-error", type=float, default=0.2, help="E [m]; the expert's cube is E too")
    ap.add_argument("--yaw-error", type=float, default=0.1, help="[rad], as the env's default")
    ap.add_argument("--radius", type=float, default=0.9,
                    help="candidates within this distance of the perceived object are judged [m]")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--env", default=ENV_ID, choices=["TORO/GraspReposition-v0", "TORO/GraspClutter-v0"])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "base_placement.json")
    args = ap.parse_args()
    if args.scenes < 1 or args.landings < 1 or args.workers < 1:
        raise SystemExit("--scenes, --landings and --workers must be at least 1")
    if not args.positioning_error > 0:
        raise SystemExit("--positioning-error must be positive (it is the expert's cube too)")

    t0 = time.perf_counter()
    jobs = [(s, args.landings, args.radius) for s in range(args.seed, args.seed + args.scenes)]
    init = (args.positioning_error, args.yaw_error, reach_ball(), args.env)
    rows: list[dict] = []
    if args.workers == 1:
        _init(*init)
        results = map(judge_scene, jobs)
    else:  # the env and its renderer are made in each worker, after the fork
        pool = mp.get_context("fork").Pool(args.workers, initializer=_init, initargs=init)
        results = pool.imap(judge_scene, jobs)
    for row in results:
        rows.append(row)
        print(f"\rscene {len(rows)}/{len(jobs)}", end="", flush=True)
    print()
    if args.workers > 1:
        pool.close()
    summary = summarize(rows)
    print(f"{args.env}, E = {args.positioning_error} m, yaw +-{args.yaw_error} rad, "
          f"{args.landings} landings per scene, {summary['scenes_judged']} of {summary['scenes']} scenes judged "
          f"(skipped: {summary['skipped']})")
    print(f"{'rule':28s} {'P(good landing)':>16s} {'95 % CI':>13s} {'grasps':>7s} {'= full':>7s} "
          f"{'- full':>7s} {'95 % CI':>15s}")
    for name, t in summary["table"].items():
        lo, hi = t["ci95"]
        dlo, dhi = t["minus_full_ci95"]
        grasps = f"{t['feasible_grasps']:7.2f}" if "feasible_grasps" in t else f"{'-':>7s}"
        same = f"{t['same_base_as_full']:7.2f}" if "same_base_as_full" in t else f"{'-':>7s}"
        print(f"{name:28s} {t['p_good_landing']:16.3f} {lo:6.3f}-{hi:.3f} {grasps} {same} "
              f"{t['minus_full']:+7.3f} {dlo:+.3f}..{dhi:+.3f}")
    result = {"env": args.env, "positioning_error": args.positioning_error, "yaw_error": args.yaw_error,
              "landings": args.landings, "first_seed": args.seed, "radius": args.radius,
              "ik": {"tol": IK_TOL, "max_iterations": IK_ITERATIONS, "solver": "newton"},
              "wall_s": time.perf_counter() - t0,
              "provenance": provenance(), **summary, "scenes_detail": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
