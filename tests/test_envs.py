"""Every registered environment: API checkers, determinism, spaces, rewards, bad input, pickling."""

from __future__ import annotations

import functools
import math
import pickle
import warnings
from collections.abc import Mapping

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import toro_envs
import toro_envs.envs.base
from toro_envs import constants as C
from toro_envs.envs.base import quat_wxyz

ENV_IDS = list(toro_envs.ENV_IDS)


def _actions(env: gym.Env, n: int, seed: int) -> list:
    env.action_space.seed(seed)
    return [env.action_space.sample() for _ in range(n)]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_and_sb3_checkers(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    messages = [str(w.message) for w in caught]
    assert not messages, messages
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout_different_seed_differs(env_id: str) -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in _actions(env, 10, 0):
            obs, *_ = env.step(a)
            out.append(obs)
        env.close()
        return np.array(out)

    a, b, c = rollout(7), rollout(7), rollout(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_copies_reward_terms(env_id: str) -> None:
    env = gym.make(env_id)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    first = obs.copy()
    obs[:] = 1e6  # the env must not hand out its own buffers
    obs2, *_ = env.step(env.action_space.sample())
    assert not np.allclose(obs2, 1e6)
    assert not np.allclose(first, obs2)
    for a in _actions(env, 5, 1):
        obs, reward, terminated, truncated, info = env.step(a)
        assert env.observation_space.contains(obs)
        assert reward == sum(info["reward_terms"].values())
        # a step that keeps the episode going must pay more than ending it by a fall (the cost of
        # a relocation is the one penalty: it is paid for the request, not avoided by falling)
        assert sum(v for k, v in info["reward_terms"].items() if k != "relocation") > 0, info["reward_terms"]
        assert isinstance(info["is_success"], bool)
        assert "termination" in info
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_actions_raise(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    a = env.action_space.sample()
    a[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(a)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, dtype=np.float32))
    # Out-of-range values are clipped, not rejected.
    env.step(np.full(env.action_space.shape, 5.0, dtype=np.float32))
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickling(env_id: str) -> None:
    env = gym.make(env_id, sensor_noise=0.5)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    obs_a, _ = env.unwrapped.reset(seed=3)
    obs_b, _ = clone.reset(seed=3)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert clone.noise.scale == 0.5
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_500_random_steps(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=2)
    for a in _actions(env, 500, 2):
        obs, reward, terminated, truncated, info = env.step(a)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert np.all(np.isfinite(env.unwrapped.data.ctrl))
        if terminated or truncated:
            env.reset()
    env.close()


def test_unknown_kwarg_values_list_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="obs_mode='foo' is not valid; valid values: 'state', 'pointcloud', 'rgbd'"):
        gym.make("TORO/Grasp-v0", obs_mode="foo")
    with pytest.raises(ValueError, match="action_mode"):
        gym.make("TORO/Reach-v0", action_mode="joint_torque")
    with pytest.raises(ValueError, match="table"):
        gym.make("TORO/Grasp-v0", table="kitchen")
    with pytest.raises(ValueError, match="control_dt"):
        gym.make("TORO/Balance-v0", control_dt=0.0105)
    with pytest.raises(TypeError):
        gym.make("TORO/Balance-v0", not_an_argument=1)


def test_make_without_import_and_registration() -> None:
    env = gym.make("toro_envs:TORO/Grasp-v0")
    assert env.spec.max_episode_steps == 500
    env.close()


@pytest.mark.parametrize("mode", ["pointcloud", "rgbd"])
def test_camera_modes_hide_the_object(mode: str) -> None:
    env = gym.make("TORO/Grasp-v0", obs_mode=mode)
    obs, _ = env.reset(seed=4)
    assert env.observation_space.contains(obs)
    assert obs["state"].shape == (env.unwrapped.observation_space["state"].shape[0],)
    u = env.unwrapped
    assert obs["state"].shape[0] == gym.make("TORO/Grasp-v0").observation_space.shape[0] - u.privileged_dim
    if mode == "pointcloud":
        pts = obs["points"][obs["mask"].astype(bool)]
        assert len(pts) == u.pointcloud_size  # the table fills the view: no padding needed
        # The object is seen: points within its bounding sphere.
        centre = u.data.xpos[u.object_body]
        assert np.sum(np.linalg.norm(pts - centre, axis=1) < 0.08) > 30
        # Seeded: the same seed gives the same cloud.
        obs_again, _ = gym.make("TORO/Grasp-v0", obs_mode=mode).reset(seed=4)
        np.testing.assert_array_equal(obs["points"], obs_again["points"])
    else:
        assert obs["rgb"].dtype == np.uint8 and obs["rgb"].std() > 5
        valid = obs["depth"][obs["depth"] > 0]
        assert 0.4 < valid.min() and valid.max() <= 3.5
    env.close()


def test_rgb_frame_renders() -> None:
    env = gym.make("TORO/Grasp-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.std() > 5
    env.close()


def _leaves(tree, path=""):
    """(path, float array) of every numeric leaf of a nested dict / Mapping."""
    if isinstance(tree, Mapping):
        for k, v in tree.items():
            yield from _leaves(v, f"{path}/{k}")
    elif isinstance(tree, (int, float, np.ndarray, tuple, list)) and not isinstance(tree, bool):
        a = np.asarray(tree)
        if a.dtype.kind in "fi":
            yield path, a.astype(float).ravel()


def _holds(values: np.ndarray, secret: np.ndarray, tol: float = 1e-3) -> bool:
    """Whether ``secret`` (k,) appears in ``values`` as k consecutive entries within ``tol``."""
    k = len(secret)
    if len(values) < k:
        return False
    windows = np.lib.stride_tricks.sliding_window_view(values, k)
    return bool(np.any(np.all(np.abs(windows - secret) < tol, axis=1)))


@pytest.mark.parametrize("env_id", ["TORO/Grasp-v0", "TORO/GraspReposition-v0"])
@pytest.mark.parametrize("mode", ["state", "pointcloud"])
def test_object_pose_only_in_the_state_mode(env_id: str, mode: str) -> None:
    """Compares values, not names: the camera modes' state vector and every info hold nothing equal
    to the object's true position or quaternion; the state mode's observation holds both, where its
    docs say (after proprioception and goal: position (3), quaternion (4))."""
    env = gym.make(env_id, obs_mode=mode, camera_period=1000)
    u = env.unwrapped
    obs, info = env.reset(seed=5)
    table = info["table"]
    assert table["base_candidates"].shape[1] == 3 and table["frame"].shape == (4, 4)
    actions = _actions(env, 3, 5)
    for step in range(len(actions) + 1):
        body = u.data.body(u.episode.scene.object_bodies[0])
        secrets = {"position": [body.xpos.copy()], "quaternion": [body.xquat.copy(), -body.xquat]}
        for name, values in secrets.items():
            leaked = [p for p, v in _leaves(info) for x in values if _holds(v, x)]
            assert not leaked, f"info after {step} steps holds the object's {name} at {leaked}"
            if mode == "state":
                start = toro_envs.envs.base.PROPRIO_DIM + u.goal_dim + (0 if name == "position" else 3)
                np.testing.assert_allclose(obs[start : start + len(values[0])], values[0], atol=1e-12)
            else:
                assert not any(_holds(obs["state"], x) for x in values), f"the state vector holds the {name}"
        if step < len(actions):
            obs, _, _, _, info = env.step(actions[step])
    env.close()


def test_grasp_reposition_starts_out_of_reach_and_relocates() -> None:
    env = gym.make("TORO/GraspReposition-v0", action_mode="wbc_setpoint")
    _, reset_info = env.reset(seed=11)
    info = reset_info
    u = env.unwrapped
    obj = u.data.xpos[u.object_body]
    assert np.linalg.norm(obj[:2] - u.base_se2()[:2]) > 0.8
    # Ask for the candidate base nearest to the object.
    cands = info["table"]["base_candidates"]
    goal = cands[np.argmin(np.linalg.norm(cands[:, :2] - obj[:2], axis=1))]
    hold = u.targets
    action = {"com": hold.com, "com_quat": _quat_rot(hold.base_rot), "hand_pos": hold.hands[0][:3, 3],
              "hand_quat": _quat(hold.hands[0]), "hand_vel": np.zeros(6),
              "posture": u.episode.stand_posture[[C.BODY_JOINTS.index(j) for j in C.CHAIN_JOINTS]],
              "grip": np.zeros(1), "gaze": obj.copy(), "base_pose": goal, "relocate": np.ones(1)}
    # The setpoint is rebuilt from the new hold targets after the relocation.
    _, _, terminated, _, info = env.step(action)
    assert info["relocation"] == "done" and info["relocations"] == 1 and info["locomotion"] == "relocate"
    err = u.base_se2()[:2] - goal[:2]
    assert np.abs(err).max() <= u.positioning_error / 2 + 0.02
    assert np.linalg.norm(obj[:2] - u.base_se2()[:2]) < 0.8
    assert info["reward_terms"]["relocation"] == -u.w_relocation
    # Standing after the move, under the controller.
    for _ in range(25):
        new_hold = u.targets
        action.update(com=new_hold.com, hand_pos=new_hold.hands[0][:3, 3], relocate=np.zeros(1),
                      com_quat=_quat_rot(new_hold.base_rot))
        action["hand_quat"] = _quat(new_hold.hands[0])
        _, _, terminated, _, info = env.step(action)
        assert not terminated, info["termination"]
    # A pose inside the table is refused.
    inside = np.array([*reset_info["table"]["frame"][:2, 3], 0.0])
    action["base_pose"], action["relocate"] = inside, np.ones(1)
    _, _, _, _, info = env.step(action)
    assert info["relocation"] == "refused" and info["relocations"] == 1
    env.close()


def _quat(pose: np.ndarray) -> np.ndarray:
    return quat_wxyz(pose[:3, :3])


def _quat_rot(rot: np.ndarray) -> np.ndarray:
    return quat_wxyz(rot)


def test_record_video(tmp_path) -> None:
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("TORO/Balance-v0", render_mode="rgb_array", width=160, height=120), str(tmp_path),
                      episode_trigger=lambda episode: True)
    env.reset(seed=0)
    for _ in range(20):
        env.step(env.action_space.sample())
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


def test_reset_options_fix_the_scene() -> None:
    env = gym.make("TORO/GraspReposition-v0")
    obj = {"kind": "box", "size": (0.05, 0.06, 0.08), "xy": (0.1, -0.1), "yaw": 0.3}
    _, info = env.reset(seed=0, options={"table": "round_table", "table_height": 0.9, "object": obj,
                                         "start_base": 4})
    u = env.unwrapped
    assert info["table"]["name"] == "round_table" and info["table"]["height"] == pytest.approx(0.9)
    assert u.object_spec.kind == "box"
    np.testing.assert_allclose(u.object_spec.pose[:2, 3], u.episode.scene.table_frame[:2, 3] + (0.1, -0.1))
    np.testing.assert_allclose(u.episode.base_se2, info["table"]["base_candidates"][4])
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"colour": "red"})
    with pytest.raises(ValueError, match="start_base"):
        env.reset(options={"start_base": 99})
    env.close()
