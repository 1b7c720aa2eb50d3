"""TORO/Reach-v1 against v0: the raised start and the goal error in the observation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import toro_envs
from toro_envs import constants as C
from toro_envs.envs.base import PROPRIO_DIM
from toro_envs.envs.tabletop import READY_CLEARANCE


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
