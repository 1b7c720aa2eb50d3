"""Records grasp outcomes (:mod:`expert.outcomes`) for a block of scenes of the cluttered task.

    python -m expert.record_outcomes --seed 0 --scenes 40 --candidates 6 \\
        --out benchmarks/results/grasp_outcomes/train.npz

One process, scene after scene; the dataset is rewritten after every scene (an interrupted run
keeps what finished, and a re-run into the same file skips the seeds it holds). ``made_by`` in the
file has the command, the settings, and the provenance (git commit, packages, machine) of every
run that added scenes. MuJoCo reads ``MUJOCO_GL`` when first imported: :func:`main` sets it
(default ``egl``) before it imports the simulator.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from toro_envs.provenance import provenance

#: The task whose grasp decisions are recorded.
ENV_ID = "TORO/GraspClutter-v0"


def record(seeds: list[int], candidates: int, out: Path) -> list:
    """Records the scenes of ``seeds`` not yet in ``out``; every record of the file."""
    import gymnasium as gym

    from expert.outcomes import DecisionExpert, load_records, record_scene, save_records

    records, made_by = load_records(out) if out.exists() else ([], {})
    settings = {"env": ENV_ID, "candidates": candidates, "expert": "ExpertConfig() (paper weights)"}
    if made_by and made_by.get("settings") != settings:
        raise ValueError(f"{out} holds records made with {made_by.get('settings')}, not {settings}: use another --out")
    done = {r.seed for r in records}
    runs = [*made_by.get("runs", []), {"command": " ".join(["python -m expert.record_outcomes", *sys.argv[1:]]),
                                       "provenance": provenance()}]
    env = gym.make(ENV_ID, obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None)
    expert = DecisionExpert(env)
    out.parent.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        if seed in done:
            continue
        rec = record_scene(expert, seed, candidates)
        records.append(rec)
        save_records(out, records, {"settings": settings, "runs": runs})
        executed = rec.success >= 0
        print(f"seed {seed}: {rec.status}, {len(rec.grasp_index)} valid grasps, {int((rec.executable >= 0).sum())} "
              f"planned, {int(executed.sum())} executed, {int(rec.success[executed].sum())} succeeded, "
              f"{rec.wall_s:.0f} s", flush=True)
    env.close()
    return records


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser(description="Record every candidate grasp's outcome from the expert's decision.")
    ap.add_argument("--seed", type=int, default=0, help="first scene seed")
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--candidates", type=int, default=6, help="executable grasps executed per scene")
    ap.add_argument("--out", type=Path, required=True, help="the dataset (.npz)")
    args = ap.parse_args(argv)
    if args.scenes < 1 or args.candidates < 1:
        ap.error("--scenes and --candidates must be >= 1")
    records = record(list(range(args.seed, args.seed + args.scenes)), args.candidates, args.out)
    decided = [r for r in records if r.status == "decided"]
    print(f"{len(records)} scenes ({len(decided)} with a decision) in {args.out}; "
          f"{sum(r.wall_s for r in records) / max(len(records), 1):.0f} s per scene")


if __name__ == "__main__":
    main()
