"""The head camera: its frame rate in the observations, and depth-only rendering (issue 17, item 5)."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from scipy.spatial import cKDTree

import toro_envs  # noqa: F401
from toro_envs import constants as C
from toro_envs.envs.base import FLOOR_CLEARANCE
from toro_envs.sensors import (
    CLOUD_RENDERINGS,
    XTION_FPS,
    CloudRendering,
    DepthNoise,
    FrameClock,
    HeadCamera,
    noisy_depth,
)

#: Simulated time over which the camera rate is counted [s].
RATE_WINDOW = 1.0
#: Allowed difference of the number of fresh frames in RATE_WINDOW from fps x RATE_WINDOW [frames].
RATE_TOLERANCE = 1


def _capture_steps(fps_num: int, fps_den: int, dt_ms: int, steps: int) -> set[int]:
    """The steps 0..steps at which a camera of fps_num / fps_den Hz captures, at the first step at or after
    each tick k / fps, counted in integers: tick k is at k * 1000 * fps_den / fps_num ms, its step is
    ceil(tick / dt_ms)."""
    out, k = set(), 0
    while True:
        step = -(-k * 1000 * fps_den // (fps_num * dt_ms))
        if step > steps:
            return out
        out.add(step)
        k += 1


@pytest.mark.parametrize(("fps_num", "fps_den", "dt_ms"), [(30, 1, 20), (20, 1, 20), (50, 1, 20), (100, 3, 10),
                                                           (200, 1, 20)])
def test_frame_clock_captures_at_the_first_step_after_each_tick(fps_num: int, fps_den: int, dt_ms: int) -> None:
    clock = FrameClock(fps_num / fps_den, dt_ms / 1000)
    steps = 300
    got = set()
    for step in range(steps + 1):
        if step == 0 or clock.due(step):  # the env captures at reset whatever the clock
            clock.captured(step)
            got.add(step)
        assert clock.age(step) == pytest.approx((step - max(got)) * dt_ms / 1000, abs=1e-12)
    assert got == _capture_steps(fps_num, fps_den, dt_ms, steps)


def test_frame_clock_checks_its_rate() -> None:
    for bad in (0.0, -30.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="frame rate"):
            FrameClock(bad, 0.02)
    clock = FrameClock(None, 0.02)
    assert not any(clock.due(step) for step in range(1000))
    with pytest.raises(ValueError, match="no frame captured"):
        clock.age(3)


@pytest.mark.parametrize("rendering", ["exact", "fast"])
def test_pointcloud_observations_follow_the_camera_rate(rendering: str) -> None:
    """Over 1 s of simulated time a fresh cloud comes 30 +- 1 times, at the expected capture times, and the
    observation between two captures is the previous frame, bit for bit."""
    env = gym.make("TORO/Grasp-v0", obs_mode="pointcloud", pointcloud_size=1024, pointcloud_rendering=rendering)
    assert env.unwrapped.camera_fps == XTION_FPS
    obs, _ = env.reset(seed=2)
    env.action_space.seed(2)
    dt = env.unwrapped.dt
    steps = int(round(RATE_WINDOW / dt))
    assert obs["frame_age"][0] == 0.0 and env.observation_space.contains(obs)
    fresh, last = [], obs
    for step in range(1, steps + 1):
        obs, *_ = env.step(env.action_space.sample())
        age = obs["frame_age"][0]
        capture_step = step - age / dt
        assert capture_step == pytest.approx(round(capture_step), abs=1e-9) and age >= 0
        if age == 0:
            fresh.append(step)
            assert not np.array_equal(obs["points"], last["points"]), f"step {step}: a fresh frame like the last"
        else:
            assert round(capture_step) == (fresh[-1] if fresh else 0)
            for key in ("points", "mask"):
                np.testing.assert_array_equal(obs[key], last[key], err_msg=f"step {step}: {key} is not the last frame")
        last = obs if age == 0 else last
    env.close()
    assert abs(len(fresh) - XTION_FPS * RATE_WINDOW) <= RATE_TOLERANCE, f"{len(fresh)} fresh frames in {RATE_WINDOW} s"
    assert set(fresh) == _capture_steps(30, 1, 20, steps) - {0}


def test_rgbd_observations_follow_the_camera_rate_and_a_frame_comes_after_reset() -> None:
    env = gym.make("TORO/Reach-v0", obs_mode="rgbd", camera_fps=10.0)
    obs, _ = env.reset(seed=1)
    env.action_space.seed(1)
    first = obs
    for step in range(1, 6):  # 10 Hz at 20 ms: the next frame at step 5
        obs, *_ = env.step(env.action_space.sample())
        assert obs["frame_age"][0] == pytest.approx(0.0 if step == 5 else step * 0.02, abs=1e-12)
        same = np.array_equal(obs["depth"], first["depth"]) and np.array_equal(obs["rgb"], first["rgb"])
        assert same == (step < 5), f"step {step}"
    obs, _ = env.reset(seed=1)
    assert obs["frame_age"][0] == 0.0
    np.testing.assert_array_equal(obs["depth"], first["depth"])  # same seed, same first frame
    env.close()


def test_without_a_rate_frames_come_at_reset_only_and_head_pointcloud_renders_on_demand() -> None:
    env = gym.make("TORO/Grasp-v0", obs_mode="pointcloud", camera_fps=None, pointcloud_size=512)
    obs0, _ = env.reset(seed=4)
    u = env.unwrapped
    a = env.action_space.sample() * 0
    for step in range(1, 4):
        obs, *_ = env.step(a)
        np.testing.assert_array_equal(obs["points"], obs0["points"])
        assert obs["frame_age"][0] == pytest.approx(step * u.dt)
    cloud1, _ = u.head_pointcloud(None)
    cloud2, _ = u.head_pointcloud(None)
    assert len(cloud1) > 1000 and not np.array_equal(cloud1, cloud2)  # two frames, two noise draws
    obs, *_ = env.step(a)
    np.testing.assert_array_equal(obs["points"], obs0["points"])  # the observation's frame is unchanged
    env.close()


def test_a_bad_camera_rate_is_refused() -> None:
    with pytest.raises(ValueError, match="frame rate"):
        gym.make("TORO/Reach-v0", obs_mode="pointcloud", camera_fps=0.0)


def _plain_renderer(model: mujoco.MjModel) -> mujoco.Renderer:
    """MuJoCo's Renderer on the model's own offscreen buffer (1280 x 960, multisampled): what the head
    camera rendered with before the depth-only path."""
    renderer = mujoco.Renderer(model, 240, 320)
    flags = renderer.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    renderer.enable_depth_rendering()
    return renderer


@pytest.mark.parametrize("env_id", ["TORO/Grasp-v0", "TORO/GraspReposition-v0"])
def test_depth_only_rendering_gives_the_same_cloud(env_id: str) -> None:
    """A depth-only camera (small buffer, no multisampling) gives the same depth images and clouds as the
    colour camera and as MuJoCo's plain renderer, for the same state and noise seed. Every renderer is
    made once and renders every frame: a renderer's first frame differs from its later ones by a float32
    ulp on many pixels (MuJoCo's), and the env's camera is made once per scene too."""
    env = gym.make(env_id, obs_mode="state")
    env.reset(seed=7)
    env.action_space.seed(7)
    u = env.unwrapped
    noise = DepthNoise()
    cameras = {"depth_only": HeadCamera(u.model, C.HEAD_CAMERA, color=False),
               "color": HeadCamera(u.model, C.HEAD_CAMERA, color=True)}
    plain_renderer = _plain_renderer(u.model)
    for _ in range(3):
        for _ in range(10):
            env.step(env.action_space.sample())
        plain_renderer.update_scene(u.data, camera=C.HEAD_CAMERA)
        plain = noisy_depth(plain_renderer.render().astype(np.float64), noise, np.random.default_rng(11))
        clouds = {}
        for name, camera in cameras.items():
            rng = np.random.default_rng(11)
            depth = camera.depth(u.data, noise, rng)
            np.testing.assert_array_equal(depth, plain, err_msg=f"{name} depth differs from the plain renderer's")
            clouds[name] = camera.points(u.data, depth, noise, rng, min_z=0.02)
        assert len(clouds["color"]) > 1000 and np.all(clouds["color"][:, 2] > 0.02)
        np.testing.assert_array_equal(clouds["depth_only"], clouds["color"])
    with pytest.raises(ValueError, match="color=True"):
        cameras["depth_only"].rgb(u.data)
    for renderer in (*cameras.values(), plain_renderer):
        renderer.close()
    env.close()


#: Largest distance of a sampled noise-free point from the exact noise-free cloud's nearest point [m]
#: (the same pixel's point by the same formula, stored as float32: rounding only).
SAME_POINT = 1e-6
#: Largest median distance of a noisy sampled point from the noise-free cloud [m]: the Xtion's noise is a
#: few millimetres at the table's 1 m (axial 1.3 mm, 3 mm depth steps, 0.8 px lateral about 2.5 mm).
NOISY_MEDIAN = 0.006


def test_sampled_points_are_pixels_of_the_exact_cloud_with_the_sensor_noise() -> None:
    """Without noise every sampled point is a point of the exact cloud (floor removed, fixed size, seeded);
    with noise the points move by the sensor's millimetres, not more, and differ from the noise-free ones."""
    env = gym.make("TORO/Grasp-v0", obs_mode="state")
    env.reset(seed=3)
    u = env.unwrapped
    camera = HeadCamera(u.model, C.HEAD_CAMERA, color=False)
    exact = camera.points(u.data, camera.depth(u.data, None, np.random.default_rng(0)), None,
                          np.random.default_rng(0), min_z=FLOOR_CLEARANCE)
    tree = cKDTree(exact)
    n = 2048
    clean, mask = camera.sampled_points(u.data, n, None, np.random.default_rng(5), min_z=FLOOR_CLEARANCE)
    assert clean.shape == (n, 3) and clean.dtype == np.float32 and mask.all()
    assert tree.query(clean)[0].max() < SAME_POINT
    assert len(np.unique(clean, axis=0)) == n and np.all(clean[:, 2] > FLOOR_CLEARANCE)
    again, _ = camera.sampled_points(u.data, n, None, np.random.default_rng(5), min_z=FLOOR_CLEARANCE)
    np.testing.assert_array_equal(clean, again)
    noisy, _ = camera.sampled_points(u.data, n, DepthNoise(), np.random.default_rng(5), min_z=FLOOR_CLEARANCE)
    moved = tree.query(noisy)[0]
    assert np.median(moved) < NOISY_MEDIAN and np.mean(moved > 1e-4) > 0.5
    everything, mask = camera.sampled_points(u.data, len(exact) + 100, None, np.random.default_rng(5),
                                             min_z=FLOOR_CLEARANCE)
    assert abs(int(mask.sum()) - len(exact)) <= 1e-3 * len(exact)  # all candidates, zero-padded
    assert np.all(everything[~mask] == 0)
    camera.close()
    env.close()


def test_fast_rendering_keeps_the_models_primitives_and_checks_its_settings() -> None:
    env = gym.make("TORO/Reach-v0", obs_mode="pointcloud", pointcloud_rendering="fast", pointcloud_size=256)
    obs, _ = env.reset(seed=1)
    quality = env.unwrapped.model.vis.quality
    assert (quality.numslices, quality.numstacks) == (28, 16)  # put back after the coarse camera was made
    assert env.observation_space.contains(obs) and obs["mask"].all()
    assert np.all(obs["points"][:, 2] > FLOOR_CLEARANCE - NOISY_MEDIAN)
    env.close()
    assert CLOUD_RENDERINGS["exact"] == CloudRendering()
    with pytest.raises(ValueError, match="pointcloud_rendering"):
        gym.make("TORO/Reach-v0", obs_mode="pointcloud", pointcloud_rendering="quick")
    with pytest.raises(ValueError, match="primitive_slices"):
        CloudRendering(primitive_slices=2)
    with pytest.raises(ValueError, match="8 x 8"):
        CloudRendering(4, 4)
