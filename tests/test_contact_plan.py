"""The contact plan as one array (controllers.ContactPlan, read by the compiled controllers._kernels.plan_feet)
against the same plan as FootTargets (BalancingController._plan, the Python form): the same feet in the wrench
distribution, force bounds, landings and sole targets along a real walk, and the same errors."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from controllers import ContactPlan, FootTarget
from controllers import _kernels as K
from toro_envs.command import Command
from toro_envs.envs.base import ToroEnv
from toro_envs.locomotion import Walk
from toro_envs.scene import SceneConfig, build_scene
from toro_envs.spatial import matrix_to_se2, se2_to_matrix
from toro_envs.wbc import WholeBodyControl


def _foot_targets(plan: ContactPlan) -> tuple[FootTarget, ...]:
    """The plan's rows as FootTargets (copies; f_min explicit)."""
    return tuple(FootTarget(swing=bool(r[K.PLAN_SWING]), load=float(r[K.PLAN_LOAD]), f_min=float(r[K.PLAN_F_MIN]),
                            pose=r[K.PLAN_POSE : K.PLAN_TWIST].reshape(4, 4).copy() if r[K.PLAN_HAS_POSE] else None,
                            twist=r[K.PLAN_TWIST :].copy() if r[K.PLAN_HAS_TWIST] else None) for r in plan.values)


def test_compiled_contact_plan_equals_the_python_form_on_a_real_walk() -> None:
    """A real walk (ToroEnv seed 0, 0.5 m forward and a 45 deg turn, to its end): every tick's ContactPlan
    (the walk's compiled tick) and the same plan as FootTargets, from the same landed flags and state,
    give bit-identical feet in the distribution, bounds, landed flags and sole targets, and the same
    answer to needs_foot_forces; touchdowns by force and height occur (feet landing)."""
    env = ToroEnv()
    env.locomotion = walk = Walk()
    env.reset(seed=0)
    env.before_step(Command(env.targets, base_goal=matrix_to_se2(se2_to_matrix(*env.base_se2())
                                                                 @ se2_to_matrix(0.5, 0.0, np.pi / 4))))
    wbc = env.wbc
    ctrl, wk = wbc.controller, wbc.controller._views
    planned = landings = 0
    while walk.walking:
        walk.before_substep(env)
        plan = env.targets.feet
        if type(plan) is ContactPlan:
            planned += 1
            feet = _foot_targets(plan)
            needs = ctrl.needs_foot_forces(plan)
            assert needs == ctrl.needs_foot_forces(feet)
            state = wbc._read_state(True)
            landed = ctrl._landed.copy()
            outs = []
            for form in (feet, plan):
                ctrl._landed[:] = landed
                run = ctrl._plan if form is feet else ctrl._plan_rows
                in_qp, bounds = run(form, state, state.contacts)
                outs.append([in_qp.copy(), bounds.copy(), ctrl._landed.copy(), wk.foot_mode.copy(),
                             wk.foot_target.copy(), wk.foot_twist.copy()])
            for a, b in zip(*outs, strict=True):
                assert np.array_equal(a, b), (a, b)
            landings += int(np.sum(outs[1][2] & ~landed))
        wbc.apply(env.targets)
        mujoco.mj_step(env.model, env.data)
    assert walk.status == "done" and planned > 3000 and landings == walk.touchdowns >= len(walk.plan.footsteps.steps)


def test_bad_contact_plans_raise_by_name() -> None:
    """The errors of the FootTarget form, for the same plans as rows."""
    model = build_scene(SceneConfig(table=None)).model
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    mujoco.mj_forward(model, d)
    wbc = WholeBodyControl(model, d)
    hold = wbc.hold_targets()
    ctrl, state = wbc.controller, wbc.state()
    f_min = ctrl.config.contact.f_min
    bad_pose = np.eye(4)
    bad_pose[0, 3] = np.nan
    for feet, match in [((FootTarget(swing=True), FootTarget(swing=True)), "every foot in swing"),
                        ((FootTarget(load=1.5), FootTarget()), r"feet\[0\].load must lie in \[0, 1\]"),
                        ((FootTarget(), FootTarget(load=float("nan"))), r"feet\[1\].load must lie in \[0, 1\]"),
                        ((FootTarget(swing=True, pose=bad_pose), FootTarget()), r"feet\[0\].pose must be finite"),
                        ((FootTarget(f_min=-1.0), FootTarget()), r"feet\[0\].f_min"),
                        ((FootTarget(),), "2 foot row")]:
        with pytest.raises(ValueError, match=match):
            ctrl.compute(state, replace(hold, feet=ContactPlan.from_feet(feet, f_min)))
    ctrl.compute(state, replace(hold, feet=ContactPlan.from_feet((FootTarget(swing=True), FootTarget()), f_min)))
    with pytest.raises(ValueError, match="foot_forces"):  # landing needs the measured forces
        ctrl.compute(state, replace(hold, feet=ContactPlan.from_feet((FootTarget(), FootTarget()), f_min)))
    with pytest.raises(ValueError, match="contiguous float64"):
        ContactPlan(np.zeros((2, K.PLAN_WIDTH - 1)))
