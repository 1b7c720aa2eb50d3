"""IK solve rate and time on the TRAC-IK protocol, and the time of one RRT-Connect plan.

The protocol of Beeson & Ames 2015 (TRAC-IK): random joint samples of the chain, uniform inside
the joint limits, give reachable tip poses by forward kinematics; each pose is solved from the
nominal configuration (the middle of the joint limits) with a 1e-5 tolerance and a 5 ms timeout.
Reported: solve rate and mean / median time per pose of ``expert.ik.IKSolver`` (Newton with
batched random restarts) timed by the wall clock and by the thread's CPU clock (timeout and times
exclude preemption by other processes: closer to what a quiet machine would see), and with an
iteration budget of the timeout's worth of attempt-iterations (8 us each, the expert's way:
repeatable under any load). For each run, the unsolved poses are described by how close their
joint sample is to a limit (the share with a joint within 2 % of its range, against all poses).
Goals (issue 8): >= 99.5 % solved and <= 1 ms mean, checked by both clocks.
The TRAC-IK paper reports 99.99 % in 0.27 ms on a KUKA LWR 4+ (C++).

Then one RRT-Connect plan in the rectangular-table scene, from the ``stand`` posture to a hand
pose above a box on the table (planning, simplification, timing and FK separately).

The timeout is wall time, as in TRAC-IK: on a loaded machine preemption counts against it. The
load average is written to the JSON.

Usage::

    python benchmarks/bench_ik.py [--n 10000] [--seed 0] [--timeout 0.005] [--tol 1e-5]
                                  [--out benchmarks/results/ik.json] [--no-plan]

(``--n 2000`` takes about a fifth of the time.)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.ik import IKSolver  # noqa: E402
from reachability import MANIPULATION_CHAIN  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.robot import Robot  # noqa: E402

GOAL_RATE = 0.995
GOAL_MEAN_MS = 1.0
#: Cost of one attempt-iteration for the iteration-budget run [s] (the CPU time measured on the
#: project's machine; the expert's budget ``ExpertConfig.ik_iterations`` is counted the same way).
ITERATION_S = 8e-6


def bench_ik(ik: IKSolver, n: int, seed: int, tol: float, timeout: float) -> dict[str, dict]:
    """Solve rate and times on the same poses, by the wall clock, the CPU clock and an iteration budget."""
    rng = np.random.default_rng(seed)
    samples = ik.random_configuration(rng, n)
    targets = [ik.fk(q) for q in samples]
    nominal = 0.5 * (ik.lower + ik.upper)
    span = ik.upper - ik.lower
    near_limit = (np.minimum(samples - ik.lower, ik.upper - samples) / span).min(axis=1) < 0.02
    for t in targets[:50]:  # warm-up
        ik.solve(t, nominal, tol=tol, timeout=timeout, rng=rng)
    out = {}
    wall, cpu = time.perf_counter, time.thread_time
    budget = max(1, round(timeout / ITERATION_S))
    runs = (("wall clock", {"timeout": timeout, "clock": wall}), ("CPU-time clock", {"timeout": timeout, "clock": cpu}),
            (f"{budget} iterations", {"timeout": None, "max_iterations": budget, "clock": cpu}))
    for name, budget_args in runs:
        rng = np.random.default_rng(seed + 1)
        ok = np.zeros(n, dtype=bool)
        times = np.empty(n)
        iters = np.empty(n)
        worst_limit = 0.0
        for i, t in enumerate(targets):
            res = ik.solve(t, nominal, tol=tol, rng=rng, **budget_args)
            ok[i], times[i], iters[i] = res.success, res.time, res.iterations
            worst_limit = max(worst_limit, float(np.max(np.maximum(ik.lower - res.q, res.q - ik.upper))))
        out[name] = {
            "solve_rate": float(ok.mean()),
            "mean_ms": float(times.mean() * 1e3),
            "median_ms": float(np.median(times) * 1e3),
            "p99_ms": float(np.percentile(times, 99) * 1e3),
            "mean_ms_solved": float(times[ok].mean() * 1e3) if ok.any() else None,
            "mean_iterations": float(iters.mean()),
            "max_limit_violation_rad": worst_limit,
            "unsolved": int((~ok).sum()),
            "unsolved_near_limit_share": float(near_limit[~ok].mean()) if (~ok).any() else None,
            "all_near_limit_share": float(near_limit.mean()),
        }
    return out


def bench_plan(seed: int) -> dict[str, float]:
    """One RRT-Connect plan from the stand posture to a pose above a box on the rectangular table."""
    import mujoco

    from expert.planning import MotionPlanner, SceneCollisionChecker, check_com, sole_corners_xy
    from toro_envs.scene import SceneConfig, build_scene, place_on_table

    cfg = dict(table="rect_table", table_pose=(0.75, 0.0, 0.0), table_height=0.80)
    frame = build_scene(SceneConfig(**cfg)).table_frame
    box = place_on_table("box", (0.06, 0.06, 0.12), frame, (-0.15, -0.15))
    scene = build_scene(SceneConfig(**cfg, objects=(box,)))
    robot = Robot(scene.model)
    qpos = robot.stand_qpos()
    t0 = time.perf_counter()
    mp = MotionPlanner(robot)
    t_setup = time.perf_counter() - t0
    mp.set_state(qpos)
    data = mujoco.MjData(scene.model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(scene.model, data)
    pelvis = np.eye(4)
    pelvis[:3, :3] = data.body("pelvis").xmat.reshape(3, 3)
    pelvis[:3, 3] = data.body("pelvis").xpos
    goal = np.eye(4)
    goal[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]  # a top grasp: the approach z_tcp points down
    goal[:3, 3] = box.pose[:3, 3] + (0.0, 0.0, 0.18)
    ik = IKSolver(robot.pin_full, MANIPULATION_CHAIN.joints, MANIPULATION_CHAIN.tip, MANIPULATION_CHAIN.base)
    rng = np.random.default_rng(seed)
    q_goal = None
    for _ in range(50):
        res = ik.solve(goal, rng.uniform(ik.lower, ik.upper), rng=rng, base_pose=pelvis, timeout=0.02)
        if res.success and mp.checker.is_valid(res.q):
            q_goal = res.q
            break
    if q_goal is None:
        return {"error": "no collision-free IK solution for the benchmark goal"}
    checks0 = mp.checker.checks
    t0 = time.perf_counter()
    result, motion = mp.plan(q_goal, timeout=5.0)
    t_total = time.perf_counter() - t0
    if not result.success:
        return {"error": f"planning failed: {result.status}"}
    fine = SceneCollisionChecker(scene.model, clearance=0.0)
    fine.set_state(qpos)
    return {
        "setup_s": t_setup,
        "rrt_connect_s": result.planning_time,
        "simplify_s": result.simplify_time,
        "plan_total_s": t_total,
        "collision_checks": mp.checker.checks - checks0,
        "raw_waypoints": len(result.raw_path),
        "simplified_waypoints": len(result.path),
        "trajectory_duration_s": motion.t[-1],
        "fine_recheck_collision_free": fine.first_invalid(result.path, 0.002) is None,
        "com_min_margin_m": float(check_com(motion.com, sole_corners_xy(scene.model, data)).margins.min()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=10_000, help="number of random reachable poses")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=0.005, help="IK timeout per pose [s]")
    parser.add_argument("--tol", type=float, default=1e-5, help="IK tolerance")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "ik.json")
    parser.add_argument("--no-plan", action="store_true", help="skip the RRT-Connect timing")
    args = parser.parse_args(argv)

    robot = Robot()
    ik = IKSolver(robot.pin_full, MANIPULATION_CHAIN.joints, MANIPULATION_CHAIN.tip, MANIPULATION_CHAIN.base)
    load_before = os.getloadavg()
    ik_results = bench_ik(ik, args.n, args.seed, args.tol, args.timeout)
    plan = None if args.no_plan else bench_plan(args.seed)
    report = {
        "protocol": {"poses": args.n, "tolerance": args.tol, "timeout_s": args.timeout, "seed": args.seed,
                     "seed_configuration": "middle of the joint limits", "chain": list(MANIPULATION_CHAIN.joints)},
        "goals": {"solve_rate": GOAL_RATE, "mean_ms": GOAL_MEAN_MS},
        "ik": ik_results,
        "plan": plan,
        "loadavg_before": load_before,
        "provenance": provenance(),  # its loadavg is the one after the run
    }
    print(f"IK, TRAC-IK protocol: {args.n} poses, tol {args.tol:g}, timeout {args.timeout * 1e3:g} ms")
    print(f"{'budget':<22}{'solved %':>10}{'mean ms':>10}{'median ms':>11}{'p99 ms':>9}{'iters':>8}")
    for name, r in ik_results.items():
        print(f"{name:<22}{100 * r['solve_rate']:>10.2f}{r['mean_ms']:>10.3f}{r['median_ms']:>11.3f}"
              f"{r['p99_ms']:>9.3f}{r['mean_iterations']:>8.1f}")
    for name in ("wall clock", "CPU-time clock"):
        r = ik_results[name]
        print(f"goals, {name}: >= {100 * GOAL_RATE:.1f} % -> {'met' if r['solve_rate'] >= GOAL_RATE else 'NOT met'}"
              f"; <= {GOAL_MEAN_MS} ms mean -> {'met' if r['mean_ms'] <= GOAL_MEAN_MS else 'NOT met'}")
        report["goals"][name] = {"solve_rate_met": r["solve_rate"] >= GOAL_RATE,
                                 "mean_ms_met": r["mean_ms"] <= GOAL_MEAN_MS}
    if plan is not None:
        print("RRT-Connect in the rect-table scene:")
        for k, v in plan.items():
            print(f"  {k:<30}{v:.4f}" if isinstance(v, float) else f"  {k:<30}{v}")
    print(f"load average before/after: {load_before} / {report['provenance']['loadavg']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
