"""Env steps per second and real-time factor of every env in every observation mode, beside
Gymnasium's Humanoid-v5 measured in the same run.

    python benchmarks/bench_envs.py [--steps 200] [--out benchmarks/results/envs.json]

Real-time factor (RTF) = simulated seconds per second of this process's CPU time; the ratio
column is RTF(env) / RTF(Humanoid-v5). CPU time leaves out the time other processes hold the
cores of a shared machine (the wall-clock figures are in the JSON too, as ``*_wall``). Random
actions; resets are excluded from the timing. The camera modes run the head camera at its default
rate (``camera_fps``, the Xtion's 30 Hz); the "frames/s sim" column is the delivered camera rate, the
number of fresh frames (``frame_age`` 0) per simulated second of the timed steps. ``pointcloud`` runs
twice, with each of the clouds of ``pointcloud_rendering`` (``exact``, ``fast``;
``toro_envs.sensors.CLOUD_RENDERINGS``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import toro_envs  # noqa: E402, F401
from toro_envs.provenance import provenance  # noqa: E402

#: The observation modes measured: (obs_mode, further env kwargs).
MODES = (("state", {}), ("pointcloud", {"pointcloud_rendering": "exact"}),
         ("pointcloud", {"pointcloud_rendering": "fast"}), ("rgbd", {}))


def measure(env_id: str, steps: int, seed: int = 0, **kwargs) -> dict:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    wall, cpu, done_steps, frames = 0.0, 0.0, 0, 0
    for a in actions:
        t0, c0 = time.perf_counter(), time.process_time()
        obs, _, terminated, truncated, _ = env.step(a)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        done_steps += 1
        frames += isinstance(obs, dict) and bool(obs["frame_age"][0] == 0)
        if terminated or truncated:
            env.reset()
    dt = env.unwrapped.dt
    camera_less = kwargs.get("obs_mode", "state") == "state"
    env.close()
    sps, sps_wall = done_steps / cpu, done_steps / wall
    return {"env": env_id, "obs_mode": kwargs.get("obs_mode", "-"),
            "pointcloud_rendering": kwargs.get("pointcloud_rendering"), "steps": done_steps, "steps_per_s": sps,
            "dt": dt, "rtf": sps * dt, "steps_per_s_wall": sps_wall, "rtf_wall": sps_wall * dt,
            "camera_frames_per_sim_s": None if camera_less else frames / (done_steps * dt)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/envs.json"))
    args = ap.parse_args()
    ref = measure("Humanoid-v5", args.steps * 10)
    rows = []
    for env_id in toro_envs.ENV_IDS:
        for mode, kwargs in MODES:
            rows.append(measure(env_id, args.steps, obs_mode=mode, **kwargs))
    ref_after = measure("Humanoid-v5", args.steps * 10)  # load may change during the run: bracket it
    ref_rtf = float(np.mean([ref["rtf"], ref_after["rtf"]]))
    ref_rtf_wall = float(np.mean([ref["rtf_wall"], ref_after["rtf_wall"]]))
    print("per second of CPU time of this process")
    print(f"{'env':28s} {'obs':17s} {'steps/s':>9s} {'RTF':>7s} {'RTF / Humanoid-v5':>18s} {'frames/s sim':>13s}")
    print(f"{'Humanoid-v5':28s} {'-':17s} {ref['steps_per_s']:9.0f} {ref_rtf:7.1f} {1.0:18.3f}")
    for r in rows:
        r["rtf_ratio"] = r["rtf"] / ref_rtf
        r["rtf_ratio_wall"] = r["rtf_wall"] / ref_rtf_wall
        hz = r["camera_frames_per_sim_s"]
        obs = r["obs_mode"] + (f" {r['pointcloud_rendering']}" if r["pointcloud_rendering"] else "")
        print(f"{r['env']:28s} {obs:17s} {r['steps_per_s']:9.1f} {r['rtf']:7.2f} {r['rtf_ratio']:18.3f} "
              f"{'-' if hz is None else f'{hz:.1f}':>13s}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"reference": {"env": "Humanoid-v5", "rtf": ref_rtf, "rtf_wall": ref_rtf_wall,
                                                  "runs": [ref, ref_after]}, "clock": "process CPU time",
                                    "rows": rows, "provenance": provenance()}, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
