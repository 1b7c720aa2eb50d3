"""The robot's own pose estimate (:class:`toro_envs.sensors.LegOdometry`): leg odometry and the IMU
with a stated drift model, in the real simulator."""

from __future__ import annotations

import numpy as np

import toro_envs  # noqa: F401  (registers the ids)
from toro_envs.command import Command
from toro_envs.envs.base import ToroEnv
from toro_envs.envs.tabletop import GraspRepositionEnv
from toro_envs.locomotion import Walk
from toro_envs.spatial import matrix_to_se2, se2_to_matrix

#: What a stance sole creeps in MuJoCo's soft contacts over a short walk, unseen by leg odometry [m].
SLIP = 2e-3
#: ... and turns [rad].
YAW_SLIP = 2e-3
#: Env steps a walk may take beyond its plan: settling (<= 3 s) and one corrective walk [env steps].
WALK_END_STEPS = 400


def _errors(env: ToroEnv) -> tuple[float, float]:
    """Planar position [m] and heading [rad] error of the odometry against the simulator's pelvis."""
    est, true = matrix_to_se2(env.readout.odometry_pose()), env.base_se2()
    return float(np.hypot(*(est[:2] - true[:2]))), float(abs(np.angle(np.exp(1j * (est[2] - true[2])))))


def test_odometry_drift_stays_within_its_bound_over_a_short_walk() -> None:
    """A short walk (0.6 m forward with a 45 deg turn): the estimate drifts (the model's noise is
    drawn at each step), but never beyond its stated bound (plus the soles' creep in the soft
    contacts, SLIP); standing, it draws no drift."""
    env = ToroEnv()
    env.locomotion = Walk()
    env.reset(seed=3)
    action = np.zeros(7, dtype=np.float32)
    for _ in range(10):
        env.step(action)
    pos, yaw = _errors(env)  # standing: no draws, only the soft contacts' creep of the soles
    assert pos < 1e-3 and yaw < 1e-3 and env.odometry.steps == 0
    goal = matrix_to_se2(se2_to_matrix(*env.base_se2()) @ se2_to_matrix(0.6, 0.0, np.pi / 4))
    env.before_step(Command(env.targets, base_goal=goal))
    worst = 0.0
    # the planned steps, then the walk's settling and its correction from the measured feet
    for _ in range(int(np.ceil(env.locomotion.plan.duration / env.dt)) + WALK_END_STEPS):
        if env.locomotion.status != "walking":
            break
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
        pos, yaw = _errors(env)
        assert pos <= env.odometry.bound_xy + SLIP and yaw <= env.odometry.bound_yaw + YAW_SLIP
        worst = max(worst, pos)
    assert env.locomotion.status == "done"
    assert env.odometry.steps >= 4  # one change of the stance foot per step
    assert worst > 1e-4  # it does drift (the model is applied)
    assert env.odometry.bound_xy < 0.15  # and the (worst-case, hence loose) bound of a short walk is small


def test_odometry_after_a_relocation_reports_the_asked_motion() -> None:
    """``relocate`` (v0): the robot does not know its landing error, so the estimate lands exactly
    on the goal asked for, and the error is the landing error, within the stated bound."""
    env = GraspRepositionEnv(action_mode="wbc_setpoint", obs_mode="state")
    env.reset(seed=1)
    goal = env.unwrapped.table_info()["base_candidates"][0]
    hold = env.wbc.hold_targets()
    env.before_step(Command(hold, base_goal=goal))
    assert env.locomotion.status == "done"
    est = matrix_to_se2(env.readout.odometry_pose())
    assert np.allclose(est[:2], goal[:2], atol=1e-3) and abs(np.angle(np.exp(1j * (est[2] - goal[2])))) < 2e-3
    pos, yaw = _errors(env)
    assert pos > 0 and pos <= env.odometry.bound_xy and yaw <= env.odometry.bound_yaw
