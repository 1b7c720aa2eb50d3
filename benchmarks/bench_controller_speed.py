"""Speed of the balancing controller against the physics step it runs beside (DESIGN.md "Time").

The controller runs at every 1 ms physics step, so its cost is stated as a ratio to MuJoCo's own
step on the same scene, measured in the same process and interleaved (other processes load this
machine at times; only a ratio of interleaved blocks means anything):

- ``bare``: ``mj_step`` alone, the torques held, from the same state as the controlled block;
- ``wbc.step``: :meth:`toro_envs.wbc.WholeBodyControl.step`: MuJoCo -> pinocchio state
  conversion and contact detection, the controller, writing ``ctrl``, and ``mj_step``;
- ``compute``: :meth:`controllers.BalancingController.compute` alone (the controller tick);
- ``apply``: :meth:`toro_envs.wbc.WholeBodyControl.apply` alone, without stepping (the state read,
  ``compute`` and the control write); ``interleave = wbc.step - bare - apply`` is what the loop costs
  beyond its parts: MuJoCo's step and the controller evicting each other's code and data from the
  caches when they alternate every tick;
- ``ratio = wbc.step / bare`` per block; the medians over blocks are reported. Goals (issue 14):
  <= 1.6 standing, <= 2.2 walking.

Each time is taken by the wall clock and by this process's CPU time (``time.process_time``):
the latter leaves out the time other processes hold the core, so it is the steadier one on a
loaded machine; both ratios are written.

Each scene is measured in quiet standing, in the second after a 15 N s hip push (where the
closed-form wrench distribution may not suffice and piqp runs), and walking: one scripted step
under a contact plan (:func:`toro_envs.stepping.single_step`: CoM shift with the load ramp, swing,
touchdown, shift back), each tick's ``wbc.step`` timed on its own (the script's own Python is not
the controller's cost), against bare blocks from the same states. ``--profile`` prints the
cProfile table of the controlled loop.

Usage::

    python benchmarks/bench_controller_speed.py [--out benchmarks/results/controller_speed.json]
                                                [--blocks 40] [--steps 200] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from toro_envs import constants as C  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.scene import SceneConfig, build_scene  # noqa: E402
from toro_envs.stepping import single_step  # noqa: E402
from toro_envs.wbc import WholeBodyControl  # noqa: E402

GOAL_RATIO = {"standing": 1.6, "pushed": None, "walking": 2.2}
SCENES = {"rect_table": SceneConfig(table="rect_table"), "floor": SceneConfig(table=None)}


def _standing(model: mujoco.MjModel) -> tuple[WholeBodyControl, object]:
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key(C.KEYFRAME).id)
    mujoco.mj_forward(model, d)
    wbc = WholeBodyControl(model, d)
    return wbc, wbc.hold_targets()


def _timed(fn, *args) -> tuple[float, float]:
    """(wall, CPU) seconds of one call. The CPU time of this process leaves out the time the OS
    gives to other processes, which the wall clock of a shared 2-core machine does not."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn(*args)
    return time.perf_counter() - w0, time.process_time() - c0


def _bare_steps(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> None:
    for _ in range(n):
        mujoco.mj_step(model, data)


def _computes(ctrl, state, targets, n: int) -> None:
    for _ in range(n):
        ctrl.compute(state, targets)


def _applies(wbc: WholeBodyControl, targets, n: int) -> None:
    for _ in range(n):
        wbc.apply(targets)


def measure(model: mujoco.MjModel, blocks: int, steps: int, push: bool) -> dict:
    """Interleaved blocks of bare and controlled steps; per-step times [us] and their ratio."""
    wbc, targets = _standing(model)
    d, ctrl = wbc.data, wbc.controller
    bare = mujoco.MjData(model)
    pelvis = model.body(C.BASE_BODY).id
    wbc.step(targets, 300)  # settle, and warm every cache
    rows = {k: [] for k in ("bare_wall", "bare_cpu", "step_wall", "step_cpu", "compute_wall", "compute_cpu",
                            "apply_wall", "apply_cpu")}
    methods = []
    for b in range(blocks):
        if push and b % 5 == 0:  # a 15 N s push every fifth block, so the blocks after it recover
            d.xfrc_applied[pelvis, 0] = 150.0
            wbc.step(targets, 100)
            d.xfrc_applied[pelvis, 0] = 0.0
        mujoco.mj_copyData(bare, model, d)
        for key, (wall, cpu), n in (("bare", _timed(_bare_steps, model, bare, steps), steps),
                                    ("step", _timed(wbc.step, targets, steps), steps),
                                    ("compute", _timed(_computes, ctrl, wbc.state(), targets, steps // 4), steps // 4),
                                    ("apply", _timed(_applies, wbc, targets, steps // 4), steps // 4)):
            rows[f"{key}_wall"].append(wall / n)
            rows[f"{key}_cpu"].append(cpu / n)
        methods.append(ctrl.last.solution.method)
    out = _summary(rows)
    out.update(blocks=blocks, steps=steps, qp_method_counts={m: methods.count(m) for m in sorted(set(methods))})
    return out


def _summary(rows: dict[str, list[float]]) -> dict:
    """Medians [us per step] and the ratio wbc.step / bare per block (median, IQR), both clocks."""
    r = {k: np.array(v) for k, v in rows.items()}
    out = {f"{k}_us": float(np.median(v) * 1e6) for k, v in r.items()}
    for clock in ("wall", "cpu"):
        ratios = r[f"step_{clock}"] / r[f"bare_{clock}"]
        out[f"ratio_{clock}_median"] = float(np.median(ratios))
        out[f"ratio_{clock}_iqr"] = [float(np.percentile(ratios, 25)), float(np.percentile(ratios, 75))]
    return out


def measure_walking(model: mujoco.MjModel, steps: int) -> dict:
    """One scripted step (toro_envs.stepping) in blocks of ``steps`` ticks: each tick's wbc.step
    timed alone, a bare block of mj_step from the block's first state; per-step times and ratio."""
    wbc, targets = _standing(model)
    wbc.step(targets, 300)
    d, ctrl = wbc.data, wbc.controller
    bare = mujoco.MjData(model)
    rows = {k: [] for k in ("bare_wall", "bare_cpu", "step_wall", "step_cpu")}
    methods: dict[str, int] = {}
    wall = cpu = 0.0
    n = 0
    for tick in single_step(wbc, targets):
        if n == 0:
            mujoco.mj_copyData(bare, model, d)
        w0, c0 = time.perf_counter(), time.process_time()
        wbc.step(tick.targets)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        m = ctrl.last.solution.method
        methods[m] = methods.get(m, 0) + 1
        n += 1
        if n == steps:
            bw, bc = _timed(_bare_steps, model, bare, steps)
            for key, value in (("bare_wall", bw), ("bare_cpu", bc), ("step_wall", wall), ("step_cpu", cpu)):
                rows[key].append(value / steps)
            wall = cpu = 0.0
            n = 0
    out = _summary(rows)
    out.update(blocks=len(rows["bare_wall"]), steps=steps, qp_method_counts=methods)
    return out


def qp_usage(model: mujoco.MjModel) -> dict:
    """Which wrench-distribution path each tick took: quiet standing and 1 s after a 15 N s push."""
    wbc, targets = _standing(model)
    pelvis = model.body(C.BASE_BODY).id
    out = {}
    for name, force in (("standing", 0.0), ("after_push", 150.0)):
        counts: dict[str, int] = {}
        for k in range(1100):
            wbc.data.xfrc_applied[pelvis, 0] = force if k < 100 else 0.0
            wbc.step(targets)
            m = wbc.controller.last.solution.method
            counts[m] = counts.get(m, 0) + 1
        out[name] = counts
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "controller_speed.json")
    parser.add_argument("--blocks", type=int, default=40)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--profile", action="store_true", help="print the cProfile table of the controlled loop")
    args = parser.parse_args()

    results: dict = {"goal_ratio": GOAL_RATIO, "scenes": {}, "provenance": provenance()}
    for name, cfg in SCENES.items():
        model = build_scene(cfg).model
        results["scenes"][name] = {
            "nv": int(model.nv),
            "standing": measure(model, args.blocks, args.steps, push=False),
            "pushed": measure(model, args.blocks, args.steps, push=True),
            "walking": measure_walking(model, args.steps),
            "qp_usage": qp_usage(model),
        }
    print("Controller speed: medians over interleaved blocks, per physics step; ratio = wbc.step / bare mj_step "
          "(goals: standing <= 1.6, walking <= 2.2), by wall clock and by this process's CPU time")
    print(f"{'scene':<11} {'case':<9} {'bare [us]':>10} {'wbc.step [us]':>14} {'compute [us]':>13} {'apply [us]':>11} "
          f"{'interleave [us]':>16} {'ratio wall':>11} {'ratio CPU':>10} {'CPU-ratio IQR':>14}")
    for name, r in results["scenes"].items():
        for case in ("standing", "pushed", "walking"):
            x = r[case]
            iqr = x["ratio_cpu_iqr"]
            compute = f"{x['compute_cpu_us']:>13.1f}" if "compute_cpu_us" in x else f"{'-':>13}"
            apply = f"{x['apply_cpu_us']:>11.1f}" if "apply_cpu_us" in x else f"{'-':>11}"
            interleave = (f"{x['step_cpu_us'] - x['bare_cpu_us'] - x['apply_cpu_us']:>16.1f}" if "apply_cpu_us" in x
                          else f"{'-':>16}")
            print(f"{name:<11} {case:<9} {x['bare_cpu_us']:>10.1f} {x['step_cpu_us']:>14.1f} "
                  f"{compute} {apply} {interleave} {x['ratio_wall_median']:>11.2f} {x['ratio_cpu_median']:>10.2f} "
                  f"{iqr[0]:>7.2f}-{iqr[1]:<6.2f}")
        print(f"{'':<11} walking wrench-distribution paths per tick: {r['walking']['qp_method_counts']}")
        print(f"{'':<11} wrench-distribution paths per tick: {r['qp_usage']}")
    print("(times: CPU time per step)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")

    if args.profile:
        model = build_scene(SCENES["rect_table"]).model
        wbc, targets = _standing(model)
        wbc.step(targets, 300)
        prof = cProfile.Profile()
        prof.runcall(wbc.step, targets, 3000)
        pstats.Stats(prof).sort_stats("tottime").print_stats(20)


if __name__ == "__main__":
    main()
