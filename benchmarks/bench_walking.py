"""Walking in the simulator (issue 14): TORO walks to random goals under the balancing controller.

Walks of the ``walk`` locomotion mode (:class:`toro_envs.locomotion.Walk`), each through the env's
command path (``ToroEnv.before_step`` with a base goal, then env steps with a zero ``hand_delta``
action until the walk ends and 0.5 s of standing):

- ``--walks`` random goals (seeded; distance 0.5-3 m from the pelvis, heading change up to 180 deg,
  ``--chain`` goals per scene one after the other without a reset; a goal the planner refuses (the
  feet or the body in or near the table) is redrawn and counted), in ``TORO/GraspReposition-v1``
  scenes (the walks start at the table) and, for ``--far-share`` of the scenes, on the bare floor
  ``FAR`` m from the world origin; ``--workers`` processes run the scenes;
- a straight 2 m walk and a 180 deg turn in place on the bare floor.

Per walk: success (no fall check fired, only the soles ever touch the floor, no robot contact with the
table or the object; contacts checked every env step; robot self-contacts are reported, not failed), the
final pelvis pose error against the goal and the error after the planned steps before the walk's
correction replanned from the measured feet, the walking speed (goal distance over the time from the
first lift-off to the last touchdown), the lifting foot's measured normal force at the tick its planned
swing starts and the peak normal force of a landing foot within ``TOUCHDOWN_WINDOW`` after its planned
touchdown (both relative to the weight), the touchdown's delay (by the sole's load) and the delay of its
detection (the first tick with the landing foot in the wrench distribution; negative: before the planned
swing end), how far each palm swings out sideways from where it was relative to the pelvis at the walk's
start (the body clearance is measured with the arms there), each palm's creep (the change of its reach
ahead of the pelvis from the walk's start to its end) and largest distance from its start position in
the pelvis frame, the ticks whose wrench distribution was softened (its QP infeasible), and whether any
torque hit its drive limit. ``--free-hand``: the free hand's Cartesian task on (``Walk(free_hand=True)``,
``walk_free_hand=True``; standing at its anchor on the torso). Writes
``benchmarks/results/walking.json`` and ``walking.png`` (one walk: footsteps, and the DCM, CoM and
VRP over time, measured against the plan).

The issue's goals: 200 walks with >= 98 % success, p95 error <= 5 cm / 3 deg (with the last steps
replanned from the measured feet), straight speed >= 0.25 m/s.

Usage::

    python benchmarks/bench_walking.py [--walks 200] [--chain 3] [--far-share 0.25] [--workers 1]
                                       [--no-special] [--scenes I ...] [--free-hand] [--seed 0]
                                       [--out benchmarks/results]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402

import toro_envs  # noqa: E402, F401
from controllers import rectangle_corners  # noqa: E402
from toro_envs import constants as C  # noqa: E402
from toro_envs.command import Command  # noqa: E402
from toro_envs.envs.base import ToroEnv  # noqa: E402
from toro_envs.locomotion import Walk  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.scene import SceneConfig  # noqa: E402
from toro_envs.spatial import matrix_to_se2, se2_to_matrix  # noqa: E402

TOUCHDOWN_WINDOW = 0.2
"""Time after a planned touchdown in which the landing foot's peak force is taken [s]."""
TOUCHDOWN_LOAD = 0.1
"""A landing foot has touched down once its measured normal force exceeds this share of the weight [1]."""
STAND_AFTER = 0.5
"""Standing after a walk before its final pose is measured [s]."""
DISTANCE = (0.5, 3.0)
"""Range of the random goals' distance from the pelvis [m]."""
MAX_REDRAWS = 20
"""Refused goals redrawn per walk before the scene's chain stops."""
FAR = 30.0
"""Distance of the far floor scenes' start from the world origin [m]."""


def relative_goal(env: ToroEnv, dx: float, dy: float, dyaw: float) -> np.ndarray:
    return matrix_to_se2(se2_to_matrix(*env.base_se2()) @ se2_to_matrix(dx, dy, dyaw))


def self_contact(env: ToroEnv) -> str:
    """The first contact between two robot geoms now, as "A / B" names ("" if none)."""
    d = env.data
    geoms = d.contact.geom[: d.ncon]
    both = np.flatnonzero(np.isin(geoms, env.robot_geoms).all(axis=1))
    return " / ".join(env.model.geom(int(g)).name for g in geoms[both[0]]) if len(both) else ""


def contacts_ok(env: ToroEnv) -> tuple[bool, bool, str]:
    """(only the soles touch the floor, no robot geom touches anything but the floor and the robot,
    the first offending pair's geom names or "")."""
    d = env.data
    geoms = d.contact.geom[: d.ncon]
    robot = np.isin(geoms, env.robot_geoms)
    pairs = geoms[robot.any(axis=1)]
    on_floor = pairs[(pairs == env.floor_geom).any(axis=1)]
    feet_only = bool(np.all(np.isin(on_floor, np.r_[env.foot_geoms, env.floor_geom])))
    bad = ~((pairs == env.floor_geom).any(axis=1) | robot[robot.any(axis=1)].all(axis=1))
    bad |= ~np.isin(pairs, np.r_[env.foot_geoms, env.floor_geom]).all(axis=1) & (pairs == env.floor_geom).any(axis=1)
    names = ""
    if bad.any():
        names = " / ".join(env.model.geom(int(g)).name or str(int(g)) for g in pairs[np.flatnonzero(bad)[0]])
    return feet_only, not bool(bad[~(pairs == env.floor_geom).any(axis=1)].any()), names


def palm_offsets(env: ToroEnv) -> np.ndarray:
    """Each palm's sideways distance from the pelvis, (2,) [m] (left, right; in the pelvis frame, outward
    positive): how far the arms swing out while walking."""
    d, m = env.data, env.model
    pelvis = m.body(C.BASE_BODY).id
    rot, origin = d.xmat[pelvis].reshape(3, 3), d.xpos[pelvis]
    return np.array([sign * (rot.T @ (d.geom_xpos[m.geom(f"{side}_palm_col").id] - origin))[1]
                     for side, sign in (("l", 1.0), ("r", -1.0))])


def palm_in_pelvis(env: ToroEnv) -> np.ndarray:
    """Each palm's position in the pelvis frame, (2, 3) [m] (left, right): x is its reach ahead of the
    pelvis, whose change over a walk is the palm's creep."""
    d, m = env.data, env.model
    pelvis = m.body(C.BASE_BODY).id
    rot, origin = d.xmat[pelvis].reshape(3, 3), d.xpos[pelvis]
    return np.array([rot.T @ (d.geom_xpos[m.geom(f"{side}_palm_col").id] - origin) for side in ("l", "r")])


def run_walk(env: ToroEnv, goal: np.ndarray, action: np.ndarray) -> dict:
    """One walk to ``goal`` through the command path; its measurements (or the refusal)."""
    walk: Walk = env.locomotion
    walk.trace = []
    env.before_step(Command(env.targets, base_goal=goal))
    if not walk.walking:
        return {"refused": walk.refusal}
    plan, weight = walk.plan, env.wbc.controller.mass * 9.81
    start = env.base_se2()
    feet_only = clear = True
    termination, touched, selfc = None, "", ""
    palms0 = palm_offsets(env)
    palms_out = np.zeros(2)
    reach0 = palm_in_pelvis(env)
    palm_dev = np.zeros(2)  # each palm's largest distance from its start position in the pelvis frame [m]
    t0 = time.perf_counter()
    while walk.walking and termination is None:
        _, _, terminated, _, info = env.step(action)
        palms_out = np.maximum(palms_out, palm_offsets(env) - palms0)
        palm_dev = np.maximum(palm_dev, np.linalg.norm(palm_in_pelvis(env) - reach0, axis=1))
        termination = info["termination"]
        ok = contacts_ok(env)
        feet_only, clear, touched = feet_only and ok[0], clear and ok[1], touched or ok[2]
        selfc = selfc or self_contact(env)
    for _ in range(int(round(STAND_AFTER / env.dt))):
        if termination is not None:
            break
        _, _, _, _, info = env.step(action)
        termination = info["termination"]
        ok = contacts_ok(env)
        feet_only, clear, touched = feet_only and ok[0], clear and ok[1], touched or ok[2]
        selfc = selfc or self_contact(env)
    wall = time.perf_counter() - t0
    reach1 = palm_in_pelvis(env)
    base = env.base_se2()
    # the error after the planned steps, before the correction replanned from the measured feet
    uncorrected = walk.uncorrected_error or walk.pose_error(env)
    trace = walk.trace
    walk.trace = None
    tm = plan.timing
    n = len(plan.footsteps.steps)
    lift, peak, late, detect = _step_forces(trace, walk, plan, weight)
    moving = n * tm.step_time - tm.double_support  # first lift-off to last touchdown
    return {"steps": n, "planner": plan.footsteps.planner, "status": walk.status, "termination": termination,
            "success": termination is None and walk.status == "done" and feet_only and clear,
            "feet_only": feet_only, "no_contact": clear, "touched": touched, "self_contact": selfc,
            "distance": float(np.hypot(*(goal[:2] - start[:2]))),
            "turn_deg": float(np.degrees(abs(np.angle(np.exp(1j * (goal[2] - start[2])))))),
            "pos_error": float(np.hypot(*(base[:2] - goal[:2]))),
            "yaw_error_deg": float(np.degrees(abs(np.angle(np.exp(1j * (base[2] - goal[2])))))),
            "uncorrected_pos_error": uncorrected[0], "uncorrected_yaw_error_deg": float(np.degrees(uncorrected[1])),
            "corrected": walk.planned_steps > n,
            "speed": float(np.hypot(*(goal[:2] - start[:2])) / moving) if n > 1 else 0.0,
            "liftoff_load": lift, "touchdown_peak": peak, "touchdown_delay": late, "touchdown_detect_delay": detect,
            "early_touchdowns": int(getattr(walk, "early_touchdowns", 0)), "touchdowns": int(walk.touchdowns),
            "palm_swing_out": palms_out.tolist(),
            "palm_reach": [reach0[:, 0].tolist(), reach1[:, 0].tolist()],  # start, end; (left, right)
            "palm_creep": (reach1[:, 0] - reach0[:, 0]).tolist(), "palm_deviation": palm_dev.tolist(),
            "saturated_ticks": int(sum(r["saturated"] for r in trace)), "ticks": len(trace),
            "softened_ticks": int(sum(r["method"] == "softened" for r in trace)),
            "sim_s": len(trace) * env.wbc.dt, "wall_s": wall, "trace": trace, "plan": plan}


def _step_forces(trace: list[dict], walk: Walk, plan, weight: float) -> tuple[list[float], ...]:
    """Per step: the lifting foot's force at its planned lift-off and the landing peak, / weight, the
    touchdown's delay [s]: from the planned touchdown to the first tick after mid-swing at which the landing
    foot carries :data:`TOUCHDOWN_LOAD` of the weight (negative: it landed early), and the detection's delay
    [s]: from the planned touchdown to the first tick after mid-swing with the foot in the wrench
    distribution (its touchdown confirmed by the controller)."""
    t = np.array([r["t"] for r in trace])
    swing = np.array([r["swing"] for r in trace])  # plan order (left, right)
    forces = np.array([r["forces"] for r in trace])  # controller order
    in_qp = np.array([r["in_qp"] for r in trace])  # controller order
    ctrl_of_plan = np.argsort(walk._plan_foot)  # plan foot -> controller foot
    lift, peak, late, detect = [], [], [], []
    for f in range(2):
        c = ctrl_of_plan[f]
        starts = np.flatnonzero(swing[1:, f] & ~swing[:-1, f]) + 1
        ends = np.flatnonzero(~swing[1:, f] & swing[:-1, f]) + 1
        lift += [float(forces[i, c] / weight) for i in starts]
        for i in ends:
            start = starts[starts < i].max()  # this swing's lift-off
            window = (t >= t[i]) & (t <= t[i] + TOUCHDOWN_WINDOW)
            peak.append(float(forces[window, c].max() / weight))
            mid = t >= 0.5 * (t[start] + t[i])
            after_mid = np.flatnonzero(mid & (forces[:, c] > TOUCHDOWN_LOAD * weight))
            if len(after_mid):
                late.append(float(t[after_mid[0]] - t[i]))
            confirmed = np.flatnonzero(mid & in_qp[:, c])
            if len(confirmed):
                detect.append(float(t[confirmed[0]] - t[i]))
    return lift, peak, late, detect


def figure(result: dict, path: Path) -> None:
    """Footsteps and the DCM / CoM / VRP of one walk, measured against the plan."""
    tr, plan = result["trace"], result["plan"]
    t = np.array([r["t"] for r in tr])
    get = {k: np.array([r[k] for r in tr]) for k in ("dcm", "com", "vrp", "com_meas", "dcm_meas")}
    fig, axes = plt.subplots(1, 3, figsize=(16, 5))
    ax = axes[0]
    for k, step in enumerate(plan.footsteps.steps):
        poly = rectangle_corners(step.pose)
        ax.fill(*np.vstack([poly, poly[:1]]).T, alpha=0.25, color="tab:blue" if step.foot == 0 else "tab:red")
        ax.text(step.pose[0], step.pose[1], str(k), fontsize=6, ha="center")
    for side in range(2):
        poly = rectangle_corners(plan.footsteps.start[side])
        ax.plot(*np.vstack([poly, poly[:1]]).T, "k-", lw=0.8)
    ax.plot(*get["dcm"][:, :2].T, "b-", lw=1, label="DCM plan")
    ax.plot(*get["dcm_meas"][:, :2].T, "b:", lw=1, label="DCM measured")
    ax.plot(*get["com"][:, :2].T, "g-", lw=1, label="CoM plan")
    ax.plot(*get["com_meas"][:, :2].T, "g:", lw=1, label="CoM measured")
    ax.plot(*get["vrp"][:, :2].T, "r-", lw=0.6, label="VRP plan")
    ax.set_aspect("equal")
    ax.set_title("footsteps (left blue, right red) and DCM / CoM / VRP")
    ax.legend(fontsize=7)
    for i, axis in enumerate("xy"):
        ax = axes[1 + i]
        for key, style in (("dcm", "b-"), ("dcm_meas", "b:"), ("com", "g-"), ("com_meas", "g:"), ("vrp", "r-")):
            ax.plot(t, get[key][:, i], style, lw=1, label=key)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{axis} [m]")
        ax.legend(fontsize=7)
    fig.suptitle(f"walk of {result['steps']} steps, {result['distance']:.2f} m, turn {result['turn_deg']:.0f} deg; "
                 f"final error {100 * result['pos_error']:.1f} cm / {result['yaw_error_deg']:.1f} deg")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def stats(values: list[float]) -> dict:
    v = np.asarray(values, dtype=float)
    if not len(v):
        return {"n": 0}
    return {"n": int(len(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
            "max": float(v.max())}


class FarFloorEnv(ToroEnv):
    """The bare floor with the robot started at ``start`` (x, y, yaw) far from the world origin."""

    start = np.zeros(3)

    def _scene_config(self, rng: np.random.Generator) -> tuple[SceneConfig, np.ndarray]:
        return SceneConfig(table=None), self.start.copy()


def _row(r: dict) -> dict:
    return {k: v for k, v in r.items() if k not in ("trace", "plan")}


def run_chain(task: tuple[int, int, int, bool, bool]) -> tuple[list[dict], list[str], dict | None]:
    """One scene (``index``, its seed, walks in it, far floor or table scene, the free hand's task): the
    chain of random walks without a reset; (rows, refusal reasons, the longest successful walk with its trace)."""
    index, seed, chain, far, free_hand = task
    rng = np.random.default_rng(seed)
    if far:
        env = FarFloorEnv()
        angle = rng.uniform(-math.pi, math.pi)
        env.start = np.array([FAR * math.cos(angle), FAR * math.sin(angle), rng.uniform(-math.pi, math.pi)])
        env.locomotion = Walk(free_hand=free_hand)
        zero = np.zeros(7, dtype=np.float32)
    else:
        env = gym.make("TORO/GraspReposition-v1", walk_free_hand=free_hand).unwrapped
        zero = np.zeros(env.action_space.shape, dtype=np.float32)
    env.reset(seed=int(rng.integers(2**31)))
    rows, refusals, best = [], [], None
    for link in range(chain):
        for _ in range(MAX_REDRAWS):
            dist, bearing = rng.uniform(*DISTANCE), rng.uniform(-math.pi, math.pi)
            dyaw = rng.uniform(-math.pi, math.pi)
            r = run_walk(env, relative_goal(env, dist * math.cos(bearing), dist * math.sin(bearing), dyaw), zero)
            if "refused" not in r:
                break
            refusals.append(r["refused"])
        else:
            break
        r.update(scene=index, link=link, kind="far_floor" if far else "table")
        print(f"scene {index} ({r['kind']}) walk {link}: {r['steps']} steps {r['distance']:.2f} m turn "
              f"{r['turn_deg']:.0f} deg -> {r['status']} success={r['success']} err {100 * r['pos_error']:.1f} cm "
              f"{r['yaw_error_deg']:.1f} deg (uncorrected {100 * r['uncorrected_pos_error']:.1f} cm) "
              f"{r['touched'] or ''} ({r['wall_s']:.0f} s wall)", flush=True)
        if r["success"] and (best is None or r["steps"] > best["steps"]):
            best = r
        rows.append(_row(r))
        if r["termination"] is not None:
            break
    env.close()
    return rows, refusals, best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--walks", type=int, default=200, help="random walks in all (chains of --chain walks)")
    ap.add_argument("--chain", type=int, default=3, help="random walks one after the other per scene, no reset")
    ap.add_argument("--far-share", type=float, default=0.25,
                    help=f"share of the scenes on the bare floor {FAR:.0f} m from the world origin (others: tables)")
    ap.add_argument("--workers", type=int, default=1, help="processes running scenes in parallel")
    ap.add_argument("--no-special", action="store_true", help="skip the 2 m straight walk and the 180 deg turn")
    ap.add_argument("--scenes", type=int, nargs="+", default=None,
                    help="run only these scene indices of the seeded draw (the same goals as in the full run)")
    ap.add_argument("--free-hand", action="store_true",
                    help="the free hand's Cartesian task on (Walk(free_hand=True), walk_free_hand=True)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    if args.walks < 0 or args.chain < 1 or not 0.0 <= args.far_share <= 1.0 or args.workers < 1:
        ap.error("--walks must be >= 0, --chain >= 1, --far-share in [0, 1], --workers >= 1")
    rng = np.random.default_rng(args.seed)
    scenes = math.ceil(args.walks / args.chain)
    far = rng.random(scenes) < args.far_share
    tasks = [(i, int(rng.integers(2**31)), min(args.chain, args.walks - i * args.chain), bool(far[i]), args.free_hand)
             for i in range(scenes)]
    if args.scenes is not None:
        unknown = sorted(set(args.scenes) - set(range(scenes)))
        if unknown:
            ap.error(f"--scenes {unknown} not among the {scenes} scenes of --walks {args.walks} --chain {args.chain}")
        tasks = [t for t in tasks if t[0] in set(args.scenes)]
    t0 = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            outcomes = list(pool.map(run_chain, tasks))
    else:
        outcomes = [run_chain(t) for t in tasks]
    results = [row for rows, _, _ in outcomes for row in rows]
    refusals = [why for _, whys, _ in outcomes for why in whys]
    bests = [b for _, _, b in outcomes if b is not None]
    special = {}
    if not args.no_special:
        floor = ToroEnv()
        floor.locomotion = Walk(free_hand=args.free_hand)
        zero7 = np.zeros(7, dtype=np.float32)
        for kind, rel in (("straight_2m", (2.0, 0.0, 0.0)), ("turn_180", (0.0, 0.0, math.pi))):
            floor.reset(seed=args.seed)
            r = run_walk(floor, relative_goal(floor, *rel), zero7)
            r.update(kind=kind)
            special[kind] = r
            print(f"{kind}: {r['steps']} steps -> {r['status']} err {100 * r['pos_error']:.1f} cm "
                  f"{r['yaw_error_deg']:.1f} deg speed {r['speed']:.3f} m/s", flush=True)
    walks = results + [_row(r) for r in special.values()]
    ok = [r for r in walks if r["success"]]
    summary = {
        "random_walks": len(results), "refused_goals": len(refusals), "refusal_reasons": refusals[:10],
        "success_rate": float(np.mean([r["success"] for r in results])) if results else None,
        "success_by_kind": {k: float(np.mean([r["success"] for r in results if r["kind"] == k]))
                            for k in ("table", "far_floor") if any(r["kind"] == k for r in results)},
        "walks_by_kind": {k: sum(r["kind"] == k for r in results) for k in ("table", "far_floor")},
        "failures": [{k: r[k] for k in ("scene", "kind", "link", "status", "termination", "feet_only", "no_contact",
                                          "touched", "steps", "distance", "turn_deg", "saturated_ticks")}
                     for r in results if not r["success"]],
        "pos_error_m": stats([r["pos_error"] for r in ok]),
        "yaw_error_deg": stats([r["yaw_error_deg"] for r in ok]),
        "uncorrected_pos_error_m": stats([r["uncorrected_pos_error"] for r in ok]),
        "uncorrected_yaw_error_deg": stats([r["uncorrected_yaw_error_deg"] for r in ok]),
        "corrected_walks": int(sum(r["corrected"] for r in ok)),
        "self_contacts": [r["self_contact"] for r in walks if r["self_contact"]],
        "liftoff_load_of_weight": stats([x for r in walks for x in r["liftoff_load"]]),
        "touchdown_peak_of_weight": stats([x for r in walks for x in r["touchdown_peak"]]),
        "touchdown_delay_s": stats([x for r in walks for x in r["touchdown_delay"]]),
        "touchdown_detect_delay_s": stats([x for r in walks for x in r["touchdown_detect_delay"]]),
        "early_touchdowns": int(sum(r["early_touchdowns"] for r in walks)),
        "touchdowns": int(sum(r["touchdowns"] for r in walks)),
        "left_palm_swing_out_m": stats([r["palm_swing_out"][0] for r in walks]),
        "right_palm_swing_out_m": stats([r["palm_swing_out"][1] for r in walks]),
        "left_palm_creep_m": stats([r["palm_creep"][0] for r in walks]),
        "left_palm_abs_creep_m": stats([abs(r["palm_creep"][0]) for r in walks]),
        "left_palm_reach_end_m": stats([r["palm_reach"][1][0] for r in walks]),
        "left_palm_deviation_m": stats([r["palm_deviation"][0] for r in walks]),
        "right_palm_deviation_m": stats([r["palm_deviation"][1] for r in walks]),
        "saturated_ticks": int(sum(r["saturated_ticks"] for r in walks)), "ticks": int(sum(r["ticks"] for r in walks)),
        "softened_ticks": int(sum(r["softened_ticks"] for r in walks)),
        "sim_s": float(sum(r["sim_s"] for r in walks)), "walk_wall_s": float(sum(r["wall_s"] for r in walks)),
        "wall_s": time.perf_counter() - t0,
        "walks": walks, "args": vars(args) | {"out": str(args.out)}, "provenance": provenance(),
    }
    if special:
        summary |= {
            "straight_speed_mps": special["straight_2m"]["speed"],
            "straight_2m": {k: special["straight_2m"][k] for k in ("status", "success", "pos_error", "yaw_error_deg")},
            "turn_180_steps": special["turn_180"]["steps"],
            "turn_180": {k: special["turn_180"][k] for k in ("status", "success", "pos_error", "yaw_error_deg")}}
    args.out.mkdir(parents=True, exist_ok=True)
    shown = max(bests, key=lambda r: r["steps"]) if bests else special.get("straight_2m")
    if shown is not None:
        figure(shown, args.out / "walking.png")
    (args.out / "walking.json").write_text(json.dumps(summary, indent=1))
    print()
    print(f"| metric | value |\n|---|---|\n| random walks | {len(results)} ({len(refusals)} goals refused, redrawn) |")
    print(f"| success | {summary['success_rate']} {summary['success_by_kind']} |")
    for key in ("pos_error_m", "yaw_error_deg", "uncorrected_pos_error_m", "uncorrected_yaw_error_deg",
                "liftoff_load_of_weight", "touchdown_peak_of_weight", "touchdown_delay_s", "touchdown_detect_delay_s",
                "left_palm_swing_out_m", "right_palm_swing_out_m", "left_palm_creep_m", "left_palm_abs_creep_m",
                "left_palm_reach_end_m", "left_palm_deviation_m", "right_palm_deviation_m"):
        s = summary[key]
        print(f"| {key} median / p95 / max | {s.get('median', float('nan')):.4f} / {s.get('p95', float('nan')):.4f}"
              f" / {s.get('max', float('nan')):.4f} |")
    if special:
        print(f"| straight speed | {summary['straight_speed_mps']:.3f} m/s |")
        print(f"| 180 deg turn in place | {summary['turn_180_steps']} steps |")
    print(f"| touchdowns confirmed before the planned swing end | {summary['early_touchdowns']} of "
          f"{summary['touchdowns']} |")
    print(f"| ticks at a torque limit | {summary['saturated_ticks']} of {summary['ticks']} |")
    print(f"| ticks with a softened wrench QP | {summary['softened_ticks']} of {summary['ticks']} |")
    print(f"| simulated / wall | {summary['sim_s']:.1f} s / {summary['wall_s']:.1f} s |")
    print(f"wrote {args.out / 'walking.json'}, {args.out / 'walking.png'}")


if __name__ == "__main__":
    main()
