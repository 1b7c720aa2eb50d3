"""``make demo``: the scripted expert in ``TORO/GraspReposition-v1``, where it walks to its new base, with a video.

Runs ``--episodes`` seeded episodes of ``TORO/GraspReposition-v1`` (the robot starts where the object
is out of reach, chooses a base by Algorithm 1, walks there under the balancing controller, looks
again and grasps) through :mod:`expert.evaluate` (table, plot, rows), then records the first of them
(seed 0, the same episode: the expert is repeatable) into ``walk_seed0.mp4``: one frame every
``VIDEO_STRIDE`` env steps, played at ``VIDEO_FPS``, so that a 30 s episode is a few hundred frames
and the rendering stays a small part of the demo's time.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import gymnasium as gym
import numpy as np

from expert.evaluate import main as evaluate

ENV_ID = "TORO/GraspReposition-v1"
#: Env steps per video frame (20 ms steps: a frame every 0.1 s of simulated time).
VIDEO_STRIDE = 5
#: Frame rate of the video [1/s] (with ``VIDEO_STRIDE`` 5: twice real time).
VIDEO_FPS = 20


class StrideVideo(gym.Wrapper):
    """Keeps one rendered frame every ``stride`` env steps (and the reset's); :meth:`save` writes them.

    Args:
        env: an env made with ``render_mode="rgb_array"``.
        stride: env steps per frame (>= 1).
    """

    def __init__(self, env: gym.Env, stride: int = VIDEO_STRIDE) -> None:
        if env.render_mode != "rgb_array":
            raise ValueError(f"StrideVideo needs render_mode='rgb_array', got {env.render_mode!r}")
        if not (isinstance(stride, int) and stride >= 1):
            raise ValueError(f"stride must be an integer >= 1 (env steps per frame), got {stride!r}")
        super().__init__(env)
        self.stride, self.frames, self._steps = stride, [], 0

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self.frames, self._steps = [self.env.render()], 0
        return out

    def step(self, action):
        out = self.env.step(action)
        self._steps += 1
        if self._steps % self.stride == 0 or out[2] or out[3]:
            self.frames.append(self.env.render())
        return out

    def save(self, path: Path, fps: int = VIDEO_FPS) -> Path:
        """Writes the frames as an MP4 (moviepy, as Gymnasium's ``RecordVideo``); the path."""
        from moviepy import ImageSequenceClip

        if not self.frames:
            raise ValueError("no frames to save: reset and step the env first")
        path.parent.mkdir(parents=True, exist_ok=True)
        ImageSequenceClip([np.asarray(f) for f in self.frames], fps=fps).write_videofile(str(path), logger=None)
        return path


def record(path: Path, seed: int = 0) -> tuple[Path, int, bool]:
    """One expert episode of ``ENV_ID`` (``seed``) into the video ``path``: (path, frames, success)."""
    import toro_envs  # noqa: F401  (registers the ids)
    from expert.policy import GraspExpert

    env = StrideVideo(gym.make(ENV_ID, obs_mode="pointcloud", action_mode="wbc_setpoint", camera_fps=None,
                               render_mode="rgb_array"))
    log = GraspExpert(env).run(seed)
    try:
        return env.save(path), len(env.frames), log.success
    finally:
        env.close()


def main() -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen, unless the caller chose a backend (before MuJoCo's import)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/demo"))
    ap.add_argument("--episodes", type=int, default=2)
    args = ap.parse_args()
    evaluate(["--env", ENV_ID, "--episodes", str(args.episodes), "--seed", "0", "--out", str(args.out)])
    out = args.out.resolve()
    video, frames, success = record(out / "walk_seed0.mp4")
    print(f"table:  {out / 'table.md'}")
    print(f"plot:   {out / 'success_by_kind.png'}")
    print(f"video:  {video} ({frames} frames, seed 0, success {success})")
    print(f"rows:   {out / 'results.csv'}")


if __name__ == "__main__":
    main()
