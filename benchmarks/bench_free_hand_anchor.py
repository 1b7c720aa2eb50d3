"""The free hand's standing target (issue 14): how it changes the right hand's reach standing.

With the free hand's Cartesian task (``toro_envs.locomotion.Walk(free_hand=True)``) the left TCP has a
target standing too. Compared here, on the bare floor (``ToroEnv``, reset seed ``--seed``), for right-hand
reaches of ``REACH`` m from the TCP's start (in the pelvis frame: forward, inward, outward, up, forward-up):

- ``one_hand``: no task for the free hand (``Walk()``, the default);
- ``torso``: the standing anchor on the torso (the code: ``toro_envs.wbc.FREE_HAND_ANCHOR_BODY``);
- ``pelvis``: the same anchor on the pelvis (the free hand then holds the waist too);
- ``follow``: the target re-anchored on the hand every env step (session 9's standing target).

Each reach moves the ``hand_delta`` target to the goal at ``hand_step`` per env step and holds it, for
``REACH_TIME`` s in all; measured at the end: the right TCP's distance from its goal, and the largest
distance of the left TCP from its start place in the pelvis frame during the reach. Prints a table, writes JSON.

Usage::

    python benchmarks/bench_free_hand_anchor.py [--seed 0] [--out benchmarks/results/free_hand_anchor.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from toro_envs import wbc  # noqa: E402
from toro_envs.envs.base import ToroEnv  # noqa: E402
from toro_envs.locomotion import Walk  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.spatial import pose_matrix  # noqa: E402

#: Length of each reach [m] and the simulated time it gets, the target's move included [s].
REACH, REACH_TIME = 0.2, 3.0
#: Reach directions in the pelvis frame (unit vectors scaled by REACH).
DIRECTIONS = {"forward": (1.0, 0.0, 0.0), "inward": (0.0, 1.0, 0.0), "outward": (0.0, -1.0, 0.0),
              "up": (0.0, 0.0, 1.0), "forward_up": (np.sqrt(0.5), 0.0, np.sqrt(0.5))}
MODES = ("one_hand", "torso", "pelvis", "follow")


def reach(mode: str, direction: tuple[float, float, float], seed: int) -> dict:
    """One reach of the right hand standing with the free hand's target of ``mode``; its errors [m]."""
    anchor_body = wbc.FREE_HAND_ANCHOR_BODY
    if mode == "pelvis":
        wbc.FREE_HAND_ANCHOR_BODY = "pelvis"  # read when the env builds its controller at reset
    env = ToroEnv()
    env.locomotion = Walk(free_hand=mode != "one_hand")
    env.reset(seed=seed)
    wbc.FREE_HAND_ANCHOR_BODY = anchor_body
    m, d = env.model, env.data
    left = m.site(wbc.free_hand_tip()).id
    if mode == "follow":
        env._free_hand_targets = lambda: (pose_matrix(d.site_xmat[left], d.site_xpos[left]),)
    pelvis, tcp = m.body("pelvis").id, env._tcp_site

    def left_in_pelvis() -> np.ndarray:
        return (d.site_xpos[left] - d.xpos[pelvis]) @ d.xmat[pelvis].reshape(3, 3)

    goal = d.site_xpos[tcp] + d.xmat[pelvis].reshape(3, 3) @ (REACH * np.asarray(direction))
    left0, drift = left_in_pelvis(), 0.0
    action = np.zeros(7, dtype=np.float32)
    for _ in range(int(round(REACH_TIME / env.dt))):
        action[:3] = np.clip((goal - env.targets.hands[0][:3, 3]) / env.hand_step, -1.0, 1.0)
        _, _, terminated, _, _ = env.step(action)
        if terminated:
            raise RuntimeError(f"the robot fell in the {mode} reach {direction}")
        drift = max(drift, float(np.linalg.norm(left_in_pelvis() - left0)))
    out = {"reach_error_m": float(np.linalg.norm(d.site_xpos[tcp] - goal)), "left_drift_m": drift}
    env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "free_hand_anchor.json")
    args = ap.parse_args()
    rows = {mode: {name: reach(mode, v, args.seed) for name, v in DIRECTIONS.items()} for mode in MODES}
    print("right TCP's distance from its goal after a 20 cm reach [mm] (the left TCP's largest move in the "
          "pelvis frame [cm])\n")
    print("| free hand's target | " + " | ".join(DIRECTIONS) + " |")
    print("|---|" + "---|" * len(DIRECTIONS))
    for mode, r in rows.items():
        print(f"| {mode} | " + " | ".join(f"{1000 * x['reach_error_m']:.1f} ({100 * x['left_drift_m']:.1f})"
                                          for x in r.values()) + " |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"reach_m": REACH, "reach_time_s": REACH_TIME, "seed": args.seed, "rows": rows,
                                    "provenance": provenance()}, indent=1))
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
