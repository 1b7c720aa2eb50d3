"""Motion planning of the chain (expert.planning): collision checks, RRT-Connect, timing, FK, CoM check.

Real MuJoCo, pinocchio and OMPL; one scene (rectangular table with a box in front of the robot)
built once per module.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from expert.ik import IKSolver
from expert.planning import (
    MotionPlanner,
    SceneCollisionChecker,
    check_com,
    sole_corners_xy,
    time_parametrize,
)
from reachability import MANIPULATION_CHAIN
from toro_envs.robot import SELF_CONTACT_PAIRS, Robot, joint_speed_limits
from toro_envs.scene import SceneConfig, build_scene, place_on_table

TABLE = dict(table="rect_table", table_pose=(0.75, 0.0, 0.0), table_height=0.80)


@pytest.fixture(scope="module")
def setup():
    frame = build_scene(SceneConfig(**TABLE)).table_frame
    box = place_on_table("box", (0.06, 0.06, 0.12), frame, (-0.15, -0.15))
    scene = build_scene(SceneConfig(**TABLE, objects=(box,)))
    robot = Robot(scene.model)
    qpos = robot.stand_qpos()
    data = mujoco.MjData(scene.model)
    data.qpos[:] = qpos
    mujoco.mj_forward(scene.model, data)
    planner = MotionPlanner(robot)
    planner.set_state(qpos)
    ik = IKSolver(robot.pin_full, MANIPULATION_CHAIN.joints, MANIPULATION_CHAIN.tip, MANIPULATION_CHAIN.base)
    return dict(scene=scene, robot=robot, qpos=qpos, data=data, planner=planner, ik=ik, box=box)


def _pelvis(data: mujoco.MjData) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = data.body("pelvis").xmat.reshape(3, 3), data.body("pelvis").xpos
    return t


def _goal_above_box(setup, straight_line_collides: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A collision-free IK solution with the TCP 18 cm above the box, approach (z_tcp) down; with
    ``straight_line_collides`` one that the straight joint-space line from the stand cannot reach.

    Seeded and on an iteration budget, the IK is deterministic.
    """
    target = np.eye(4)
    target[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]
    target[:3, 3] = setup["box"].pose[:3, 3] + (0.0, 0.0, 0.18)
    rng = np.random.default_rng(0)
    ik, checker = setup["ik"], setup["planner"].checker
    q_start = setup["planner"].current_chain()
    for _ in range(100):
        res = ik.solve(target, ik.random_configuration(rng), rng=rng, base_pose=_pelvis(setup["data"]), timeout=None,
                       max_iterations=6000)
        if not (res.success and checker.is_valid(res.q)):
            continue
        if straight_line_collides and all(checker.is_valid(q) for q in np.linspace(q_start, res.q, 400)):
            continue
        return res.q, target
    raise AssertionError("no suitable collision-free IK solution above the box")


# ---------------------------------------------------------------------- collision checking
def test_stand_is_collision_free(setup) -> None:
    checker = setup["planner"].checker
    q0 = setup["planner"].current_chain()
    assert checker.is_valid(q0), checker.collisions(q0)


def _hand_in_table(setup) -> np.ndarray:
    """Chain angles (7,) at which the arm is in the table and touches nothing else (seeded search)."""
    checker = setup["planner"].checker
    rng = np.random.default_rng(1)
    for _ in range(2000):
        q = checker.lower + rng.random(7) * (checker.upper - checker.lower)
        hits = checker.collisions(q)
        if hits and all("table" in a or "table" in b for a, b, _ in hits):
            return q
    raise AssertionError("no configuration with the arm in the table found")


def test_table_collision_detected(setup) -> None:
    """An arm configuration in the table top is a collision with the table."""
    checker = setup["planner"].checker
    q = _hand_in_table(setup)
    assert not checker.is_valid(q)
    assert any("table" in a or "table" in b for a, b, _ in checker.collisions(q))


def test_self_collision_detected_and_simulated_only_for_the_self_contact_pairs(setup) -> None:
    """Arm-vs-body contacts count in the checker; the simulated model reports only those of its explicit
    self-contact pairs (:data:`toro_envs.robot.SELF_CONTACT_PAIRS`), never other robot geoms touching."""
    checker = setup["planner"].checker
    m = setup["scene"].model
    rng = np.random.default_rng(2)

    def self_pairs(hits):
        ids = [(m.geom(a).id, m.geom(b).id) for a, b, _ in hits]
        return [(a, b) for a, b in ids if (checker.arm_geoms[a] and checker.body_geoms[b])
                or (checker.arm_geoms[b] and checker.body_geoms[a])]

    found = None
    for _ in range(500):
        q = checker.lower + rng.random(7) * (checker.upper - checker.lower)
        if self_pairs(checker.collisions(q)):
            found = q
            break
    assert found is not None, "no self-colliding sample found"
    assert not checker.is_valid(found)
    d = mujoco.MjData(m)
    d.qpos[:] = setup["qpos"]
    d.qpos[checker.qpos_adr] = found
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    sim = [(m.geom(int(c.geom[0])).name, m.geom(int(c.geom[1])).name, 0.0) for c in d.contact[: d.ncon]]
    pairs = {frozenset(p) for p in SELF_CONTACT_PAIRS}
    assert all(frozenset((m.geom(a).name, m.geom(b).name)) in pairs for a, b in self_pairs(sim))


def test_clearance_inflates(setup) -> None:
    """A configuration with the hand about 10 cm above the top is valid without clearance, not with 0.5 m."""
    ik = setup["ik"]
    target = np.eye(4)
    target[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]
    target[:3, 3] = (0.45, -0.25, 0.80 + 0.12)
    base = _pelvis(setup["data"])
    res = ik.solve(target, None, rng=np.random.default_rng(3), base_pose=base, timeout=0.05)
    assert res.success
    loose = SceneCollisionChecker(setup["scene"].model, clearance=0.0)
    loose.set_state(setup["qpos"])
    tight = SceneCollisionChecker(setup["scene"].model, clearance=0.5)
    tight.set_state(setup["qpos"])
    assert loose.is_valid(res.q)
    assert not tight.is_valid(res.q)


# ---------------------------------------------------------------------- planning
def test_planned_path_is_collision_free_at_finer_resolution(setup) -> None:
    planner = setup["planner"]
    q_start = planner.current_chain()
    # The straight line collides: the planner has to go around the table.
    q_goal, target = _goal_above_box(setup, straight_line_collides=True)
    result, motion = planner.plan(q_goal, timeout=10.0)
    assert result.success, result.status
    np.testing.assert_allclose(result.path[0], q_start)
    np.testing.assert_allclose(result.path[-1], q_goal)
    # Re-check: a tenth of the planner's step, no clearance (the planner used 1 cm).
    fine = SceneCollisionChecker(setup["scene"].model, clearance=0.0)
    fine.set_state(setup["qpos"])
    assert fine.first_invalid(result.path, planner.planner.resolution / 10) is None
    # The timed trajectory's samples are on the path, so they are collision-free too.
    assert all(fine.is_valid(q) for q in motion.q)
    # The hand ends at the IK target; the joint path is the null-space target.
    np.testing.assert_allclose(motion.hand[-1], target, atol=1e-4)
    assert motion.q.shape == (len(motion.t), 7) and motion.hand.shape == (len(motion.t), 4, 4)


def test_invalid_requests(setup) -> None:
    planner = setup["planner"]
    q_start = planner.current_chain()
    with pytest.raises(ValueError, match="NaN"):
        planner.planner.plan(q_start, np.full(7, np.nan))
    result = planner.planner.plan(q_start, _hand_in_table(setup), timeout=0.5)
    assert not result.success and "invalid goal" in result.status


def test_plans_repeat_whatever_ran_before(setup) -> None:
    """A plan is a function of its inputs: the same request gives the same path after other plans
    and other OMPL random numbers in the process, and from another planner object."""
    from ompl import geometric as og
    from ompl import util as ou

    from expert.planning import ChainPlanner

    planner = setup["planner"].planner
    q_start = setup["planner"].current_chain()
    q_goal, _ = _goal_above_box(setup, straight_line_collides=True)
    first = planner.plan(q_start, q_goal)
    assert first.success and first.iterations >= 1, first.status
    # Other work in between: another plan, OMPL generators drawn from, a simplifier made.
    other = q_goal + 0.02
    assert planner.plan(q_start, other).success
    [ou.RNG().uniform01() for _ in range(5)]
    og.PathSimplifier(planner.si)
    for again in (planner.plan(q_start, q_goal), ChainPlanner(planner.checker, resolution=planner.resolution)
                  .plan(q_start, q_goal)):
        np.testing.assert_array_equal(again.raw_path, first.raw_path)
        np.testing.assert_array_equal(again.path, first.path)
        assert again.iterations == first.iterations and again.seed == first.seed
    # Another request is seeded differently.
    assert planner.plan(q_start, other).seed != first.seed


def test_iteration_budget() -> None:
    from controllers.ompl_seeding import MAX_SEED, IterationBudget, input_seed, seed_plan

    budget = IterationBudget(3)
    assert [budget.condition() for _ in range(5)] == [False, False, False, True, True]
    assert budget.used == 3
    with pytest.raises(ValueError, match="iterations"):
        IterationBudget(0)
    with pytest.raises(ValueError, match="seed"):
        seed_plan(0)
    a = np.arange(7.0)
    assert input_seed(a, a) == input_seed(a.copy(), a.copy())
    assert input_seed(a, a) != input_seed(a, a + 1e-12)
    assert input_seed(a[:3], a[3:]) != input_seed(a[:4], a[4:])
    assert 1 <= input_seed(a) <= MAX_SEED


def test_rrt_stops_at_its_budget(setup) -> None:
    planner = setup["planner"].planner
    q_goal, _ = _goal_above_box(setup, straight_line_collides=True)
    result = planner.plan(setup["planner"].current_chain(), q_goal, iterations=1, simplify=False)
    assert result.iterations == 1
    with pytest.raises(ValueError, match="iterations"):
        planner.plan(setup["planner"].current_chain(), q_goal, iterations=0)


# ---------------------------------------------------------------------- time parametrization
def test_time_parametrization_respects_speed_limits(setup) -> None:
    vmax = joint_speed_limits(setup["scene"].model, MANIPULATION_CHAIN.joints)
    rng = np.random.default_rng(4)
    path = rng.uniform(-1.0, 1.0, size=(5, 7))
    path[2] = path[1]  # a repeated waypoint takes no time
    scale = 0.8
    traj = time_parametrize(path, vmax, dt=0.002, speed_scale=scale)
    ratio = np.abs(traj.qd) / vmax
    assert ratio.max() <= scale + 1e-9
    assert ratio.max() >= 0.99 * scale  # the slowest segment's binding joint reaches its limit
    np.testing.assert_allclose(traj.q[0], path[0])
    np.testing.assert_allclose(traj.q[-1], path[-1])
    np.testing.assert_allclose(traj.qd[[0, -1]], 0.0, atol=1e-12)
    # The velocities are the derivative of the positions.
    fd = np.gradient(traj.q, traj.t, axis=0)
    assert np.abs(fd[1:-1] - traj.qd[1:-1]).max() < 1e-2 * vmax.max()
    # Each waypoint is passed at its time.
    for k, tk in enumerate(traj.waypoint_times):
        i = int(np.argmin(np.abs(traj.t - tk)))
        assert np.abs(traj.q[i] - path[[0, 1, 3, 4]][k]).max() < 0.01
    with pytest.raises(ValueError):
        time_parametrize(path, -vmax)
    with pytest.raises(ValueError):
        time_parametrize(path, vmax, speed_scale=1.5)


# ---------------------------------------------------------------------- CoM check
def test_com_trajectory_starts_at_the_simulated_com(setup) -> None:
    planner, data = setup["planner"], setup["data"]
    hand, com, pelvis = planner.kinematics.evaluate(setup["qpos"], planner.current_chain()[None])
    m = setup["scene"].model
    np.testing.assert_allclose(com[0], data.subtree_com[m.body("pelvis").id], atol=1e-6)
    np.testing.assert_allclose(pelvis, _pelvis(data), atol=1e-12)
    tcp = data.site("r_hand_tcp")
    np.testing.assert_allclose(hand[0][:3, 3], tcp.xpos, atol=1e-9)


def test_com_check_accepts_stand_and_refuses_shifted_polygon(setup) -> None:
    planner = setup["planner"]
    q_goal, _ = _goal_above_box(setup)
    result, motion = planner.plan(q_goal, timeout=10.0)
    assert result.success
    corners = sole_corners_xy(setup["scene"].model, setup["data"])
    ok = check_com(motion.com, corners)
    assert ok.valid and ok.first_invalid is None and ok.margins.min() > 0.02
    shifted = corners + (0.30, 0.0)  # the feet 30 cm ahead: the CoM is behind the heels
    bad = check_com(motion.com, shifted)
    assert not bad.valid and bad.first_invalid == 0 and bad.margins.max() < 0


def test_keep_out_makes_configurations_invalid(setup) -> None:
    """The extra validity test (the hand against a perceived object) is applied to every check."""
    checker = setup["planner"].checker
    q0 = setup["planner"].current_chain()
    tcp = checker.model.site(MANIPULATION_CHAIN.tip).id
    seen = []

    def far_from_stand_tcp(data: mujoco.MjData) -> bool:
        seen.append(data.site_xpos[tcp].copy())
        return False

    try:
        checker.keep_out = far_from_stand_tcp
        assert not checker.is_valid(q0)
        np.testing.assert_allclose(seen[-1], setup["data"].site(MANIPULATION_CHAIN.tip).xpos, atol=1e-9)
        checker.keep_out = lambda data: True
        assert checker.is_valid(q0)
    finally:
        checker.keep_out = None
    assert checker.is_valid(q0)
