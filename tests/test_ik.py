"""IK of the manipulation chain (expert.ik): round trips, limits, failure within the timeout, inputs."""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import expert.ik as ik_module
from expert.ik import IKSolver
from reachability import MANIPULATION_CHAIN
from toro_envs.robot import Robot

#: Correctness tests time the solver by its own CPU time, so that a loaded machine's preemption
#: cannot make them fail (speed is measured in benchmarks/bench_ik.py).
CPU = time.thread_time


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


@pytest.fixture(scope="module")
def ik(robot: Robot) -> IKSolver:
    return IKSolver(robot.pin_full, MANIPULATION_CHAIN.joints, MANIPULATION_CHAIN.tip, MANIPULATION_CHAIN.base)


def _pose_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(pin.log6(pin.SE3(a).actInv(pin.SE3(b))).vector))


def test_fk_matches_mujoco(robot: Robot, ik: IKSolver) -> None:
    """The reduced model's tip pose in the pelvis frame equals MuJoCo's site pose, on random states."""
    m = robot.mj_model
    d = mujoco.MjData(m)
    adr = [m.joint(j).qposadr[0] for j in MANIPULATION_CHAIN.joints]
    rng = np.random.default_rng(3)
    for _ in range(5):
        d.qpos[:] = robot.stand_qpos()
        d.qpos[:3] += rng.normal(scale=0.1, size=3)
        quat = rng.normal(size=4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        q = ik.random_configuration(rng)
        d.qpos[adr] = q
        mujoco.mj_kinematics(m, d)
        pelvis = np.eye(4)
        pelvis[:3, :3], pelvis[:3, 3] = d.body("pelvis").xmat.reshape(3, 3), d.body("pelvis").xpos
        tcp = np.eye(4)
        tcp[:3, :3], tcp[:3, 3] = d.site("r_hand_tcp").xmat.reshape(3, 3), d.site("r_hand_tcp").xpos
        np.testing.assert_allclose(pelvis @ ik.fk(q), tcp, atol=1e-9)


def test_round_trips_from_other_seeds(ik: IKSolver) -> None:
    """FK of random joint samples, solved from unrelated seeds: error < 1e-5, limits respected."""
    rng = np.random.default_rng(0)
    samples = ik.random_configuration(rng, 60)
    seeds = ik.random_configuration(rng, 60)
    solved = 0
    for q, seed in zip(samples, seeds, strict=True):
        target = ik.fk(q)
        # A generous timeout: this checks correctness, not speed (benchmarks/bench_ik.py does).
        res = ik.solve(target, seed, tol=1e-5, timeout=0.1, rng=rng, clock=CPU)
        assert np.all(res.q >= ik.lower) and np.all(res.q <= ik.upper)
        if res.success:
            solved += 1
            assert res.error < 1e-5
            assert _pose_error(ik.fk(res.q), target) < 1e-5
    assert solved >= 59


def test_solution_near_a_limit(ik: IKSolver) -> None:
    """A pose whose joint sample sits on several limits is still solved inside the limits."""
    q = 0.5 * (ik.lower + ik.upper)
    q[[2, 4, 6]] = ik.upper[[2, 4, 6]]
    res = ik.solve(ik.fk(q), None, timeout=0.2, rng=np.random.default_rng(2), clock=CPU)
    assert res.success
    assert np.all(res.q >= ik.lower) and np.all(res.q <= ik.upper)


def test_random_restarts_solve_what_the_seed_does_not(ik: IKSolver) -> None:
    """Poses the attempt from the nominal seed does not solve: the batched random restarts do."""
    rng = np.random.default_rng(6)
    hard = []
    for q in ik.random_configuration(rng, 200):
        res = ik.solve(ik.fk(q), None, timeout=0.1, rng=rng, clock=CPU)
        if res.restarts > 0:
            hard.append((q, res))
        if len(hard) == 4:
            break
    assert len(hard) == 4  # about a quarter of the poses need restarts
    for q, res in hard:
        target = ik.fk(q)
        assert res.success and res.restarts >= ik_module._BATCH  # the batch's random starts count as restarts
        assert np.all(res.q >= ik.lower) and np.all(res.q <= ik.upper)
        assert _pose_error(ik.fk(res.q), target) < 1e-5


def test_world_target_with_base_pose(ik: IKSolver) -> None:
    """A target in world with the pelvis pose gives the same solution as the target in the pelvis frame."""
    rng = np.random.default_rng(4)
    q = ik.random_configuration(rng)
    base = pin.SE3(pin.exp3(np.array([0.1, -0.2, 0.7])), np.array([1.0, -0.5, 1.09])).homogeneous
    res = ik.solve(base @ ik.fk(q), q + 0.05, timeout=0.1, rng=rng, base_pose=base, clock=CPU)
    assert res.success
    assert _pose_error(base @ ik.fk(res.q), base @ ik.fk(q)) < 1e-5


def test_unreachable_pose_fails_within_timeout(ik: IKSolver) -> None:
    """A pose 3 m away reports failure, with the best (in-limit) q, and returns at its timeout."""
    target = np.eye(4)
    target[:3, 3] = (3.0, 0.0, 0.0)
    timeout = 0.005
    t0 = time.perf_counter()
    res = ik.solve(target, None, timeout=timeout, rng=np.random.default_rng(5))
    elapsed = time.perf_counter() - t0
    assert not res.success
    assert res.error > 1.0
    assert np.all(res.q >= ik.lower) and np.all(res.q <= ik.upper)
    assert res.time >= timeout
    # One iteration past the deadline at most; a loaded CI machine gets slack for preemption.
    assert elapsed < timeout + 0.1
    # How many restarts fit in 5 ms depends on the machine's load (one batch on a busy CI core):
    # restarts are checked on the iteration budget, where they do not (test below).


def test_iteration_budget_is_repeatable(ik: IKSolver) -> None:
    """With an iteration budget alone the answer depends only on the inputs and the rng: equal
    answers from equal seeds whatever the machine's load, and a failed solve stops at its budget."""
    rng = np.random.default_rng(11)
    budget = 400
    hard = ik.fk(ik.lower + 0.02 * (ik.upper - ik.lower))  # near the limits: restarts
    far = np.eye(4)
    far[:3, 3] = (3.0, 0.0, 0.0)
    targets = [ik.fk(q) for q in ik.random_configuration(rng, 4)] + [hard, far]
    for target in targets:
        a, b = (ik.solve(target, None, timeout=None, max_iterations=budget, rng=np.random.default_rng(7))
                for _ in range(2))
        assert (a.success, a.iterations, a.restarts, a.error) == (b.success, b.iterations, b.restarts, b.error)
        np.testing.assert_array_equal(a.q, b.q)
        assert a.iterations < budget + ik_module._BATCH
    assert not a.success and a.restarts > 0
    assert a.iterations >= budget  # the last batch iteration ends past the budget


def test_invalid_inputs(ik: IKSolver) -> None:
    good = ik.fk(np.zeros(ik.n))
    bad = good.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ik.solve(bad)
    with pytest.raises(ValueError, match="NaN"):
        ik.solve(good, np.full(ik.n, np.nan))
    with pytest.raises(ValueError, match="shape"):
        ik.solve(good, np.zeros(3))
    with pytest.raises(ValueError, match="4x4"):
        ik.solve(good[:3])
    skewed = good.copy()
    skewed[:3, :3] *= 2.0
    with pytest.raises(ValueError, match="orthonormal"):
        ik.solve(skewed)
    with pytest.raises(ValueError, match="timeout"):
        ik.solve(good, timeout=0.0)
    with pytest.raises(ValueError, match="tol"):
        ik.solve(good, tol=-1.0)
    with pytest.raises(ValueError, match="budget"):
        ik.solve(good, timeout=None)
    with pytest.raises(ValueError, match="max_iterations"):
        ik.solve(good, max_iterations=0)
    with pytest.raises(ValueError, match="NaN"):
        ik.fk(np.full(ik.n, np.nan))


def test_bad_chain_names(robot: Robot) -> None:
    with pytest.raises(ValueError, match="not in the model"):
        IKSolver(robot.pin_full, ("waist", "no_such_joint"), "r_hand_tcp", "pelvis")
    with pytest.raises(ValueError, match="frame"):
        IKSolver(robot.pin_full, MANIPULATION_CHAIN.joints, "no_such_frame", "pelvis")
    with pytest.raises(ValueError, match="moves with the chain"):
        IKSolver(robot.pin_full, MANIPULATION_CHAIN.joints, "r_hand_tcp", "r_hand")
