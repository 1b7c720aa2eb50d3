"""train.bc's action representation on TORO/Grasp-v0: the flat setpoint's layout, the hand target it is
relative to, quaternion signs and constant entries (issue 17)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

import toro_envs  # noqa: F401
from train.bc import (
    ACTION_LAYOUT,
    HAND_TARGET_OBS,
    HAND_TARGET_QUAT_OBS,
    BCConfig,
    continuous_quaternions,
    from_relative_hand,
    to_relative_hand,
    train_bc,
)


def _flat_env():
    from expert.record import FlatSetpoint

    return FlatSetpoint(gym.make("TORO/Grasp-v0", obs_mode="state", action_mode="wbc_setpoint"))


def test_action_layout_and_the_observed_hand_target() -> None:
    """ACTION_LAYOUT is the flattening of the env's setpoint Dict; after a step the state observation holds
    the step's hand_pos and hand_quat at HAND_TARGET_OBS / HAND_TARGET_QUAT_OBS."""
    env = _flat_env()
    dict_space = env.env.action_space
    marked = {k: np.full(s.shape, i, dtype=float) for i, (k, s) in enumerate(dict_space.spaces.items())}
    flat = spaces.flatten(dict_space, marked)
    for i, key in enumerate(dict_space.spaces):
        assert np.all(flat[ACTION_LAYOUT[key]] == i), key
    assert sum(s.stop - s.start for s in ACTION_LAYOUT.values()) == env.action_space.shape[0]
    env.reset(seed=3)
    u = env.unwrapped
    hand = u.targets.hands[0].copy()
    hand[:3, 3] += [0.01, -0.005, 0.01]
    from toro_envs.spatial import quat_wxyz, rotvec_to_mat

    hand[:3, :3] = rotvec_to_mat(np.array([0.05, 0.0, -0.05])) @ hand[:3, :3]
    action = {"com": u.targets.com.copy(), "com_quat": quat_wxyz(u.targets.base_rot), "gaze": np.array([1.0, 0, 0.5]),
              "grip": np.zeros(1), "hand_pos": hand[:3, 3], "hand_quat": quat_wxyz(hand[:3, :3]),
              "hand_vel": np.zeros(6), "posture": u.data.qpos[[u.model.joint(j).qposadr[0] for j in (
                  "waist", "r_shoulder_pitch", "r_shoulder_abd", "r_upperarm_rot", "r_elbow", "r_forearm_rot",
                  "r_wrist")]].copy()}
    obs, *_ = env.step(spaces.flatten(dict_space, action))
    env.close()
    assert np.allclose(obs[HAND_TARGET_OBS], action["hand_pos"], atol=1e-9)
    assert abs(abs(obs[HAND_TARGET_QUAT_OBS] @ action["hand_quat"]) - 1.0) < 1e-9


def test_relative_hand_round_trip_and_continuous_quaternions() -> None:
    rng = np.random.default_rng(0)
    n = 50
    actions = rng.normal(size=(n, 31))
    obs = rng.normal(size=(n, 100))
    for key in ("com_quat", "hand_quat"):
        q = np.cumsum(0.05 * rng.normal(size=(n, 4)), axis=0) + [0.1, 0.7, 0.0, 0.7]
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        q *= np.where(q[:, :1] < 0, -1.0, 1.0)  # w >= 0, as recorded: a sign flip where w crosses 0
        actions[:, ACTION_LAYOUT[key]] = q
    tq = rng.normal(size=(n, 4))
    obs[:, HAND_TARGET_QUAT_OBS] = tq / np.linalg.norm(tq, axis=1, keepdims=True)
    fixed = continuous_quaternions(actions)
    for key in ("com_quat", "hand_quat"):
        q = fixed[:, ACTION_LAYOUT[key]]
        assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0) and q[0, 0] >= 0
        assert np.allclose(np.abs(q), np.abs(actions[:, ACTION_LAYOUT[key]]))
    back = from_relative_hand(obs, to_relative_hand(obs, fixed))
    assert np.allclose(back[:, ACTION_LAYOUT["hand_pos"]], fixed[:, ACTION_LAYOUT["hand_pos"]])
    dots = np.sum(back[:, ACTION_LAYOUT["hand_quat"]] * fixed[:, ACTION_LAYOUT["hand_quat"]], axis=1)
    assert np.allclose(np.abs(dots), 1.0)
    assert np.allclose(np.delete(back, np.r_[11:18], axis=1), np.delete(fixed, np.r_[11:18], axis=1))


def test_constant_action_entries_are_reproduced_exactly() -> None:
    """An entry the demonstrations hold constant comes out as that constant, whatever the observation."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(256, 5))
    actions = np.column_stack([obs[:, 0] * 2.0, np.full(256, 0.25)])
    policy, _ = train_bc(obs, actions, BCConfig(hidden=(16,), epochs=2, batch_size=64))
    out = np.array([policy.act(o) for o in rng.normal(scale=5.0, size=(20, 5))])
    assert np.all(out[:, 1] == 0.25) and np.std(out[:, 0]) > 0


def _hold_setpoint(u) -> dict:
    from toro_envs.spatial import quat_wxyz

    hand = u.targets.hands[0]
    chain = [u.model.joint(j).qposadr[0] for j in ("waist", "r_shoulder_pitch", "r_shoulder_abd", "r_upperarm_rot",
                                                   "r_elbow", "r_forearm_rot", "r_wrist")]
    return {"com": u.targets.com.copy(), "com_quat": quat_wxyz(u.targets.base_rot), "gaze": np.array([1.0, 0, 0.5]),
            "grip": np.zeros(1), "hand_pos": hand[:3, 3].copy(), "hand_quat": quat_wxyz(hand[:3, :3]),
            "hand_vel": np.zeros(6), "posture": u.data.qpos[chain].copy()}


def test_dart_noise_is_correlated_with_the_named_std_and_leaves_the_rest() -> None:
    from scipy.spatial.transform import Rotation

    from expert.record import DART_CORRELATION_STEPS, DART_HAND_POS, DART_HAND_ROT, DART_POSTURE, ActionNoise

    clean = {"com": np.array([0.1, 0.0, 0.9]), "com_quat": np.array([1.0, 0, 0, 0]), "gaze": np.ones(3),
             "grip": np.zeros(1), "hand_pos": np.array([0.3, -0.2, 1.0]), "hand_quat": np.array([0.5, 0.5, 0.5, 0.5]),
             "hand_vel": np.zeros(6), "posture": np.linspace(-0.5, 0.5, 7)}
    noise = ActionNoise(2.0, seed=5)
    out = [noise(clean) for _ in range(4000)]
    dpos = np.array([o["hand_pos"] for o in out]) - clean["hand_pos"]
    rot = Rotation.from_quat(np.roll(np.array([o["hand_quat"] for o in out]), -1, axis=1))
    drot = (rot * Rotation.from_quat(np.roll(clean["hand_quat"], -1)).inv()).as_rotvec()
    dq = np.array([o["posture"] for o in out]) - clean["posture"]
    for d, std in ((dpos, DART_HAND_POS), (drot, DART_HAND_ROT), (dq, DART_POSTURE)):
        assert np.allclose(d.std(axis=0), 2.0 * std, rtol=0.25)
        lag1 = np.mean([np.corrcoef(d[1:, i], d[:-1, i])[0, 1] for i in range(d.shape[1])])
        assert abs(lag1 - np.exp(-1.0 / DART_CORRELATION_STEPS)) < 0.05
    for key in ("com", "com_quat", "gaze", "grip", "hand_vel"):
        assert all(np.array_equal(o[key], clean[key]) for o in out)
    assert np.array_equal(clean["hand_pos"], [0.3, -0.2, 1.0])  # the expert's dict is not touched
    again = ActionNoise(2.0, seed=5)
    assert np.array_equal(again(clean)["hand_pos"], out[0]["hand_pos"])
    with pytest.raises(ValueError, match="noise scale"):
        ActionNoise(-1.0, seed=0)


def test_recorder_executes_the_noisy_action_and_stores_the_clean_one() -> None:
    """With DART noise the env's hand target in force is the perturbed one, the stored label the expert's."""
    from expert.record import Recorder

    env = Recorder(gym.make("TORO/Grasp-v0", obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None),
                   points=16, noise=1.0)
    env.reset(seed=2)
    u = env.unwrapped
    clean = _hold_setpoint(u)
    env.step(clean)
    stored = spaces.unflatten(env.env.action_space, env.episode.actions[-1])
    env.close()
    assert np.array_equal(stored["hand_pos"], clean["hand_pos"])
    offset = np.linalg.norm(u.targets.hands[0][:3, 3] - clean["hand_pos"])
    assert 1e-5 < offset < 0.1


def test_velocity_columns_are_the_robots_velocities() -> None:
    """VELOCITY_OBS are exactly the robot's entries of the state observation that change with qvel alone."""
    import mujoco

    from train.bc import VELOCITY_OBS

    env = gym.make("TORO/Grasp-v0", obs_mode="state", action_mode="wbc_setpoint")
    env.reset(seed=4)
    u = env.unwrapped
    u.data.qvel[:] = np.random.default_rng(0).normal(scale=0.3, size=u.model.nv)
    mujoco.mj_forward(u.model, u.data)
    moving = u._get_obs()
    u.data.qvel[:] = 0.0
    mujoco.mj_forward(u.model, u.data)
    still = u._get_obs()
    env.close()
    cols = np.zeros(len(still), dtype=bool)
    for c in VELOCITY_OBS:
        cols[c] = True
    changed = ~np.isclose(moving, still, atol=1e-12)
    robot = np.arange(len(still)) < 91  # the proprioception; after it the object's state (its velocity too)
    assert np.array_equal(changed & robot, cols) and np.all(still[cols] == 0.0)


def test_chunk_targets_stay_in_their_episode_and_the_actor_replays_chunks() -> None:
    from train.bc import ChunkedActor, chunk_targets

    actions = np.arange(7.0)[:, None] * [1.0, 10.0]  # two episodes: steps 0-3 and 0-2
    times = np.array([0.0, 0.1, 0.2, 0.3, 0.0, 0.1, 0.2])
    later = chunk_targets(actions, times, 3)
    assert np.array_equal(later[0], actions)
    assert np.array_equal(later[2][:, 0], [2, 3, 3, 3, 6, 6, 6])  # clipped at each episode's last step
    with pytest.raises(ValueError, match="start each episode"):
        chunk_targets(actions, times[1:].tolist() + [0.4], 2)
    torch.set_num_threads(1)
    obs = np.random.default_rng(2).normal(size=(7, 3))
    policy, _ = train_bc(obs, actions, BCConfig(hidden=(8,), epochs=1, chunk=3), times)
    chunk = policy.act_chunk(obs[0])
    assert chunk.shape == (3, 2)
    actor = ChunkedActor(policy, dt=0.1)
    got = [actor(obs[k], k) for k in range(4)]  # a new chunk only at step 3
    assert np.allclose(got[:3], chunk) and np.allclose(got[3], policy.act_chunk(obs[3])[0])
    assert np.allclose(policy.act(obs[0]), chunk[0])
