"""Walk plan figure and numbers: footsteps, DCM, CoM and VRP of a planned walk (as Englsberger's figures).

Plans a walk of about 1 m forward with a 90 deg turn (goal pelvis pose (1.0, 0.5, pi/2): 1 m
ahead, 0.5 m to the left, facing left) from feet side by side at the origin, times it with the
default :class:`controllers.WalkTiming`, and draws: the footsteps in the floor plane with the DCM,
CoM and VRP paths; the x and y of DCM, CoM and VRP over time with the phases shaded; and a 3 m
walk around a table (OMPL). It also measures:

- planning wall time for a 3 m straight goal without and with a table in the way (median of
  ``--repeats`` plans; OMPL's RRT-Connect is random, so the obstacle plans differ),
- the straight walking speed (longest step length x step rate) and the walk's mean speed,
- the steps of a 180 deg turn in place, with the default yaw limit and with pi / 7,
- the CPU time of one ``WalkPlan.sample`` (the 1 kHz tick's call) against a bare ``mj_step`` of the
  robot on the floor in the same process, and the time to build a plan.

Usage::

    python benchmarks/plot_walk_plan.py [--out benchmarks/results] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import matplotlib
import mujoco

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers import (  # noqa: E402
    FootstepPlanner,
    StepLimits,
    WalkPlan,
    WalkSample,
    WalkTiming,
    rectangle_corners,
)
from toro_envs import constants as C  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.scene import SceneConfig, build_scene  # noqa: E402

Z_COM = 0.94  # CoM height of the bent-knee stand [m] (TORO_SPEC.md)
LEFT = np.array([0.0, 0.113, 0.0])
RIGHT = np.array([0.0, -0.113, 0.0])
FIGURE_GOAL = np.array([1.0, 0.5, math.pi / 2])
FAR_GOAL = np.array([3.0, 0.0, 0.0])
TABLE_TOP = np.array([[1.0, -0.5], [1.8, -0.5], [1.8, 0.5], [1.0, 0.5]])
TABLE_LEGS = [np.array([[x - 0.03, y - 0.03], [x + 0.03, y - 0.03], [x + 0.03, y + 0.03], [x - 0.03, y + 0.03]])
              for x in (1.05, 1.75) for y in (-0.45, 0.45)]
COLORS = {"left": "tab:blue", "right": "tab:red", "dcm": "tab:green", "com": "black", "vrp": "tab:orange"}


def trace(plan: WalkPlan, dt: float = 1e-3) -> dict[str, np.ndarray]:
    """DCM, CoM, VRP (N, 3) and phase names over the plan on a ``dt`` grid."""
    ts = np.arange(0.0, plan.duration + dt / 2, dt)
    s = WalkSample()
    out = {"t": ts, "dcm": np.empty((len(ts), 3)), "com": np.empty((len(ts), 3)), "vrp": np.empty((len(ts), 3))}
    phases = []
    for i, t in enumerate(ts):
        plan.sample(t, s)
        out["dcm"][i], out["com"][i], out["vrp"][i] = s.dcm, s.com, s.vrp
        phases.append(s.phase)
    out["phase"] = np.array(phases)
    return out


def median_time(fn, repeats: int) -> tuple[float, float, object]:
    """Median wall and CPU seconds of ``repeats`` calls, and the last result."""
    wall, cpu, result = [], [], None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu)), result


def draw_feet(ax, plan, obstacles=()) -> None:
    for obstacle in obstacles:
        ax.add_patch(Polygon(obstacle, closed=True, color="0.75"))
    for side, pose in zip(("left", "right"), plan.start, strict=True):
        ax.add_patch(Polygon(rectangle_corners(pose), closed=True, fill=False, ec=COLORS[side], ls="--"))
    for k, step in enumerate(plan.steps):
        ax.add_patch(Polygon(rectangle_corners(step.pose), closed=True, fill=False, ec=COLORS[step.side]))
        ax.text(step.pose[0], step.pose[1], str(k + 1), fontsize=6, ha="center", va="center")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def shade_phases(ax, tr) -> None:
    single = tr["phase"] == "single"
    edges = np.flatnonzero(np.diff(single.astype(int)))
    starts, ends = tr["t"][edges[::2] + 1], tr["t"][edges[1::2] + 1]
    for a, b in zip(starts, ends, strict=False):
        ax.axvspan(a, b, color="0.92", lw=0)


def tick_cost(plan: WalkPlan, blocks: int = 20) -> dict[str, float]:
    """CPU time of one ``WalkPlan.sample`` and of one bare ``mj_step`` of the robot on the floor [us].

    Interleaved blocks over the whole plan at 1 ms; CPU time of this process (the wall clock of the
    shared 2-core machine counts other processes too); medians over blocks and their ratio.
    """
    model = build_scene(SceneConfig(table=None)).model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(C.KEYFRAME).id)
    s = WalkSample()
    ticks = np.arange(0.0, plan.duration, 1e-3).tolist()
    sample, step = [], []
    for _ in range(blocks):
        c0 = time.process_time()
        for t in ticks:
            plan.sample(t, s)
        c1 = time.process_time()
        mujoco.mj_resetDataKeyframe(model, data, model.key(C.KEYFRAME).id)
        for _ in range(len(ticks) // 4):
            mujoco.mj_step(model, data)
        c2 = time.process_time()
        sample.append((c1 - c0) / len(ticks) * 1e6)
        step.append((c2 - c1) / (len(ticks) // 4) * 1e6)
    ratio = np.array(sample) / np.array(step)
    return {"sample_cpu_us": float(np.median(sample)), "mj_step_cpu_us": float(np.median(step)),
            "sample_over_mj_step": float(np.median(ratio))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    planner = FootstepPlanner()
    timing = WalkTiming()

    # the figure's walk
    steps = planner.plan(LEFT, RIGHT, FIGURE_GOAL)
    build_s, _, walk = median_time(lambda: WalkPlan(steps, Z_COM, timing), args.repeats)
    tr = trace(walk)
    tick = tick_cost(walk)

    # planning times and the numbers of the task
    free_s, free_cpu_s, free = median_time(lambda: planner.plan(LEFT, RIGHT, FAR_GOAL), args.repeats)
    obstacles = [TABLE_TOP, *TABLE_LEGS]
    table_s, table_cpu_s, around = median_time(lambda: planner.plan(LEFT, RIGHT, FAR_GOAL, obstacles), args.repeats)
    lengths = np.diff(np.concatenate([[0.0], [st.pose[0] for st in free.steps]]))
    far_walk = WalkPlan(free, Z_COM, timing)
    turn = {f"{yaw:.3f}": len(FootstepPlanner(StepLimits(yaw=yaw)).plan(LEFT, RIGHT, np.array([0, 0, math.pi])).steps)
            for yaw in (StepLimits().yaw, math.pi / 7 + 1e-6)}

    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    ax = axes[0, 0]
    draw_feet(ax, steps)
    for key in ("vrp", "dcm", "com"):
        ax.plot(tr[key][:, 0], tr[key][:, 1], color=COLORS[key], label=key.upper(), lw=1.2)
    ax.set_title(f"1 m forward with a 90 deg turn: {len(steps.steps)} steps")
    ax.legend(loc="upper left", fontsize=8)
    for ax, axis, name in ((axes[0, 1], 0, "x"), (axes[1, 0], 1, "y")):
        shade_phases(ax, tr)
        for key in ("vrp", "dcm", "com"):
            ax.plot(tr["t"], tr[key][:, axis], color=COLORS[key], label=key.upper(), lw=1.2)
        ax.set_xlabel("t [s] (grey: single support)")
        ax.set_ylabel(f"{name} [m]")
        ax.set_title(f"{name} over time")
        ax.legend(fontsize=8)
    ax = axes[1, 1]
    draw_feet(ax, around, obstacles)
    if len(around.path):
        ax.plot(around.path[:, 0], around.path[:, 1], ":", color="0.3", label="OMPL path")
    far_tr = trace(WalkPlan(around, Z_COM, timing)) if around.ok else None
    if far_tr is not None:
        ax.plot(far_tr["dcm"][:, 0], far_tr["dcm"][:, 1], color=COLORS["dcm"], lw=1.0, label="DCM")
    ax.set_title(f"3 m around a table ({around.planner}): {len(around.steps)} steps")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    png = args.out / "walk_plan.png"
    fig.savefig(png, dpi=130)

    result = {
        "figure_goal": FIGURE_GOAL.tolist(),
        "figure_steps": len(steps.steps),
        "figure_duration_s": walk.duration,
        "com_height_m": Z_COM,
        "b_s": walk.b,
        "timing": vars(timing) | {"single_support": timing.single_support},
        "limits": {k: v for k, v in vars(StepLimits()).items()},
        "plan_3m_free_s": free_s,
        "plan_3m_free_cpu_s": free_cpu_s,
        "plan_3m_free_steps": len(free.steps),
        "plan_3m_table_s": table_s,
        "plan_3m_table_cpu_s": table_cpu_s,
        "plan_3m_table_ok": around.ok,
        "plan_3m_table_steps": len(around.steps),
        "plan_3m_table_planner": around.planner,
        "straight_speed_m_per_s": float(lengths.max() / timing.step_time),
        "mean_speed_3m_m_per_s": float(3.0 / far_walk.duration),
        "walk_3m_duration_s": far_walk.duration,
        "turn_180_steps_by_yaw_limit": turn,
        "walkplan_build_s": build_s,
        **tick,
        "repeats": args.repeats,
        "load_average": os.getloadavg()[0],
        "provenance": provenance(),
    }
    (args.out / "walk_plan.json").write_text(json.dumps(result, indent=2))
    print(f"{'quantity':42s} value")
    for key in ("figure_steps", "plan_3m_free_s", "plan_3m_free_cpu_s", "plan_3m_free_steps", "plan_3m_table_s",
                "plan_3m_table_cpu_s", "plan_3m_table_steps",
                "plan_3m_table_planner", "straight_speed_m_per_s", "mean_speed_3m_m_per_s",
                "turn_180_steps_by_yaw_limit", "walkplan_build_s", "sample_cpu_us", "mj_step_cpu_us",
                "sample_over_mj_step", "load_average"):
        print(f"{key:42s} {result[key]}")
    print(f"wrote {png} and {args.out / 'walk_plan.json'}")


if __name__ == "__main__":
    main()
