"""Expert demonstrations as Minari datasets (Farama's format for offline RL and imitation).

    python -m expert.record --env TORO/Grasp-v0 --episodes N --dataset toro/grasp/expert-v0 \\
        [--seed 0] [--workers 1] [--points 512] [--staging runs/record/toro_grasp_expert-v0]

The scripted expert (:class:`expert.policy.GraspExpert`) runs on an env made with
``action_mode="wbc_setpoint", obs_mode="pointcloud"``; :class:`Recorder`, a wrapper below the expert,
keeps every ``env.step`` the expert makes, with the learner's observations of the same step:

* **state** (dataset ``--dataset``): the ``obs_mode="state"`` observation of the same env, i.e. the
  point-cloud observation's ``state`` part (proprioception + goal) followed by the task's privileged
  state (the object's pose and size, which the recorder, not the expert, reads from the env);
* **point cloud** (the same id with ``-pointcloud`` before the version, :func:`pointcloud_id`):
  ``state`` (proprioception + goal, float32), ``points`` (``--points`` x 3, float16, a seeded
  subsample of the observation's valid points, zero-padded) and ``mask`` (int8). The expert's env
  takes frames only at reset and after a relocation (``camera_fps=None``, as in
  :mod:`expert.evaluate`, so that the expert sees the same sensor noise and acts the same).

**Actions** are stored as the expert's ``wbc_setpoint`` dict flattened to one Box
(``gymnasium.spaces.flatten``, the Dict's keys in sorted order: com 3, com_quat 4, gaze 3, grip 1,
hand_pos 3, hand_quat 4, hand_vel 6, posture 7; absolute targets in world, float64): replaying them in
an env wrapped in :class:`FlatSetpoint` repeats the expert's episode exactly (physics is
deterministic given the seed). A learner acts in ``TORO/Grasp-v0`` made with ``obs_mode="state",
action_mode="wbc_setpoint"`` and wrapped in :class:`FlatSetpoint` (the datasets' ``env_spec``
names the env and its arguments, the wrapper is not in the spec).
Why not ``hand_delta``: converted step by step to ``hand_delta`` increments
(:func:`hand_delta_action`; CoM, posture and gaze have no equivalent there), the expert successes
of seeds 0-9 replay as 7 successes, against 10 of 10 as flat setpoints (:func:`measure_replay`,
``benchmarks/results/bc_grasp/replay.json``).

**Episodes** end where the expert stops: a success, a fall, the time limit or a failure it gives up
on. An episode the expert ends before the env does is stored as truncated at its last step.
Per episode: ``seed`` (minari's episode metadata, :func:`episode_seeds`), and in ``infos``
``is_success`` per step (the first entry is the reset's, False); the episode's success is
``infos["is_success"][-1]``.

**Resumable and parallel**: each finished episode is written at once to ``--staging`` as
``seed_<seed>.npz``; a rerun skips the seeds already there. ``--workers N`` (N > 1) records on N
Ray actors (:mod:`expert.parallel`: ``ray.init(num_cpus=N)`` here, or the cluster of
``RAY_ADDRESS``); the episodes come back to this process, which stages them as they arrive
(1 worker runs in this process). An episode is the same in either path (the expert is
repeatable). The datasets are (re)built from every staged episode at the end, so stopping and
rerunning loses at most the episodes in progress. Minari writes under ``MINARI_DATASETS_PATH``
(default ``~/.minari/datasets``).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import toro_envs  # noqa: F401  (registers the env ids; imports no simulator)

#: Default number of points of the compact point-cloud variant.
DATASET_POINTS = 512
#: Rewards of a random policy are not measured (minari would run 100 episodes); the floor of the reward.
REF_MIN_SCORE = 0.0
#: DART noise at ``noise=1`` (:class:`ActionNoise`): std of the executed hand target's position offset [m],
#: of its rotation offset [rad] and of the chain posture's offset [rad]; the controller tolerates a constant
#: 0.2 rad hand-orientation offset on the expert's actions (3 of 3 seeds, ``benchmarks/results/bc_grasp``).
DART_HAND_POS = 0.01
DART_HAND_ROT = 0.05
DART_POSTURE = 0.02
#: Correlation time of the DART offsets [env steps] (an AR(1) process: the learner's errors drift, they
#: are not white).
DART_CORRELATION_STEPS = 10.0
_SEED_FILE = re.compile(r"seed_(\d+)\.npz$")


class FlatSetpoint(gym.ActionWrapper):
    """A ``wbc_setpoint`` env that takes its actions as one flat Box (the Dict flattened by
    ``gymnasium.spaces.flatten``, see the module docs); the learner's action interface."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if env.unwrapped.action_mode != "wbc_setpoint":
            raise ValueError("FlatSetpoint wraps an env made with action_mode='wbc_setpoint'")
        self._dict_space = env.action_space
        self.action_space = spaces.flatten_space(env.action_space)

    def action(self, action: np.ndarray) -> dict:
        return spaces.unflatten(self._dict_space, np.asarray(action, dtype=np.float64))


@dataclasses.dataclass
class Episode:
    """One recorded episode (observations have one entry more than actions: the reset's)."""

    seed: int
    state: list = dataclasses.field(default_factory=list)  # (T + 1) state-mode observations
    proprio: list = dataclasses.field(default_factory=list)  # (T + 1) point-cloud obs' state part
    points: list = dataclasses.field(default_factory=list)  # (T + 1) (n, 3) float16
    mask: list = dataclasses.field(default_factory=list)  # (T + 1) (n,) int8
    actions: list = dataclasses.field(default_factory=list)  # T flat setpoints
    rewards: list = dataclasses.field(default_factory=list)
    terminations: list = dataclasses.field(default_factory=list)
    truncations: list = dataclasses.field(default_factory=list)
    success: list = dataclasses.field(default_factory=lambda: [False])  # (T + 1) info["is_success"]

    def arrays(self) -> dict[str, np.ndarray]:
        truncations = list(self.truncations)
        if truncations and not (self.terminations[-1] or truncations[-1]):
            truncations[-1] = True  # the expert stopped before the env ended the episode
        return {"seed": np.array(self.seed), "state": np.array(self.state), "proprio": np.array(self.proprio),
                "points": np.array(self.points), "mask": np.array(self.mask), "actions": np.array(self.actions),
                "rewards": np.array(self.rewards, dtype=np.float64),
                "terminations": np.array(self.terminations, dtype=bool),
                "truncations": np.array(truncations, dtype=bool), "success": np.array(self.success, dtype=bool)}


class ActionNoise:
    """DART-style perturbation of the executed action (the stored label stays the expert's): offsets of
    the hand target's position and orientation and of the chain posture, each an AR(1) process with
    stationary std ``scale`` times :data:`DART_HAND_POS` / :data:`DART_HAND_ROT` / :data:`DART_POSTURE`
    and correlation time :data:`DART_CORRELATION_STEPS`, seeded per episode. The expert's targets are
    absolute (a plan), so its label at a perturbed state is still the right one, and the learner sees
    states off the expert's path with the target that leads back to it."""

    def __init__(self, scale: float, seed: int) -> None:
        if not (scale >= 0.0 and np.isfinite(scale)):
            raise ValueError(f"noise scale must be a finite number >= 0, got {scale!r}")
        self.scale = float(scale)
        self._rng = np.random.default_rng([int(seed), 17])
        self._keep = float(np.exp(-1.0 / DART_CORRELATION_STEPS))
        self._std = self.scale * np.array([DART_HAND_POS] * 3 + [DART_HAND_ROT] * 3 + [DART_POSTURE] * 7)
        self._offset = self._rng.normal(size=13) * self._std

    def __call__(self, action: dict) -> dict:
        """The perturbed copy of a ``wbc_setpoint`` dict."""
        from scipy.spatial.transform import Rotation

        from toro_envs.spatial import quat_to_mat, quat_wxyz

        innovation = self._rng.normal(size=13) * self._std * np.sqrt(1.0 - self._keep**2)
        self._offset = self._keep * self._offset + innovation
        out = {k: np.array(v, dtype=np.float64, copy=True) for k, v in action.items()}
        out["hand_pos"] = out["hand_pos"] + self._offset[:3]
        turn = Rotation.from_rotvec(self._offset[3:6]).as_matrix()
        out["hand_quat"] = quat_wxyz(turn @ quat_to_mat(out["hand_quat"]))
        out["posture"] = out["posture"] + self._offset[6:]
        return out


class Recorder(gym.Wrapper):
    """Keeps the expert's steps with the learner's observations (see the module docs).

    Args:
        env: a ``wbc_setpoint`` / ``pointcloud`` env (with its TimeLimit).
        points: size of the stored point-cloud subsample.
        noise: DART noise scale (:class:`ActionNoise`): 0 executes the expert's actions as they are.
    """

    def __init__(self, env: gym.Env, points: int = DATASET_POINTS, noise: float = 0.0) -> None:
        super().__init__(env)
        u = env.unwrapped
        if u.action_mode != "wbc_setpoint" or u.obs_mode != "pointcloud":
            raise ValueError("Recorder wraps an env made with action_mode='wbc_setpoint', obs_mode='pointcloud'")
        if points < 1:
            raise ValueError(f"points must be >= 1, got {points!r}")
        self.points = points
        self.noise = float(noise)
        self.episode: Episode | None = None
        self._rng = np.random.default_rng()
        self._noise: ActionNoise | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is None:
            raise ValueError("Recorder needs reset(seed=...): every stored episode has its seed")
        obs, info = self.env.reset(seed=seed, options=options)
        self.episode = Episode(seed=int(seed))
        self._rng = np.random.default_rng(seed)
        self._noise = ActionNoise(self.noise, seed) if self.noise > 0 else None
        self._keep_obs(obs)
        return obs, info

    def step(self, action: dict):
        executed = action if self._noise is None else self._noise(action)
        obs, reward, terminated, truncated, info = self.env.step(executed)
        ep = self.episode
        ep.actions.append(spaces.flatten(self.env.action_space, action))
        ep.rewards.append(float(reward))
        ep.terminations.append(bool(terminated))
        ep.truncations.append(bool(truncated))
        ep.success.append(bool(info.get("is_success", False)))
        self._keep_obs(obs)
        return obs, reward, terminated, truncated, info

    def _keep_obs(self, obs: dict) -> None:
        ep, u = self.episode, self.env.unwrapped
        ep.state.append(np.concatenate([obs["state"], u._privileged_obs()]))
        ep.proprio.append(obs["state"].astype(np.float32))
        valid = obs["points"][obs["mask"].astype(bool)]
        n = min(len(valid), self.points)
        idx = self._rng.choice(len(valid), size=n, replace=False)
        pts = np.zeros((self.points, 3), dtype=np.float16)
        pts[:n] = valid[idx]
        mask = np.zeros(self.points, dtype=np.int8)
        mask[:n] = 1
        ep.points.append(pts)
        ep.mask.append(mask)


# ------------------------------------------------------------------------------- recording
def staged_seeds(staging: Path) -> set[int]:
    """Seeds whose episodes are in the staging folder."""
    return {int(m.group(1)) for p in staging.glob("seed_*.npz") if (m := _SEED_FILE.search(p.name))}


class EpisodeRecorder:
    """The expert on a :class:`Recorder` env in one process; ``recorder(seed)`` runs that episode
    and returns its arrays (:meth:`Episode.arrays`), the work of a worker (:mod:`expert.parallel`)."""

    def __init__(self, env_id: str, points: int = DATASET_POINTS, noise: float = 0.0) -> None:
        from expert.policy import GraspExpert

        self.env = Recorder(gym.make(env_id, obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None),
                            points, noise)
        self.expert = GraspExpert(self.env)

    def __call__(self, seed: int) -> dict[str, np.ndarray]:
        self.expert.run(seed)
        return self.env.episode.arrays()

    def close(self) -> None:
        self.env.close()


def _make_recorder(env_id: str, points: int, noise: float, key: None) -> EpisodeRecorder:
    return EpisodeRecorder(env_id, points, noise)


def stage(staging: Path, episode: dict[str, np.ndarray]) -> None:
    """Writes one episode's arrays to ``staging/seed_<seed>.npz`` (whole episodes only: written
    under another name, then renamed)."""
    seed = int(episode["seed"])
    tmp = staging / f".seed_{seed:06d}.tmp.npz"
    np.savez_compressed(tmp, **episode)
    tmp.replace(staging / f"seed_{seed:06d}.npz")


def record(env_id: str, seeds: list[int], staging: Path, points: int = DATASET_POINTS, workers: int = 1,
           noise: float = 0.0) -> list[int]:
    """Records the seeds not yet staged, in this process (``workers`` = 1) or on ``workers`` Ray
    actors (:mod:`expert.parallel`), staging each episode as it arrives; returns the seeds
    recorded now, sorted. ``noise``: DART noise scale of :class:`ActionNoise` (0: none); a staging
    folder should hold episodes of one noise scale."""
    from expert.parallel import run_jobs

    todo = sorted(set(seeds) - staged_seeds(staging))
    staging.mkdir(parents=True, exist_ok=True)
    done = []
    make = functools.partial(_make_recorder, env_id, points, noise)
    for episode in run_jobs(make, [(None, s) for s in todo], workers):
        stage(staging, episode)
        done.append(int(episode["seed"]))
    return sorted(done)


# ------------------------------------------------------------------------------- datasets
def pointcloud_id(dataset_id: str) -> str:
    """The point-cloud variant's id: ``-pointcloud`` before the version (``a/b/expert-v0`` ->
    ``a/b/expert-pointcloud-v0``)."""
    m = re.fullmatch(r"(.+?)(-v\d+)?", dataset_id)
    return f"{m.group(1)}-pointcloud{m.group(2) or ''}"


def episode_seeds(dataset) -> list[int]:
    """The seeds of a :class:`minari.MinariDataset`'s episodes, in episode order (minari keeps them in
    the episodes' metadata)."""
    return [int(m["seed"]) for m in dataset.storage.get_episode_metadata(dataset.episode_indices)]


def load_staged(staging: Path, seeds: list[int] | None = None) -> list[dict[str, np.ndarray]]:
    """The staged episodes (all, or those of ``seeds``) in seed order."""
    chosen = sorted(staged_seeds(staging) if seeds is None else seeds)
    missing = [s for s in chosen if not (staging / f"seed_{s:06d}.npz").exists()]
    if missing:
        raise FileNotFoundError(f"seeds {missing[:5]} are not staged in {staging}; record them first")
    out = []
    for s in chosen:
        with np.load(staging / f"seed_{s:06d}.npz") as z:
            out.append({k: z[k] for k in z.files})
    return out


def _spaces(env_id: str, n_state: int, n_proprio: int, points: int) -> dict:
    from toro_envs.envs.base import OBS_BOUND  # here, not at the top: it imports MuJoCo, which fixes its GL backend

    env = FlatSetpoint(gym.make(env_id, obs_mode="state", action_mode="wbc_setpoint"))
    action = env.action_space
    env.close()
    big = OBS_BOUND
    state = spaces.Box(-big, big, (n_state,), np.float64)
    cloud = spaces.Dict({"state": spaces.Box(-big, big, (n_proprio,), np.float32),
                         "points": spaces.Box(-100.0, 100.0, (points, 3), np.float16),
                         "mask": spaces.Box(0, 1, (points,), np.int8)})
    return {"action": action, "state": state, "pointcloud": cloud}


def build_datasets(env_id: str, dataset_id: str, staging: Path, seeds: list[int] | None = None) -> tuple:
    """(Re)builds the state dataset and its point-cloud variant from the staged episodes; returns
    both :class:`minari.MinariDataset`. Existing datasets of these ids are replaced."""
    import minari
    from minari.data_collector import EpisodeBuffer

    episodes = load_staged(staging, seeds)
    if not episodes:
        raise ValueError(f"no staged episodes in {staging}")
    first = episodes[0]
    sp = _spaces(env_id, first["state"].shape[1], first["proprio"].shape[1], first["points"].shape[1])
    specs = {mode: dataclasses.replace(gym.spec(env_id), kwargs={**gym.spec(env_id).kwargs, "obs_mode": mode,
                                                                  "action_mode": "wbc_setpoint"})
             for mode in ("state", "pointcloud")}
    wins = sum(bool(e["success"][-1]) for e in episodes)
    about = (f"{len(episodes)} episodes of the scripted expert (expert.policy.GraspExpert) on {env_id}, "
             f"{wins} successful. Actions: the wbc_setpoint dict flattened (expert.record.FlatSetpoint).")
    made = []
    for variant, did in (("state", dataset_id), ("pointcloud", pointcloud_id(dataset_id))):
        buffers = []
        for k, e in enumerate(episodes):
            obs = (e["state"] if variant == "state" else
                   {"state": e["proprio"], "points": e["points"], "mask": e["mask"]})
            buffers.append(EpisodeBuffer(id=k, seed=int(e["seed"]), observations=obs, actions=e["actions"],
                                         rewards=e["rewards"], terminations=e["terminations"],
                                         truncations=e["truncations"], infos={"is_success": e["success"]}))
        if did in minari.list_local_datasets():
            minari.delete_dataset(did)
        made.append(minari.create_dataset_from_buffers(
            did, buffers, env=specs[variant], eval_env=specs[variant], algorithm_name="GraspExpert (scripted)",
            author="toro-envs",
            author_email="toro-envs (no e-mail)", code_permalink="expert/record.py", action_space=sp["action"],
            observation_space=sp[variant],
            ref_min_score=REF_MIN_SCORE, ref_max_score=float(np.mean([e["rewards"].sum() for e in episodes])),
            description=about + (" Observations: state-mode." if variant == "state" else
                                 " Observations: proprioception, float16 head-camera points, mask."),
            requirements=["toro-envs"]))
    return tuple(made)


# ------------------------------------------------------------------------------- replay
def hand_delta_action(env: gym.Env, setpoint: dict) -> np.ndarray:
    """The ``hand_delta`` action (7,) that moves the env's current hand target toward a setpoint's
    ``hand_pos``/``hand_quat`` (increments in units of ``hand_step``/``hand_rot_step``, clipped to
    [-1, 1]) with its grip; the setpoint's CoM, posture and gaze have no ``hand_delta`` equivalent."""
    from scipy.spatial.transform import Rotation

    from toro_envs.spatial import quat_to_mat

    u = env.unwrapped
    target = u.targets.hands[0]
    dpos = (setpoint["hand_pos"] - target[:3, 3]) / u.hand_step
    drot = Rotation.from_matrix(quat_to_mat(setpoint["hand_quat"]) @ target[:3, :3].T).as_rotvec() / u.hand_rot_step
    return np.clip(np.concatenate([dpos, drot, [2.0 * setpoint["grip"][0] - 1.0]]), -1.0, 1.0)


def replay_success(env_id: str, episode: dict, mode: str) -> bool:
    """Replays a staged episode's actions from its seed in the state env, as flat setpoints
    (``mode="wbc_setpoint"``) or converted to ``hand_delta`` increments step by step
    (:func:`hand_delta_action`); whether the env reports success at the replay's last step."""
    if mode not in ("wbc_setpoint", "hand_delta"):
        raise ValueError(f"mode must be 'wbc_setpoint' or 'hand_delta', got {mode!r}")
    flat = FlatSetpoint(gym.make(env_id, obs_mode="state", action_mode="wbc_setpoint"))
    dict_space = flat.env.action_space
    env = flat if mode == "wbc_setpoint" else gym.make(env_id, obs_mode="state", action_mode="hand_delta")
    env.reset(seed=int(episode["seed"]))
    info: dict = {}
    for a in episode["actions"]:
        action = a if mode == "wbc_setpoint" else hand_delta_action(env, spaces.unflatten(dict_space, a))
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    flat.close()
    env.close()
    return bool(info.get("is_success", False))


def measure_replay(env_id: str, staging: Path, episodes: int) -> dict:
    """Replay success of the first ``episodes`` staged expert successes in both action modes."""
    chosen = [e for e in load_staged(staging) if e["success"][-1]][:episodes]
    out = {"env": env_id, "episodes": len(chosen), "seeds": [int(e["seed"]) for e in chosen]}
    for mode in ("wbc_setpoint", "hand_delta"):
        out[mode] = sum(replay_success(env_id, e, mode) for e in chosen)
    return out


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser(description="Record the scripted expert as Minari datasets.")
    ap.add_argument("--env", default="TORO/Grasp-v0")
    ap.add_argument("--episodes", type=int, required=True)
    ap.add_argument("--seed", type=int, default=0, help="first seed (episodes use seed, seed + 1, ...)")
    ap.add_argument("--dataset", required=True, help="minari dataset id, e.g. toro/grasp/expert-v0")
    ap.add_argument("--staging", type=Path, default=None, help="folder of the staged episodes (resume)")
    ap.add_argument("--points", type=int, default=DATASET_POINTS, help="points per step of the point-cloud variant")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--noise", type=float, default=0.0,
                    help="DART noise scale: the executed hand target and posture perturbed (1: 1 cm, 0.05 rad, "
                         "0.02 rad std, correlated over 10 steps), the expert's clean action stored")
    ap.add_argument("--replay", type=int, default=0, metavar="K",
                    help="also replay the first K staged successes as flat setpoints and as hand_delta increments")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    staging = args.staging or Path("runs/record") / args.dataset.replace("/", "_")
    seeds = list(range(args.seed, args.seed + args.episodes))
    done = record(args.env, seeds, staging, args.points, args.workers, args.noise)
    state, cloud = build_datasets(args.env, args.dataset, staging, seeds)
    wins = sum(bool(ep.infos["is_success"][-1]) for ep in state.iterate_episodes())
    print(f"recorded {len(done)} new episodes into {staging}; {args.dataset} and {pointcloud_id(args.dataset)}: "
          f"{state.total_episodes} episodes, {state.total_steps} steps, {wins} successful")
    if args.replay:
        r = measure_replay(args.env, staging, args.replay)
        print(f"replay of {r['episodes']} expert successes: {r['wbc_setpoint']} successful as flat setpoints, "
              f"{r['hand_delta']} as hand_delta increments")


if __name__ == "__main__":
    main()
