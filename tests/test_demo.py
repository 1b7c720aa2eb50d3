"""``make demo``'s video wrapper (expert/demo.py): one frame every ``stride`` env steps, written as MP4."""

from __future__ import annotations

import gymnasium as gym
import pytest

import toro_envs  # noqa: F401  (registers the ids)
from expert.demo import StrideVideo


def test_stride_video_keeps_every_stride_th_frame_and_writes_an_mp4(tmp_path) -> None:
    env = StrideVideo(gym.make("TORO/Balance-v0", render_mode="rgb_array", width=160, height=120), stride=5)
    env.reset(seed=0)
    for _ in range(12):
        env.step(env.action_space.sample())
    # the reset's frame and those after steps 5 and 10
    assert len(env.frames) == 3
    assert env.frames[0].shape == (120, 160, 3)
    assert env.frames[1].std() > 0  # a rendered image, not a blank one
    path = env.save(tmp_path / "walk.mp4", fps=10)
    env.close()
    assert path.exists() and path.stat().st_size > 1000


def test_stride_video_refuses_bad_settings(tmp_path) -> None:
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        StrideVideo(gym.make("TORO/Balance-v0"))
    with pytest.raises(ValueError, match="stride must be an integer >= 1"):
        StrideVideo(gym.make("TORO/Balance-v0", render_mode="rgb_array", width=160, height=120), stride=0)
    env = StrideVideo(gym.make("TORO/Balance-v0", render_mode="rgb_array", width=160, height=120))
    with pytest.raises(ValueError, match="no frames to save"):
        env.save(tmp_path / "none.mp4")
    env.close()
