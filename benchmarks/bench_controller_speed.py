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

The DCM walk (``dcm_walk``, the floor scene of :class:`toro_envs.envs.base.ToroEnv`): a 1 m
forward walk of the ``walk`` locomotion mode (:class:`toro_envs.locomotion.Walk`: footstep plan,
DCM and swing references, the DCM tracking law, the contact plan), each tick's
``Walk.before_substep`` (the walk's Python per tick), ``wbc.apply`` and ``mj_step`` timed alone
(``step`` is their sum: what the env's substep costs), against bare blocks from the same states; the
median ``wbc.apply`` per wrench-distribution path (closed form, QP, softened QP) beside.
``--only-infeasibility-ab N``: N pairs of that walk in this process, alternating the committed code
with the code before the infeasibility certificate (:data:`controllers.wrench_qp.INFEASIBLE_MARGIN`
set to infinity in the controller's compiled tick: every infeasible single-support tick asks piqp
for the hard QP first): per-tick step and softened-tick ``wbc.apply`` medians, and whether the two
walks end at the same pelvis position. ``--only-walk-tick-ab N``: the same for the walk's own tick,
its reference form in numpy and Python (``Walk.python_tick = True``: :meth:`Walk._tick_python`, the
code before it was compiled) against the compiled tick (:func:`toro_envs.locomotion._walk_tick`):
per-step bare, step, ``Walk.before_substep`` and ``wbc.apply`` medians and the ratio per walk.

Each scene is measured in quiet standing, in the second after a 15 N s hip push (where the
closed-form wrench distribution may not suffice and piqp runs), and walking: one scripted step
under a contact plan (:func:`toro_envs.stepping.single_step`: CoM shift with the load ramp, swing,
touchdown, shift back), each tick's ``wbc.step`` timed on its own (the script's own Python is not
the controller's cost), against bare blocks from the same states. ``--profile`` prints the
cProfile table of the controlled loop.

The scenes carry the robot's self-contact pairs (:data:`toro_envs.robot.SELF_CONTACT_PAIRS`); their
cost is measured on its own (``self_contacts``): quiet standing and the scripted step on the same
scene compiled with and without the pairs, bare ``mj_step`` and ``wbc.step`` of both in interleaved
blocks from the same states.

Usage::

    python benchmarks/bench_controller_speed.py [--out benchmarks/results/controller_speed.json]
                                                [--blocks 40] [--steps 200] [--profile]
                                                [--only-self-contacts] [--only-infeasibility-ab N]
                                                [--only-walk-tick-ab N]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time
from dataclasses import replace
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
        m = ctrl.last_method  # not ctrl.last: code that reads it in its tick would then find it assembled, for free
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


def measure_dcm_walk(steps: int, forward: float = 1.0, hard_first: bool = False, python_tick: bool = False) -> dict:
    """The ``walk`` mode's 1 m forward walk on the floor, tick by tick: ``Walk.before_substep``
    (``walk_us``), ``wbc.apply`` (``apply_us``) and ``mj_step``, their sum as ``step``, against a bare
    block of ``mj_step`` from each block's first state; per-step CPU and wall times and the ratio.
    hard_first: the code before the infeasibility certificate; python_tick: the walk's tick in numpy and
    Python (``Walk.python_tick``) instead of compiled (see the module docstring)."""
    from controllers import _kernels
    from toro_envs.command import Command
    from toro_envs.envs.base import ToroEnv
    from toro_envs.locomotion import Walk
    from toro_envs.spatial import matrix_to_se2, se2_to_matrix

    env = ToroEnv()
    env.locomotion = Walk()
    env.locomotion.python_tick = python_tick
    env.reset(seed=0)
    env.before_step(Command(env.targets, base_goal=matrix_to_se2(se2_to_matrix(*env.base_se2())
                                                                 @ se2_to_matrix(forward, 0.0, 0.0))))
    walk, wbc, model, d = env.locomotion, env.wbc, env.model, env.data
    if hard_first:  # the kernel's margin (packed gains, controllers._kernels): no tick is flagged infeasible
        wbc.controller._views.gains[_kernels.INFEASIBLE] = np.inf
    bare = mujoco.MjData(model)
    rows = {k: [] for k in ("bare_wall", "bare_cpu", "step_wall", "step_cpu", "walk_cpu", "apply_cpu")}
    methods: dict[str, int] = {}
    apply_by_method: dict[str, list[float]] = {}  # CPU time of each tick's wbc.apply, by wrench-distribution path
    acc = np.zeros(4)  # this block's step wall, step CPU, walk CPU, apply CPU
    n = 0
    while walk.walking:
        if n == 0:
            mujoco.mj_copyData(bare, model, d)
        w0, c0 = time.perf_counter(), time.process_time()
        walk.before_substep(env)
        c1 = time.process_time()
        wbc.apply(env.targets)
        c2 = time.process_time()
        mujoco.mj_step(model, d)
        acc += (time.perf_counter() - w0, time.process_time() - c0, c1 - c0, c2 - c1)
        m = wbc.controller.last_method  # not ctrl.last (as above)
        methods[m] = methods.get(m, 0) + 1
        apply_by_method.setdefault(m, []).append(c2 - c1)
        n += 1
        if n == steps:
            bw, bc = _timed(_bare_steps, model, bare, steps)
            for key, value in zip(("bare_wall", "bare_cpu", "step_wall", "step_cpu", "walk_cpu", "apply_cpu"),
                                  (bw, bc, *acc), strict=True):
                rows[key].append(value / steps)
            acc[:] = 0.0
            n = 0
    out = _summary(rows)
    out.update(blocks=len(rows["bare_wall"]), steps=steps, qp_method_counts=methods, status=walk.status,
               apply_cpu_us_by_method={m: float(np.median(v) * 1e6) for m, v in apply_by_method.items()},
               final_pelvis=d.qpos[:3].tolist())
    return out


def infeasibility_ab(pairs: int, steps: int) -> dict:
    """``pairs`` DCM walks of each code (hard QP first, then the committed certificate), alternating."""
    runs = {"hard_first": [], "certificate": []}
    for _ in range(pairs):
        for name in runs:
            runs[name].append(measure_dcm_walk(steps, hard_first=name == "hard_first"))
    out = {name: {"step_cpu_us": float(np.median([r["step_cpu_us"] for r in rs])),
                  "ratio_cpu_median": float(np.median([r["ratio_cpu_median"] for r in rs])),
                  "softened_apply_cpu_us": float(np.median([r["apply_cpu_us_by_method"].get("softened", np.nan)
                                                            for r in rs])),
                  "qp_method_counts": rs[0]["qp_method_counts"], "runs": rs} for name, rs in runs.items()}
    pelvis = np.array([r["final_pelvis"] for rs in runs.values() for r in rs])
    out["final_pelvis_spread_m"] = float(np.abs(pelvis - pelvis[0]).max())
    return out


def walk_tick_ab(pairs: int, steps: int) -> dict:
    """``pairs`` DCM walks of each walk tick (``Walk.python_tick``: numpy and Python; compiled), alternating."""
    runs = {"python_tick": [], "compiled_tick": []}
    for _ in range(pairs):
        for name in runs:
            runs[name].append(measure_dcm_walk(steps, python_tick=name == "python_tick"))
    keys = ("step_cpu_us", "bare_cpu_us", "walk_cpu_us", "apply_cpu_us", "ratio_cpu_median", "ratio_wall_median")
    out = {name: {**{k: float(np.median([r[k] for r in rs])) for k in keys},
                  "closed_form_apply_cpu_us": float(np.median([r["apply_cpu_us_by_method"]["closed_form"]
                                                               for r in rs])),
                  "qp_method_counts": rs[0]["qp_method_counts"], "runs": rs} for name, rs in runs.items()}
    pelvis = np.array([r["final_pelvis"] for rs in runs.values() for r in rs])
    out["final_pelvis_spread_m"] = float(np.abs(pelvis - pelvis[0]).max())
    return out


def self_contact_cost(config: SceneConfig, blocks: int, steps: int) -> dict:
    """Per-step CPU times [us] of the scene compiled with and without the self-contact pairs, in
    interleaved blocks from the same states: bare ``mj_step`` and ``wbc.step``, in quiet standing and
    along the scripted step (its states and targets recorded first on the scene with the pairs).

    Returns:
        ``{"standing": {...}, "walking": {...}}``, each with ``bare_with_cpu_us``, ``bare_without_cpu_us``,
        ``step_with_cpu_us``, ``step_without_cpu_us`` (medians) and the medians of the per-block ratios
        with / without (``bare_ratio``, ``step_ratio``).
    """
    models = {"with": build_scene(config).model, "without": build_scene(config, self_contacts=False).model}
    if models["with"].npair == models["without"].npair:
        raise RuntimeError("the scene has no self-contact pairs to measure")
    source, hold = _standing(models["with"])
    source.step(hold, 300)
    standing = []
    for _ in range(blocks):  # block start states of quiet standing, each with its targets
        standing.append((_snapshot(source.data), [hold] * steps))
        source.step(hold, steps)
    source, hold = _standing(models["with"])
    source.step(hold, 300)
    walking, block = [], []
    for tick in single_step(source, hold):
        if not block:
            start = _snapshot(source.data)
        block.append(_frozen(tick.targets))
        source.step(tick.targets)
        if len(block) == steps:
            walking.append((start, block))
            block = []
    out = {}
    for case, starts in (("standing", standing), ("walking", walking)):
        wbcs = {v: WholeBodyControl(m, mujoco.MjData(m)) for v, m in models.items()}
        bares = {v: mujoco.MjData(m) for v, m in models.items()}
        rows = {f"{k}_{v}": [] for k in ("bare", "step") for v in models}
        for state, targets in starts:
            for v, model in models.items():
                _restore(bares[v], model, state)
                rows[f"bare_{v}"].append(_timed(_bare_steps, model, bares[v], len(targets))[1] / len(targets))
                _restore(wbcs[v].data, model, state)
                rows[f"step_{v}"].append(_timed(_step_along, wbcs[v], targets)[1] / len(targets))
        r = {k: np.array(v) for k, v in rows.items()}
        out[case] = {**{f"{k}_cpu_us": float(np.median(v) * 1e6) for k, v in r.items()},
                     "bare_ratio": float(np.median(r["bare_with"] / r["bare_without"])),
                     "step_ratio": float(np.median(r["step_with"] / r["step_without"])), "blocks": len(starts)}
    return out


def _frozen(targets):
    """A copy of one tick's targets that later ticks cannot change: :func:`single_step` rewrites its CoM,
    velocity, acceleration and swing pose arrays in place, so that recorded targets would all hold the
    last tick's values (the replayed step then had every swing target at the landing pose and every
    CoM target at the end of the step)."""
    feet = None if targets.feet is None else tuple(
        replace(f, pose=None if f.pose is None else f.pose.copy(), twist=None if f.twist is None else f.twist.copy())
        for f in targets.feet)
    return replace(targets, com=targets.com.copy(), com_vel=targets.com_vel.copy(), com_acc=targets.com_acc.copy(),
                   feet=feet)


_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
"""What a snapshot keeps: the whole integration state (the same for both compilations: the pairs add none)."""


def _snapshot(data: mujoco.MjData) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(data.model, _STATE))
    mujoco.mj_getState(data.model, data, state, _STATE)
    return state


def _restore(data: mujoco.MjData, model: mujoco.MjModel, state: np.ndarray) -> None:
    mujoco.mj_setState(model, data, state, _STATE)
    mujoco.mj_forward(model, data)


def _step_along(wbc: WholeBodyControl, targets: list) -> None:
    for t in targets:
        wbc.step(t)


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


def _print_self_contacts(cost: dict) -> None:
    print("Self-contact pairs: CPU time per step with / without them, medians of interleaved blocks")
    print(f"{'scene':<11} {'case':<9} {'bare with':>10} {'without':>8} {'ratio':>6} {'wbc.step with':>14} "
          f"{'without':>8} {'ratio':>6}")
    for name, r in cost.items():
        for case, x in r.items():
            print(f"{name:<11} {case:<9} {x['bare_with_cpu_us']:>10.1f} {x['bare_without_cpu_us']:>8.1f} "
                  f"{x['bare_ratio']:>6.3f} {x['step_with_cpu_us']:>14.1f} {x['step_without_cpu_us']:>8.1f} "
                  f"{x['step_ratio']:>6.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "controller_speed.json")
    parser.add_argument("--blocks", type=int, default=40)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--profile", action="store_true", help="print the cProfile table of the controlled loop")
    parser.add_argument("--only-self-contacts", action="store_true",
                        help="measure only the cost of the self-contact pairs (into --out)")
    parser.add_argument("--only-infeasibility-ab", type=int, default=0, metavar="N",
                        help="only N pairs of the DCM walk before / after the infeasibility certificate (into --out)")
    parser.add_argument("--only-walk-tick-ab", type=int, default=0, metavar="N",
                        help="only N pairs of the DCM walk, the walk tick in Python / compiled (into --out)")
    args = parser.parse_args()
    if args.only_walk_tick_ab:
        ab = walk_tick_ab(args.only_walk_tick_ab, args.steps)
        print("DCM walk, the walk's tick in Python / compiled: medians over walks (CPU time per physics step)")
        for name in ("python_tick", "compiled_tick"):
            x = ab[name]
            print(f"{name:<14} bare {x['bare_cpu_us']:5.1f} us  step {x['step_cpu_us']:6.1f} us  Walk.before_substep "
                  f"{x['walk_cpu_us']:5.1f} us  wbc.apply {x['apply_cpu_us']:5.1f} us (closed form "
                  f"{x['closed_form_apply_cpu_us']:5.1f} us)  ratio {x['ratio_cpu_median']:.2f}  per walk "
                  + " / ".join(f"{r['ratio_cpu_median']:.2f}" for r in x["runs"]))
        print(f"final pelvis positions agree within {ab['final_pelvis_spread_m']:.2e} m")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"walk_tick_ab": ab, "provenance": provenance()}, indent=2))
        print(f"wrote {args.out}")
        return
    if args.only_infeasibility_ab:
        ab = infeasibility_ab(args.only_infeasibility_ab, args.steps)
        print("DCM walk, the infeasibility certificate: medians over walks (CPU time)")
        for name in ("hard_first", "certificate"):
            x = ab[name]
            print(f"{name:<12} step {x['step_cpu_us']:6.1f} us  ratio {x['ratio_cpu_median']:.2f}  softened-tick apply "
                  f"{x['softened_apply_cpu_us']:6.1f} us  paths {x['qp_method_counts']}")
        print(f"final pelvis positions agree within {ab['final_pelvis_spread_m']:.2e} m")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"infeasibility_ab": ab, "provenance": provenance()}, indent=2))
        print(f"wrote {args.out}")
        return
    if args.only_self_contacts:
        results = {"self_contacts": {name: self_contact_cost(cfg, args.blocks, args.steps)
                                     for name, cfg in SCENES.items()}, "provenance": provenance()}
        _print_self_contacts(results["self_contacts"])
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))
        print(f"wrote {args.out}")
        return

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
    results["dcm_walk"] = measure_dcm_walk(args.steps)
    results["self_contacts"] = {name: self_contact_cost(cfg, args.blocks, args.steps) for name, cfg in SCENES.items()}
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
    x = results["dcm_walk"]
    print(f"{'floor':<11} {'DCM walk':<9} {x['bare_cpu_us']:>10.1f} {x['step_cpu_us']:>14.1f} "
          f"{'walk ' + format(x['walk_cpu_us'], '.1f'):>13} {x['apply_cpu_us']:>11.1f} {'-':>16} "
          f"{x['ratio_wall_median']:>11.2f} {x['ratio_cpu_median']:>10.2f} "
          f"{x['ratio_cpu_iqr'][0]:>7.2f}-{x['ratio_cpu_iqr'][1]:<6.2f}")
    print(f"{'':<11} DCM walk ({x['status']}): Walk.before_substep in the compute column; wrench-distribution "
          f"paths per tick: {x['qp_method_counts']}; median apply [us] by path: "
          + ", ".join(f"{m} {t:.1f}" for m, t in x["apply_cpu_us_by_method"].items()))
    print("(times: CPU time per step)")
    _print_self_contacts(results["self_contacts"])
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
