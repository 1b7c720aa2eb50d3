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
from toro_envs.locomotion import GOAL_CONTACT
from toro_envs.spatial import quat_wxyz

ENV_IDS = list(toro_envs.ENV_IDS)
#: The ids of the long checks (the API checkers, 500 random steps): TORO/ApproachGrasp-v0 is
#: GraspRepositionEnv with another start and a longer walk range (its start: tests/test_approach.py);
#: GraspReposition-v1 runs these checks with the same class and walking (about 2 min saved).
#: TORO/GraspClutter-v1 is GraspClutter-v0 with GraspReposition-v1's walking (tests/test_clutter.py).
LONG_CHECK_IDS = [i for i in ENV_IDS if i not in ("TORO/ApproachGrasp-v0", "TORO/GraspClutter-v1")]


def _actions(env: gym.Env, n: int, seed: int) -> list:
    env.action_space.seed(seed)
    return [env.action_space.sample() for _ in range(n)]


@pytest.mark.parametrize("env_id", LONG_CHECK_IDS)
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


@pytest.mark.parametrize("env_id", LONG_CHECK_IDS)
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


def test_bad_numbers_and_reset_options_name_the_argument() -> None:
    """A NaN, a wrong sign or a non-integer index is an error naming the argument (they passed before: a
    NaN leash was no leash, a NaN weight a NaN reward, start_base 2.5 the base 2, a NaN table height an
    error about the object's pose)."""
    for env_id, kwargs, match in [
            ("TORO/Reach-v0", {"settle_time": float("nan")}, r"settle_time must be a finite number >= 0 \[s\]"),
            ("TORO/Reach-v0", {"hand_step": float("nan")}, "hand_step"),
            ("TORO/Reach-v0", {"target_leash": -1.0}, r"target_leash must be a finite number > 0 \[m\]"),
            ("TORO/Reach-v0", {"width": 0}, "width"),
            ("TORO/Reach-v0", {"pos_tol": -0.02}, "pos_tol"),
            ("TORO/Balance-v0", {"w_com": float("nan")}, "w_com must be a finite number >= 0"),
            ("TORO/Grasp-v0", {"lift_height": 0.0}, "lift_height"),
            ("TORO/Grasp-v0", {"table_height": 0.9}, r"table_height must be \(min, max\)"),  # was a TypeError
            ("TORO/GraspReposition-v0", {"base_range": float("nan")}, "base_range"),
            ("TORO/GraspReposition-v0", {"positioning_error": float("nan")}, "positioning_error must be a finite"),
            ("TORO/GraspReposition-v0", {"relocate_settle": -0.5}, "relocate_settle must be a finite")]:
        with pytest.raises(ValueError, match=match):
            gym.make(env_id, **kwargs)
    env = gym.make("TORO/Grasp-v0")
    for options, match in [({"table_height": float("nan")}, r"options\['table_height'\] must be a height within"),
                           ({"table_height": 3.0}, r"within \[0.5, 1.2\] m, got 3.0"),
                           ({"start_base": 2.5}, r"an int\) in \[0, \d+\], got 2.5"),
                           ({"start_base": "1"}, "an int")]:
        with pytest.raises(ValueError, match=match):
            env.reset(seed=0, options=options)
    env.reset(seed=0, options={"table_height": 0.9, "start_base": np.int64(0)})
    assert env.unwrapped.episode.scene.table_height == 0.9
    env.close()


def test_bad_setpoint_actions_raise_and_change_nothing() -> None:
    env = gym.make("TORO/Grasp-v0", action_mode="wbc_setpoint")
    env.reset(seed=0)
    u = env.unwrapped
    t = u.targets
    hold = {"com": t.com.copy(), "com_quat": quat_wxyz(t.base_rot), "hand_pos": t.hands[0][:3, 3].copy(),
            "hand_quat": quat_wxyz(t.hands[0][:3, :3]), "hand_vel": np.zeros(6), "posture": t.posture[u._chain_idx],
            "grip": np.zeros(1), "gaze": u.gaze_point()}
    qpos = u.data.qpos.copy()
    for change, match in [({"base_pose": np.zeros(3), "relocate": np.ones(1)}, r"\['base_pose', 'relocate'\] that "
                                                                              "GraspEnv does not take"),
                          ({"com": np.array([np.nan, 0.0, 1.0])}, r"action\['com'\] contains NaN"),
                          ({"hand_quat": np.zeros(4)}, "quaternion must not be zero"),
                          ({"posture": np.zeros(6)}, "shape")]:
        with pytest.raises(ValueError, match=match):
            env.step({**hold, **change})
        assert u.targets is t and np.array_equal(u.data.qpos, qpos)
    with pytest.raises(ValueError, match=r"misses keys \['grip'\]"):
        env.step({k: v for k, v in hold.items() if k != "grip"})
    env.step(hold)
    assert np.all(np.isfinite(u.data.ctrl))
    env.close()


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
    env = gym.make(env_id, obs_mode=mode, camera_fps=None)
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
    assert "table" in info["relocation_refusal"]  # the reason names what the robot would touch
    assert info["relocation_refusal_kind"] == GOAL_CONTACT  # and its kind, for programs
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


# --- reward terms against quantities computed here from the simulator --------------------------------
def _rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.spatial.transform import Rotation

    return float(Rotation.from_matrix(a @ b.T).magnitude())


@pytest.mark.parametrize("tolerance", [(0.02, 0.2), (10.0, 4.0)])
def test_reach_reward_terms(tolerance: tuple[float, float]) -> None:
    """Distance 1 - tanh(d / 0.2 m) of the hand site from the goal of the observation, orientation,
    success (every step with a huge tolerance, none with the default) and alive."""
    env = gym.make("TORO/Reach-v0", pos_tol=tolerance[0], rot_tol=tolerance[1])
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    goal_pos = obs[toro_envs.envs.base.PROPRIO_DIM :][:3].copy()
    goal_rot = toro_envs.envs.base.quat_to_mat(obs[toro_envs.envs.base.PROPRIO_DIM :][3:7])
    for a in _actions(env, 5, 3):
        _, reward, _, _, info = env.step(a)
        tcp = u.data.site(C.CHAIN_TIP)
        dist = float(np.linalg.norm(tcp.xpos - goal_pos))
        angle = _rotation_angle(tcp.xmat.reshape(3, 3), goal_rot)
        expected = {"distance": 1.0 - math.tanh(dist / 0.2), "orientation": 0.1 * (1.0 - angle / math.pi),
                    "success": float(dist < tolerance[0] and angle < tolerance[1]), "alive": 0.1}
        assert info["reward_terms"] == pytest.approx(expected, abs=1e-7)
        assert reward == pytest.approx(sum(expected.values()), abs=1e-7)
    assert info["is_success"] == (tolerance[0] > 1)


def _touching(d, geom: int, names: set[str], m) -> bool:
    pairs = [(c.geom1, c.geom2) for c in d.contact[: d.ncon]]
    return any(geom in p and m.geom(p[0] if p[1] == geom else p[1]).name in names for p in pairs)


@pytest.mark.parametrize("env_id", ["TORO/Grasp-v0", "TORO/GraspReposition-v0"])
def test_grasp_reward_terms(env_id: str) -> None:
    """Reach 1 - tanh(|tcp - object| / 0.2 m), grasp (thumb and a finger on the object), lift (while
    grasped), success; GraspReposition's relocation -0.5 exactly in the steps that relocated."""
    env = gym.make(env_id)
    env.reset(seed=2)
    u = env.unwrapped
    m, d = u.model, u.data
    name = u.episode.scene.object_bodies[0]
    rest = d.body(name).xpos[2]
    geom = m.geom(f"{name}_geom").id
    thumb = {f"r_thumb_{p}_col" for p in ("prox", "dist")}
    fingers = {f"r_{f}_{p}_col" for f in C.FINGERS[1:] for p in ("prox", "dist")} | {"r_palm_pad"}
    relocations, relocated_steps = 0, 0
    for a in _actions(env, 40, 4):
        _, reward, terminated, _, info = env.step(a)
        grasped = _touching(d, geom, thumb, m) and _touching(d, geom, fingers, m)
        lift = d.body(name).xpos[2] - rest
        expected = {"reach": 1.0 - math.tanh(np.linalg.norm(d.site(C.CHAIN_TIP).xpos - d.body(name).xpos) / 0.2),
                    "grasp": 0.5 * grasped, "lift": 2.0 * float(np.clip(lift / 0.1, 0, 1)) * grasped, "success": 0.0}
        if env_id == "TORO/GraspReposition-v0":
            moved = info["relocations"] - relocations
            relocations, relocated_steps = info["relocations"], relocated_steps + moved
            expected["relocation"] = -0.5 * moved
        assert info["reward_terms"] == pytest.approx(expected, abs=1e-7)
        assert reward == pytest.approx(sum(expected.values()), abs=1e-7)
        if terminated:
            break
    if env_id == "TORO/GraspReposition-v0":
        assert relocated_steps > 0  # the random triggers did relocate (else the check above saw only zeros)


def test_balance_reward_terms() -> None:
    """CoM term from the sole corners of the feet on the floor, posture from the stand keyframe."""
    env = gym.make("TORO/Balance-v0")
    env.reset(seed=3)
    u = env.unwrapped
    m, d = u.model, u.data
    stand = m.key("stand").qpos
    adr = [m.joint(j).qposadr[0] for j in C.BODY_JOINTS]
    for a in _actions(env, 5, 5):
        _, reward, _, _, info = env.step(a)
        feet = [s for s in C.SIDES if _touching(d, m.geom("floor").id, {f"{s}_foot_col"}, m)]
        corners = np.array([d.site(f"{s}_sole_{c}").xpos[:2] for s in feet for c in ("fl", "fr", "bl", "br")])
        com = d.subtree_com[m.body("pelvis").id][:2]
        expected = {"alive": 1.0, "com": -100.0 * float(np.sum((com - corners.mean(axis=0)) ** 2)),
                    "posture": -0.1 * float(np.sum((d.qpos[adr] - stand[adr]) ** 2)),
                    "action": -0.01 * float(np.sum(np.clip(a, -1, 1) ** 2))}
        assert len(feet) == 2
        assert info["reward_terms"] == pytest.approx(expected, abs=1e-7)
        assert reward == pytest.approx(sum(expected.values()), abs=1e-7)


def test_named_thresholds_change_the_outcome() -> None:
    """``fall_height`` ends the episode, ``upright_height`` decides Balance's success."""
    env = gym.make("TORO/Balance-v0")
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert not terminated and info["is_success"]
    env = gym.make("TORO/Balance-v0", fall_height=1.5, upright_height=1.5)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert terminated and info["termination"] == "fall_pelvis_height" and not info["is_success"]
    with pytest.raises(ValueError, match="workspace_box"):
        gym.make("TORO/Reach-v0", workspace_box=((0, 0, 0), (0.1, -0.1, 0.1)))


# --- the command path ---------------------------------------------------------------------------------
def _neck_angles(u, point: np.ndarray) -> np.ndarray:
    """Yaw and pitch that point the head at a world point, computed here from the neck and torso."""
    neck, torso = u.data.body("neck"), u.data.body("torso")
    rel = torso.xmat.reshape(3, 3).T @ (point - neck.xpos)
    return np.array([np.arctan2(rel[1], rel[0]), np.arctan2(-rel[2], np.hypot(rel[0], rel[1]))])


def test_setpoint_action_reaches_the_controller_as_one_command() -> None:
    env = gym.make("TORO/GraspReposition-v0", action_mode="wbc_setpoint")
    env.reset(seed=6)
    u = env.unwrapped
    hold = u.targets
    hand = hold.hands[0].copy()
    hand[:3, 3] += (0.03, -0.02, 0.04)
    posture = u.episode.stand_posture[u._chain_idx] + 0.05
    gaze = u.gaze_point() + (0.1, 0.2, 0.05)  # within the neck's range (a point behind would be clipped)
    action = {"com": hold.com + (0.01, 0.0, -0.01), "com_quat": quat_wxyz(hold.base_rot), "hand_pos": hand[:3, 3],
              "hand_quat": quat_wxyz(hand[:3, :3]), "hand_vel": np.arange(6) * 0.01, "posture": posture,
              "grip": np.array([0.7]), "gaze": gaze, "base_pose": u.base_se2(), "relocate": np.zeros(1)}
    command = u._command(action)
    assert command.base_goal is None and command.grip == {"r": pytest.approx(0.7)}
    np.testing.assert_array_equal(command.gaze, gaze)
    expected_neck = _neck_angles(u, gaze)
    env.step(action)
    t = u.targets
    np.testing.assert_allclose(t.com, action["com"])
    np.testing.assert_allclose(t.base_rot, hold.base_rot, atol=1e-9)
    np.testing.assert_allclose(t.hands[0], hand, atol=1e-9)
    np.testing.assert_allclose(t.hand_vels[0], action["hand_vel"])
    np.testing.assert_allclose(t.posture[u._chain_idx], posture)
    assert u.wbc.grip["r"] == pytest.approx(0.7)
    np.testing.assert_allclose(u.wbc.neck_target, expected_neck, atol=1e-9)
    neck_ctrl = [u.model.actuator(j).id for j in C.NECK_JOINTS]
    np.testing.assert_allclose(u.data.ctrl[neck_ctrl], expected_neck, atol=1e-9)  # what the servos got
    # A base request is the command's base goal, handed to the locomotion layer.
    action["relocate"] = np.ones(1)
    np.testing.assert_array_equal(u._command(action).base_goal, action["base_pose"])
    env.close()


def test_hand_delta_action_reaches_the_controller_as_one_command() -> None:
    env = gym.make("TORO/Reach-v0")
    env.reset(seed=6)
    u = env.unwrapped
    before = u.targets.hands[0].copy()
    neck = u.wbc.neck_target.copy()
    a = np.array([0.5, -0.5, 1.0, 0.0, 0.0, 0.0, 0.2], dtype=np.float32)
    command = u._command(a)
    assert command.gaze is None and command.base_goal is None
    env.step(a)
    np.testing.assert_allclose(u.targets.hands[0][:3, 3], before[:3, 3] + np.array([0.5, -0.5, 1.0]) * u.hand_step,
                               atol=1e-12)
    np.testing.assert_allclose(u.targets.hands[0][:3, :3], before[:3, :3], atol=1e-12)
    assert u.wbc.grip["r"] == pytest.approx(0.6)
    np.testing.assert_array_equal(u.wbc.neck_target, neck)  # hand_delta does not move the head
    # The workspace box bounds the target (here a box 5 cm ahead of the pelvis at most).
    env = gym.make("TORO/Reach-v0", workspace_box=((-0.2, -0.9, -0.7), (0.05, 0.5, 0.7)))
    env.reset(seed=6)
    u = env.unwrapped
    forward = np.array([1, 0, 0, 0, 0, 0, 0], dtype=np.float32)
    for _ in range(3):
        env.step(forward)
    x, y, yaw = u.base_se2()
    ahead = np.array([np.cos(yaw), np.sin(yaw)]) @ (u._command(forward).targets.hands[0][:2, 3] - (x, y))
    assert ahead == pytest.approx(0.05, abs=1e-9)
    env.close()


# --- vector envs ----------------------------------------------------------------------------------------
def _mixed_tables(env_id: str, vector_cls):
    tables = [None, None] if env_id.startswith("TORO/Balance-") else ["rect_table", "round_table"]
    kwargs = [{} if t is None else {"table": t} for t in tables]
    return vector_cls([functools.partial(gym.make, env_id, **k) for k in kwargs])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sync_vector_env_with_mixed_tables(env_id: str) -> None:
    envs = _mixed_tables(env_id, gym.vector.SyncVectorEnv)
    obs, info = envs.reset(seed=3)
    if not env_id.startswith("TORO/Balance-"):  # Balance has no table
        assert [t["name"] for t in info["table"]] == ["rect_table", "round_table"]
        assert [len(t["base_candidates"]) for t in info["table"]] == [20, 16]
    envs.action_space.seed(0)
    for _ in range(3):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert reward.shape == (2,) and np.all(np.isfinite(reward)) and obs.shape[0] == 2
    envs.close()


def test_make_vec_async() -> None:
    envs = gym.make_vec("TORO/Reach-v0", num_envs=2, vectorization_mode="async")
    _, info = envs.reset(seed=3)
    assert {t["name"] for t in info["table"]} == {"rect_table", "round_table"}  # the seeds of issue 17
    envs.action_space.seed(0)
    for _ in range(2):
        _, reward, *_ = envs.step(envs.action_space.sample())
        assert reward.shape == (2,)
    envs.close()


def test_relocate_status_and_hand_delta_cooldown() -> None:
    """A hand_delta trigger held high relocates once per ``relocate_cooldown`` steps; status per step."""
    env = gym.make("TORO/GraspReposition-v0", relocate_cooldown=5)
    env.reset(seed=11)
    u = env.unwrapped
    assert u.locomotion.status is None and u.locomotion.ready
    a = np.zeros(11, dtype=np.float32)
    a[7:11] = (1.0, 1.0, 0.25, 1.0)  # 1.2 m from the table centre in x and y: free floor
    moved = []
    for _ in range(11):
        _, reward, terminated, _, info = env.step(a)
        assert not terminated, info["termination"]
        moved.append(info["reward_terms"]["relocation"] < 0)
        assert info["locomotion"] == "relocate" and info["relocation"] == "done"
    assert moved == [True, False, False, False, False, True, False, False, False, False, True]
    assert info["relocations"] == 3
    centre = u.episode.scene.table_frame[:2, 3]
    assert np.abs(u.base_se2()[:2] - (centre + 1.2)).max() <= u.positioning_error / 2 + 0.02
    env.close()
