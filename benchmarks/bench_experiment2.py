"""Experiment II of the paper (Sec. VI-B, Figs. 8-9): a hip push during a hand motion, then the hand held back.

TORO stands in front of the rectangular table (top at 0.65 m, below the hanging hand) and moves its
right hand along a smooth path to a point above the table (20 cm forward and inward, 18 cm above
the top),
under the balancing controller (targets: CoM and pelvis orientation held, the hand on its path
with its velocity as feed-forward, the posture for the null space). Two disturbances, as in the
paper:

1. **hip push** during the motion: a force on ``pelvis`` (``xfrc_applied``) for 0.1 s. The CoM
   deviates (paper: 3.6 cm); the hand must stay on its path (goal <= 1 cm).
2. **hand held back** for about 1 s while its target moves on: a stiff spring-damper force on the
   ``r_hand`` body toward the point where it was grabbed (``xfrc_applied`` at the body's CoM). The
   hand deviates (paper: 3.4 cm); the CoM must stay put (goal <= 1 cm).

The same motion without disturbances is run as a reference, so the table also gives each
deviation caused by the disturbance (disturbed minus undisturbed error, as vectors). Writes the
Fig. 8 analogue (position and orientation errors of the CoM frame and the right hand over time)
and the Fig. 9 analogue (CoM and hip projected on the floor, with the support polygon) as PNG.

Usage::

    MUJOCO_GL=egl python benchmarks/bench_experiment2.py [--out benchmarks/results/experiment2.json]
        [--push-force 150] [--push-dir 1 0] [--hold-stiffness 10000]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers import BalancingConfig, support_margin, support_polygon  # noqa: E402
from toro_envs import constants as C  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.scene import SceneConfig, build_scene  # noqa: E402
from toro_envs.wbc import WholeBodyControl  # noqa: E402

PAPER_CM = {"com_push": 3.6, "hand_hold": 3.4}
#: The rectangular table in front of the robot, its top (0.65 m) clear of the hanging fingertips.
SCENE = SceneConfig(table="rect_table", table_pose=(0.60, 0.0, 0.0), table_height=0.65)
#: Hand goal relative to the standing TCP [m]: 20 cm forward and inward, over the table top.
GOAL = (0.14, 0.14, 0.0)
GOAL_CM = {"hand_push": 1.0, "com_hold": 1.0}


@dataclass(frozen=True)
class Timeline:
    """Times of the experiment [s]."""

    reach: tuple[float, float] = (1.0, 7.0)  # hand forward and inward over the table
    push: tuple[float, float] = (2.0, 2.1)
    hold: tuple[float, float] = (4.0, 5.0)
    end: float = 8.5
    watch: float = 1.0  # how long after each disturbance's start its peak is looked for


def min_jerk(s: float) -> tuple[float, float]:
    """Position and rate of the quintic 0 -> 1 profile at phase s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


def hand_path(t: float, start: np.ndarray, goal: np.ndarray, tl: Timeline) -> tuple[np.ndarray, np.ndarray]:
    """Desired TCP position (3,) [m] and velocity (3,) [m/s] at time t: start -> goal, min-jerk."""
    t0, t1 = tl.reach
    s, ds = min_jerk((t - t0) / (t1 - t0))
    rate = ds / (t1 - t0) if t0 <= t <= t1 else 0.0
    return start + s * (goal - start), rate * (goal - start)


def run(model: mujoco.MjModel, tl: Timeline, push_force: np.ndarray | None, hold_gains: tuple[float, float] | None,
        offset: np.ndarray, posture_plan: np.ndarray | None = None,
        config: BalancingConfig | None = None) -> dict:
    """One run of the experiment; returns the time series (one row per physics step).

    Args:
        posture_plan: the null-space joint trajectory (n_steps, 25) [rad], the planner's joint-space
            goal that matches the hand path (paper Sec. V-C); None: the joints' own angles at each
            step (no posture stiffness), which is how the plan is recorded.
        config: controller configuration; None: ``default_config()``.
    """
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key(C.KEYFRAME).id)
    mujoco.mj_forward(model, d)
    wbc = WholeBodyControl(model, d, config)
    targets = wbc.hold_targets()
    com0, rot0 = targets.com.copy(), targets.base_rot.copy()
    hand0 = targets.hands[0].copy()
    start = hand0[:3, 3].copy()
    goal = start + offset
    pelvis, hand_body = model.body(C.BASE_BODY).id, model.body("r_hand").id
    tcp = model.site(C.CHAIN_TIP).id
    dt = model.opt.timestep
    n = round(tl.end / dt)
    rows = {k: np.zeros((n, 3)) for k in ("com_err", "com_rot_err", "hand_err", "hand_rot_err", "com", "pelvis")}
    t_axis = np.arange(n) * dt
    grab = None
    jac_p, jac_r = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    margins = np.zeros(n)
    posture = np.zeros((n, len(targets.posture)))
    # qpos addresses of the controller's joints (pinocchio q index - 7 = revolute joint number)
    joint_adr = wbc.smap.qpos_idx[wbc.controller.q_idx - 7]
    polygon = support_polygon(wbc.support_corners())
    feet = d.site_xpos[wbc.corner_sites][..., :2].copy()  # (2, 4, 2): the sole corners, in order
    for k in range(n):
        t = k * dt
        p_d, v_d = hand_path(t, start, goal, tl)
        pose = hand0.copy()
        pose[:3, 3] = p_d
        targets.hands = (pose,)
        targets.hand_vels = (np.concatenate([v_d, np.zeros(3)]),)
        if posture_plan is None:
            targets.posture = d.qpos[joint_adr].copy()
        else:
            targets.posture = posture_plan[k]
        d.xfrc_applied[:] = 0.0
        if push_force is not None and tl.push[0] <= t < tl.push[1]:
            d.xfrc_applied[pelvis, :3] = push_force
        if hold_gains is not None and tl.hold[0] <= t < tl.hold[1]:
            point = d.xipos[hand_body]
            if grab is None:
                grab = point.copy()
            mujoco.mj_jac(model, d, jac_p, jac_r, point, hand_body)
            vel = jac_p @ d.qvel
            d.xfrc_applied[hand_body, :3] = hold_gains[0] * (grab - point) - hold_gains[1] * vel
        wbc.step(targets)
        info = wbc.controller.last
        rows["com"][k] = info.com
        rows["com_err"][k] = info.com - com0
        rows["com_rot_err"][k] = pin.log3(d.xmat[pelvis].reshape(3, 3) @ rot0.T)
        rows["hand_err"][k] = d.site_xpos[tcp] - p_d
        rows["hand_rot_err"][k] = pin.log3(d.site_xmat[tcp].reshape(3, 3) @ hand0[:3, :3].T)
        rows["pelvis"][k] = d.xpos[pelvis]
        margins[k] = support_margin(info.com[:2], polygon)
        posture[k] = d.qpos[joint_adr]
    return {"posture": posture, "t": t_axis, **rows, "margin": margins, "polygon": polygon, "feet": feet, "goal": goal,
            "start": start, "feet_in_contact": bool(wbc.contacts().all())}


def window(t: np.ndarray, span: tuple[float, float]) -> np.ndarray:
    return (t >= span[0]) & (t < span[1])


def peak(x: np.ndarray, mask: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(x[mask], axis=1)))


def plot(nominal: dict, disturbed: dict, tl: Timeline, path: Path) -> None:
    """Fig. 8 analogue: position and orientation errors of the CoM frame and the right hand."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = disturbed["t"]
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    panels = (("com_err", "CoM position error [cm]", 100.0), ("com_rot_err", "CoM frame (pelvis) orientation "
              "error [deg]", np.degrees(1.0)), ("hand_err", "right hand position error [cm]", 100.0),
              ("hand_rot_err", "right hand orientation error [deg]", np.degrees(1.0)))
    for ax, (key, label, scale) in zip(axes, panels, strict=True):
        for i, (axis, color) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"), strict=True)):
            ax.plot(t, disturbed[key][:, i] * scale, color=color, lw=1.2, label=axis)
        ax.plot(t, np.linalg.norm(disturbed[key], axis=1) * scale, color="k", lw=1.0, label="norm")
        ax.plot(t, np.linalg.norm(nominal[key], axis=1) * scale, color="k", lw=0.8, ls=":", label="norm, undisturbed")
        ax.axvspan(*tl.push, color="orange", alpha=0.3)
        ax.axvspan(*tl.hold, color="purple", alpha=0.15)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=5, fontsize=7, loc="upper right")
    axes[0].set_title("Experiment II analogue: hip push (orange) during the reach, hand held back (purple)")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_floor(nominal: dict, disturbed: dict, tl: Timeline, path: Path) -> None:
    """Fig. 9 analogue: CoM and hip (pelvis) projected on the floor, with the support polygon."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    poly = np.vstack([disturbed["polygon"], disturbed["polygon"][:1]])
    t = disturbed["t"]
    push = window(t, (tl.push[0], tl.push[0] + tl.watch))
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.5), gridspec_kw={"width_ratios": [1, 1.6]})
    for ax, zoom in zip(axes, (False, True), strict=True):
        ax.fill(poly[:, 0], poly[:, 1], color="0.92", label="support polygon")
        for foot in disturbed["feet"]:
            sole = np.vstack([foot, foot[:1]])
            ax.plot(sole[:, 0], sole[:, 1], color="0.5", lw=1)
        for key, color, name in (("com", "tab:blue", "CoM"), ("pelvis", "tab:red", "hip (pelvis)")):
            xy = disturbed[key][:, :2]
            ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.2, label=name)
            ax.plot(xy[push, 0], xy[push, 1], color=color, lw=3, alpha=0.4)
            ax.plot(nominal[key][:, 0], nominal[key][:, 1], color=color, lw=0.9, ls=":",
                    label=f"{name}, undisturbed")
            ax.plot(*xy[0], "o", color=color, ms=4)
        if zoom:
            pts = np.vstack([disturbed["com"][:, :2], disturbed["pelvis"][:, :2]])
            lo, hi = pts.min(axis=0) - 0.01, pts.max(axis=0) + 0.01
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_title("zoom (thick: 1 s after the push)", fontsize=10)
            ax.legend(fontsize=7, loc="best")
        else:
            ax.set_title("CoM and hip projected on the floor", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "experiment2.json")
    parser.add_argument("--push-force", type=float, default=150.0, help="hip push force [N] for 0.1 s")
    parser.add_argument("--push-dir", type=float, nargs=2, default=(1.0, 0.0), help="push direction (x, y)")
    parser.add_argument("--hold-stiffness", type=float, default=10000.0, help="hand-holding spring [N/m]")
    parser.add_argument("--hold-damping", type=float, default=150.0, help="hand-holding damper [N s/m]")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args()

    tl = Timeline()
    model = build_scene(SCENE).model
    offset = np.array(GOAL)
    u = np.array([*args.push_dir, 0.0])
    u /= np.linalg.norm(u)
    # The planner's joint-space trajectory for the null space (paper Sec. V-C): the joint angles
    # of an undisturbed execution of the hand path, so that posture and hand goals agree.
    plan = run(model, tl, None, None, offset)["posture"]
    nominal = run(model, tl, None, None, offset, plan)
    disturbed = run(model, tl, args.push_force * u, (args.hold_stiffness, args.hold_damping), offset, plan)

    t = disturbed["t"]
    push_w = window(t, (tl.push[0], tl.push[0] + tl.watch))
    hold_w = window(t, (tl.hold[0], tl.hold[1] + 0.3))
    caused = {key: disturbed[key] - nominal[key] for key in ("com_err", "hand_err")}
    res = {
        "push": {"force_N": args.push_force, "direction": u.tolist(), "impulse_Ns": args.push_force
                 * (tl.push[1] - tl.push[0]), "window_s": [tl.push[0], tl.push[0] + tl.watch],
                 "peak_com_deviation_cm": 100 * peak(disturbed["com_err"], push_w),
                 "peak_hand_deviation_cm": 100 * peak(disturbed["hand_err"], push_w),
                 "peak_com_deviation_caused_cm": 100 * peak(caused["com_err"], push_w),
                 "peak_hand_deviation_caused_cm": 100 * peak(caused["hand_err"], push_w),
                 "paper_com_cm": PAPER_CM["com_push"], "goal_hand_cm": GOAL_CM["hand_push"]},
        "hold": {"stiffness_N_per_m": args.hold_stiffness, "damping_Ns_per_m": args.hold_damping,
                 "window_s": [tl.hold[0], tl.hold[1] + 0.3],
                 "peak_hand_deviation_cm": 100 * peak(disturbed["hand_err"], hold_w),
                 "peak_com_deviation_cm": 100 * peak(disturbed["com_err"], hold_w),
                 "peak_hand_deviation_caused_cm": 100 * peak(caused["hand_err"], hold_w),
                 "peak_com_deviation_caused_cm": 100 * peak(caused["com_err"], hold_w),
                 "paper_hand_cm": PAPER_CM["hand_hold"], "goal_com_cm": GOAL_CM["com_hold"]},
        "undisturbed": {"peak_hand_tracking_error_cm": 100 * peak(nominal["hand_err"], t >= 0),
                        "peak_com_deviation_cm": 100 * peak(nominal["com_err"], t >= 0)},
        "final_hand_error_cm": 100 * float(np.linalg.norm(disturbed["hand_err"][-1])),
        "min_com_support_margin_cm": 100 * float(disturbed["margin"].min()),
        "feet_in_contact_at_end": disturbed["feet_in_contact"],
        "hand_path_m": {"start": disturbed["start"].tolist(), "goal": disturbed["goal"].tolist()},
        "timeline_s": {"reach": tl.reach, "push": tl.push, "hold": tl.hold, "end": tl.end},
        "provenance": provenance(),
    }
    res["push"]["goal_met"] = res["push"]["peak_hand_deviation_cm"] <= GOAL_CM["hand_push"]
    res["hold"]["goal_met"] = res["hold"]["peak_com_deviation_cm"] <= GOAL_CM["com_hold"]

    p, h = res["push"], res["hold"]
    print(f"Experiment II analogue: {p['impulse_Ns']:.1f} N s hip push along {u[:2].round(2).tolist()} during the "
          f"reach; hand held by a {args.hold_stiffness:.0f} N/m spring for {tl.hold[1] - tl.hold[0]:.1f} s")
    print(f"{'disturbance':<12} {'quantity':<26} {'ours [cm]':>10} {'caused [cm]':>12} {'paper [cm]':>11} "
          f"{'goal [cm]':>10}")
    print(f"{'hip push':<12} {'peak CoM deviation':<26} {p['peak_com_deviation_cm']:>10.2f} "
          f"{p['peak_com_deviation_caused_cm']:>12.2f} {PAPER_CM['com_push']:>11.1f} {'-':>10}")
    print(f"{'hip push':<12} {'peak hand deviation':<26} {p['peak_hand_deviation_cm']:>10.2f} "
          f"{p['peak_hand_deviation_caused_cm']:>12.2f} {'-':>11} {'<= 1.0':>10}")
    print(f"{'hand held':<12} {'peak hand deviation':<26} {h['peak_hand_deviation_cm']:>10.2f} "
          f"{h['peak_hand_deviation_caused_cm']:>12.2f} {PAPER_CM['hand_hold']:>11.1f} {'-':>10}")
    print(f"{'hand held':<12} {'peak CoM deviation':<26} {h['peak_com_deviation_cm']:>10.2f} "
          f"{h['peak_com_deviation_caused_cm']:>12.2f} {'-':>11} {'<= 1.0':>10}")
    print(f"undisturbed run: peak hand tracking error {res['undisturbed']['peak_hand_tracking_error_cm']:.2f} cm, "
          f"peak CoM deviation {res['undisturbed']['peak_com_deviation_cm']:.2f} cm; min CoM margin to the support "
          f"polygon {res['min_com_support_margin_cm']:.1f} cm; final hand error {res['final_hand_error_cm']:.2f} cm")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not args.no_figures:
        fig8 = args.out.with_name(args.out.stem + "_fig8_errors.png")
        fig9 = args.out.with_name(args.out.stem + "_fig9_floor.png")
        plot(nominal, disturbed, tl, fig8)
        plot_floor(nominal, disturbed, tl, fig9)
        res["figures"] = [str(fig8.relative_to(ROOT)) if fig8.is_relative_to(ROOT) else str(fig8),
                          str(fig9.relative_to(ROOT)) if fig9.is_relative_to(ROOT) else str(fig9)]
        print(f"wrote {fig8} and {fig9}")
    args.out.write_text(json.dumps(res, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
