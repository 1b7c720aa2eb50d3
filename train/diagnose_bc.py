"""Which part of the cloned setpoint makes the robot fall: BC rollouts with one action group replaced
by the expert's own (issue 17).

    python -m train.diagnose_bc --staging runs/record/toro_grasp_expert-v0 [--demos 30] [--seeds 0 1 2]
        [--out benchmarks/results/bc_grasp/diagnosis.json]

Trains :func:`train.bc.train_bc` on the first ``--demos`` successful staged episodes of
:mod:`expert.record`, then rolls it out on the recorded seeds ``--seeds`` (episodes it was trained on:
a fall there is compounding error, not a lack of data) in the dataset's env (``FlatSetpoint``,
``terminate_on_success=True``), once as it is and once per group of :data:`GROUPS` with that group's
entries taken from the expert's recorded action of the same step (its last one after the recording
ends), once per group with all the other groups from the expert (the learner's group alone), and once
all from the expert (the recorded episode, open loop). A group whose replacement removes the falls, or
that alone makes the robot fall, is the one the learner gets wrong.

    python -m train.diagnose_bc --staging STAGE --seeds 0 1 2 --hand-rotation 0.05 0.1 0.2 0.4 \
        [--out benchmarks/results/bc_grasp/hand_rotation_tolerance.json]

instead replays the expert's recorded actions (no learner) with their hand orientation turned by each
angle [rad]: once by a constant offset about an axis drawn per seed ("bias"), once by a fresh axis every
step ("white"); what orientation error the controller tolerates before TORO falls or misses.
"""

from __future__ import annotations

import argparse
import json
import os
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np

import toro_envs  # noqa: F401

#: Groups of the flat ``wbc_setpoint`` action (:data:`train.bc.ACTION_LAYOUT`): the CoM frame (position
#: and orientation), gaze, grip, the hand (position, orientation, feed-forward twist), the chain posture.
GROUPS = {"com": slice(0, 7), "gaze": slice(7, 10), "grip": slice(10, 11), "hand": slice(11, 24),
          "posture": slice(24, 31)}
ENV_ID = "TORO/Grasp-v0"


def rollout(policy, expert_actions: np.ndarray, seed: int, replaced: tuple[str, ...]) -> dict:
    """One BC episode on ``seed`` with the ``replaced`` groups from the expert's actions."""
    from train.bc import ChunkedActor, _normalized_quats

    env = _grasp_env()
    dict_space, actor = env.unwrapped.action_space, ChunkedActor(policy, env.unwrapped.dt)
    obs, _ = env.reset(seed=seed)
    k = 0
    while True:
        a = actor(obs, k)
        ref = expert_actions[min(k, len(expert_actions) - 1)]
        for g in replaced:
            a[GROUPS[g]] = ref[GROUPS[g]]
        obs, _, terminated, truncated, info = env.step(_normalized_quats(a, dict_space))
        k += 1
        if terminated or truncated:
            break
    env.close()
    return {"seed": seed, "replaced": list(replaced), "steps": k, "success": bool(info["is_success"]),
            "ending": info.get("termination") or ("success" if info["is_success"] else "time_limit")}


def _grasp_env():
    from expert.record import FlatSetpoint

    return FlatSetpoint(gym.make(ENV_ID, obs_mode="state", action_mode="wbc_setpoint", terminate_on_success=True))


def _ending(info: dict, ended: bool) -> str:
    if info["is_success"]:
        return "success"
    return info.get("termination") or ("time_limit" if ended else "actions_ran_out")


def turned_hand_replay(expert_actions: np.ndarray, seed: int, angle: float, kind: str) -> dict:
    """The expert's recorded actions on ``seed`` with ``hand_quat`` turned by ``angle`` [rad]: about one
    axis drawn from the seed (``kind="bias"``) or about a fresh random axis each step (``"white"``)."""
    from scipy.spatial.transform import Rotation

    from train.bc import ACTION_LAYOUT, _rotations, _wxyz

    if kind not in ("bias", "white"):
        raise ValueError(f"kind must be 'bias' or 'white', got {kind!r}")
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    env = _grasp_env()
    env.reset(seed=seed)
    quat = ACTION_LAYOUT["hand_quat"]
    k, ended, info = 0, False, {}
    for a in expert_actions:
        a = np.array(a, dtype=np.float64, copy=True)
        v = axis if kind == "bias" else rng.normal(size=3)
        turn = Rotation.from_rotvec(angle * v / np.linalg.norm(v))
        a[quat] = _wxyz(turn * _rotations(a[None, quat]))[0]
        _, _, terminated, truncated, info = env.step(a)
        k += 1
        if terminated or truncated:
            ended = True
            break
    env.close()
    return {"seed": seed, "angle": angle, "kind": kind, "steps": k, "success": bool(info["is_success"]),
            "ending": _ending(info, ended)}


def hand_rotation_tolerance(by_seed: dict, seeds: list[int], angles: list[float], out: Path) -> None:
    """Runs :func:`turned_hand_replay` for every kind, angle and seed; prints a table, writes ``out``."""
    rows = [turned_hand_replay(by_seed[s]["actions"], s, a, kind) for kind in ("bias", "white")
            for a in angles for s in seeds]
    print("| offset | angle [rad] | successes | endings |\n|---|---|---|---|")
    for kind in ("bias", "white"):
        for a in angles:
            got = [r for r in rows if r["kind"] == kind and r["angle"] == a]
            print(f"| {kind} | {a} | {sum(r['success'] for r in got)}/{len(got)} | "
                  f"{dict(Counter(r['ending'] for r in got))} |")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"seeds": seeds, "angles": angles, "rows": rows}, indent=2))
    print(f"wrote {out}")


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from expert.record import load_staged
    from train.bc import BCConfig, continuous_quaternions, train_bc

    ap = argparse.ArgumentParser(description="BC rollouts with one action group from the expert.")
    ap.add_argument("--staging", type=Path, required=True, help="staging folder of expert.record")
    ap.add_argument("--demos", type=int, default=30)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="recorded seeds to roll out on")
    ap.add_argument("--epochs", type=int, default=BCConfig.epochs)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bc_grasp/diagnosis.json"))
    ap.add_argument("--relative-hand", action="store_true", help="learn hand_pos relative to the target in force")
    ap.add_argument("--drop", nargs="+", default=[], help="observation groups left out (train.bc.OBS_GROUPS)")
    ap.add_argument("--clock", action="store_true", help="give the net the time since the reset")
    ap.add_argument("--chunk", type=int, default=1, help="setpoints predicted per observation (open loop)")
    ap.add_argument("--hand-rotation", type=float, nargs="+", default=None, metavar="RAD",
                    help="replay the expert's actions with the hand orientation turned by these angles instead")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    episodes = [e for e in load_staged(args.staging) if e["success"][-1]][: args.demos]
    by_seed = {int(e["seed"]): e for e in episodes}
    missing = [s for s in args.seeds if s not in by_seed]
    if missing:
        raise SystemExit(f"seeds {missing} are not among the {len(episodes)} successful demos used")
    if args.hand_rotation is not None:
        hand_rotation_tolerance(by_seed, args.seeds, args.hand_rotation, args.out)
        return
    env = _grasp_env()
    dt = float(env.unwrapped.dt)
    env.close()
    policy, losses = train_bc(np.concatenate([e["state"][:-1] for e in episodes]),
                              np.concatenate([continuous_quaternions(e["actions"]) for e in episodes]),
                              BCConfig(epochs=args.epochs, relative_hand=args.relative_hand, drop=tuple(args.drop),
                                       clock=args.clock, chunk=args.chunk),
                              np.concatenate([np.arange(len(e["actions"])) * dt for e in episodes]))
    rows = []
    others = [tuple(h for h in GROUPS if h != g) for g in GROUPS]  # the learner's one group alone
    for replaced in [(), *[(g,) for g in GROUPS], *others, tuple(GROUPS)]:
        for seed in args.seeds:
            rows.append(rollout(policy, by_seed[seed]["actions"], seed, replaced))
            print(rows[-1], flush=True)
    summary = {}
    for r in rows:
        key = "+".join(r["replaced"]) or "none"
        s = summary.setdefault(key, {"episodes": 0, "successes": 0, "mean_steps": 0.0, "endings": Counter()})
        s["episodes"] += 1
        s["successes"] += r["success"]
        s["mean_steps"] += r["steps"] / len(args.seeds)
        s["endings"][r["ending"]] += 1
    print("| expert's group | successes | mean steps | endings |\n|---|---|---|---|")
    for key, s in summary.items():
        print(f"| {key} | {s['successes']}/{s['episodes']} | {s['mean_steps']:.0f} | {dict(s['endings'])} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"relative_hand": args.relative_hand, "drop": args.drop, "clock": args.clock,
                                     "demos": len(episodes),
                                     "steps": int(sum(len(e["actions"]) for e in episodes)),
                                    "final_loss": losses[-1], "seeds": args.seeds, "rows": rows,
                                    "summary": {k: {**v, "endings": dict(v["endings"])} for k, v in summary.items()}},
                                   indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
