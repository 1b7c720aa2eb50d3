"""What a Reach policy can get through the ``hand_delta`` action space: scripted policies measured.

    python -m train.diagnose_reach --env TORO/Reach-v0 --policy straight --episodes 10 [--seed 5000]
        [--env-kwargs '{"target_leash": 0.05}'] [--out runs/diagnose_reach]

Policies (all at full action where the error is large):

- ``zero``: the zero action (the hand target held);
- ``random``: uniform actions in [-1, 1]^7;
- ``straight``: the hand target moved straight toward the goal and turned toward its orientation,
  ``a = clip((p* - p) / hand_step)``, ``clip(rotvec(R* R^T) / hand_rot_step)``;
- ``position``: as ``straight`` without turning (the orientation left as it starts);
- ``up_first``: as ``straight`` but straight up while the TCP is below the table top +
  ``UP_FIRST_CLEARANCE`` and more than ``UP_FIRST_RADIUS`` from the goal horizontally;
- ``target``: the controller's hand target (not the TCP) moved straight to the goal pose and held
  there, ``a = clip((p* - p_target) / hand_step)``, ``clip(rotvec(R* R_target^T) / hand_rot_step)``:
  the compliant hand settles on its target instead of being driven past it.

Prints one row per episode and a summary (success at the last step, success at any step, return and
its reward terms, falls, the start's distance and angle, the largest TCP motion in one step) and
writes ``<out>/<env>_<policy>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
from collections import Counter
from pathlib import Path

import numpy as np

from toro_envs.spatial import mat_to_rotvec

#: ``up_first`` goes straight up while the TCP is below the table top plus this [m] ...
UP_FIRST_CLEARANCE = 0.08
#: ... and farther than this from the goal horizontally [m].
UP_FIRST_RADIUS = 0.05
POLICIES = ("zero", "random", "straight", "position", "up_first", "target")


def target_action(env) -> np.ndarray:
    """The ``target`` policy's action: the hand target moved toward the goal pose, hand open."""
    u = env.unwrapped
    target = u.targets.hands[0]
    a = np.full(7, -1.0)
    a[:3] = np.clip((u.goal[:3, 3] - target[:3, 3]) / u.hand_step, -1.0, 1.0)
    a[3:6] = np.clip(mat_to_rotvec(u.goal[:3, :3] @ target[:3, :3].T) / u.hand_rot_step, -1.0, 1.0)
    return a.astype(np.float32)


def scripted_action(env, policy: str, rng: np.random.Generator) -> np.ndarray:
    """The action of ``policy`` (see the module docs) in the env's current state."""
    u = env.unwrapped
    if policy == "zero":
        return np.zeros(7, dtype=np.float32)
    if policy == "random":
        return rng.uniform(-1.0, 1.0, 7).astype(np.float32)
    if policy == "target":
        return target_action(env)
    tcp = u.data.site_xpos[u._tcp_site]
    a = np.zeros(7)
    a[:3] = np.clip((u.goal[:3, 3] - tcp) / u.hand_step, -1.0, 1.0)
    rot_error = u.goal[:3, :3] @ u.data.site_xmat[u._tcp_site].reshape(3, 3).T
    a[3:6] = np.clip(mat_to_rotvec(rot_error) / u.hand_rot_step, -1, 1)
    if policy == "position":
        a[3:6] = 0.0
    a[6] = -1.0  # hand open
    below = tcp[2] < u.episode.scene.table_height + UP_FIRST_CLEARANCE
    if policy == "up_first" and below and np.linalg.norm((u.goal[:3, 3] - tcp)[:2]) > UP_FIRST_RADIUS:
        a[:3] = (0.0, 0.0, 1.0)
    return a.astype(np.float32)


def run_episode(env, policy: str, seed: int, rng: np.random.Generator) -> dict:
    """One seeded episode of ``policy``: its summary row."""
    env.reset(seed=seed)
    u = env.unwrapped
    d0, a0 = u._errors()
    ret, terms, ever, moves = 0.0, Counter(), False, []
    prev = u.data.site_xpos[u._tcp_site].copy()
    while True:
        _, reward, terminated, truncated, info = env.step(scripted_action(env, policy, rng))
        ret += float(reward)
        terms.update(info["reward_terms"])
        ever |= info["is_success"]
        moves.append(float(np.linalg.norm(u.data.site_xpos[u._tcp_site] - prev)))
        prev = u.data.site_xpos[u._tcp_site].copy()
        if terminated or truncated:
            break
    return {"seed": seed, "success": bool(info["is_success"]), "success_any_step": bool(ever), "return": ret,
            "reward_terms": dict(terms), "length": u.episode.steps, "fall": info["termination"],
            "start_distance": d0, "start_angle": a0, "end_distance": info["distance"], "end_angle": info["angle"],
            "max_tcp_step": max(moves)}


def summarize(rows: list[dict]) -> dict:
    """Means over the episodes, and the falls by reason."""
    mean = {k: float(np.mean([r[k] for r in rows])) for k in
            ("success", "success_any_step", "return", "length", "start_distance", "start_angle", "end_distance",
             "end_angle")}
    terms = {k: float(np.mean([r["reward_terms"][k] for r in rows])) for k in rows[0]["reward_terms"]}
    falls = Counter(r["fall"] for r in rows if r["fall"] is not None)
    return {**mean, "reward_terms": terms, "falls": dict(falls), "max_tcp_step": max(r["max_tcp_step"] for r in rows)}


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is first imported (in gym.make)
    import gymnasium as gym

    import toro_envs  # noqa: F401  (registers the ids)

    ap = argparse.ArgumentParser(description="Scripted Reach policies through the hand_delta action space.")
    ap.add_argument("--env", default="TORO/Reach-v0", choices=[i for i in toro_envs.ENV_IDS if "Reach" in i])
    ap.add_argument("--policy", default="straight", choices=POLICIES)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=5000, help="first episode seed")
    ap.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON dict of env kwargs")
    ap.add_argument("--out", type=Path, default=Path("runs/diagnose_reach"))
    args = ap.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    env = gym.make(args.env, **args.env_kwargs)
    rng = np.random.default_rng(args.seed)
    rows = []
    for k in range(args.episodes):
        rows.append(run_episode(env, args.policy, args.seed + k, rng))
        r = rows[-1]
        print(f"seed {r['seed']}: success {r['success']:d} (any step {r['success_any_step']:d}), return "
              f"{r['return']:.1f}, end {100 * r['end_distance']:.1f} cm / {r['end_angle']:.2f} rad, fall {r['fall']}")
    env.close()
    summary = {"env": args.env, "policy": args.policy, "env_kwargs": args.env_kwargs, "episodes": args.episodes,
               "seed": args.seed, **summarize(rows), "rows": rows}
    s = summary
    print(f"{args.env} {args.policy} {args.env_kwargs}: success {100 * s['success']:.0f} % (any step "
          f"{100 * s['success_any_step']:.0f} %), return {s['return']:.1f} {s['reward_terms']}, falls {s['falls']}, "
          f"start {100 * s['start_distance']:.1f} cm / {s['start_angle']:.2f} rad, largest TCP step "
          f"{100 * s['max_tcp_step']:.1f} cm")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"{args.env.replace('/', '_')}_{args.policy}.json"
    path.write_text(json.dumps(summary, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
