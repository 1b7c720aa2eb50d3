"""The balancing controller (paper Sec. V) on the real model: real MuJoCo, pinocchio and piqp."""

from __future__ import annotations

import gc
import weakref
from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controllers import (
    BalancingConfig,
    ContactModel,
    ControllerConfigError,
    FingerController,
    FootTarget,
    Targets,
    WrenchSolver,
    build_wrench_qp,
    com_is_valid,
    support_margin,
    support_polygon,
)
from controllers.wrench_qp import INFEASIBLE_MARGIN, contact_inequalities
from toro_envs import constants as C
from toro_envs.command import Command
from toro_envs.envs.base import ToroEnv
from toro_envs.locomotion import Walk
from toro_envs.scene import SceneConfig, build_scene
from toro_envs.spatial import matrix_to_se2, se2_to_matrix
from toro_envs.stepping import StepScript, single_step
from toro_envs.wbc import WholeBodyControl, default_config


@pytest.fixture(scope="module")
def floor_model() -> mujoco.MjModel:
    return build_scene(SceneConfig(table=None)).model


def _standing(model: mujoco.MjModel, **config) -> tuple[WholeBodyControl, Targets]:
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    mujoco.mj_forward(model, d)
    wbc = WholeBodyControl(model, d, default_config(**config) if config else None)
    return wbc, wbc.hold_targets()


def _soles(wbc: WholeBodyControl) -> np.ndarray:
    return np.array([wbc.data.site(s).xpos.copy() for s in C.SOLE_SITES])


# --- the wrench distribution QP ----------------------------------------------------------------
def _random_problem(rng: np.random.Generator, contacts=(True, True), scale=1.0):
    """A grasp map of two flat feet at random places around the CoM, and a random required wrench."""
    grasp = np.zeros((6, 12))
    for i in range(2):
        yaw = rng.uniform(-0.5, 0.5)
        r = pin.rpy.rpyToMatrix(0, 0, yaw)
        p = np.array([rng.uniform(-0.1, 0.1), (-1) ** i * 0.11, -0.97])
        grasp[:3, 6 * i : 6 * i + 3] = r
        grasp[3:, 6 * i + 3 : 6 * i + 6] = r
        grasp[3:, 6 * i : 6 * i + 3] = pin.skew(p) @ r
    rhs = np.array([rng.normal(0, 30), rng.normal(0, 30), 750 + rng.normal(0, 50),
                    rng.normal(0, 20), rng.normal(0, 20), rng.normal(0, 5)]) * scale
    default = np.tile([0, 0, 375.0, 0, 0, 0], 2) * np.repeat(np.asarray(contacts, float), 6)
    weights = np.tile([1.0, 1, 1, 20, 20, 20], 2)
    return build_wrench_qp(grasp, rhs, default, weights, ContactModel(), np.array(contacts))


def test_qp_solutions_meet_contact_model_and_equality() -> None:
    rng = np.random.default_rng(0)
    solver = WrenchSolver()
    methods = set()
    for trial in range(200):
        contacts = (True, True) if trial % 4 else (True, False)
        qp = _random_problem(rng, contacts, scale=0.3 if contacts == (True, False) else 1.0)
        sol = solver.solve(qp)
        methods.add(sol.method)
        if sol.softened:
            continue
        assert qp.violation(sol.x) <= 1e-6
        np.testing.assert_allclose(qp.A @ sol.x, qp.b, atol=1e-6)
        if not contacts[1]:
            assert np.all(sol.x[6:] == 0.0)
        # Spelled out: unilateral, friction pyramid, CoP in the sole, torsion (eq. 8).
        cm = ContactModel()
        for w in sol.x.reshape(2, 6)[np.array(contacts)]:
            fz = w[2]
            assert fz >= cm.f_min - 1e-6
            assert abs(w[0]) <= cm.mu / np.sqrt(2) * fz + 1e-6 and abs(w[1]) <= cm.mu / np.sqrt(2) * fz + 1e-6
            assert abs(w[3]) <= cm.half_width * fz + 1e-6 and abs(w[4]) <= cm.half_length * fz + 1e-6
            assert abs(w[5]) <= cm.mu_torsion * fz + 1e-6
    assert {"closed_form", "qp"} <= methods  # both paths were exercised


def test_qp_closed_form_is_the_qp_optimum() -> None:
    """Where the closed form is used, piqp finds the same minimum."""
    rng = np.random.default_rng(5)
    qp = _random_problem(rng)
    qp.b[:] = (0, 0, 750, 0, 0, 0)
    sol = WrenchSolver().solve(qp)
    assert sol.method == "closed_form"
    forced = WrenchSolver(tol=-1.0).solve(qp)  # a negative tolerance rejects the closed form
    assert forced.method == "qp"
    np.testing.assert_allclose(sol.x, forced.x, atol=1e-5)


def test_infeasible_qp_falls_back_and_reports() -> None:
    rng = np.random.default_rng(1)
    qp = _random_problem(rng)
    qp.b[:] = (0, 0, -500.0, 0, 0, 0)  # the floor cannot pull the robot down
    sol = WrenchSolver().solve(qp)
    assert sol.softened and sol.residual > 100
    assert np.all(np.isfinite(sol.x)) and qp.violation(sol.x) <= 1e-6


def _walk_wrench_problems() -> list[tuple]:
    """The wrench QPs the controller hands to its solver in a real walk of 1 m and a quarter turn (``walk``
    locomotion, ``ToroEnv`` seed 0, to its end), with the ``feasible`` argument it passed: its own solver
    called as always, each problem recorded. (A straight 1 m walk gave 386 such problems before the free
    hand had its Cartesian task in walking envs, and none since; this walk gives 771, 550 of them flagged.)"""
    env = ToroEnv()
    env.locomotion = Walk()
    env.reset(seed=0)
    ctrl = env.wbc.controller
    solve, problems = ctrl.solver.solve, []

    def recorded(qp, closed_form=True, single_support=None, feasible=None):
        problems.append((qp, feasible))
        return solve(qp, closed_form, single_support, feasible)

    ctrl.solver.solve = recorded
    goal = matrix_to_se2(se2_to_matrix(*env.base_se2()) @ se2_to_matrix(1.0, 0.0, np.pi / 2))
    env.before_step(Command(env.targets, base_goal=goal))
    while env.locomotion.walking:
        env.locomotion.before_substep(env)
        env.wbc.apply(env.targets)
        mujoco.mj_step(env.model, env.data)
    assert env.locomotion.status == "done"
    return problems


def test_a_walks_infeasible_ticks_skip_the_hard_qp() -> None:
    """In single support eq. (7) has one solution (six free entries, six equations): where it
    violates the contact model by more than INFEASIBLE_MARGIN the tick goes straight to the softened
    problem. On a real walk's problems: the kernel flags exactly those ticks, piqp's hard attempt
    fails on each (the reference path: hard QP, then softened), and the direct softened solve and the
    solver's own certificate (closed form first) give the reference's solutions."""
    problems = _walk_wrench_problems()
    assert len(problems) > 100
    config = BalancingConfig(actuated_joints=("a",))
    solvers = [WrenchSolver(soften_weight=config.soften_weight, soften_moment_weights=config.soften_moment_weights,
                            single_support_moment_weights=config.single_support_moment_weights) for _ in range(3)]
    for qp, feasible in problems:
        free = qp.x_l != qp.x_u
        unique = WrenchSolver()._closed_form(qp)
        flagged = np.count_nonzero(free) == 6 and unique is not None and qp.violation(unique) > INFEASIBLE_MARGIN
        assert (feasible is False) == flagged
        ref = solvers[0].solve(qp, closed_form=False)  # the hard QP first
        direct = solvers[1].solve(qp, closed_form=False, feasible=feasible)
        certified = solvers[2].solve(qp)
        if feasible is not False:  # two feet in the QP, or a feasible single support (turning): the reference's
            assert direct.method == certified.method == ref.method  # way (piqp's warm starts differ: no 1e-9)
            continue
        assert ref.method == direct.method == certified.method == "softened"  # the hard attempt fails on each
        for sol in (direct, certified):
            np.testing.assert_allclose(sol.x, ref.x, rtol=1e-9, atol=1e-9 * np.abs(ref.x).max())
    assert sum(f is False for _, f in problems) > 100


# --- the controller on the robot ----------------------------------------------------------------
def test_zero_error_is_gravity_compensation(floor_model: mujoco.MjModel) -> None:
    """With zero errors the torques are the static ones: g(q) - J^T F for the QP's foot wrenches."""
    wbc, targets = _standing(floor_model)
    d = wbc.data
    d.qpos[floor_model.joint("r_elbow").qposadr[0]] = 1.2  # not only the keyframe
    mujoco.mj_forward(floor_model, d)
    targets = wbc.hold_targets()
    ctrl = wbc.controller
    tau = ctrl.compute(wbc.state(), targets)
    info = ctrl.last
    np.testing.assert_allclose(info.f_c, 0.0, atol=1e-9)
    np.testing.assert_allclose(info.f_int, 0.0, atol=1e-9)
    q = wbc.state().q
    pm = ctrl.model
    pd = pm.createData()
    g = pin.computeGeneralizedGravity(pm, pd, q)
    pin.computeJointJacobians(pm, pd, q)
    pin.updateFramePlacements(pm, pd)
    jtf = np.zeros(pm.nv)
    for fid, w in zip(ctrl.foot_ids, info.foot_wrenches, strict=True):
        r = pd.oMf[fid].rotation
        jtf += pin.getFrameJacobian(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED).T @ np.concatenate([r @ w[:3], r @ w[3:]])
    np.testing.assert_allclose((g - jtf)[:6], 0.0, atol=1e-8)  # the feet carry the whole weight
    np.testing.assert_allclose(tau, (g - jtf)[ctrl.v_idx], atol=1e-8)


def test_stands_still_for_10_s(floor_model: mujoco.MjModel) -> None:
    wbc, targets = _standing(floor_model)
    soles0 = _soles(wbc)
    com0 = targets.com.copy()
    drift = 0.0
    for _ in range(10):
        wbc.step(targets, 1000)
        drift = max(drift, np.linalg.norm(wbc.controller.last.com - com0))
        assert wbc.contacts().all()
    assert drift < 0.005
    assert np.abs(_soles(wbc) - soles0).max() < 1e-3  # no slip, no lift
    assert all(w.number == 0 for w in wbc.data.warning)


def test_com_sway_is_tracked(floor_model: mujoco.MjModel) -> None:
    wbc, targets = _standing(floor_model)
    com0 = targets.com.copy()
    freq, amp = 0.25, 0.03
    errors, reached = [], []
    for k in range(4000):
        t = k * 1e-3
        targets.com = com0 + (0, amp * np.sin(2 * np.pi * freq * t), 0)
        targets.com_vel = np.array([0, amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t), 0])
        wbc.step(targets)
        errors.append(np.linalg.norm(wbc.controller.last.com - targets.com))
        reached.append(wbc.controller.last.com[1] - com0[1])
    assert max(errors[500:]) < 0.01
    assert max(reached) > 0.025 and min(reached) < -0.025  # +/-3 cm really happened
    assert wbc.contacts().all()


def test_hand_reaches_20_cm_while_balancing(floor_model: mujoco.MjModel) -> None:
    wbc, targets = _standing(floor_model)
    com0 = targets.com.copy()
    start = targets.hands[0].copy()
    goal = start.copy()
    goal[:3, 3] += (0.20, 0.0, 0.0)  # 20 cm forward, inside the joint limits from the stand posture
    assert np.linalg.norm(goal[:3, 3] - start[:3, 3]) == pytest.approx(0.20)
    for k in range(3000):
        s = min(1.0, k / 1500)
        s = s * s * (3 - 2 * s)  # smooth 1.5 s motion, then 1.5 s hold
        pose = start.copy()
        pose[:3, 3] = start[:3, 3] + s * (goal[:3, 3] - start[:3, 3])
        targets.hands = (pose,)
        wbc.step(targets)
    assert np.linalg.norm(wbc.data.site(C.CHAIN_TIP).xpos - goal[:3, 3]) < 0.01
    assert np.linalg.norm(wbc.controller.last.com - com0) < 0.01


def test_survives_a_hip_push(floor_model: mujoco.MjModel) -> None:
    """A 15 N s sagittal push (100 ms) at the pelvis, about 60 % of the capture limit."""
    wbc, targets = _standing(floor_model)
    soles0 = _soles(wbc)
    com0 = targets.com.copy()
    pelvis = floor_model.body("pelvis").id
    peak = 0.0
    for k in range(3000):
        wbc.data.xfrc_applied[pelvis, 0] = 150.0 if 200 <= k < 300 else 0.0
        wbc.step(targets)
        peak = max(peak, np.linalg.norm(wbc.controller.last.com[:2] - com0[:2]))
    assert peak > 0.01  # the push moved the robot
    assert np.linalg.norm(wbc.controller.last.com - com0) < 0.005  # and it came back
    assert wbc.data.body("pelvis").xpos[2] > 1.0
    assert np.abs(_soles(wbc) - soles0).max() < 5e-3


def test_bad_targets_and_states_raise(floor_model: mujoco.MjModel) -> None:
    wbc, targets = _standing(floor_model)
    ctrl, state = wbc.controller, wbc.state()
    with pytest.raises(ValueError, match="targets.com contains NaN"):
        ctrl.compute(state, replace(targets, com=np.array([0.0, np.nan, 1.0])))
    with pytest.raises(ValueError, match=r"targets.posture must have shape \(25,\)"):
        ctrl.compute(state, replace(targets, posture=np.zeros(7)))
    with pytest.raises(ValueError, match=r"hands\[0\] contains NaN"):
        bad = targets.hands[0].copy()
        bad[0, 3] = np.inf
        ctrl.compute(state, replace(targets, hands=(bad,)))
    with pytest.raises(ValueError, match="targets.hands must hold 1"):
        ctrl.compute(state, replace(targets, hands=()))
    bad_state = replace(state, v=state.v * np.nan)
    with pytest.raises(ValueError, match="state.q must be finite"):
        ctrl.compute(bad_state, targets)


def test_far_targets_give_finite_saturated_torques(floor_model: mujoco.MjModel) -> None:
    """Targets no foot wrench can realise: the QP softens (7), reports it, torques stay finite."""
    wbc, targets = _standing(floor_model)
    far = replace(targets, com=targets.com + (2.0, 0.0, -1.0))
    tau = wbc.controller.compute(wbc.state(), far)
    info = wbc.controller.last
    assert info.solution.softened
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= wbc.controller.torque_limits)


def test_config_validation() -> None:
    with pytest.raises(ControllerConfigError, match="com_stiffness"):
        BalancingConfig(actuated_joints=("a",), com_stiffness=(-1.0, 0, 0))
    with pytest.raises(ControllerConfigError, match="null_stiffness"):
        BalancingConfig(actuated_joints=("a", "b"), null_stiffness=np.ones(3))
    with pytest.raises(ControllerConfigError, match="mu"):
        ContactModel(mu=0.0)
    with pytest.raises(ControllerConfigError, match="distinct"):
        BalancingConfig(actuated_joints=("a", "a"))


def test_finger_controller_closes_in_close_time() -> None:
    fc = FingerController(np.zeros(6), np.full(6, 1.6), close_time=0.8)
    out = [fc.compute(1.0, 0.2, 0.01) for _ in range(100)]
    levels = [o[1] / 1.6 for o in out]
    assert levels[39] == pytest.approx(0.5, abs=1e-9)  # half closed after 0.4 s
    assert levels[79] == pytest.approx(1.0) and levels[-1] == pytest.approx(1.0)
    assert all(o[0] == 0.2 for o in out)  # thumb rotation passes through
    with pytest.raises(ValueError):
        fc.compute(np.nan, 0.0, 0.01)


def test_support_polygon_and_com_validity() -> None:
    corners = np.array([[0.1, 0.16], [0.1, 0.06], [-0.1, 0.16], [-0.1, 0.06],
                        [0.1, -0.06], [0.1, -0.16], [-0.1, -0.06], [-0.1, -0.16]])
    poly = support_polygon(corners)
    assert len(poly) == 4
    assert support_margin(np.zeros(2), poly) == pytest.approx(0.1)
    np.testing.assert_array_equal(com_is_valid(np.array([[0.0, 0.0], [0.095, 0.0], [0.2, 0.0]]), corners, 0.02),
                                  [True, False, False])


def test_pushed_robot_controller_stays_finite(floor_model: mujoco.MjModel) -> None:
    """A push too hard to survive: torques stay finite and within limits all the way down."""
    wbc, targets = _standing(floor_model)
    pelvis = floor_model.body("pelvis").id
    for k in range(1500):
        wbc.data.xfrc_applied[pelvis, 0] = 600.0 if 100 <= k < 200 else 0.0
        wbc.step(targets)
        assert np.all(np.isfinite(wbc.last_tau))
    assert np.all(np.abs(wbc.last_tau) <= wbc.controller.torque_limits)


# --- the fast assembly of compute() against the step-by-step methods -----------------------------
def _reference_tau(ctrl, state, targets) -> np.ndarray:
    """Eq. (9) assembled from the public step functions, one end-effector at a time (the
    controller's first, unoptimised form): what compute() must reproduce. Under a contact plan the
    feet in the wrench distribution are those of compute()'s last tick (the touchdown bookkeeping
    is tested on its own)."""
    d, c = ctrl.data, ctrl.config
    ctrl.kinematics(state.q)
    ctrl._update_minv(state.q)
    com = d.com[0].copy()
    base_rot = d.oMi[1].rotation
    f_c = ctrl.com_wrench(com, d.Jcom @ state.v, base_rot, base_rot @ state.v[3:6], targets)
    rhs = ctrl.mass * ctrl.g0 - f_c
    rhs[:3] += ctrl.mass * targets.com_acc
    contacts, bounds, feet = state.contacts, None, targets.feet
    if feet is not None:
        contacts = ctrl.last.in_qp
        f_max = np.array([f.load for f in feet]) * c.contact.f_max
        f_min = np.minimum([c.contact.f_min if f.f_min is None else f.f_min for f in feet], f_max)
        bounds = np.array([f_min, f_max])
    rows, wrenches = [], []
    vels = targets.hand_vels or (np.zeros(6),) * len(ctrl.hand_ids)
    for fid, target, tvel in zip(ctrl.hand_ids, targets.hands, vels, strict=True):
        j6, ji = ctrl.ee_jacobians(fid)
        w = ctrl.hand_wrench(d.oMf[fid], j6 @ state.v, target, tvel)
        rhs -= ctrl.adjoint_transpose(d.oMf[fid].translation) @ w
        rows.append(ji)
        wrenches.append(w)
    contact_rows = []
    for i, fid in enumerate(ctrl.foot_ids):
        j6, ji = ctrl.ee_jacobians(fid)
        if contacts[i]:
            contact_rows.append((i, ji))
        elif feet is not None and feet[i].pose is not None:
            tw = np.zeros(6) if feet[i].twist is None else feet[i].twist
            w = ctrl.foot_wrench(d.oMf[fid], j6 @ state.v, feet[i].pose, tw)
            rhs -= ctrl.adjoint_transpose(d.oMf[fid].translation) @ w
            rows.append(ji)
            wrenches.append(w)
        else:
            w = ctrl.hand_wrench(d.oMf[fid], j6 @ state.v, ctrl._foot_hold[i], np.zeros(6))
            rhs -= ctrl.adjoint_transpose(d.oMf[fid].translation) @ w
            rows.append(ji)
            wrenches.append(w)
    sol = WrenchSolver(soften_weight=c.soften_weight, soften_moment_weights=c.soften_moment_weights,
                       single_support_moment_weights=c.single_support_moment_weights).solve(
        ctrl.wrench_problem(rhs, contacts, bounds))
    foot_w = sol.x.reshape(-1, 6)
    tau = np.zeros(ctrl.n)
    for i, ji in contact_rows:
        r = d.oMf[ctrl.foot_ids[i]].rotation
        tau -= ji.T @ np.concatenate([r @ foot_w[i, :3], r @ foot_w[i, 3:]])
    for ji, w in zip(rows, wrenches, strict=True):
        tau -= ji.T @ w
    jac = np.vstack([ji for _, ji in contact_rows] + rows)
    dq = state.v[ctrl.v_idx]
    tau_null = c.null_stiffness * (state.q[ctrl.q_idx] - targets.posture) + c.null_damping * dq
    tau -= ctrl.project_null(jac, tau_null) + c.joint_damping * dq
    return np.clip(tau, -ctrl.torque_limits, ctrl.torque_limits)


@pytest.mark.parametrize("dynamic", [True, False])
def test_compute_matches_the_step_by_step_form(floor_model: mujoco.MjModel, dynamic: bool) -> None:
    wbc, targets = _standing(floor_model, dynamic_projector=dynamic)
    ctrl = wbc.controller
    rng = np.random.default_rng(3)
    methods = set()
    for trial in range(40):
        state = wbc.state()
        state.q[7:] += rng.normal(0, 0.05, state.q.size - 7)
        state.v[:] = rng.normal(0, 0.3, state.v.size)
        state.contacts = np.array([trial % 3 != 1, trial % 5 != 2])
        t = replace(targets, com=targets.com + rng.normal(0, 0.03, 3),
                    hand_vels=(rng.normal(0, 0.1, 6),) if trial % 2 else None)
        tau = ctrl.compute(state, t)  # also sets the hold pose of a foot that just lifted
        method = ctrl.last.solution.method
        methods.add(method)
        # piqp solves to its tolerance, from a scaling it reuses across ticks (the reference's
        # solver is new): its solutions agree to ~1e-5 N m, the closed form's to rounding
        atol = 1e-6 if method == "closed_form" else 1e-4
        np.testing.assert_allclose(tau, _reference_tau(ctrl, state, t), rtol=1e-6, atol=atol)
    assert len(methods) >= 2  # more than the closed-form path was compared


def test_compute_matches_the_step_by_step_form_under_a_plan(floor_model: mujoco.MjModel) -> None:
    """As above with contact plans: load bounds, swing feet with targets and twists, CoM feedforward."""
    wbc, targets = _standing(floor_model)
    ctrl = wbc.controller
    rng = np.random.default_rng(5)
    soles = _soles(wbc)
    for trial in range(30):
        state = wbc.state()
        state.q[7:] += rng.normal(0, 0.03, state.q.size - 7)
        state.v[:] = rng.normal(0, 0.3, state.v.size)
        state.foot_forces = np.full(2, 400.0)
        swing = trial % 3
        feet = []
        for i in range(2):
            pose = np.eye(4)
            pose[:3, 3] = soles[i] + rng.normal(0, 0.03, 3)
            feet.append(FootTarget(swing=swing == i + 1, load=float(rng.uniform(0.05, 1.0)),
                                   f_min=float(rng.uniform(0, 100)) if trial % 2 else None,
                                   pose=pose if trial % 4 else None, twist=rng.normal(0, 0.2, 6)))
        t = replace(targets, com=targets.com + rng.normal(0, 0.02, 3), com_acc=rng.normal(0, 0.5, 3), feet=tuple(feet))
        tau = ctrl.compute(state, t)
        atol = 1e-6 if ctrl.last.solution.method == "closed_form" else 1e-4
        np.testing.assert_allclose(tau, _reference_tau(ctrl, state, t), rtol=1e-6, atol=atol)


def test_softening_keeps_the_force_and_gives_up_the_moment() -> None:
    """An infeasible demand: with the moment rows weighted down, the force rows are met better."""
    rng = np.random.default_rng(2)
    qp = _random_problem(rng)
    qp.b[:] = (400.0, 0, 750, 0, 0, 0)  # more horizontal force than friction gives
    res = {}
    for m in (1.0, 0.01):
        sol = WrenchSolver(soften_moment_weights=m).solve(qp)
        assert sol.softened and qp.violation(sol.x) <= 1e-6
        r = qp.A @ sol.x - qp.b
        res[m] = (np.linalg.norm(r[:3]), np.linalg.norm(r[3:]))
    assert res[0.01][0] < res[1.0][0]
    with pytest.raises(ControllerConfigError, match="soften_moment_weights"):
        BalancingConfig(actuated_joints=("a",), soften_moment_weights=(1.0, 0.0, 1.0))


def test_a_walks_single_support_has_its_own_torsion_bound_and_softening() -> None:
    """In a walk's single support (``single_support=True``) the stance foot's torsion bound is
    ``mu_torsion_single_support`` and an outward roll moment beyond the sole is given up for the
    force (roll weight 0.01); otherwise the standing bound and weights (roll 1) apply."""
    cm = ContactModel()
    for single, torsion in ((False, cm.mu_torsion), (True, cm.mu_torsion_single_support)):
        g, _, _, _ = contact_inequalities(cm, np.array([True, False]), single_support=single)
        assert np.isclose(-g[8, 2], torsion) and g[8, 5] == 1.0  # row: tau_z - torsion f_z <= 0
    rng = np.random.default_rng(3)
    one = _random_problem(rng, contacts=(True, False))
    one.b[:] = (0.0, 120.0, 750.0, 60.0, 0.0, 0.0)  # sideways force and roll: the CoP beyond the sole
    solver = WrenchSolver(soften_moment_weights=(1.0, 0.01, 1.0), single_support_moment_weights=(0.01, 0.01, 1.0))
    for single, weights in ((True, (0.01, 0.01, 1.0)), (False, (1.0, 0.01, 1.0))):
        sol = solver.solve(one, single_support=single)
        alone = WrenchSolver(soften_moment_weights=weights).solve(one)
        assert sol.softened and alone.softened
        np.testing.assert_allclose(sol.x, alone.x, atol=1e-6)
    force_residual = [np.linalg.norm((one.A @ solver.solve(one, single_support=s).x - one.b)[:3])
                      for s in (True, False)]
    assert force_residual[0] < force_residual[1]
    with pytest.raises(ControllerConfigError, match="single_support_moment_weights"):
        BalancingConfig(actuated_joints=("a",), single_support_moment_weights=(0.0, 0.01, 1.0))


def test_targets_as_lists_and_contact_flags(floor_model: mujoco.MjModel) -> None:
    """Targets given as lists pass the (slow-path) validation; contacts() equals a brute-force scan."""
    wbc, targets = _standing(floor_model)
    listed = replace(targets, com=targets.com.tolist(), posture=list(targets.posture))
    listed.validate(1, 25)
    with pytest.raises(ValueError, match="targets.com contains NaN"):
        replace(targets, com=[0.0, float("nan"), 1.0]).validate(1, 25)
    for _ in range(3):
        wbc.step(targets, 50)
        geoms = wbc.data.contact.geom[: wbc.data.ncon]
        brute = np.array([np.any(geoms == floor_model.geom(f"{s}_foot_col").id) for s in C.SIDES])
        np.testing.assert_array_equal(wbc.contacts(), brute)
    wbc.data.qpos[2] += 0.2  # lifted clear of the floor: no contact at all
    mujoco.mj_forward(floor_model, wbc.data)
    assert not wbc.contacts().any()


@pytest.mark.parametrize(("axis", "impulse"), [(0, 20.0), (1, 30.0)])
def test_survives_pushes_near_the_capture_limit(floor_model: mujoco.MjModel, axis: int, impulse: float) -> None:
    """Sagittal 20 N s and lateral 30 N s hip pushes (about 80 % of the DCM capture limits, 24 and
    40 N s for this model): the feet stay flat and in place and the CoM comes back."""
    wbc, targets = _standing(floor_model)
    corners = wbc.corner_sites.ravel()
    corners0 = wbc.data.site_xpos[corners].copy()
    com0 = targets.com.copy()
    pelvis = floor_model.body("pelvis").id
    lift = 0.0
    for k in range(3500):
        wbc.data.xfrc_applied[pelvis, axis] = impulse / 0.1 if 100 <= k < 200 else 0.0
        wbc.step(targets)
        lift = max(lift, float(np.max(wbc.data.site_xpos[corners, 2] - corners0[:, 2])))
    assert lift < 5e-3
    assert np.abs(wbc.data.site_xpos[corners, :2] - corners0[:, :2]).max() < 5e-3
    assert np.linalg.norm(wbc.controller.last.com - com0) < 0.01
    assert wbc.contacts().all()


def test_targets_changed_in_place_are_read(floor_model: mujoco.MjModel) -> None:
    """The controller reuses its view of the same target arrays tick after tick; values written into
    them in place (as a planner streaming setpoints may do) are what the next tick reads."""
    wbc, targets = _standing(floor_model)
    ctrl, state = wbc.controller, wbc.state()
    ctrl.compute(state, targets)
    targets.com[1] += 0.02  # in place: the same array object
    targets.hands[0][2, 3] += 0.05
    tau = ctrl.compute(state, targets)
    fresh = replace(targets, com=targets.com.copy(), hands=(targets.hands[0].copy(),))
    np.testing.assert_allclose(tau, ctrl.compute(state, fresh), atol=1e-9)
    assert np.abs(tau - ctrl.compute(state, replace(fresh, com=fresh.com - [0, 0.02, 0]))).max() > 1.0


def test_kernel_log3_matches_pinocchio_near_zero_and_pi() -> None:
    """The compiled rotation error equals pin.log3 for random, tiny and nearly half-turn rotations."""
    from controllers import _kernels

    rng = np.random.default_rng(4)
    out = np.empty(3)
    for angle in [*rng.uniform(0, np.pi, 200), 1e-9, 1e-5, 1e-3, np.pi - 1e-2, np.pi - 1e-4, np.pi - 1e-7]:
        axis = rng.normal(size=3)
        rot = pin.exp3(angle * axis / np.linalg.norm(axis))
        _kernels.log3(rot, out)
        expected = pin.log3(rot)
        if angle > np.pi - 1e-3:  # +-pi axis sign is a convention; compare as rotations
            np.testing.assert_allclose(pin.exp3(out), rot, atol=1e-7)
            assert abs(np.linalg.norm(out) - np.linalg.norm(expected)) < 1e-7
        else:
            np.testing.assert_allclose(out, expected, atol=1e-10)
    a = rng.normal(size=(18, 18))
    spd, b = a @ a.T + np.eye(18), rng.normal(size=18)
    x = b.copy()
    assert _kernels.chol_solve(spd.copy(), x)
    np.testing.assert_allclose(spd @ x, b, atol=1e-9)
    assert not _kernels.chol_solve(-spd, b.copy())  # not positive definite: reported, as dposv does


# --- walking: single support under a contact plan ----------------------------------------------
def test_single_support_step(floor_model: mujoco.MjModel) -> None:
    """One scripted step (toro_envs.stepping): the CoM over the left sole with the right foot's load
    ramped to zero, the right foot lifted 5 cm by its target, held 1 s, put down 10 cm forward
    (touchdown from force and height), the CoM shifted back. No fall, no NaN, no torque at its
    limit, the stance foot does not slip or twist, and the lifting foot carries < 5 % of the weight
    at lift-off."""
    wbc, hold = _standing(floor_model)
    wbc.step(hold, 300)
    ctrl, d = wbc.controller, wbc.data
    stance = d.site("l_sole")
    p0, r0 = stance.xpos.copy(), stance.xmat.reshape(3, 3).copy()
    x0 = d.site("r_sole").xpos[0]
    slip = twist = 0.0
    phase = None
    lift_off_force = None
    in_qp = {}
    for tick in single_step(wbc, hold, StepScript(swing=0)):
        if tick.phase == "lift" and phase != "lift":
            lift_off_force = wbc.sole_forces()[0]
        phase = tick.phase
        wbc.step(tick.targets)
        last = ctrl.last
        assert np.all(np.isfinite(wbc.last_tau)) and not last.saturated, phase
        in_qp.setdefault(phase, set()).add(tuple(last.in_qp))
        slip = max(slip, float(np.linalg.norm(stance.xpos[:2] - p0[:2])))
        rel = stance.xmat.reshape(3, 3) @ r0.T
        twist = max(twist, abs(float(np.arctan2(rel[1, 0], rel[0, 0]))))
    assert lift_off_force < 0.05 * ctrl.mass * 9.81
    assert slip < 1e-3 and twist < np.radians(0.05)
    assert in_qp["hold"] == {(False, True)} and in_qp["settle"] == {(True, True)}
    assert d.qpos[2] > 1.0  # the pelvis is up: no fall
    assert abs(d.site("r_sole").xpos[0] - x0 - 0.10) < 0.01 and wbc.contacts().all()
    assert np.linalg.norm(ctrl.last.com[:2] - hold.com[:2] - (0.05, 0.0)) < 0.01  # between the feet again


def test_planned_swing_and_touchdown(floor_model: mujoco.MjModel) -> None:
    """A foot planned in swing leaves the wrench distribution although it still touches; planned in
    stance again it re-enters only once it carries the touchdown force."""
    wbc, hold = _standing(floor_model)
    ctrl = wbc.controller
    state = wbc.state(forces=True)
    assert state.contacts.all()
    ctrl.compute(state, replace(hold, feet=(FootTarget(swing=True, load=0.0), FootTarget())))
    assert ctrl.last.in_qp.tolist() == [False, True]
    assert np.abs(ctrl.last.foot_wrenches[0]).max() < 1e-6  # fixed to zero (piqp: to its tolerance)
    state.foot_forces = np.array([5.0, 700.0])  # touching, but not yet loaded: not landed
    ctrl.compute(state, replace(hold, feet=(FootTarget(load=0.1), FootTarget())))
    assert ctrl.last.in_qp.tolist() == [False, True]
    state.foot_forces = np.array([40.0, 700.0])
    ctrl.compute(state, replace(hold, feet=(FootTarget(load=0.1), FootTarget())))
    assert ctrl.last.in_qp.tolist() == [True, True]
    wrenches = ctrl.last.foot_wrenches
    assert wrenches[0, 2] <= 0.1 * ctrl.config.contact.f_max + 1e-6  # the load bound holds
    assert wrenches[1, 2] > 3 * wrenches[0, 2]  # the rest on the other foot


def test_com_acceleration_feedforward_enters_the_demand(floor_model: mujoco.MjModel) -> None:
    """com_acc adds m a to the force the feet must provide (eq. 7's right-hand side)."""
    wbc, hold = _standing(floor_model)
    ctrl, state = wbc.controller, wbc.state()
    ctrl.compute(state, hold)
    b0 = ctrl.last.qp.b
    acc = np.array([0.3, -0.2, 0.5])
    ctrl.compute(state, replace(hold, com_acc=acc))
    np.testing.assert_allclose(ctrl.last.qp.b - b0, np.r_[ctrl.mass * acc, 0, 0, 0], atol=1e-9)


_QP_FIELDS = ("P", "c", "A", "b", "x_l", "x_u", "default", "weights")


def _late_read_run(model: mujoco.MjModel, read_at_once: bool) -> tuple[list, list]:
    """Ticks under contact plans (random loads and CoM accelerations, single and double support)
    and without one; each tick's wrench QP arrays, read at once or after the last tick, and each
    tick's ``last_method``."""
    wbc, hold = _standing(model)
    ctrl, state = wbc.controller, wbc.state()
    state.foot_forces = np.full(2, 400.0)
    rng = np.random.default_rng(11)
    infos, methods = [], []
    for trial in range(12):
        loads = rng.uniform(0.05, 1.0, 2)
        feet = None if trial % 4 == 3 else (FootTarget(swing=trial % 4 == 1, load=float(loads[0])),
                                           FootTarget(load=float(loads[1])))
        ctrl.compute(state, replace(hold, com_acc=rng.normal(0.0, 1.0, 3), feet=feet))
        info = ctrl.last
        com, com_vel = ctrl.last_com
        np.testing.assert_array_equal(com, info.com)
        np.testing.assert_array_equal(com_vel, info.com_vel)
        np.testing.assert_array_equal(ctrl.last_in_qp, info.in_qp)
        assert ctrl.last_method == info.solution.method
        methods.append(ctrl.last_method)
        infos.append(info)
        if read_at_once:
            infos[-1] = _qp_arrays(info.qp)
    return [i if read_at_once else _qp_arrays(i.qp) for i in infos], methods


def _qp_arrays(qp) -> list[np.ndarray]:
    return [np.array(getattr(qp, f)) for f in _QP_FIELDS] + [np.array(a) for a in qp.stacked]


def test_last_read_after_later_ticks_is_its_own_tick(floor_model: mujoco.MjModel) -> None:
    """``last_com``, ``last_in_qp`` and ``last_method`` equal :attr:`last`'s fields; ``last.qp`` (built on
    first access from copies of its tick's buffers) read after eleven more ticks is the problem of its
    own tick, the same as read at once: closed-form, QP and plan-free ticks."""
    at_once, methods = _late_read_run(floor_model, read_at_once=True)
    late, methods_late = _late_read_run(floor_model, read_at_once=False)
    assert methods == methods_late
    assert "closed_form" in methods and {"qp", "softened"} & set(methods)
    for tick, (a, b) in enumerate(zip(at_once, late, strict=True)):
        for name, x, y in zip(_QP_FIELDS + ("G stacked", "h stacked"), a, b, strict=True):
            np.testing.assert_array_equal(x, y, err_msg=f"tick {tick}: {name}")
    assert any(not np.array_equal(a[3], at_once[0][3]) for a in at_once[1:])  # the ticks' problems differ


def test_a_kept_info_does_not_keep_the_controller_alive(floor_model: mujoco.MjModel) -> None:
    """A :class:`ControllerInfo` kept after its controller is gone holds no reference to it, and its
    lazily built ``qp`` still works: the tick's solution meets the QP's wrench balance A x = b, on a
    closed-form tick and on one under a contact plan (its own bounds and weights)."""
    wbc, hold = _standing(floor_model)
    ctrl, state = wbc.controller, wbc.state()
    state.foot_forces = np.full(2, 400.0)
    ctrl.compute(state, hold)
    plain = ctrl.last
    ctrl.compute(state, replace(hold, feet=(FootTarget(load=0.3), FootTarget(load=0.7))))
    planned = ctrl.last
    assert callable(plain.qp_source) and callable(planned.qp_source)  # not built yet
    alive = weakref.ref(ctrl)
    del wbc, ctrl
    gc.collect()
    assert alive() is None
    for info in (plain, planned):
        qp = info.qp
        np.testing.assert_allclose(qp.A @ info.solution.x, qp.b, atol=1e-6)
    assert not np.array_equal(planned.qp.weights, plain.qp.weights) or not np.array_equal(planned.qp.x_u,
                                                                                           plain.qp.x_u)


def test_bad_plans_raise(floor_model: mujoco.MjModel) -> None:
    wbc, hold = _standing(floor_model)
    ctrl, state = wbc.controller, wbc.state()
    bad_pose = np.eye(4)
    bad_pose[0, 3] = np.nan
    for feet, match in [((FootTarget(swing=True), FootTarget(swing=True)), "every foot in swing"),
                        ((FootTarget(load=1.5), FootTarget()), r"feet\[0\].load must lie in \[0, 1\]"),
                        ((FootTarget(load=float("nan")), FootTarget()), r"load must lie in \[0, 1\]"),
                        ((FootTarget(swing=True, pose=bad_pose), FootTarget()), r"feet\[0\].pose must be finite"),
                        ((FootTarget(swing=True, twist=np.zeros(3)), FootTarget()), r"twist must be finite"),
                        ((FootTarget(f_min=-1.0), FootTarget()), "f_min"),
                        ((FootTarget(),), "2 FootTarget")]:
        with pytest.raises(ValueError, match=match):
            ctrl.compute(state, replace(hold, feet=feet))
    with pytest.raises(ValueError, match="2 FootTarget"):  # through the env's path too
        wbc.apply(replace(hold, feet=(FootTarget(),) * 3))
    ctrl.compute(state, replace(hold, feet=(FootTarget(swing=True), FootTarget())))
    with pytest.raises(ValueError, match="foot_forces"):  # landing needs the measured forces
        ctrl.compute(state, replace(hold, feet=(FootTarget(), FootTarget())))
    with pytest.raises(ValueError, match="com_acc contains NaN"):
        ctrl.compute(state, replace(hold, com_acc=np.array([0.0, np.nan, 0.0])))


def test_sole_forces_match_mujoco(floor_model: mujoco.MjModel) -> None:
    """The compiled sole normal forces equal mj_contactForce summed per sole; standing they carry the weight."""
    wbc, hold = _standing(floor_model)
    wbc.step(hold, 200)
    d = wbc.data
    expected, f = np.zeros(2), np.zeros(6)
    for c in range(d.ncon):
        mujoco.mj_contactForce(floor_model, d, c, f)
        for s, g in enumerate(wbc.foot_geoms):
            expected[s] += f[0] if g in d.contact.geom[c] else 0.0
    np.testing.assert_allclose(wbc.sole_forces(), expected, rtol=1e-12)
    assert abs(expected.sum() - wbc.controller.mass * 9.81) < 0.02 * wbc.controller.mass * 9.81


# --- the compiled rigid-body terms and the action layer's compiled tick ---------------------------
def test_compiled_rigid_body_terms_match_pinocchio() -> None:
    """controllers._dynamics against pinocchio on random configurations of the controller's model:
    placements, data.J, CoM and its Jacobian, and M^-1 through the tree factorization."""
    from controllers import _dynamics
    from toro_envs.robot import Robot

    pm = Robot().pin_model(lock_fingers=True)
    pd = pm.createData()
    fids = tuple(pm.getFrameId(f) for f in (*C.SOLE_SITES, C.CHAIN_TIP))
    ints, floats = _dynamics.model_constants(pm, fids)
    dof_parent = ints[-pm.nv :]
    jfull, jcom, com = np.zeros((6, pm.nv)), np.zeros((3, pm.nv)), np.zeros(3)
    poses, ld = np.zeros((len(fids), 4, 4)), np.zeros((pm.nv, pm.nv))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = pin.randomConfiguration(pm, -3 * np.ones(pm.nq), 3 * np.ones(pm.nq))
        _dynamics.terms(q, ints, floats, pm.njoints, jfull, jcom, com, poses, ld)
        pin.jacobianCenterOfMass(pm, pd, q, False)
        np.testing.assert_allclose(jfull, pd.J, atol=1e-12)
        np.testing.assert_allclose(jcom, pd.Jcom, atol=1e-12)
        np.testing.assert_allclose(com, pd.com[0], atol=1e-12)
        for e, fid in enumerate(fids):
            np.testing.assert_allclose(poses[e], pin.updateFramePlacement(pm, pd, fid).homogeneous, atol=1e-12)
        minv = pin.computeMinverse(pm, pd, q)
        minv = np.triu(minv) + np.triu(minv, 1).T
        b = rng.normal(size=pm.nv)
        x = b.copy()
        _dynamics.solve(ld, dof_parent, x)
        np.testing.assert_allclose(x, minv @ b, rtol=1e-9, atol=1e-12)
        z = rng.normal(size=(pm.nv, 4))
        zs = z.copy()
        _dynamics.solve_lt_scaled(ld, dof_parent, zs)
        np.testing.assert_allclose(zs.T @ zs, z.T @ minv @ z, rtol=1e-9, atol=1e-9)


def test_compiled_dynamics_refuses_other_joints() -> None:
    from controllers import _dynamics

    with pytest.raises(ValueError, match="free flyer"):  # a fixed-base arm
        _dynamics.model_constants(pin.buildSampleModelManipulator(), ())
    model = pin.Model()
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.addJoint(base, pin.JointModelPX(), pin.SE3.Identity(), "slider")
    with pytest.raises(ValueError, match="slider"):
        _dynamics.model_constants(model, ())


def test_apply_writes_the_tick_controls(floor_model: mujoco.MjModel) -> None:
    """WholeBodyControl.apply's compiled write: body torques, neck targets, and each hand's finger
    targets as a FingerController with the same commands gives them."""
    wbc, targets = _standing(floor_model)
    wbc.set_grip({"r": 1.0})
    wbc.thumb_rot["l"] = 0.3
    ref = {s: FingerController(wbc.fingers[s].open, wbc.fingers[s].closed) for s in C.SIDES}
    act = wbc.robot.finger_actuator_ids
    for _ in range(50):
        tau = wbc.apply(targets)
        mujoco.mj_step(wbc.model, wbc.data)
        np.testing.assert_array_equal(wbc.data.ctrl[wbc.robot.body_actuator_ids], tau)
        np.testing.assert_array_equal(wbc.data.ctrl[wbc.robot.neck_actuator_ids], wbc.neck_target)
        for s in C.SIDES:
            expected = ref[s].compute(wbc.grip[s], wbc.thumb_rot[s], wbc.dt)
            np.testing.assert_array_equal(wbc.data.ctrl[act[s]], expected)
            assert wbc.fingers[s].level == ref[s].level
    assert wbc.fingers["r"].level == pytest.approx(50 * wbc.dt / 0.8) and wbc.fingers["l"].level == 0.0
    wbc.thumb_rot["r"] = float("nan")
    with pytest.raises(ValueError, match="thumb"):
        wbc.apply(targets)
