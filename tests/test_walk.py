"""The ``walk`` locomotion mode in the real simulator (issue 14): TORO walks under the balancing
controller, across env steps, and ``TORO/GraspReposition-v1`` walks for its relocation requests."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import toro_envs  # noqa: F401  (registers the ids)
from toro_envs import constants as C
from toro_envs.command import Command
from toro_envs.envs.base import FALL_TILT, FALL_WHILE_WALKING, ToroEnv
from toro_envs.locomotion import BEYOND_RANGE, GOAL_INSIDE, WALK_SETTLE_MAX, Walk
from toro_envs.scene import ObjectSpec, SceneConfig
from toro_envs.spatial import matrix_to_se2, pose_matrix, quat_wxyz, se2_to_matrix
from toro_envs.wbc import FREE_HAND_ANCHOR_BODY, WholeBodyControl, default_config, free_hand_tip

#: Tolerance of a finished walk's pelvis pose against its goal [m], [rad] (the issue's goal for
#: walks whose last steps are replanned from the measured feet is 5 cm / 3 deg; these walks are not
#: replanned and must still meet it).
POS_TOL, YAW_TOL = 0.05, np.radians(3.0)


def _relative_goal(env: ToroEnv, dx: float, dy: float, dyaw: float) -> np.ndarray:
    """A pelvis goal (x, y, yaw) given in the pelvis' current frame."""
    return matrix_to_se2(se2_to_matrix(*env.base_se2()) @ se2_to_matrix(dx, dy, dyaw))


def _pose_error(env: ToroEnv, goal: np.ndarray) -> tuple[float, float]:
    base = env.base_se2()
    return float(np.hypot(*(base[:2] - goal[:2]))), float(abs(np.angle(np.exp(1j * (base[2] - goal[2])))))


def _only_feet_on_floor(env: ToroEnv) -> bool:
    """Whether the robot touches nothing but the floor, and that with its soles (self-contacts, e.g.
    a forearm brushing the torso, are allowed)."""
    d = env.data
    geoms = d.contact.geom[: d.ncon]
    robot = np.isin(geoms, env.robot_geoms)
    outside = robot.any(axis=1) & ~robot.all(axis=1)
    return bool(np.all(np.isin(geoms[outside], np.r_[env.foot_geoms, env.floor_geom])))


def test_walk_one_metre_and_a_quarter_turn() -> None:
    """On the bare floor: 1 m forward and a 90 deg turn ends standing within POS_TOL / YAW_TOL of
    the goal; status per env step, no NaN, only the feet ever touch the floor, every planned
    touchdown confirmed by the controller."""
    env = ToroEnv()
    env.locomotion = Walk()
    env.reset(seed=0)
    goal = _relative_goal(env, 1.0, 0.0, np.pi / 2)
    env.before_step(Command(env.targets, base_goal=goal))  # the goal enters through the command path
    walk = env.locomotion
    assert walk.status == "walking" and not walk.ready
    steps = len(walk.plan.footsteps.steps)
    action = np.zeros(7, dtype=np.float32)
    progress, statuses = [], set()
    # the planned steps, standing settle_time, and a correction replanned from the measured feet
    for _ in range(int(np.ceil((2 * walk.plan.duration + 2 * WALK_SETTLE_MAX) / env.dt))):
        if walk.ready:
            break
        _, _, terminated, _, _ = env.step(action)
        info = walk.info()
        statuses.add(info["relocation"])
        progress.append(info["walk_progress"])
        assert not terminated and np.all(np.isfinite(env.data.qpos)) and np.all(np.isfinite(env.wbc.last_tau))
        assert _only_feet_on_floor(env)
    assert statuses == {"walking", "done"} and walk.count == 1 and walk.ready
    assert np.all(np.diff(progress) >= 0) and progress[-1] == 1.0
    assert walk.touchdowns == walk.planned_steps >= steps  # each landing (a correction's too) confirmed
    for _ in range(25):  # it keeps standing after the walk
        env.step(action)
    pos, yaw = _pose_error(env, goal)
    assert pos < POS_TOL and yaw < YAW_TOL, (pos, np.degrees(yaw))
    assert env.wbc.contacts().all() and env.data.qpos[2] > env.fall_height


def test_a_walk_before_the_controllers_first_compute_is_a_clear_error() -> None:
    """Reset with ``settle_time=0`` (no controller tick yet), a walk asked for at the first step raises
    an error naming the problem and the fix; after one env step (the controller has run) it walks."""
    env = ToroEnv(settle_time=0.0)
    env.locomotion = Walk()
    env.reset(seed=0)
    goal = _relative_goal(env, 0.3, 0.0, 0.0)
    with pytest.raises(RuntimeError, match="before the balancing controller's first compute.*settle_time > 0"):
        env.before_step(Command(env.targets, base_goal=goal))
        env.step(np.zeros(7, dtype=np.float32))  # where the tick would otherwise fail, unclearly
    assert env.locomotion.status is None  # nothing started
    env.step(np.zeros(7, dtype=np.float32))
    env.before_step(Command(env.targets, base_goal=goal))
    assert env.locomotion.status == "walking"
    env.close()


#: How far each hand's TCP may move from its place in the pelvis frame during a 1 m walk [m] (largest
#: distance; measured 3.3 cm left and 3.2 cm right: the pelvis sways and rolls about the planned CoM
#: that the hands' frame follows), and where it must end after it [m] (measured 1 mm). Without the
#: free hand's Cartesian task the left TCP moved up to 6.8 cm and ended 6.2 cm from its place.
HAND_HOLD_TOL, HAND_END_TOL = 0.05, 0.01


def test_hands_hold_their_place_relative_to_the_pelvis_while_walking() -> None:
    """1 m straight on the bare floor: both TCPs (the free left hand has a Cartesian task too) stay
    within HAND_HOLD_TOL of where they were in the pelvis frame and end within HAND_END_TOL of it."""
    env = ToroEnv()
    env.locomotion = Walk(free_hand=True)
    env.reset(seed=0)
    d = env.data
    pelvis, tips = env.model.body("pelvis").id, [env.model.site(s).id for s in C.TCP_SITES]

    def in_pelvis() -> np.ndarray:
        rot = d.xmat[pelvis].reshape(3, 3)
        return (d.site_xpos[tips] - d.xpos[pelvis]) @ rot

    start = in_pelvis()
    env.before_step(Command(env.targets, base_goal=_relative_goal(env, 1.0, 0.0, 0.0)))
    walk, action, largest = env.locomotion, np.zeros(7, dtype=np.float32), np.zeros(2)
    for _ in range(int(np.ceil((2 * walk.plan.duration + 2 * WALK_SETTLE_MAX) / env.dt))):
        if walk.ready:
            break
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
        largest = np.maximum(largest, np.linalg.norm(in_pelvis() - start, axis=1))
    assert walk.status == "done"
    end = np.linalg.norm(in_pelvis() - start, axis=1)
    assert np.all(largest < HAND_HOLD_TOL) and np.all(end < HAND_END_TOL), (largest, end)


#: A push on the free (left) hand standing: force on its body [N] for PUSH_STEPS env steps, then
#: STAND_STEPS env steps without it; the push must move the TCP at least PUSH_MOVES [m] from its anchor
#: (measured 2.0 cm) and the TCP must then be back within BACK_TOL [m] (measured 1.1 mm; with the
#: target re-anchored on the hand every env step, session 9's standing target, it stayed 8.8 cm off).
PUSH_FORCE, PUSH_STEPS, STAND_STEPS, PUSH_MOVES, BACK_TOL = (30.0, 0.0, 20.0), 25, 50, 0.01, 0.01


def test_the_free_hands_standing_anchor_does_not_follow_a_drift() -> None:
    """Standing with the free hand's task: a push moves the left TCP, its target stays at the anchor
    taken at reset (the same pose relative to the torso) and the hand goes back there."""
    env = ToroEnv()
    env.locomotion = Walk(free_hand=True)
    env.reset(seed=0)
    m, d = env.model, env.data
    tcp, torso = m.site(free_hand_tip()).id, m.body(FREE_HAND_ANCHOR_BODY).id
    hand = int(m.site_bodyid[tcp])

    def on_torso(pose: np.ndarray) -> np.ndarray:
        return np.linalg.solve(pose_matrix(d.xmat[torso], d.xpos[torso]), pose)

    def tcp_pose() -> np.ndarray:
        return pose_matrix(d.site_xmat[tcp], d.site_xpos[tcp])

    anchor = on_torso(tcp_pose())
    action, pushed = np.zeros(7, dtype=np.float32), 0.0
    for k in range(PUSH_STEPS + STAND_STEPS):
        d.xfrc_applied[hand, :3] = PUSH_FORCE if k < PUSH_STEPS else 0.0
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
        pushed = max(pushed, float(np.linalg.norm(on_torso(tcp_pose())[:3, 3] - anchor[:3, 3])))
        np.testing.assert_allclose(on_torso(env.wbc.free_hand_targets()[0]), anchor, atol=1e-9)
    back = float(np.linalg.norm(on_torso(tcp_pose())[:3, 3] - anchor[:3, 3]))
    assert pushed > PUSH_MOVES and back < BACK_TOL, (pushed, back)
    env.close()


def test_a_free_hand_without_its_anchor_is_a_clear_error() -> None:
    """A controller with the free hand's task asked for its targets before the anchor was taken."""
    env = ToroEnv()
    env.reset(seed=0)
    wbc = WholeBodyControl(env.model, env.data, default_config(free_hand=True))
    with pytest.raises(RuntimeError, match="anchor_free_hands"):
        wbc.free_hand_targets()
    wbc.anchor_free_hands()
    assert len(wbc.free_hand_targets()) == 1
    env.close()


#: Height of the floor patch under one landing in the early-touchdown test [m], and how long before its
#: planned swing end that foot's touchdown must be confirmed [s] (measured 95 ms; 14-19 ms for the
#: landings on the floor). Before the early detection the landing target was pressed 1.5 cm below the
#: planned floor, the foot on the patch stood 3 cm above it, beyond ``touchdown_height``, its touchdown
#: was never confirmed and the robot fell two steps later.
PATCH_HEIGHT, PATCH_EARLY = 0.015, 0.05


class _PatchEnv(ToroEnv):
    """The bare floor with a heavy plate ``PATCH_HEIGHT`` thick under the sole pose ``patch`` (x, y, yaw)."""

    patch = np.zeros(3)

    def _scene_config(self, rng: np.random.Generator) -> tuple[SceneConfig, np.ndarray]:
        plate = ObjectSpec("box", (0.26, 0.14, PATCH_HEIGHT), mass=20.0,
                           pose=se2_to_matrix(*self.patch, z=PATCH_HEIGHT / 2))
        return SceneConfig(table=None, objects=(plate,)), np.zeros(3)


def test_a_foot_that_lands_early_on_a_raised_patch_is_confirmed_before_its_swing_ends() -> None:
    """A 0.8 m walk whose second step lands on a 1.5 cm plate: that foot touches down before the plan's
    swing end, the controller confirms it then (the foot is in the wrench distribution while the plan
    still swings it, PATCH_EARLY before the end at least), and the walk ends standing."""
    env = _PatchEnv()
    env.locomotion = Walk()
    env.reset(seed=0)
    goal = _relative_goal(env, 0.8, 0.0, 0.0)
    step = env.locomotion.plan_footsteps(env, goal).steps[1]
    env.patch = step.pose
    env.reset(seed=0)  # the same start, now with the plate under the second landing
    walk = env.locomotion
    walk.trace = []
    env.before_step(Command(env.targets, base_goal=goal))
    action = np.zeros(7, dtype=np.float32)
    for _ in range(int(np.ceil((2 * walk.plan.duration + 2 * WALK_SETTLE_MAX) / env.dt))):
        if walk.ready:
            break
        _, _, terminated, _, _ = env.step(action)
        assert not terminated and np.all(np.isfinite(env.wbc.last_tau))
    assert walk.status == "done" and walk.touchdowns == walk.planned_steps
    f = step.foot  # plan order
    c = list(walk._plan_foot).index(f)  # controller order
    t = np.array([r["t"] for r in walk.trace])
    swing = np.array([r["swing"][f] for r in walk.trace])
    in_qp = np.array([r["in_qp"][c] for r in walk.trace])
    first_swing_end = np.flatnonzero(swing[:-1] & ~swing[1:])[0] + 1  # this foot's first landing: the plate
    confirmed = np.flatnonzero(swing[:first_swing_end] & in_qp[:first_swing_end])
    assert len(confirmed) and t[first_swing_end] - t[confirmed[0]] >= PATCH_EARLY, "no early touchdown confirmed"
    assert walk.early_touchdowns >= 1


@pytest.fixture(scope="module")
def v1() -> gym.Env:
    env = gym.make("TORO/GraspReposition-v1", action_mode="wbc_setpoint", walk_in_one_step=True)
    yield env
    env.close()


def _hold_action(env: gym.Env) -> dict:
    """A ``wbc_setpoint`` action that holds the current targets (no relocation request)."""
    u = env.unwrapped
    targets, hand = u.targets, u.targets.hands[0]
    return {"com": targets.com.copy(), "com_quat": quat_wxyz(targets.base_rot), "hand_pos": hand[:3, 3].copy(),
            "hand_quat": quat_wxyz(hand[:3, :3]), "hand_vel": np.zeros(6), "posture": targets.posture[u._chain_idx],
            "grip": np.zeros(1), "gaze": u.gaze_point(), "base_pose": u.base_se2(), "relocate": np.zeros(1)}


def test_v1_refuses_a_goal_inside_the_table(v1: gym.Env) -> None:
    _, info = v1.reset(seed=3, options={"table": "rect_table"})
    u = v1.unwrapped
    start = u.base_se2()
    action = _hold_action(v1)
    action["base_pose"] = np.array([*info["table"]["frame"][:2, 3], 0.0])  # the table's centre
    action["relocate"] = np.ones(1)
    _, _, terminated, _, info = v1.step(action)
    assert info["locomotion"] == "walk" and info["relocation"] == "refused"  # one form with Relocate's
    assert "obstacle" in info["relocation_refusal"] and info["relocations"] == 0 and not terminated
    assert info["relocation_refusal_kind"] == GOAL_INSIDE
    assert np.abs(u.base_se2() - start).max() < 0.01  # the robot stays
    action["base_pose"] = start + (5.0, 0.0, 0.0)  # beyond walk_range
    _, _, _, _, info = v1.step(action)
    assert info["relocation"] == "refused" and "beyond the allowed" in info["relocation_refusal"]
    assert info["relocation_refusal_kind"] == BEYOND_RANGE


def test_v1_walk_in_one_macro_step(v1: gym.Env) -> None:
    """``walk_in_one_step``: a short walk back from the table ends within the request's env step."""
    v1.reset(seed=3, options={"table": "rect_table"})
    u = v1.unwrapped
    goal = _relative_goal(u, -0.15, 0.0, 0.0)
    action = _hold_action(v1)
    action["base_pose"], action["relocate"] = goal, np.ones(1)
    t0 = u.data.time
    _, reward, terminated, _, info = v1.step(action)
    assert info["relocation"] == "done" and info["relocations"] == 1 and not terminated
    assert info["relocation_refusal"] == info["relocation_refusal_kind"] == ""
    assert info["reward_terms"]["relocation"] == -u.w_relocation
    assert u.data.time - t0 >= u.locomotion.plan.duration - 1e-6  # the whole walk in one env step (float time)
    pos, yaw = _pose_error(u, goal)
    assert pos < POS_TOL and yaw < YAW_TOL and _only_feet_on_floor(u)
    assert info["walk_error"] == pytest.approx([pos, yaw], abs=2e-3)  # measured when the walk was done


def _tip_forward(env: ToroEnv, angle: float) -> None:
    """Rotates the whole robot about the line through its soles' front corners by ``angle`` [rad]
    (a rigid collapse forward over the toes), then forwards the simulator."""
    d = env.data
    toes = d.site_xpos[env.wbc.corner_sites[:, :2].ravel()].mean(axis=0)  # front corners (fl, fr)
    quat, rot = np.empty(4), np.empty(9)
    mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 1.0, 0.0]), angle)
    mujoco.mju_quat2Mat(rot, quat)
    d.qpos[:3] = toes + rot.reshape(3, 3) @ (d.qpos[:3] - toes)
    base = d.qpos[3:7].copy()
    mujoco.mju_mulQuat(d.qpos[3:7], quat, base)
    mujoco.mj_forward(env.model, d)


def test_fall_check_catches_a_collapse_with_the_pelvis_up() -> None:
    """A robot tipped forward over its toes, with the pelvis above ``fall_height`` and nothing but the
    soles on the floor, is a fall: by the CoM outside the support polygon below the tilt limit, by
    the tilt beyond it. Standing is not."""
    env = ToroEnv()
    env.reset(seed=0)
    assert env._termination() is None
    saved = env.data.qpos.copy()
    for angle, reason in ((0.6 * FALL_TILT, "fall_com_outside_support"), (1.1 * FALL_TILT, "fall_torso_tilt")):
        env.data.qpos[:] = saved
        _tip_forward(env, angle)
        assert env.data.xpos[env._pelvis][2] > env.fall_height and _only_feet_on_floor(env)
        assert env._termination() == reason


def test_a_fall_while_walking_ends_the_episode_with_its_own_reason() -> None:
    """A robot tipped over mid-walk: the episode ends as ``fall_while_walking`` (the check that fired
    in ``info["fall_check"]``), the walk as ``"fell"``; the same tip while standing is the check's own
    reason."""
    env = ToroEnv()
    env.locomotion = Walk()
    env.reset(seed=0)
    saved = env.data.qpos.copy()
    _tip_forward(env, 1.1 * FALL_TILT)
    assert env._termination() == "fall_torso_tilt"  # standing: no walk under way
    env.data.qpos[:] = saved
    mujoco.mj_forward(env.model, env.data)
    env.before_step(Command(env.targets, base_goal=_relative_goal(env, 1.0, 0.0, 0.0)))
    assert env.locomotion.walking
    action = np.zeros(7, dtype=np.float32)
    env.step(action)
    _tip_forward(env, 1.1 * FALL_TILT)
    _, _, terminated, _, info = env.step(action)
    assert terminated and info["termination"] == FALL_WHILE_WALKING and info["termination"].startswith("fall")
    assert info["fall_check"] in ("fall_torso_tilt", "fall_body_contact", "fall_pelvis_height")
    assert info["relocation"] == "fell" and info["relocation_refusal"] == ""
