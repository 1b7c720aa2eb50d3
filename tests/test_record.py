"""Expert demonstrations as Minari datasets (expert.record) and behaviour cloning on them (train.bc):
a tiny dataset is recorded, loaded with minari, replayed, and fed to the BC trainer for one epoch."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

pytest.importorskip("minari")
import minari  # noqa: E402

import toro_envs  # noqa: F401, E402
from expert.record import (  # noqa: E402
    FlatSetpoint,
    build_datasets,
    episode_seeds,
    pointcloud_id,
    record,
    staged_seeds,
)
from train.bc import BCConfig, evaluate_bc, load_demos, train_bc  # noqa: E402

ENV = "TORO/Grasp-v0"
DATASET = "toro/grasp/test-v0"
POINTS = 64
SEED = 0


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root / "datasets"))
        staging = root / "staging"
        assert record(ENV, [SEED], staging, points=POINTS) == [SEED]
        state, cloud = build_datasets(ENV, DATASET, staging, [SEED])
        yield {"staging": staging, "state": state, "cloud": cloud}


def test_dataset_loads_with_minari(datasets):
    data = minari.load_dataset(DATASET)
    assert data.total_episodes == 1
    ep = next(data.iterate_episodes())
    assert episode_seeds(data) == [SEED]
    assert ep.actions.shape == (len(ep.rewards), 31)
    assert ep.observations.shape == (len(ep.rewards) + 1, data.observation_space.shape[0])
    assert ep.infos["is_success"].shape == (len(ep.rewards) + 1,)
    assert ep.terminations[-1] or ep.truncations[-1]
    cloud = next(minari.load_dataset(pointcloud_id(DATASET)).iterate_episodes())
    assert cloud.observations["points"].dtype == np.float16
    assert cloud.observations["points"].shape == (len(ep.rewards) + 1, POINTS, 3)
    assert cloud.observations["mask"].any()
    np.testing.assert_array_equal(cloud.actions, ep.actions)


def test_recording_resumes(datasets):
    assert staged_seeds(datasets["staging"]) == {SEED}
    assert record(ENV, [SEED], datasets["staging"], points=POINTS) == []  # nothing left to record


def test_stored_actions_replay_the_expert(datasets):
    """The flat setpoints, replayed in the learner's env, give the recorded states and outcome."""
    ep = next(minari.load_dataset(DATASET).iterate_episodes())
    env = FlatSetpoint(gym.make(ENV, obs_mode="state", action_mode="wbc_setpoint"))
    obs, _ = env.reset(seed=SEED)
    np.testing.assert_allclose(obs, ep.observations[0], atol=1e-9)
    for action in ep.actions:
        obs, _, _, _, info = env.step(action)
    env.close()
    np.testing.assert_allclose(obs, ep.observations[-1], atol=1e-6)
    assert info["is_success"] == bool(ep.infos["is_success"][-1])


def test_bc_trains_one_epoch_and_rolls_out(datasets):
    demos = load_demos(DATASET, 1, successful_only=False)
    with pytest.raises(ValueError, match="fewer than"):
        load_demos(DATASET, 2, successful_only=False)
    untrained, _ = train_bc(demos["obs"], demos["actions"], BCConfig(epochs=0))
    policy, losses = train_bc(demos["obs"], demos["actions"], BCConfig(epochs=1, batch_size=32))
    assert len(losses) == 1 and np.isfinite(losses[0])

    def mse(p):
        x = (torch.as_tensor(demos["obs"], dtype=torch.float32) - p.obs_mean) / p.obs_std
        y = (torch.as_tensor(demos["actions"], dtype=torch.float32) - p.act_mean) / p.act_std
        with torch.no_grad():
            return torch.nn.functional.mse_loss(p(x), y).item()

    assert mse(policy) < 0.5 * mse(untrained)
    result = evaluate_bc(policy, demos["env_spec"], episodes=1, seed=10**5)
    assert result["episodes"] == 1 and sum(result["endings"].values()) == 1 and result["mean_length"] >= 1
