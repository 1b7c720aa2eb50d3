"""Experiment II of the paper (Sec. VI-B, Figs. 8-9) with the full scripted expert.

An apple-like sphere (r = 4 cm) lies on the rectangular table within reach of the first candidate
base, where the robot starts; the expert (:class:`expert.policy.GraspExpert`) perceives it, plans
a grasp and executes it. During the reach (the transit of the planned motion, the expert's
``_follow``) two disturbances are applied inside the env's physics substeps (the env's
``_before_substep`` hook, wrapped on the instance; ``xfrc_applied``, cleared afterwards):

1. **hip push**: a force on ``pelvis`` (150 N for 0.1 s, sagittal by default) a little after the
   transit starts. Paper: the CoM deviates 3.6 cm, the hand stays on its path.
2. **hand held back** for 1 s after the push: a stiff spring-damper force on the ``r_hand`` body
   (at its CoM) toward the point where it was when the hold began. Paper: the hand deviates
   3.4 cm, the CoM is unaffected.

Errors are those of the controller's tracking: CoM minus its setpoint (the planned CoM), pelvis
orientation against its setpoint, TCP against the hand setpoint. The same episode is also run
without disturbances, each run in a fresh process so that the seeded planners plan the same
motion (checked); the difference of the two gives the deviation each disturbance caused.
Writes the Fig. 8 analogue (errors over time) and the Fig. 9 analogue (CoM and pelvis on the
floor with the support polygon) as PNG, with the plotting helpers of ``bench_experiment2.py``.

Usage::

    MUJOCO_GL=egl python benchmarks/bench_expert_experiment2.py [--seed 0] [--push-force 150]
        [--push-dir 1 0] [--push-delay 0.2] [--hold-end 0.25] [--hold-time 1.0] [--max-force 0]
        [--out benchmarks/results/expert_experiment2.json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from toro_envs.provenance import provenance  # noqa: E402

ENV_ID = "TORO/GraspReposition-v0"
PAPER_CM = {"com_push": 3.6, "hand_hold": 3.4}
#: The sphere in the first rect-table base's reach zone: pelvis frame (0.38, -0.18) -> table (-0.22, -0.18).
SPHERE_XY = (-0.22, -0.18)


def episode(cfg: dict) -> dict:
    """One expert episode with (or without) the disturbances; runs in a fresh process."""
    import gymnasium as gym
    import mujoco
    import pinocchio as pin
    from bench_experiment1 import FixedOptions

    import toro_envs  # noqa: F401
    from controllers import support_margin, support_polygon
    from expert.config import ExpertConfig
    from expert.policy import GraspExpert
    from expert.stages import command
    from toro_envs import constants as C

    env = gym.make(ENV_ID, obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    options = {"table": "rect_table", "table_height": cfg["table_height"], "start_base": 0,
               "object": {"kind": "sphere", "size": (cfg["radius"],), "xy": tuple(cfg["xy"]), "mass": 0.15}}
    wrapped = FixedOptions(env, options)
    expert = GraspExpert(wrapped, ExpertConfig())
    u = env.unwrapped
    state = {"transit": None, "grab": None, "rows": [], "phase": "perceive", "motions": [], "first_plan": None,
             "replayed": False, "primitive_pos": None}
    # The commands are hooked where the stages send them (this process runs this one episode).
    follow, cartesian = command.follow, command.cartesian
    disturbed = cfg["disturbed"]

    def my_follow(ctx, motion, grip=0.0):
        if state["transit"] is None:  # the first planned motion: the reach (transit to the pre-grasp)
            t0, dur = float(u.data.time), float(motion.t[-1])
            push = (t0 + cfg["push_delay"], t0 + cfg["push_delay"] + cfg["push_time"])
            end = t0 + dur + cfg["hold_end"]  # the hold ends this long after the transit ends
            hold = (max(end - cfg["hold_time"], push[1]), end)
            state["transit"] = {"t0": t0, "duration": dur, "push": push, "hold": hold}
            state["motions"].append({"n": len(motion.t), "q_sum": float(np.sum(motion.q)),
                                     "q_end": motion.q[-1].tolist()})
        state["phase"] = "transit"
        out = follow(ctx, motion, grip)
        state["phase"] = "after transit"
        return out

    plan_grasp = expert.plan_grasp

    def my_plan_grasp(ctx, grasps, selection):
        """The undisturbed run's first plan is replayed in the disturbed run (same motion in both)."""
        primitive = ctx.target
        replay = cfg.get("replay")
        if replay is not None and state["first_plan"] is None:
            if np.linalg.norm(primitive.pose[:3, 3] - np.asarray(replay["primitive_pos"])) < 0.01:
                state["first_plan"] = replay["plan"]
                state["replayed"] = True
                return replay["plan"]
        plan = plan_grasp(ctx, grasps, selection)
        if state["first_plan"] is None and plan is not None:
            state["first_plan"] = plan
            state["primitive_pos"] = primitive.pose[:3, 3].tolist()
        return plan

    expert.plan_grasp = my_plan_grasp

    def my_cartesian(ctx, start, goal, q_goal, duration, grip):
        state["phase"] = "close/lift" if grip > 0 else "approach"
        return cartesian(ctx, start, goal, q_goal, duration, grip)

    command.follow, command.cartesian = my_follow, my_cartesian
    m = None
    pelvis = hand_body = tcp = None
    jac_p, jac_r = None, None
    original_substep = u._before_substep

    def before_substep(k):
        original_substep(k)
        d = u.data
        t = float(d.time)
        tr = state["transit"]
        if tr is None:
            return
        d.xfrc_applied[pelvis] = 0.0
        d.xfrc_applied[hand_body] = 0.0
        if disturbed and tr["push"][0] <= t < tr["push"][1]:
            d.xfrc_applied[pelvis, :3] = cfg["push_force"] * np.array([*cfg["push_dir"], 0.0])
        if disturbed and tr["hold"][0] <= t < tr["hold"][1]:
            point = d.xipos[hand_body]
            if state["grab"] is None:
                state["grab"] = point.copy()
            mujoco.mj_jac(m, d, jac_p, jac_r, point, hand_body)
            vel = jac_p @ d.qvel
            force = cfg["stiffness"] * (state["grab"] - point) - cfg["damping"] * vel
            mag = float(np.linalg.norm(force))
            if cfg["max_force"] > 0 and mag > cfg["max_force"]:  # a hold that gives way above this force
                force *= cfg["max_force"] / mag
            d.xfrc_applied[hand_body, :3] = force
        tg = u.targets
        com = d.subtree_com[pelvis].copy()
        poly = support_polygon(u.wbc.support_corners())
        state["rows"].append({
            "t": t - tr["t0"], "com": com, "com_err": com - tg.com,
            "com_rot_err": pin.log3(d.xmat[pelvis].reshape(3, 3) @ tg.base_rot.T),
            "hand_err": d.site_xpos[tcp] - tg.hands[0][:3, 3],
            "hand_rot_err": pin.log3(d.site_xmat[tcp].reshape(3, 3) @ tg.hands[0][:3, :3].T),
            "pelvis": d.xpos[pelvis].copy(), "margin": float(np.atleast_1d(support_margin(com[:2], poly))[0]),
            "hold_force": float(np.linalg.norm(d.xfrc_applied[hand_body, :3])),
            "push_force": float(np.linalg.norm(d.xfrc_applied[pelvis, :3])),
            "phase": state["phase"], "poly": poly, "feet": d.site_xpos[u.wbc.corner_sites][..., :2].copy()})

    u._before_substep = before_substep
    # Bodies are looked up once the scene exists (the expert resets inside run()).
    original_reset_task = u._reset_task

    def reset_task(rng):
        nonlocal m, pelvis, hand_body, tcp, jac_p, jac_r
        original_reset_task(rng)
        m = u.model
        pelvis, hand_body, tcp = m.body(C.BASE_BODY).id, m.body("r_hand").id, m.site(C.CHAIN_TIP).id
        jac_p, jac_r = np.zeros((3, m.nv)), np.zeros((3, m.nv))

    u._reset_task = reset_task
    t_wall = time.perf_counter()
    log = expert.run(cfg["seed"])
    wall = time.perf_counter() - t_wall
    rows = state["rows"]
    if not rows:
        return {"log": {"success": log.success, "failure": log.failure}, "transit": None, "wall_s": wall}
    series = {k: np.array([r[k] for r in rows]) for k in ("t", "com", "com_err", "com_rot_err", "hand_err",
                                                           "hand_rot_err", "pelvis", "margin",
                                                           "hold_force", "push_force")}
    series["phase"] = [r["phase"] for r in rows]
    series["polygon"] = rows[0]["poly"]
    series["feet"] = rows[0]["feet"]
    env.close()
    return {"log": {"success": bool(log.success), "failure": log.failure, "attempts": log.attempts,
                    "relocations": log.relocations, "outcomes": list(log.outcomes), "fell": bool(log.fell),
                    "object_kind": log.object_kind, "sim_s": log.sim_s, "grasps_generated": log.grasps_generated},
            "transit": state["transit"], "motions": state["motions"], "series": series, "wall_s": wall,
            "grab": None if state["grab"] is None else state["grab"].tolist(), "replayed": state["replayed"],
            "replay": None if state["first_plan"] is None or state["replayed"] else
            {"plan": state["first_plan"], "primitive_pos": state["primitive_pos"]}}


def window(t: np.ndarray, span: tuple[float, float]) -> np.ndarray:
    return (t >= span[0]) & (t < span[1])


def peak(x: np.ndarray, mask: np.ndarray) -> float | None:
    return float(np.max(np.linalg.norm(x[mask], axis=1))) if mask.any() else None


def cm(x: float | None) -> float | None:
    return None if x is None else 100.0 * x


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "expert_experiment2.json")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--radius", type=float, default=0.04, help="sphere radius [m]")
    parser.add_argument("--xy", type=float, nargs=2, default=SPHERE_XY, help="sphere position, table frame [m]")
    parser.add_argument("--table-height", type=float, default=0.9)
    parser.add_argument("--push-force", type=float, default=150.0, help="hip push [N]")
    parser.add_argument("--push-time", type=float, default=0.1, help="push duration [s]")
    parser.add_argument("--push-dir", type=float, nargs=2, default=(1.0, 0.0),
                        help="push direction (x, y) in the pelvis frame at the start (sagittal: 1 0)")
    parser.add_argument("--push-delay", type=float, default=0.2, help="push start after the transit starts [s]")
    parser.add_argument("--hold-end", type=float, default=0.25,
                        help="the hold ends this long after the transit ends [s] (it starts hold-time earlier, "
                        "not before the push ends): the hand is held where the reach slows down")
    parser.add_argument("--hold-time", type=float, default=1.0, help="hand held back for [s]")
    parser.add_argument("--stiffness", type=float, default=10000.0, help="hand-holding spring [N/m]")
    parser.add_argument("--damping", type=float, default=150.0, help="hand-holding damper [N s/m]")
    parser.add_argument("--max-force", type=float, default=0.0,
                        help="the hold gives way above this force [N] (0: no limit)")
    parser.add_argument("--watch", type=float, default=1.0, help="window after the push start for its peak [s]")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args()

    t_all = time.perf_counter()
    u = np.array(args.push_dir, float)
    u /= np.linalg.norm(u)
    # The start base faces world +x (table at yaw 0, first candidate yaw 0): the pelvis frame's x is world x.
    base = {"seed": args.seed, "radius": args.radius, "xy": list(args.xy), "table_height": args.table_height,
            "push_force": args.push_force, "push_dir": u.tolist(), "push_time": args.push_time,
            "push_delay": args.push_delay, "hold_end": args.hold_end, "hold_time": args.hold_time,
            "stiffness": args.stiffness, "damping": args.damping,
            "max_force": args.max_force}
    # Each run in a fresh process; the disturbed one replays the undisturbed one's first plan, so both
    # follow the same motion whatever the (time-budgeted) IK and planner would find under load.
    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"), max_tasks_per_child=1) as pool:
        nominal = pool.submit(episode, {**base, "disturbed": False}).result()
        disturbed = pool.submit(episode, {**base, "disturbed": True, "replay": nominal["replay"]}).result()
    nominal.pop("replay", None)
    disturbed.pop("replay", None)

    res = {"setting": {k: v for k, v in base.items()}, "env": ENV_ID, "table": "rect_table", "start_base": 0,
           "disturbed": {"expert": disturbed["log"], "wall_s": disturbed["wall_s"], "transit": disturbed["transit"]},
           "undisturbed": {"expert": nominal["log"], "wall_s": nominal["wall_s"], "transit": nominal["transit"]},
           "provenance": provenance()}
    if disturbed["transit"] is None:
        print("the expert never started a planned reach:", disturbed["log"])
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res, indent=2))
        return
    tr = disturbed["transit"]
    s, n = disturbed["series"], nominal.get("series")
    t = s["t"]
    # The push's peak is looked for until the hold starts (or ``watch`` s after the push, if earlier).
    push_span = (tr["push"][0] - tr["t0"], min(tr["push"][0] + args.watch, tr["hold"][0]) - tr["t0"])
    hold_span = (tr["hold"][0] - tr["t0"], tr["hold"][1] - tr["t0"] + 0.3)
    push_w, hold_w = window(t, push_span), window(t, hold_span)
    push_n = window(n["t"], push_span) if n is not None else None
    hold_n = window(n["t"], hold_span) if n is not None else None
    same_plan = bool(n is not None and nominal["motions"] == disturbed["motions"])
    k = min(len(t), len(n["t"])) if n is not None else 0
    caused = None
    if same_plan:
        caused = {key: s[key][:k] - n[key][:k] for key in ("com_err", "hand_err")}
    res["same_plan_in_both_runs"] = same_plan
    res["disturbed_run_replayed_the_plan"] = bool(disturbed.get("replayed"))
    res["transit_duration_s"] = tr["duration"]
    res["hold_extends_past_transit_s"] = max(0.0, tr["hold"][1] - tr["t0"] - tr["duration"])
    pm, hm = push_w[:k], hold_w[:k]
    res["push"] = {"force_N": args.push_force, "direction": u.tolist(), "impulse_Ns": args.push_force * args.push_time,
                   "window_s_from_transit_start": list(push_span),
                   "peak_com_deviation_cm": cm(peak(s["com_err"], push_w)),
                   "peak_hand_deviation_cm": cm(peak(s["hand_err"], push_w)),
                   "peak_com_deviation_caused_cm": cm(peak(caused["com_err"], pm)) if caused else None,
                   "peak_hand_deviation_caused_cm": cm(peak(caused["hand_err"], pm)) if caused else None,
                   "undisturbed_peak_com_error_cm": cm(peak(n["com_err"], push_n)) if n else None,
                   "undisturbed_peak_hand_error_cm": cm(peak(n["hand_err"], push_n)) if n else None,
                   "paper_com_cm": PAPER_CM["com_push"]}
    res["hold"] = {"stiffness_N_per_m": args.stiffness, "damping_Ns_per_m": args.damping, "duration_s": args.hold_time,
                   "window_s_from_transit_start": [tr["hold"][0] - tr["t0"], tr["hold"][1] - tr["t0"] + 0.3],
                   "peak_hand_deviation_cm": cm(peak(s["hand_err"], hold_w)),
                   "peak_com_deviation_cm": cm(peak(s["com_err"], hold_w)),
                   "peak_hand_deviation_caused_cm": cm(peak(caused["hand_err"], hm)) if caused else None,
                   "peak_com_deviation_caused_cm": cm(peak(caused["com_err"], hm)) if caused else None,
                   "undisturbed_peak_hand_error_cm": cm(peak(n["hand_err"], hold_n)) if n else None,
                   "undisturbed_peak_com_error_cm": cm(peak(n["com_err"], hold_n)) if n else None,
                   "peak_force_N": float(s["hold_force"].max()),
                   "mean_force_during_hold_N": float(s["hold_force"][s["hold_force"] > 0].mean())
                   if (s["hold_force"] > 0).any() else 0.0,
                   "max_force_limit_N": args.max_force or None,
                   "paper_hand_cm": PAPER_CM["hand_hold"]}
    res["min_com_support_margin_cm"] = 100.0 * float(s["margin"].min())
    res["min_com_support_margin_undisturbed_cm"] = 100.0 * float(n["margin"].min()) if n else None
    phases = s["phase"]
    res["phase_starts_s"] = {p: float(t[phases.index(p)]) for p in dict.fromkeys(phases)}

    d, p, h = disturbed["log"], res["push"], res["hold"]
    print(f"disturbed run replayed the undisturbed plan: {res['disturbed_run_replayed_the_plan']}")

    def f(x):
        return "-" if x is None else f"{x:.2f}"

    print(f"Experiment II with the expert: sphere r = {100 * args.radius:.0f} cm on the rect table at {args.xy}; "
          f"{p['impulse_Ns']:.1f} N s hip push along {u.round(2).tolist()} {args.push_delay:.2f} s into the reach "
          f"(transit {tr['duration']:.2f} s), hand held by a {args.stiffness:.0f} N/m spring for "
          f"{args.hold_time:.1f} s; peak hold force {h['peak_force_N']:.0f} N")
    print(f"picked up with disturbances: {d['success']} (outcomes {d['outcomes']}, {d['failure'] or 'no failure'}); "
          f"without: {nominal['log']['success']}; same plan in both runs: {same_plan}")
    print(f"{'disturbance':<12} {'quantity':<22} {'ours [cm]':>10} {'caused [cm]':>12} {'undist. [cm]':>13} "
          f"{'paper [cm]':>11}")
    print(f"{'hip push':<12} {'peak CoM deviation':<22} {f(p['peak_com_deviation_cm']):>10} "
          f"{f(p['peak_com_deviation_caused_cm']):>12} {f(p['undisturbed_peak_com_error_cm']):>13} "
          f"{PAPER_CM['com_push']:>11.1f}")
    print(f"{'hip push':<12} {'peak hand deviation':<22} {f(p['peak_hand_deviation_cm']):>10} "
          f"{f(p['peak_hand_deviation_caused_cm']):>12} {f(p['undisturbed_peak_hand_error_cm']):>13} {'(on path)':>11}")
    print(f"{'hand held':<12} {'peak hand deviation':<22} {f(h['peak_hand_deviation_cm']):>10} "
          f"{f(h['peak_hand_deviation_caused_cm']):>12} {f(h['undisturbed_peak_hand_error_cm']):>13} "
          f"{PAPER_CM['hand_hold']:>11.1f}")
    print(f"{'hand held':<12} {'peak CoM deviation':<22} {f(h['peak_com_deviation_cm']):>10} "
          f"{f(h['peak_com_deviation_caused_cm']):>12} {f(h['undisturbed_peak_com_error_cm']):>13} "
          f"{'(unaffected)':>11}")
    print(f"min CoM margin to the support polygon: {res['min_com_support_margin_cm']:.1f} cm (undisturbed "
          f"{f(res['min_com_support_margin_undisturbed_cm'])} cm); hold extends "
          f"{res['hold_extends_past_transit_s']:.2f} s past the transit; phases start at {res['phase_starts_s']}")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not args.no_figures and n is not None:
        from bench_experiment2 import Timeline, plot, plot_floor

        tl = Timeline(reach=(0.0, tr["duration"]), push=(tr["push"][0] - tr["t0"], tr["push"][1] - tr["t0"]),
                      hold=(tr["hold"][0] - tr["t0"], tr["hold"][1] - tr["t0"]), end=float(t[-1]), watch=args.watch)
        # Time is counted from the start of the transit; both runs are cut to the common length.
        cut = {key: (v[:k] if isinstance(v, np.ndarray) and v.ndim and len(v) == len(t) else v) for key, v in s.items()}
        ncut = {key: (v[:k] if isinstance(v, np.ndarray) and v.ndim and len(v) == len(n["t"]) else v)
                for key, v in n.items()}
        fig8 = args.out.with_name(args.out.stem + "_fig8_errors.png")
        fig9 = args.out.with_name(args.out.stem + "_fig9_floor.png")
        plot(ncut, cut, tl, fig8)
        plot_floor(ncut, cut, tl, fig9)
        res["figures"] = [str(x.relative_to(ROOT)) if x.is_relative_to(ROOT) else str(x) for x in (fig8, fig9)]
        print(f"wrote {fig8} and {fig9}")
    res["wall_s_total"] = time.perf_counter() - t_all
    args.out.write_text(json.dumps(res, indent=2))
    print(f"wrote {args.out} (wall {res['wall_s_total']:.0f} s)")


if __name__ == "__main__":
    main()
