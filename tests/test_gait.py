"""The gait at both ends of its step-time range (issue 14): TORO walks about 1 m with 0.6 s and with
1.0 s steps in the real simulator and ends standing at its goal, no torque at its drive limit."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import FootstepPlanner, StepLimits, WalkTiming
from controllers.dcm import STEP_TIME_RANGE
from toro_envs.command import Command
from toro_envs.envs.base import ToroEnv
from toro_envs.locomotion import WALK_SETTLE_MAX, Walk
from toro_envs.spatial import matrix_to_se2, se2_to_matrix

#: Tolerance of the finished walk's pelvis pose against its goal [m] (the issue's 5 cm).
POS_TOL = 0.05


#: Step length [m] walked at each end of the step-time range: 0.6 s steps take 0.15 m (0.25 m/s; at
#: the default 0.20 m the hip pitch drives reach their limits on a few ticks), 1.0 s steps the default.
STEP_LENGTH = {STEP_TIME_RANGE[0]: 0.15, STEP_TIME_RANGE[1]: StepLimits().forward}


@pytest.mark.parametrize("step_time", STEP_TIME_RANGE)
def test_walk_one_metre_at_the_ends_of_the_step_time_range(step_time: float) -> None:
    env = ToroEnv()
    env.locomotion = Walk(timing=WalkTiming(step_time=step_time),
                          planner=FootstepPlanner(StepLimits(forward=STEP_LENGTH[step_time])))
    env.reset(seed=0)
    goal = matrix_to_se2(se2_to_matrix(*env.base_se2()) @ se2_to_matrix(1.0, 0.0, 0.0))
    env.before_step(Command(env.targets, base_goal=goal))
    walk = env.locomotion
    walk.trace = []  # every physics tick of the walk
    assert walk.walking and walk.plan.timing.step_time == step_time
    action = np.zeros(7, dtype=np.float32)
    # the planned steps, standing until settled and, beyond 1 cm of the goal, a correction
    for _ in range(int(np.ceil((2 * walk.plan.duration + 2 * WALK_SETTLE_MAX) / env.dt))):
        if walk.ready:
            break
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
    assert walk.status == "done" and walk.touchdowns == walk.planned_steps
    assert not any(tick["saturated"] for tick in walk.trace)
    assert np.hypot(*(env.base_se2()[:2] - goal[:2])) < POS_TOL
    assert env.wbc.contacts().all() and env.data.qpos[2] > env.fall_height


#: Largest pelvis yaw [rad] on a straight walk (the walking frame keeps yaw 0). With the stance foot's
#: torsion bound at 0.02 m (``ContactModel.mu_torsion``) the first stride of this walk yawed the
#: pelvis 8.9 deg (the QP could not give the stance foot the swing leg's yaw moment); with 0.03 m, 0.3 deg.
STRAIGHT_YAW_TOL = np.radians(2.0)


def test_straight_walk_holds_the_pelvis_yaw() -> None:
    """The stance foot resists the swing leg's yaw moment: on 1.2 m straight ahead (default gait:
    0.20 m steps of 0.7 s) the pelvis keeps its heading and no torque reaches its limit."""
    env = ToroEnv()
    env.locomotion = Walk()
    env.reset(seed=0)
    yaw0 = env.base_se2()[2]
    goal = matrix_to_se2(se2_to_matrix(*env.base_se2()) @ se2_to_matrix(1.2, 0.0, 0.0))
    env.before_step(Command(env.targets, base_goal=goal))
    walk = env.locomotion
    walk.trace = []
    action = np.zeros(7, dtype=np.float32)
    worst = 0.0
    for _ in range(int(np.ceil((2 * walk.plan.duration + 2 * WALK_SETTLE_MAX) / env.dt))):
        if walk.ready:
            break
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
        worst = max(worst, abs(float(np.angle(np.exp(1j * (env.base_se2()[2] - yaw0))))))
    assert walk.status == "done"
    assert worst < STRAIGHT_YAW_TOL, np.degrees(worst)
    assert not any(tick["saturated"] for tick in walk.trace)
