"""Push limit of the balancing controller: the largest hip push survived without stepping.

A force on the ``pelvis`` body (``xfrc_applied``) for a fixed 0.1 s, sagittal (+x) and lateral
(+y), is bisected over its size. A push counts as survived when, over the whole run (push plus
``--after`` seconds):

- no sole corner rises more than ``--lift-tol`` above where it stood (no heel/toe/edge lift),
- no sole slides more than ``--slip-tol`` in the floor plane,
- and 4 s after the push both feet touch the floor, the CoM is back within ``--return-tol`` of where it
  stood and the pelvis is at its standing height (the robot returned to stand).

The reference is the capture limit of the divergent component of motion (DCM) of this model: an
impulse p changes the CoM velocity by p / m, so the DCM ``xi = x + b v`` (``b = sqrt(z_com / g)``)
jumps by ``b p / m``; the largest impulse a flat-footed robot can capture puts xi on the sole edge,

    p_max = m d / b,   d = distance from the standing CoM to the support polygon's edge,

computed from the model's ``stand`` CoM and foot geometry (the collision box of each sole). The
goal is >= 80 % of that limit in each direction.

Walking (issue 14): the same 0.1 s hip push at the middle of a single support of a straight walk
(``toro_envs.locomotion.Walk`` with its defaults, ``WALK_DISTANCE`` forward on the bare floor),
sagittal (forward) and lateral (outward, toward the stance foot's side: the DCM is pushed past the
stance sole while the next footstep stays where it was planned). The footsteps are not changed. A
push counts as survived when the walk ends ``done`` with no fall check fired, both soles on the floor
and the pelvis within ``WALK_GOAL_TOL`` of the walk's goal. The goal is >= 8 N s.

Usage::

    python benchmarks/bench_push_limit.py [--out benchmarks/results/push_limit.json] [--iters 9]
        [--cases standing walking] [--walk-iters 6]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers import BalancingConfig  # noqa: E402
from toro_envs import constants as C  # noqa: E402
from toro_envs.command import Command  # noqa: E402
from toro_envs.envs.base import ToroEnv  # noqa: E402
from toro_envs.locomotion import Walk  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.scene import SceneConfig, build_scene  # noqa: E402
from toro_envs.spatial import matrix_to_se2, se2_to_matrix  # noqa: E402
from toro_envs.wbc import WholeBodyControl  # noqa: E402

GOAL_FRACTION = 0.8
DIRECTIONS = {"sagittal": np.array([1.0, 0.0, 0.0]), "lateral": np.array([0.0, 1.0, 0.0])}
WALK_GOAL_NS = 8.0
"""The issue's goal for a push while walking, without changing the footsteps [N s]."""
WALK_DISTANCE = 1.0
"""Length of the straight walk a walking push hits [m]."""
WALK_PUSH_STEP = 2
"""Index of the step whose single support the push hits (its middle); by then the walk is periodic."""
WALK_GOAL_TOL = 0.10
"""Largest pelvis distance from the walk's goal for a pushed walk to count as survived [m]."""
WALK_PUSH_MAX_NS = 40.0
"""Upper end of the walking bisection [N s]."""


@dataclass(frozen=True)
class Tolerances:
    """What "without stepping" and "returned to stand" mean, [m]."""

    lift: float = 0.005
    slip: float = 0.005
    back: float = 0.01


def capture_limits(model: mujoco.MjModel) -> dict:
    """DCM capture limits (N s) of the ``stand`` keyframe, from the model's CoM and foot boxes."""
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key(C.KEYFRAME).id)
    mujoco.mj_forward(model, d)
    pelvis = model.body(C.BASE_BODY).id
    mass = float(model.body_subtreemass[pelvis])
    com = d.subtree_com[pelvis].copy()
    corners = []
    for s in C.SIDES:
        g = model.geom(f"{s}_foot_col").id
        half = model.geom_size[g]
        rot = d.geom_xmat[g].reshape(3, 3)
        for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
            corners.append(d.geom_xpos[g] + rot @ np.array([sx * half[0], sy * half[1], -half[2]]))
    corners = np.array(corners)
    z_com = float(com[2] - corners[:, 2].mean())
    g0 = float(-model.opt.gravity[2])
    b = math.sqrt(z_com / g0)
    out = {"mass_kg": mass, "com_stand_m": com.tolist(), "z_com_m": z_com, "b_s": b}
    for name, u in DIRECTIONS.items():
        # the support polygon of two aligned boxes: its edge along u is the farthest corner along u
        dist = float(np.max(corners[:, :2] @ u[:2]) - com[:2] @ u[:2])
        out[name] = {"edge_distance_m": dist, "impulse_limit_Ns": mass * dist / b}
    return out


def push_trial(model: mujoco.MjModel, direction: np.ndarray, force: float, duration: float = 0.1,
               before: float = 0.3, after: float = 4.0, tol: Tolerances = Tolerances(),
               config: BalancingConfig | None = None) -> dict:
    """One push of ``force`` N along ``direction`` for ``duration`` s at the pelvis; returns what happened.

    ``config`` replaces the controller's default configuration (None: ``default_config()``).
    """
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key(C.KEYFRAME).id)
    mujoco.mj_forward(model, d)
    wbc = WholeBodyControl(model, d, config)
    targets = wbc.hold_targets()
    pelvis = model.body(C.BASE_BODY).id
    corners = wbc.corner_sites.ravel()
    soles = np.array([model.site(s).id for s in C.SOLE_SITES])
    corners0 = d.site_xpos[corners].copy()
    soles0 = d.site_xpos[soles].copy()
    com0 = targets.com.copy()
    pelvis_z0 = float(d.xpos[pelvis, 2])
    dt = model.opt.timestep
    k0, k1, n = round(before / dt), round((before + duration) / dt), round((before + duration + after) / dt)
    lift = slip = peak = 0.0
    fallen = False
    for k in range(n):
        d.xfrc_applied[pelvis, :3] = force * direction if k0 <= k < k1 else 0.0
        wbc.step(targets)
        lift = max(lift, float(np.max(d.site_xpos[corners, 2] - corners0[:, 2])))
        slip = max(slip, float(np.max(np.linalg.norm(d.site_xpos[soles, :2] - soles0[:, :2], axis=1))))
        peak = max(peak, float(np.linalg.norm(wbc.controller.last.com[:2] - com0[:2])))
        if d.xpos[pelvis, 2] < pelvis_z0 - 0.2 or lift > 0.05:  # on its way down: no need to watch it fall
            fallen = True
            break
    back = float(np.linalg.norm(wbc.controller.last.com - com0))
    stands = (not fallen and bool(wbc.contacts().all()) and back <= tol.back
              and abs(float(d.xpos[pelvis, 2]) - pelvis_z0) <= 0.02)
    return {"force_N": force, "impulse_Ns": force * duration, "survived": bool(stands and lift <= tol.lift
            and slip <= tol.slip), "max_lift_m": lift, "max_slip_m": slip, "peak_com_m": peak,
            "final_com_error_m": back, "fallen": fallen}


def bisect_limit(model: mujoco.MjModel, direction: np.ndarray, f_hi: float, iters: int, duration: float,
                 tol: Tolerances) -> tuple[dict | None, list[dict]]:
    """Largest surviving force in [0, f_hi] by bisection; returns (best surviving trial, all trials)."""
    trials = []
    hi = push_trial(model, direction, f_hi, duration, tol=tol)
    trials.append(hi)
    if hi["survived"]:
        return hi, trials
    lo_f, hi_f, best = 0.0, f_hi, None
    for _ in range(iters):
        mid = 0.5 * (lo_f + hi_f)
        t = push_trial(model, direction, mid, duration, tol=tol)
        trials.append(t)
        if t["survived"]:
            lo_f, best = mid, t
        else:
            hi_f = mid
    return best, trials


def walk_push_trial(direction: str, impulse: float, duration: float = 0.1) -> dict:
    """One straight walk with a hip push of ``impulse`` N s over ``duration`` s at the middle of step
    ``WALK_PUSH_STEP``'s single support; ``direction`` "sagittal" (forward) or "lateral" (toward the
    stance foot's side)."""
    env = ToroEnv()
    env.locomotion = walk = Walk()
    env.reset(seed=0)
    goal = matrix_to_se2(se2_to_matrix(*env.base_se2()) @ se2_to_matrix(WALK_DISTANCE, 0.0, 0.0))
    env.before_step(Command(env.targets, base_goal=goal))
    plan = walk.plan
    tm = plan.timing
    step = plan.footsteps.steps[WALK_PUSH_STEP]
    t_push = tm.start_time + WALK_PUSH_STEP * tm.step_time + 0.5 * tm.single_support - 0.5 * duration
    heading = se2_to_matrix(*env.base_se2())[:3, :3]
    stance_side = 1.0 if step.side == "right" else -1.0  # the stance foot is the other one: left is +y
    push = heading @ (DIRECTIONS["sagittal"] if direction == "sagittal" else stance_side * DIRECTIONS["lateral"])
    force = impulse / duration
    pelvis = env.model.body(C.BASE_BODY).id
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    termination = None
    steps_after = int(round(STAND_AFTER_WALK / env.dt))
    while (walk.walking or steps_after > 0) and termination is None:
        t = walk._t if walk.walking else math.inf
        env.data.xfrc_applied[pelvis, :3] = force * push if t_push <= t < t_push + duration - 1e-9 else 0.0
        _, _, _, _, info = env.step(action)
        termination = info["termination"]
        steps_after -= not walk.walking
    error = float(np.hypot(*(env.base_se2()[:2] - goal[:2])))
    survived = (termination is None and walk.status == "done" and bool(env.wbc.contacts().all())
                and error <= WALK_GOAL_TOL)
    return {"impulse_Ns": impulse, "survived": bool(survived), "termination": termination, "status": walk.status,
            "goal_error_m": error, "stance": "left" if step.side == "right" else "right", "push_time_s": t_push}


STAND_AFTER_WALK = 1.0
"""Standing after a pushed walk before it is judged [s]."""


def bisect_walk_limit(direction: str, iters: int, duration: float) -> tuple[dict | None, list[dict]]:
    """Largest surviving walking push in [0, WALK_PUSH_MAX_NS] by bisection; (best trial, all trials)."""
    lo, hi, best, trials = 0.0, WALK_PUSH_MAX_NS, None, []
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        t = walk_push_trial(direction, mid, duration)
        trials.append(t)
        print(f"  walking {direction} {mid:.2f} N s: survived={t['survived']} ({t['termination'] or t['status']})",
              flush=True)
        if t["survived"]:
            lo, best = mid, t
        else:
            hi = mid
    return best, trials


def walking_limits(iters: int, duration: float) -> dict:
    out = {}
    for name in DIRECTIONS:
        best, trials = bisect_walk_limit(name, iters, duration)
        survived = 0.0 if best is None else best["impulse_Ns"]
        out[name] = {"survived_impulse_Ns": survived, "goal_Ns": WALK_GOAL_NS, "goal_met": survived >= WALK_GOAL_NS,
                     "resolution_Ns": WALK_PUSH_MAX_NS / 2**iters, "best_trial": best, "trials": trials}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "push_limit.json")
    parser.add_argument("--iters", type=int, default=9, help="bisection steps after the upper bound")
    parser.add_argument("--duration", type=float, default=0.1, help="push duration [s]")
    parser.add_argument("--lift-tol", type=float, default=Tolerances.lift)
    parser.add_argument("--slip-tol", type=float, default=Tolerances.slip)
    parser.add_argument("--return-tol", type=float, default=Tolerances.back)
    parser.add_argument("--cases", nargs="+", choices=("standing", "walking"), default=["standing", "walking"])
    parser.add_argument("--walk-iters", type=int, default=6, help="bisection steps of a walking push")
    args = parser.parse_args()
    tol = Tolerances(args.lift_tol, args.slip_tol, args.return_tol)

    model = build_scene(SceneConfig(table=None)).model
    limits = capture_limits(model)
    results = {"tolerances_m": {"lift": tol.lift, "slip": tol.slip, "return": tol.back},
               "duration_s": args.duration, "capture": limits, "directions": {}}
    t0 = time.perf_counter()
    for name, u in DIRECTIONS.items() if "standing" in args.cases else ():
        limit = limits[name]["impulse_limit_Ns"]
        best, trials = bisect_limit(model, u, 2.0 * limit / args.duration, args.iters, args.duration, tol)
        survived = 0.0 if best is None else best["impulse_Ns"]
        results["directions"][name] = {"survived_impulse_Ns": survived, "capture_limit_Ns": limit,
                                       "fraction_of_limit": survived / limit, "goal_met": survived / limit
                                       >= GOAL_FRACTION, "best_trial": best, "trials": trials}
    if "walking" in args.cases:
        results["walking"] = walking_limits(args.walk_iters, args.duration)
    results["wall_s"] = time.perf_counter() - t0
    results["provenance"] = provenance()

    print(f"Hip push limit, {args.duration * 1e3:.0f} ms push at the pelvis, m = {limits['mass_kg']:.2f} kg, "
          f"z_com = {limits['z_com_m']:.3f} m, b = {limits['b_s']:.3f} s")
    if results["directions"]:
        print(f"{'direction':<10} {'survived [N s]':>15} {'DCM limit [N s]':>16} {'fraction':>9} {'goal':>6} "
              f"{'lift [mm]':>10} {'slip [mm]':>10} {'peak CoM [cm]':>14}")
    for name, r in results["directions"].items():
        b = r["best_trial"] or {"max_lift_m": float("nan"), "max_slip_m": float("nan"), "peak_com_m": float("nan")}
        print(f"{name:<10} {r['survived_impulse_Ns']:>15.2f} {r['capture_limit_Ns']:>16.2f} "
              f"{r['fraction_of_limit']:>8.0%} {'>=80%':>6} {b['max_lift_m'] * 1e3:>10.2f} "
              f"{b['max_slip_m'] * 1e3:>10.2f} {b['peak_com_m'] * 1e2:>14.2f}")
    for name, r in results.get("walking", {}).items():
        print(f"walking {name:<10} survived {r['survived_impulse_Ns']:.2f} N s (+{r['resolution_Ns']:.2f}), "
              f"goal >= {WALK_GOAL_NS:.0f} N s: {'met' if r['goal_met'] else 'not met'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
