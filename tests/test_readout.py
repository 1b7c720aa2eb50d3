"""The env's robot readout (toro_envs.readout) against the simulator's own values on a random state."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import toro_envs  # noqa: F401
from toro_envs import constants as C
from toro_envs.spatial import quat_wxyz


@pytest.fixture(scope="module")
def env():
    env = gym.make("TORO/Grasp-v0", obs_mode="state", action_mode="wbc_setpoint")
    env.reset(seed=4)
    yield env.unwrapped
    env.close()


def _random_state(u, rng: np.random.Generator) -> None:
    """Every hinge joint at a random angle in its range, the pelvis moved and turned, forward kinematics."""
    m, d = u.model, u.data
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi)
            d.qpos[m.jnt_qposadr[j]] = rng.uniform(lo, hi)
    root = m.joint(C.FREE_JOINT).qposadr[0]
    d.qpos[root : root + 3] += rng.normal(0.0, 0.2, 3)
    quat = rng.normal(size=4)
    d.qpos[root + 3 : root + 7] = quat / np.linalg.norm(quat)
    mujoco.mj_forward(m, d)


def _pose(xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = xmat.reshape(3, 3), xpos
    return t


def test_readout_equals_the_simulator_on_a_random_state(env) -> None:
    u, rng = env, np.random.default_rng(7)
    m, d, r = u.model, u.data, u.readout
    _random_state(u, rng)
    np.testing.assert_array_equal(r.pelvis_pose(), _pose(d.body("pelvis").xmat, d.body("pelvis").xpos))
    np.testing.assert_allclose(r.base_se2(), u.base_se2(), atol=1e-12)
    np.testing.assert_array_equal(r.tcp_pose(), _pose(d.site("r_hand_tcp").xmat, d.site("r_hand_tcp").xpos))
    np.testing.assert_array_equal(r.camera_pose(), _pose(d.cam("head_rgbd").xmat, d.cam("head_rgbd").xpos))
    names = ["r_elbow", "waist", "l_knee", "neck_yaw"]
    np.testing.assert_array_equal(r.joint_positions(names), [d.joint(n).qpos[0] for n in names])
    flex = [d.joint(f"r_{f}_flex").qpos[0] / m.joint(f"r_{f}_flex").range[1] for f in ("index", "middle", "ring",
                                                                                       "little")]
    assert r.finger_closure() == pytest.approx(float(np.mean(flex)), abs=1e-15)
    corners = [d.site(f"{s}_sole_{c}").xpos[:2] for s in ("r", "l") for c in ("fl", "fr", "bl", "br")]
    np.testing.assert_array_equal(r.sole_corners_xy(), corners)
    centres, radii = r.self_spheres()
    geoms = [g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == m.body("pelvis").id
             and m.geom_contype[g] != 0]
    assert len(geoms) > 20
    np.testing.assert_array_equal(centres, d.geom_xpos[geoms])
    np.testing.assert_array_equal(radii, m.geom_rbound[geoms])


def test_readout_knows_the_robot_not_the_objects(env) -> None:
    """The configuration is the robot's measured one with the object at the model default; the
    planning model names the object's body to be ignored."""
    u = env
    m, d, r = u.model, u.data, u.readout
    _random_state(u, np.random.default_rng(8))
    body = m.body(u.object_body)
    adr = int(m.jnt_qposadr[body.jntadr[0]])
    d.qpos[adr : adr + 3] += (0.3, -0.2, 0.1)  # the object moved: the robot does not know it
    q = r.configuration()
    obj = np.zeros(m.nq, dtype=bool)
    obj[adr : adr + 7] = True
    np.testing.assert_array_equal(q[~obj], d.qpos[~obj])
    np.testing.assert_array_equal(q[obj], m.qpos0[obj])
    planning = r.planning_model()
    assert planning.model is m and planning.ignore_bodies == (body.name,)


def test_readout_setpoints_are_copies_and_follow_the_actions(env) -> None:
    u = env
    u.reset(seed=5)
    r = u.readout
    t = r.setpoints()
    np.testing.assert_array_equal(t.com, u.targets.com)
    np.testing.assert_array_equal(t.base_rot, u.targets.base_rot)
    np.testing.assert_array_equal(t.hands[0], u.targets.hands[0])
    t.hands[0][:3, 3] += 1.0
    t.com[:] = 0.0
    assert not np.allclose(u.targets.hands[0][:3, 3], t.hands[0][:3, 3]) and np.all(u.targets.com != 0.0)
    hand = r.setpoints().hands[0]
    hand[:3, 3] += (0.03, 0.0, 0.02)
    com = r.setpoints().com + (0.01, 0.0, 0.0)
    u.step({"com": com, "com_quat": quat_wxyz(r.setpoints().base_rot), "hand_pos": hand[:3, 3],
            "hand_quat": quat_wxyz(hand[:3, :3]), "hand_vel": np.zeros(6),
            "posture": r.joint_positions(C.CHAIN_JOINTS), "grip": np.zeros(1), "gaze": u.gaze_point()})
    after = r.setpoints()
    np.testing.assert_allclose(after.hands[0], hand, atol=1e-12)
    np.testing.assert_allclose(after.com, com, atol=1e-15)
    with pytest.raises(ValueError, match="unknown joint names"):
        r.joint_positions(["r_elbow", "elbow"])


def test_camera_pose_looking_at_is_where_the_neck_puts_the_camera() -> None:
    """``camera_pose_looking_at(p)`` predicts the camera once the neck servos have turned to look at
    ``p`` (the controller and the physics in the loop for 1 s): within 3 mm and 1.5 deg (the pitch
    servo, kp 40 Nm/rad, sags about 1 deg under the head's weight), where the camera before the turn
    is more than 3 cm away; the simulation is not touched by the prediction."""
    from toro_envs.envs.base import ToroEnv

    env = ToroEnv()
    env.reset(seed=0)
    r, wbc = env.readout, env.wbc
    point = (r.pelvis_pose() @ np.array([0.9, 0.6, 0.0, 1.0]))[:3]  # ahead, to the left, at the pelvis' height
    before, qpos = r.camera_pose(), env.data.qpos.copy()
    predicted = r.camera_pose_looking_at(point)
    np.testing.assert_array_equal(env.data.qpos, qpos)
    np.testing.assert_array_equal(r.camera_pose(), before)
    wbc.look_at(point)
    wbc.step(env.targets, 1000)
    after = r.camera_pose()
    assert np.linalg.norm(before[:3, 3] - after[:3, 3]) > 0.03
    # against the prediction made now (the body sways a little while the head turns)
    predicted_now = r.camera_pose_looking_at(point)
    assert np.linalg.norm(predicted_now[:3, 3] - after[:3, 3]) < 0.003
    angle = np.arccos(np.clip((np.trace(predicted_now[:3, :3].T @ after[:3, :3]) - 1) / 2, -1, 1))
    assert np.degrees(angle) < 1.5
    assert np.linalg.norm(predicted[:3, 3] - after[:3, 3]) < 0.01  # made before the turn
    env.close()
