"""Learning improves on random actions (issue 17): a short behaviour-cloning run on TORO/Reach-v2.

Not timed; it runs in well under a minute on two cores. The teacher is the scripted ``target`` policy of
``train.diagnose_reach`` (the hand target moved straight to the goal), which holds v2's tolerance; the
learner is ``train.bc``'s MLP in plain torch, fitted on a few of its episodes and rolled out on other seeds.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

import toro_envs  # noqa: F401
from train.bc import BCConfig, train_bc
from train.diagnose_reach import target_action

ENV_ID = "TORO/Reach-v2"
#: Seeds of the teacher's episodes and of the held-out evaluation episodes (disjoint).
DEMO_SEEDS = tuple(range(100, 108))
EVAL_SEEDS = (900, 901, 902)
#: The cloned policy's mean return must beat the best of the untrained baselines (random actions, the
#: zero action, the teacher's mean action) by this much per 100-step episode [1]: on v2 the zero action
#: earns about 100 (the bounded distance and alive terms), random actions less, the teacher about 190.
RETURN_MARGIN = 40.0


def _rollout(env: gym.Env, act, seed: int) -> tuple[float, bool, list[np.ndarray], list[np.ndarray]]:
    """One episode of ``act(obs) -> action``: its return, success at the last step, observations and actions."""
    obs, _ = env.reset(seed=seed)
    ret, observations, actions = 0.0, [], []
    while True:
        action = np.asarray(act(obs), dtype=np.float32)
        observations.append(obs)
        actions.append(action)
        obs, reward, terminated, truncated, info = env.step(action)
        ret += float(reward)
        if terminated or truncated:
            return ret, bool(info["is_success"]), observations, actions


def test_behaviour_cloning_beats_random_actions_on_the_same_seeds() -> None:
    torch.set_num_threads(1)
    env = gym.make(ENV_ID)
    obs, act = [], []
    for seed in DEMO_SEEDS:
        _, success, o, a = _rollout(env, lambda _obs: target_action(env), seed)
        assert success, f"the teacher failed on seed {seed}"
        obs += o
        act += a
    obs, act = np.array(obs), np.array(act)
    policy, losses = train_bc(obs, act, BCConfig(hidden=(256, 256), epochs=200, seed=0))
    assert losses[-1] < 0.5 * losses[0], f"the loss did not fall: {losses[0]:.3f} -> {losses[-1]:.3f}"
    rng = np.random.default_rng(0)
    mean_action = act.mean(axis=0)
    baselines = {"random": lambda _obs: rng.uniform(-1, 1, 7), "zero": lambda _obs: np.zeros(7),
                 "mean_action": lambda _obs: mean_action}
    runs = {name: [_rollout(env, f, s)[:2] for s in EVAL_SEEDS] for name, f in baselines.items()}
    runs["cloned"] = [_rollout(env, lambda o: np.clip(policy.act(o), -1.0, 1.0), s)[:2] for s in EVAL_SEEDS]
    env.close()
    returns = {name: float(np.mean([r[0] for r in rows])) for name, rows in runs.items()}
    successes = {name: sum(r[1] for r in rows) for name, rows in runs.items()}
    best = max(baselines, key=returns.get)
    assert returns["cloned"] > returns[best] + RETURN_MARGIN, f"returns {returns}, successes {successes}"
    assert successes["cloned"] > max(successes[name] for name in baselines), f"successes {successes}"
