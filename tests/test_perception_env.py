"""Perception on clouds rendered by the env's head camera (not only synthetic ones)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import toro_envs  # noqa: F401
from expert.perception import parse_scene


@pytest.mark.parametrize("seed", [0, 1, 4])  # sphere on the round table, cylinder, box
def test_head_camera_cloud_is_parsed(seed: int) -> None:
    env = gym.make("TORO/Grasp-v0", obs_mode="pointcloud")
    env.reset(seed=seed)
    u = env.unwrapped
    points, _ = u.head_pointcloud(None)
    camera = u.data.cam_xpos[u.model.camera("head_rgbd").id]
    result = parse_scene(points, viewpoint=camera)
    # The referee compares with the truth the expert never sees.
    truth = u.object_spec
    centre = u.data.xpos[u.object_body]
    assert result.plane is not None
    assert abs(-result.plane.offset / result.plane.normal[2] - u.episode.scene.table_height) < 0.01
    found = min(result.objects, key=lambda o: np.linalg.norm(o.pose[:3, 3] - centre))
    assert found.kind == truth.kind
    assert np.linalg.norm(found.pose[:3, 3] - centre) < 0.01
    if truth.kind == "box":  # extents in any order (the fitted frame sorts them)
        np.testing.assert_allclose(np.sort(found.size[:2]), np.sort(truth.size[:2]), atol=0.01)
        assert found.size[2] == pytest.approx(truth.size[2], abs=0.005)
    else:
        np.testing.assert_allclose(found.size, truth.size, atol=0.005)
    env.close()
