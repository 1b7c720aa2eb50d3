"""Behaviour cloning from the expert's Minari demonstrations, in plain torch.

    python -m train.bc --dataset toro/grasp/expert-v0 --demos 25 50 100 [--epochs 60] [--eval-episodes 20]
        [--eval-seed 100000] [--out benchmarks/results/bc_grasp]

For each ``--demos`` n: an MLP is trained on the first n successful episodes of the dataset (state
observations -> the flattened ``wbc_setpoint`` action, :mod:`expert.record`), observations and actions
standardized with the training data's mean and std, mean-squared error, Adam; then rolled out on
``--eval-episodes`` held-out seeds (``--eval-seed`` on, far from the recorded seeds) in the
dataset's env (``TORO/Grasp-v0``, ``obs_mode="state"``, ``action_mode="wbc_setpoint"``, wrapped in
:class:`expert.record.FlatSetpoint`) with ``terminate_on_success=True``: the expert too stops at its
success, so neither is asked to hold the object beyond the task's 1 s. Success is
``info["is_success"]`` at the last step with the suite's 95 % Wilson interval
(:func:`expert.evaluate.wilson`). Writes ``<out>/demos<n>/policy.pt``, ``<out>/results.json`` and
``<out>/table.md`` (success against the number of demonstrations).
"""

from __future__ import annotations

import argparse
import json
import os
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import nn

import toro_envs  # noqa: F401

#: Floor of the standardization's std (constant observation entries, e.g. unused size slots).
STD_FLOOR = 1e-6
#: Seed of the first evaluation episode: far from the recorded seeds (0, 1, ...).
EVAL_SEED = 100_000
#: The flat ``wbc_setpoint`` action of :mod:`expert.record` (the Dict's keys in sorted order).
ACTION_LAYOUT = {"com": slice(0, 3), "com_quat": slice(3, 7), "gaze": slice(7, 10), "grip": slice(10, 11),
                 "hand_pos": slice(11, 14), "hand_quat": slice(14, 18), "hand_vel": slice(18, 24),
                 "posture": slice(24, 31)}
#: The quaternions (w, x, y, z) among them: q and -q are one rotation.
QUAT_KEYS = ("com_quat", "hand_quat")
#: Where the state observation holds the hand target in force, i.e. the previous step's ``hand_pos`` and
#: ``hand_quat`` (``ToroEnv._proprio``: the target's pose after the TCP's pose and velocity; checked in tests).
HAND_TARGET_OBS = slice(81, 84)
HAND_TARGET_QUAT_OBS = slice(84, 88)
#: The robot's velocities in the state observation (``ToroEnv._proprio``): the 25 body joints', the pelvis's
#: linear and angular, the CoM's and the TCP's (checked in tests). They tell the previous action (the hand
#: follows its target), so a net that reads them copies it: the hand's error grew ~10 mm per step from step 0.
VELOCITY_OBS = (slice(27, 52), slice(59, 65), slice(68, 71), slice(78, 81))
#: The arm's and hand's own state in the state observation: the joint angles (body 25, neck 2), the CoM, the
#: TCP's pose and the fingers' closure level. An absolute hand target regressed from them copies them back (the
#: hand follows its target): the learner's hand orientation drifted 19 degrees in 15 steps.
ARM_STATE_OBS = (slice(0, 27), slice(65, 68), slice(71, 78), slice(88, 89))
#: Groups of observation entries that can be left out of the net's input (``BCConfig.drop``).
OBS_GROUPS = {"velocities": VELOCITY_OBS, "hand_target": (HAND_TARGET_OBS, HAND_TARGET_QUAT_OBS),
              "arm_state": ARM_STATE_OBS}


@dataclass
class BCConfig:
    """Training settings."""

    hidden: tuple[int, ...] = (256, 256)
    epochs: int = 60
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-5
    seed: int = 0
    #: Learn ``hand_pos`` and ``hand_quat`` as the step from the hand target in force (observed; the
    #: rotation as the quaternion of R_action R_target^T) instead of absolute: the absolute orientation's
    #: regression errors made TORO fall within 53-78 steps with every other entry the expert's.
    relative_hand: bool = False
    #: Groups of :data:`OBS_GROUPS` left out of the net's input (they enter as their mean).
    drop: tuple[str, ...] = ()
    #: Give the net the time since the reset [s] as one more input (the expert streams a plan in time).
    clock: bool = False
    #: Action chunks: the net predicts the next ``chunk`` setpoints from one observation, executed open loop
    #: before the next prediction (1: one setpoint per observation).
    chunk: int = 1


def load_demos(dataset_id: str, demos: int | None = None, successful_only: bool = True) -> dict:
    """(obs, actions) pairs of the first ``demos`` (successful) episodes of a state dataset, with the
    episode count and seeds."""
    import minari

    from expert.record import episode_seeds

    data = minari.load_dataset(dataset_id)
    dt = env_dt(data.env_spec)
    obs, act, seeds, times = [], [], [], []
    for ep, seed in zip(data.iterate_episodes(), episode_seeds(data), strict=True):
        if successful_only and not bool(ep.infos["is_success"][-1]):
            continue
        if demos is not None and len(seeds) >= demos:
            break
        obs.append(ep.observations[:-1])
        act.append(continuous_quaternions(ep.actions))
        times.append(np.arange(len(ep.actions)) * dt)  # step k observed k dt after the reset
        seeds.append(seed)
    if demos is not None and len(seeds) < demos:
        raise ValueError(f"{dataset_id} has {len(seeds)} usable episodes, fewer than the {demos} asked for; "
                         "record more with python -m expert.record")
    if not seeds:
        raise ValueError(f"{dataset_id} has no usable episodes")
    return {"obs": np.concatenate(obs), "actions": np.concatenate(act), "times": np.concatenate(times), "seeds": seeds,
            "action_space": data.action_space, "env_spec": data.env_spec}


def env_dt(env_spec) -> float:
    """The env step [s] of a dataset's env."""
    env = gym.make(env_spec.id, **env_spec.kwargs)
    dt = float(env.unwrapped.dt)
    env.close()
    return dt


def continuous_quaternions(actions: np.ndarray) -> np.ndarray:
    """One episode's flat setpoints with each quaternion's sign chosen so that it turns continuously:
    the first with w >= 0, each next on the side of the one before. The recorded quaternions have
    w >= 0, so a hand turning through w = 0 flips sign within an episode (17 of the first 30 recorded
    episodes); a regression to both signs averages them to a wrong rotation."""
    out = np.array(actions, dtype=np.float64, copy=True)
    for key in QUAT_KEYS:
        q = out[:, ACTION_LAYOUT[key]]
        q[0] *= 1.0 if q[0, 0] >= 0 else -1.0
        for k in range(1, len(q)):
            if q[k] @ q[k - 1] < 0:
                q[k] = -q[k]
        out[:, ACTION_LAYOUT[key]] = q
    return out


def _rotations(quats_wxyz: np.ndarray):
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.roll(quats_wxyz, -1, axis=-1))  # scipy's are (x, y, z, w)


def _wxyz(rotations) -> np.ndarray:
    q = np.roll(rotations.as_quat(), 1, axis=-1)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def to_relative_hand(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Flat setpoints (N, 31) with ``hand_pos``/``hand_quat`` as the step from the observed hand target in
    force: the position difference and the quaternion of R_action R_target^T (w >= 0)."""
    out = np.array(actions, dtype=np.float64, copy=True)
    pos, quat = ACTION_LAYOUT["hand_pos"], ACTION_LAYOUT["hand_quat"]
    out[:, pos] -= obs[:, HAND_TARGET_OBS]
    out[:, quat] = _wxyz(_rotations(actions[:, quat]) * _rotations(obs[:, HAND_TARGET_QUAT_OBS]).inv())
    return out


def from_relative_hand(obs: np.ndarray, relative: np.ndarray) -> np.ndarray:
    """The inverse of :func:`to_relative_hand` (the step's quaternion normalized)."""
    out = np.array(relative, dtype=np.float64, copy=True)
    pos, quat = ACTION_LAYOUT["hand_pos"], ACTION_LAYOUT["hand_quat"]
    out[:, pos] += obs[:, HAND_TARGET_OBS]
    step = relative[:, quat] / np.linalg.norm(relative[:, quat], axis=1, keepdims=True)
    out[:, quat] = _wxyz(_rotations(step) * _rotations(obs[:, HAND_TARGET_QUAT_OBS]))
    return out


class BCPolicy(nn.Module):
    """MLP on standardized observations, its output the standardized action."""

    def __init__(self, obs_mean: np.ndarray, obs_std: np.ndarray, act_mean: np.ndarray, act_std: np.ndarray,
                 hidden: tuple[int, ...], relative_hand: bool = False, drop: tuple[str, ...] = (),
                 clock: bool = False, chunk: int = 1) -> None:
        super().__init__()
        if chunk < 1 or len(act_mean) % chunk:
            raise ValueError(f"chunk must be >= 1 and divide the action size {len(act_mean)}, got {chunk}")
        self.chunk = int(chunk)
        unknown = set(drop) - set(OBS_GROUPS)
        if unknown:
            raise ValueError(f"unknown observation groups {sorted(unknown)}; valid: {', '.join(OBS_GROUPS)}")
        self.relative_hand = bool(relative_hand)
        self.drop = tuple(drop)
        self.clock = bool(clock)
        for name, v in (("obs_mean", obs_mean), ("obs_std", obs_std), ("act_mean", act_mean), ("act_std", act_std)):
            self.register_buffer(name, torch.as_tensor(v, dtype=torch.float32))
        used = np.ones(len(obs_mean), dtype=bool)
        for group in self.drop:
            for cols in OBS_GROUPS[group]:
                used[cols] = False
        #: Observation entries the net reads; the others enter as 0 (their standardized mean).
        self.register_buffer("obs_used", torch.as_tensor(used))
        #: Action entries constant in the demonstrations: :meth:`act` gives their mean (set by train_bc).
        self.register_buffer("act_constant", torch.zeros(len(act_mean), dtype=torch.bool))
        sizes = [len(obs_mean), *hidden]
        layers: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            layers += [nn.Linear(a, b), nn.ReLU()]
        layers.append(nn.Linear(sizes[-1], len(act_mean)))
        self.net = nn.Sequential(*layers)
        self.hidden = tuple(hidden)

    def forward(self, obs_norm: torch.Tensor) -> torch.Tensor:
        return self.net(torch.where(self.obs_used, obs_norm, 0.0))

    def act(self, obs: np.ndarray, time: float | None = None) -> np.ndarray:
        """The action (flat setpoint, physical units) for one observation, ``time`` [s] since the reset
        (needed with ``clock``): the first of :meth:`act_chunk`."""
        return self.act_chunk(obs, time)[0]

    def act_chunk(self, obs: np.ndarray, time: float | None = None) -> np.ndarray:
        """The next ``chunk`` actions (chunk, action size) for one observation."""
        net_in = np.asarray(obs, dtype=float)
        if self.clock:
            if time is None:
                raise ValueError("this policy reads the time since the reset: call act(obs, time)")
            net_in = np.append(net_in, time)
        with torch.no_grad():
            x = (torch.as_tensor(net_in, dtype=torch.float32) - self.obs_mean) / self.obs_std
            a = torch.where(self.act_constant, self.act_mean, self(x) * self.act_std + self.act_mean)
            a = a.double().numpy().reshape(self.chunk, -1)
        if self.relative_hand:
            a = from_relative_hand(np.repeat(np.asarray(obs, dtype=float)[None], self.chunk, axis=0), a)
        return a


class ChunkedActor:
    """Runs a :class:`BCPolicy` in an episode: a new chunk every ``policy.chunk`` steps, its setpoints
    one per step in between. ``actor(obs, k)`` is the action of step ``k`` (0 after the reset)."""

    def __init__(self, policy: BCPolicy, dt: float) -> None:
        self.policy, self.dt = policy, float(dt)
        self._chunk: np.ndarray | None = None

    def __call__(self, obs: np.ndarray, k: int) -> np.ndarray:
        if k % self.policy.chunk == 0 or self._chunk is None:
            self._chunk = self.policy.act_chunk(obs, k * self.dt)
        return self._chunk[k % self.policy.chunk].copy()


def chunk_targets(actions: np.ndarray, times: np.ndarray, chunk: int) -> list[np.ndarray]:
    """For each sample, the actions 0 .. chunk - 1 steps later in its episode (the episode's last one
    after its end): ``chunk`` arrays like ``actions``. Episodes start where ``times`` is 0."""
    starts = np.flatnonzero(np.asarray(times) == 0.0)
    if len(starts) == 0 or starts[0] != 0:
        raise ValueError("times must start each episode at 0 (load_demos gives them)")
    ends = np.append(starts[1:], len(actions)) - 1
    last = np.repeat(ends, np.diff(np.append(starts, len(actions))))
    k = np.arange(len(actions))
    return [actions[np.minimum(k + j, last)] for j in range(chunk)]


def _standardizer(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    std = x.std(axis=0)
    # A column constant in the demonstrations (e.g. a box's third size slot when no box is among them)
    # is left unscaled: dividing by a tiny std would blow up any other value it takes at evaluation.
    return x.mean(axis=0), np.where(std < STD_FLOOR, 1.0, std)


def _constant_columns(x: np.ndarray) -> np.ndarray:
    """Columns that do not vary in the data (std below ``STD_FLOOR``)."""
    return x.std(axis=0) < STD_FLOOR


def train_bc(obs: np.ndarray, actions: np.ndarray, config: BCConfig,
             times: np.ndarray | None = None) -> tuple[BCPolicy, list[float]]:
    """Fits a :class:`BCPolicy` by mean-squared error; returns it and the mean loss per epoch. ``times``:
    each sample's time since its episode's reset [s], needed with ``config.clock``."""
    if len(obs) != len(actions) or len(obs) == 0:
        raise ValueError(f"obs and actions must be non-empty and of one length, got {len(obs)} and {len(actions)}")
    torch.manual_seed(config.seed)
    if config.chunk > 1 and times is None:
        raise ValueError("BCConfig(chunk > 1) needs times, one per observation (load_demos gives them)")
    parts = chunk_targets(actions, times, config.chunk) if config.chunk > 1 else [actions]
    if config.relative_hand:
        parts = [to_relative_hand(obs, a) for a in parts]
    actions = np.concatenate(parts, axis=1)
    if config.clock:
        if times is None or len(times) != len(obs):
            raise ValueError("BCConfig(clock=True) needs times, one per observation (load_demos gives them)")
        obs = np.column_stack([obs, times])
    policy = BCPolicy(*_standardizer(obs), *_standardizer(actions), config.hidden, config.relative_hand,
                      config.drop, config.clock, config.chunk)
    x = (torch.as_tensor(obs, dtype=torch.float32) - policy.obs_mean) / policy.obs_std
    y = (torch.as_tensor(actions, dtype=torch.float32) - policy.act_mean) / policy.act_std
    opt = torch.optim.Adam(policy.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    gen = torch.Generator().manual_seed(config.seed)
    losses = []
    for _ in range(config.epochs):
        order = torch.randperm(len(x), generator=gen)
        total = 0.0
        for start in range(0, len(x), config.batch_size):
            idx = order[start : start + config.batch_size]
            loss = nn.functional.mse_loss(policy(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(x))
    # An action entry the demonstrations hold constant (the CoM frame's orientation in Grasp-v0) is
    # that constant, not the net's leftover output on an unscaled column: 0.01-0.02 there tilted the
    # CoM frame's target and TORO fell within 21 steps (train.diagnose_bc).
    policy.act_constant.copy_(torch.as_tensor(_constant_columns(actions)))
    return policy.eval(), losses


def _normalized_quats(action: np.ndarray, space: spaces.Dict) -> np.ndarray:
    """The flat setpoint with its quaternions (``com_quat``, ``hand_quat``) of unit norm."""
    d = spaces.unflatten(space, action)
    for key in ("com_quat", "hand_quat"):
        d[key] = d[key] / np.linalg.norm(d[key])
    return spaces.flatten(space, d)


def make_eval_env(env_spec) -> gym.Env:
    """The dataset's env with the learner's action interface, ending at success."""
    from expert.record import FlatSetpoint

    kwargs = {**env_spec.kwargs, "terminate_on_success": True}
    return FlatSetpoint(gym.make(env_spec.id, **kwargs))


def evaluate_bc(policy: BCPolicy, env_spec, episodes: int, seed: int = EVAL_SEED) -> dict:
    """Rolls the policy out on seeds ``seed, seed + 1, ...``; success rate with its Wilson interval."""
    from expert.evaluate import wilson

    env = make_eval_env(env_spec)
    dict_space = env.unwrapped.action_space
    actor = ChunkedActor(policy, env.unwrapped.dt)
    successes, reasons, lengths = 0, Counter(), []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        n = 0
        while True:
            obs, _, terminated, truncated, info = env.step(_normalized_quats(actor(obs, n), dict_space))
            n += 1
            if terminated or truncated:
                reasons[info.get("termination") or ("success" if info["is_success"] else "time_limit")] += 1
                break
        successes += bool(info["is_success"])
        lengths.append(n)
    env.close()
    low, high = wilson(successes, episodes)
    return {"episodes": episodes, "seed": seed, "successes": successes, "success_rate": successes / episodes,
            "success_ci95": [low, high], "mean_length": float(np.mean(lengths)), "endings": dict(reasons)}


def save_policy(policy: BCPolicy, path: Path, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": policy.state_dict(), "hidden": policy.hidden, "relative_hand": policy.relative_hand,
                "drop": policy.drop, "clock": policy.clock, "chunk": policy.chunk, "meta": meta}, path)


def load_policy(path: Path) -> BCPolicy:
    blob = torch.load(path, map_location="cpu")
    sd = blob["state_dict"]
    policy = BCPolicy(sd["obs_mean"].numpy(), sd["obs_std"].numpy(), sd["act_mean"].numpy(), sd["act_std"].numpy(),
                      tuple(blob["hidden"]), bool(blob.get("relative_hand", False)), tuple(blob.get("drop", ())),
                      bool(blob.get("clock", False)), int(blob.get("chunk", 1)))
    sd.setdefault("obs_used", policy.obs_used)  # saved before drop existed: every entry read
    policy.load_state_dict(sd)
    return policy.eval()


def write_table(results: list[dict], out: Path) -> None:
    lines = ["| demonstrations | steps | success | 95 % CI | episodes | endings |", "|---|---|---|---|---|---|"]
    for r in results:
        ev, (lo, hi) = r["eval"], r["eval"]["success_ci95"]
        lines.append(f"| {r['demos']} | {r['steps']} | {100 * ev['success_rate']:.0f} % "
                     f"| {100 * lo:.0f}-{100 * hi:.0f} % | {ev['episodes']} | {ev['endings']} |")
    (out / "table.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser(description="Behaviour cloning from the expert's Minari dataset.")
    ap.add_argument("--dataset", default="toro/grasp/expert-v0")
    ap.add_argument("--demos", type=int, nargs="+", required=True, help="numbers of demonstrations to train on")
    ap.add_argument("--epochs", type=int, default=BCConfig.epochs)
    ap.add_argument("--seed", type=int, default=0, help="training seed")
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bc_grasp"))
    ap.add_argument("--relative-hand", action="store_true", help="learn hand_pos relative to the target in force")
    ap.add_argument("--drop", nargs="+", default=[], choices=list(OBS_GROUPS),
                    help="observation groups left out of the net's input")
    ap.add_argument("--clock", action="store_true", help="give the net the time since the reset")
    ap.add_argument("--chunk", type=int, default=1, help="setpoints predicted per observation (open loop)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    config = BCConfig(epochs=args.epochs, seed=args.seed, relative_hand=args.relative_hand, drop=tuple(args.drop),
                      clock=args.clock, chunk=args.chunk)
    results = []
    for n in args.demos:
        demos = load_demos(args.dataset, n)
        policy, losses = train_bc(demos["obs"], demos["actions"], config, demos["times"])
        meta = {"dataset": args.dataset, "demos": n, "seeds": demos["seeds"], "config": asdict(config)}
        save_policy(policy, args.out / f"demos{n}" / "policy.pt", meta)
        ev = evaluate_bc(policy, demos["env_spec"], args.eval_episodes, args.eval_seed)
        results.append({"demos": n, "steps": len(demos["obs"]), "final_loss": losses[-1], "eval": ev,
                        "config": asdict(config), "dataset": args.dataset})
        print(f"{n} demos ({len(demos['obs'])} steps, loss {losses[-1]:.4f}): success "
              f"{100 * ev['success_rate']:.0f} % (95 % CI {100 * ev['success_ci95'][0]:.0f}-"
              f"{100 * ev['success_ci95'][1]:.0f} %) over {ev['episodes']} held-out episodes", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2))
    write_table(results, args.out)


if __name__ == "__main__":
    main()
