"""The walk's compiled per-tick arithmetic (toro_envs.locomotion._walk_frame_into) against its reference
forms (Walk._plan_yaw, Walk._hand_frame, toro_envs.spatial.rot_z): pure numbers, no simulator."""

from __future__ import annotations

import numpy as np

from controllers import WalkSample
from controllers.swing import pose_matrix
from toro_envs.locomotion import Walk, _walk_frame_into
from toro_envs.spatial import rot_z


def test_compiled_walk_frame_equals_the_reference() -> None:
    """Random sole poses (yaws across +-pi), twists, start orientation and hand offsets: the pelvis
    orientation, yaw rate and hand targets within 1e-12 of the numpy forms."""
    rng = np.random.default_rng(0)
    walk = Walk()
    for _ in range(200):
        s = WalkSample()
        for f in range(2):
            pose_matrix(*rng.uniform(-3, 3, 2), 0.01, rng.uniform(-np.pi, np.pi), s.foot_poses[f])
        s.foot_twists[:] = rng.normal(size=(2, 6))
        s.com[:] = rng.uniform(-3, 3, 3)
        walk._sample = s
        yaw0 = rng.uniform(-np.pi, np.pi)
        rot0 = rot_z(rng.uniform(-np.pi, np.pi)) @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
        rel = np.stack([np.linalg.inv(walk._hand_frame()) @ pose_matrix(*rng.normal(size=3), 1.0, np.eye(4))
                        for _ in range(2)])
        rel[:, :3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        rot, omega, hands = np.empty((3, 3)), np.zeros(3), np.empty((2, 4, 4))
        _walk_frame_into(s.foot_poses, s.foot_twists, s.com, yaw0, rot0, rel, rot, omega, hands)
        yaw = walk._plan_yaw(s)
        np.testing.assert_allclose(rot, rot_z(yaw - yaw0) @ rot0, rtol=0, atol=1e-12)
        assert abs(omega[2] - 0.5 * (s.foot_twists[0, 5] + s.foot_twists[1, 5])) <= 1e-15 and not omega[:2].any()
        for j in range(2):
            np.testing.assert_allclose(hands[j], walk._hand_frame() @ rel[j], rtol=0, atol=1e-12)


def _targets_values(env) -> dict:
    """The targets' values, copied, the contact plan as ContactPlan rows (a FootTarget's None f_min as the
    contact model's f_min)."""
    from controllers import ContactPlan

    t = env.targets
    f_min = env.wbc.controller.config.contact.f_min
    feet = t.feet if type(t.feet) is ContactPlan else ContactPlan.from_feet(t.feet, f_min)
    return {"com": t.com.copy(), "com_vel": t.com_vel.copy(), "com_acc": t.com_acc.copy(),
            "base_rot": t.base_rot.copy(), "base_omega": t.base_omega.copy(),
            "hands": np.array(t.hands), "posture": t.posture.copy(), "feet": feet.values.copy()}


def test_compiled_walk_tick_equals_the_python_tick_on_a_real_walk() -> None:
    """A real walk (ToroEnv seed 0, 0.6 m forward, 0.2 m left and a 90 deg turn, to its end, the correction
    included): before every tick the Python tick (Walk._tick_python: the plan's sample, dcm_tracking_force,
    the walking frame, Walk._foot_target, a new Targets) runs on the walk's state and is undone; the
    compiled tick (_walk_tick) then gives the same targets (CoM, its velocity and acceleration
    feedforward, pelvis orientation and yaw rate, hands, and the contact plan: every foot's swing flag,
    load, f_min, pose and twist or None, as ContactPlan rows) within 1e-12, the same touchdown counts
    and landed flags; the plan's compiled sample equals WalkPlan.sample_reference (DCM, CoM, VRP, feet)
    within 1e-12; both kinds of landing (before and at the plan's swing end) and every contact-plan
    form occur."""
    import mujoco

    from toro_envs.command import Command
    from toro_envs.envs.base import ToroEnv
    from toro_envs.locomotion import FOOT_LANDED, FOOT_LANDING, FOOT_STANCE, FOOT_SWING
    from toro_envs.spatial import matrix_to_se2, se2_to_matrix

    env = ToroEnv()
    env.locomotion = walk = Walk()
    env.reset(seed=0)
    env.before_step(Command(env.targets, base_goal=matrix_to_se2(se2_to_matrix(*env.base_se2())
                                                                 @ se2_to_matrix(0.6, 0.2, np.pi / 2))))
    wbc = env.wbc
    reference = WalkSample()
    worst = {"targets": 0.0, "sample": 0.0}
    codes, ticks = set(), 0
    while walk.walking:
        if walk._t <= walk.plan.duration:  # a tick of the plan (after it the robot holds its final stance)
            saved = (walk._feet_state.copy(), walk.touchdowns, walk.early_touchdowns, env.targets, walk._targets)
            walk._tick_python(env)
            expected = _targets_values(env)
            after = (walk._feet_state.copy(), walk.touchdowns, walk.early_touchdowns)
            walk._feet_state[:], walk.touchdowns, walk.early_touchdowns, env.targets, walk._targets = saved
            walk._tick_compiled(env)
            got = _targets_values(env)
            assert (walk.touchdowns, walk.early_touchdowns) == after[1:] and np.array_equal(walk._feet_state, after[0])
            for key in ("com", "com_vel", "com_acc", "base_rot", "base_omega", "hands", "posture", "feet"):
                worst["targets"] = max(worst["targets"], float(np.abs(got[key] - expected[key]).max()))
            codes.update(walk._codes.tolist())
            walk.plan.sample_reference(walk._t, reference)
            for key in ("dcm", "dcm_vel", "vrp", "com", "com_vel", "foot_poses", "foot_twists", "load_share"):
                worst["sample"] = max(worst["sample"], float(np.abs(getattr(walk._sample, key)
                                                                    - getattr(reference, key)).max()))
            assert np.array_equal(walk._sample.swing, reference.swing)
            walk._ticks += 1
            walk._t = walk._ticks * walk._dt
            if walk._t > walk.plan.duration:
                walk._end_of_leg(env)
        else:
            walk.before_substep(env)
        wbc.apply(env.targets)
        mujoco.mj_step(env.model, env.data)
        ticks += 1
    assert walk.status == "done" and walk.touchdowns == walk.planned_steps and walk.early_touchdowns >= 1
    assert codes == {FOOT_SWING, FOOT_LANDING, FOOT_LANDED, FOOT_STANCE}, codes
    assert worst["targets"] <= 1e-12 and worst["sample"] <= 1e-12, worst
    assert ticks > 5000
