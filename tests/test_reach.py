"""TORO/Reach-v1 against v0: the raised start and the goal error in the observation; v2: goals the arm can hold."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import toro_envs
from toro_envs import constants as C
from toro_envs.envs.base import PROPRIO_DIM
from toro_envs.envs.tabletop import READY_CLEARANCE
from toro_envs.spatial import se2_to_matrix
from train.diagnose_reach import target_action


def test_reach_v1_starts_raised_above_the_table_with_the_goal_error_observed() -> None:
    """The TCP starts above the table top near the ready pose, palm down, only the soles touch anything,
    and the observation's last 6 entries are the goal's position and rotation error from the TCP."""
    env = gym.make("TORO/Reach-v1")
    assert env.observation_space.shape == (PROPRIO_DIM + 13,) and env.spec.max_episode_steps == 100
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        u = env.unwrapped
        m, d = u.model, u.data
        tcp = d.site(C.CHAIN_TIP)
        ready = u._ready_pose()
        assert np.linalg.norm(tcp.xpos - ready[:3, 3]) < 0.02
        assert tcp.xpos[2] > u.episode.scene.table_height + READY_CLEARANCE / 2
        assert Rotation.from_matrix(tcp.xmat.reshape(3, 3) @ ready[:3, :3].T).magnitude() < 0.1
        touching = {m.body(m.geom_bodyid[g]).name for pair in d.contact.geom[: d.ncon] for g in pair}
        assert touching <= {"world", "l_foot", "r_foot"}, touching
        goal = obs[PROPRIO_DIM:]
        np.testing.assert_allclose(goal[7:10], goal[:3] - tcp.xpos, atol=1e-9)
        rot_err = Rotation.from_quat(goal[3:7], scalar_first=True) * Rotation.from_matrix(tcp.xmat.reshape(3, 3)).inv()
        np.testing.assert_allclose(goal[10:13], rot_err.as_rotvec(), atol=1e-6)
        _, _, terminated, _, info = env.step(np.zeros(7, dtype=np.float32))
        assert not terminated and info["angle"] < 1.0
    env.close()


def test_reach_v0_is_unchanged_by_v1() -> None:
    """v0 keeps its observation, its 150 steps and its start (the hand hanging below the table top)."""
    env = gym.make("TORO/Reach-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (PROPRIO_DIM + 7,) and env.spec.max_episode_steps == 150
    u = env.unwrapped
    assert u.data.site(C.CHAIN_TIP).xpos[2] < u.episode.scene.table_height
    env.close()
    assert "TORO/Reach-v1" in toro_envs.ENV_IDS
    with pytest.raises(ValueError, match="start='sit' is not valid"):
        gym.make("TORO/Reach-v1", start="sit")


def _goal_yaw(env) -> float:
    """The goal's yaw from the robot's heading [rad]."""
    u = env.unwrapped
    g = u.goal
    return float(np.angle(np.exp(1j * (np.arctan2(g[1, 0], g[0, 0]) - u.episode.base_se2[2]))))


def _run_target_policy(env, seed: int) -> dict:
    """One episode of the scripted ``target`` policy: the last step's info."""
    env.reset(seed=seed)
    while True:
        _, _, terminated, truncated, info = env.step(target_action(env))
        if terminated or truncated:
            return info


def test_reach_v2_goals_turn_toward_the_body_and_the_controller_holds_them() -> None:
    """v2 draws goal yaws in [0, 0.6] rad (v1 in +/-0.6) and observes the goal relative to the hand target;
    moving the hand target straight to the goal ends every v2 episode inside the tolerance, while a v1 goal
    turned outward (seed 5000, -0.51 rad) leaves the hand short, the arm stopped by the body: r_shoulder_abd at
    its lower limit or (with the self-contact pairs of issue 14) the forearm on the torso, the cause v2 removes."""
    v1, v2 = gym.make("TORO/Reach-v1"), gym.make("TORO/Reach-v2")
    yaws = {}
    for name, env in (("v1", v1), ("v2", v2)):
        yaws[name] = []
        for seed in range(8):
            env.reset(seed=seed)
            yaws[name].append(_goal_yaw(env))
    assert min(yaws["v2"]) >= 0.0 and max(yaws["v2"]) <= 0.6 and min(yaws["v1"]) < -0.1
    assert v2.observation_space.shape == (PROPRIO_DIM + 19,) and v2.spec.max_episode_steps == 100
    obs, _ = v2.reset(seed=3)
    target = v2.unwrapped.targets.hands[0]
    np.testing.assert_allclose(obs[-6:-3], obs[PROPRIO_DIM : PROPRIO_DIM + 3] - target[:3, 3], atol=1e-12)
    rot_err = Rotation.from_quat(obs[PROPRIO_DIM + 3 : PROPRIO_DIM + 7], scalar_first=True)
    np.testing.assert_allclose(obs[-3:], (rot_err * Rotation.from_matrix(target[:3, :3]).inv()).as_rotvec(), atol=1e-6)
    for seed in (5000, 5001, 5002):
        info = _run_target_policy(v2, seed)
        assert info["is_success"] and info["termination"] is None, (seed, info["distance"], info["angle"])
    info = _run_target_policy(v1, 5000)
    u = v1.unwrapped
    abd = u.model.joint("r_shoulder_abd")
    assert _goal_yaw(v1) < -0.4 and not info["is_success"] and info["distance"] > 0.03
    touching = {frozenset((u.model.geom(int(c.geom[0])).name, u.model.geom(int(c.geom[1])).name))
                for c in u.data.contact[: u.data.ncon]}
    assert u.data.qpos[abd.qposadr[0]] - abd.range[0] < 0.01 or frozenset(("r_forearm_col", "torso_col")) in touching
    with pytest.raises(ValueError, match="goal_yaw"):
        gym.make("TORO/Reach-v2", goal_yaw=(0.6, 0.0))
    v1.close()
    v2.close()


def test_reach_v3_is_v2_with_a_steeper_orientation_reward() -> None:
    """v3 has v2's goals and observations; its orientation term is ``w_rot (1 - tanh(angle / 0.2 rad))`` with
    ``w_rot`` = 1 (v2: ``0.5 (1 - angle / pi)``), read back from the step's reward terms."""
    v2, v3 = gym.make("TORO/Reach-v2"), gym.make("TORO/Reach-v3")
    obs2, _ = v2.reset(seed=4)
    obs3, _ = v3.reset(seed=4)
    np.testing.assert_allclose(obs3, obs2, atol=1e-12)
    action = np.zeros(v2.action_space.shape)
    _, r2, _, _, info2 = v2.step(action)
    _, r3, _, _, info3 = v3.step(action)
    angle = info3["angle"]
    assert angle == pytest.approx(info2["angle"], abs=1e-12) and angle > 0.05
    assert info2["reward_terms"]["orientation"] == pytest.approx(0.5 * (1 - angle / np.pi), rel=1e-12)
    assert info3["reward_terms"]["orientation"] == pytest.approx(1 - np.tanh(angle / 0.2), rel=1e-12)
    assert r3 - info3["reward_terms"]["orientation"] == pytest.approx(r2 - info2["reward_terms"]["orientation"])
    with pytest.raises(ValueError, match="rot_scale"):
        gym.make("TORO/Reach-v3", rot_scale=0.0)
    v2.close()
    v3.close()


def _goal_in_pelvis(env) -> np.ndarray:
    """The goal's position in the frame of the robot's base (x ahead, y left) [m]."""
    u = env.unwrapped
    return (np.linalg.inv(se2_to_matrix(*u.episode.base_se2)) @ u.goal)[:3, 3]


def test_reach_v4_keeps_goals_where_the_forearm_clears_the_torso() -> None:
    """v4 is v3 with goals at least 15 cm right of the midline: v3's seed 1001 (10 cm right of it, palm down)
    leaves the hand target at the goal but the hand 2.7 cm short, the right forearm pressed on the torso; v4's goal
    of the same seed lies farther right and the same policy reaches it."""
    v3, v4 = gym.make("TORO/Reach-v3"), gym.make("TORO/Reach-v4")
    ys = []
    for seed in range(8):
        v4.reset(seed=seed)
        ys.append(_goal_in_pelvis(v4)[1])
    assert -0.30 <= min(ys) and max(ys) <= -0.15 and v4.observation_space == v3.observation_space
    info = _run_target_policy(v3, 1001)
    u = v3.unwrapped
    touching = {frozenset((u.model.geom(int(c.geom[0])).name, u.model.geom(int(c.geom[1])).name))
                for c in u.data.contact[: u.data.ncon]}
    assert _goal_in_pelvis(v3)[1] > -0.15 and not info["is_success"] and info["distance"] > 0.02
    assert frozenset(("r_forearm_col", "torso_col")) in touching
    info = _run_target_policy(v4, 1001)
    assert info["is_success"] and info["termination"] is None, (info["distance"], info["angle"])
    for zone in (((0.30, 0.45), (-0.30, 0.0)), ((0.45, 0.30), (-0.30, -0.15)), "x"):
        with pytest.raises(ValueError, match="goal_zone"):
            gym.make("TORO/Reach-v4", goal_zone=zone)
    v3.close()
    v4.close()
