"""DCM walking (controllers.dcm, controllers.swing): the backward recursion against a case solved by
hand, continuity of DCM / VRP / CoM over whole plans, start from and stop at rest, swing-foot
trajectories, load shares, and the tracking law's closed loop."""

import math

import numpy as np
import pytest

from controllers.dcm import GRAVITY, WalkPlan, WalkSample, WalkTiming, dcm_recursion, dcm_tracking_force
from controllers.footprints import convex_polygon, point_polygon_distance, rectangle_corners
from controllers.footsteps import FootstepPlanner
from controllers.swing import SwingTrajectory, load_share

Z_COM = 0.94  # bent-knee stand, TORO_SPEC.md
LEFT = np.array([0.0, 0.113, 0.0])
RIGHT = np.array([0.0, -0.113, 0.0])


@pytest.fixture(scope="module")
def plans():
    planner = FootstepPlanner()
    goals = [np.array([1.0, 0.3, math.pi / 2]), np.array([0.6, -0.4, -0.5]), np.array([0.0, 0.0, math.pi])]
    out = [WalkPlan(planner.plan(LEFT, RIGHT, g), Z_COM) for g in goals]
    out.append(WalkPlan(planner.plan(LEFT, RIGHT, goals[0]), Z_COM,
                        WalkTiming(step_time=1.0, double_support=0.3, alpha=0.3, start_time=0.6), com_xy=[0.01, 0.02]))
    out.append(WalkPlan(planner.plan(LEFT, RIGHT, goals[1]), Z_COM,
                        WalkTiming(step_time=0.6, double_support=0.1, alpha=0.8, start_time=0.3, settle_time=2.0)))
    return out


def _trace(plan: WalkPlan, dt: float = 1e-3):
    ts = np.arange(0.0, plan.duration + dt / 2, dt)
    s = WalkSample()
    keys = ("dcm", "dcm_vel", "vrp", "com", "com_vel", "load_share", "foot_twists")
    rows = {k: [] for k in (*keys, "foot_poses", "swing")}
    for t in ts:
        plan.sample(t, s)
        for k in keys:
            rows[k].append(getattr(s, k).copy())
        rows["foot_poses"].append(s.foot_poses.copy())
        rows["swing"].append(s.swing.copy())
    return ts, {k: np.array(v) for k, v in rows.items()}


def test_recursion_matches_the_hand_solution():
    """Three steps on constant VRPs, then rest: the exponentials written out by hand."""
    b = math.sqrt(Z_COM / GRAVITY)
    r = np.array([[0.0, -0.1, Z_COM], [0.2, 0.1, Z_COM], [0.4, -0.1, Z_COM], [0.4, 0.0, Z_COM]])
    T = np.array([0.8, 0.7, 0.9])
    xi = dcm_recursion(r, T, b)
    xi2 = r[3]  # the last step ends where the walk rests
    xi1 = r[2] + math.exp(-0.9 / b) * (xi2 - r[2])
    xi0 = r[1] + math.exp(-0.7 / b) * (xi1 - r[1])
    np.testing.assert_allclose(xi, [xi0, xi1, xi2, r[3]], atol=1e-15)
    # and forward: the DCM leaving xi0 on r[1] for T[1] arrives at xi1 (xidot = (xi - r) / b)
    x = xi0.copy()
    h = 1e-5
    for _ in range(int(round(0.7 / h))):
        x += h * (x - r[1]) / b
    np.testing.assert_allclose(x, xi1, atol=1e-5)
    with pytest.raises(ValueError, match="n >= 1"):
        dcm_recursion(r[:1], np.zeros(0), b)


def test_single_support_follows_the_recursion(plans):
    plan = plans[0]
    tm = plan.timing
    s = WalkSample()
    for k, step in enumerate(plan.footsteps.steps):
        stance = plan.feet[k, 1 - step.foot]
        t_lo = tm.start_time + k * tm.step_time
        switch = t_lo + tm.single_support + tm.alpha * tm.double_support
        for t in np.linspace(t_lo, t_lo + tm.single_support, 5)[1:-1]:
            plan.sample(t, s)
            assert s.phase == "single" and s.step == k
            np.testing.assert_allclose(s.vrp, [stance[0], stance[1], Z_COM], atol=1e-12)
            expect = s.vrp + math.exp((t - switch) / plan.b) * (plan.dcm_eos[k] - s.vrp)
            np.testing.assert_allclose(s.dcm, expect, atol=1e-12)


@pytest.mark.parametrize("index", range(5))
def test_dcm_vrp_and_com_are_continuous(plans, index):
    plan = plans[index]
    ts, tr = _trace(plan)
    dt = ts[1] - ts[0]
    # analytic velocities against finite differences of the positions (midpoint rule)
    for pos, vel in (("dcm", "dcm_vel"), ("com", "com_vel")):
        fd = np.diff(tr[pos], axis=0) / dt
        np.testing.assert_allclose(fd, 0.5 * (tr[vel][1:] + tr[vel][:-1]), atol=1e-4)  # O(dt^2 jerk)
    # the CoM is the DCM's first-order follower
    np.testing.assert_allclose(tr["com_vel"], -(tr["com"] - tr["dcm"]) / plan.b, atol=1e-12)
    # no jumps across the pieces' boundaries (eps to each side)
    eps = 1e-7
    a, c = WalkSample(), WalkSample()
    for t in plan._t0[1:]:
        plan.sample(t - eps, a)
        plan.sample(t + eps, c)
        for key in ("dcm", "dcm_vel", "vrp", "com", "com_vel", "load_share"):
            assert np.abs(getattr(a, key) - getattr(c, key)).max() < 1e-4, (t, key)
        # the poses too, but for the landing foot's height target: the swing's ends swing_sink below
        # the floor, the stance pose after it lies on the floor
        jump = np.abs(a.foot_poses - c.foot_poses)
        landing = a.swing & ~c.swing
        assert np.all(jump[landing, 2, 3] <= plan.timing.swing_sink + 1e-9), t
        jump[landing, 2, 3] = 0.0
        assert jump.max() < 1e-5, t
        assert np.abs(a.foot_twists - c.foot_twists).max() < 1e-4, t
    # the CoM acceleration is the LIP's, (x - r_vrp) / b^2 (no hidden jumps inside a piece)
    acc = np.diff(tr["com_vel"], axis=0) / dt
    np.testing.assert_allclose(acc, 0.5 * ((tr["com"] - tr["vrp"])[1:] + (tr["com"] - tr["vrp"])[:-1]) / plan.b**2,
                               atol=2e-3)


@pytest.mark.parametrize("index", range(5))
def test_start_from_rest_and_stop_between_the_feet(plans, index):
    plan = plans[index]
    s = plan.sample(0.0)
    np.testing.assert_allclose(s.dcm, plan.com_start, atol=1e-12)
    np.testing.assert_allclose(s.com, plan.com_start, atol=1e-12)
    np.testing.assert_allclose(s.vrp, plan.com_start, atol=1e-12)
    assert np.abs(s.dcm_vel).max() < 1e-12 and np.abs(s.com_vel).max() < 1e-12
    # the VRP has shifted onto the first stance foot by lift-off
    first = plan.footsteps.steps[0]
    stance = plan.feet[0, 1 - first.foot]
    lift = plan.sample(plan.timing.start_time)
    np.testing.assert_allclose(lift.vrp[:2], stance[:2], atol=1e-9)
    end = plan.sample(plan.duration)
    middle = plan.feet[-1, :, :2].mean(axis=0)
    np.testing.assert_allclose(end.dcm[:2], middle, atol=1e-12)
    assert np.linalg.norm(end.com[:2] - middle) < 1e-3
    assert np.linalg.norm(end.com_vel) < 3e-3
    assert end.phase == "stand" and not end.swing.any()
    np.testing.assert_allclose(end.load_share, [0.5, 0.5], atol=1e-9)
    # long after the end (the robot stands on): finite, and the CoM at rest over the rest point
    late = plan.sample(plan.duration + 1e4)
    assert all(np.all(np.isfinite(getattr(late, k))) for k in ("dcm", "dcm_vel", "vrp", "com", "com_vel"))
    np.testing.assert_allclose(late.com[:2], middle, atol=1e-12)
    assert np.abs(late.com_vel).max() < 1e-12


@pytest.mark.parametrize("index", range(5))
def test_vrp_stays_on_the_soles_in_contact(plans, index):
    plan = plans[index]
    s = WalkSample()
    for t in np.arange(0.0, plan.duration, 2e-3):
        plan.sample(t, s)
        down = [f for f in range(2) if not s.swing[f]]
        corners = np.concatenate([rectangle_corners(_planar(s.foot_poses[f]), (0.20, 0.10))
                                  for f in down])
        assert point_polygon_distance(s.vrp[:2], convex_polygon(corners)) < 1e-9, (t, s.phase)


def _planar(pose):
    return np.array([pose[0, 3], pose[1, 3], math.atan2(pose[1, 0], pose[0, 0])])


@pytest.mark.parametrize("index", range(5))
def test_contact_schedule_and_load_shares(plans, index):
    plan = plans[index]
    ts, tr = _trace(plan)
    shares, swing = tr["load_share"], tr["swing"]
    np.testing.assert_allclose(shares.sum(axis=1), 1.0, atol=1e-12)
    assert shares.min() >= 0.0 and shares.max() <= 1.0
    # ramps, never jumps: a few times the mean rate of a 0 -> 1 ramp over one double support, per 1 ms tick
    assert np.abs(np.diff(shares, axis=0)).max() < 4e-3 / plan.timing.double_support
    assert not swing.all(axis=1).any()  # never both feet up
    assert np.all(shares[swing] == 0.0)
    # each swing of the plan is one run of the flag, as long as single support
    tm = plan.timing
    for f in range(2):
        flag = swing[:, f].astype(int)
        rises, falls = np.flatnonzero(np.diff(flag) == 1), np.flatnonzero(np.diff(flag) == -1)
        assert len(rises) == len(falls) == sum(s.foot == f for s in plan.footsteps.steps)
        np.testing.assert_allclose((falls - rises) * 1e-3, tm.single_support, atol=2e-3)
    s = WalkSample()
    for k, step in enumerate(plan.footsteps.steps):
        lift_off = tm.start_time + k * tm.step_time
        plan.sample(lift_off - 1e-7, s)
        assert not s.swing[step.foot] and s.load_share[step.foot] < 1e-5, "the share reaches 0 before lift-off"
        plan.sample(lift_off + tm.single_support + 1e-7, s)
        assert not s.swing[step.foot] and s.load_share[step.foot] < 1e-5, "and starts from 0 after touchdown"


def test_swing_trajectory_lifts_and_lands_flat_at_rest():
    swing = SwingTrajectory(np.array([0.0, -0.1, 0.0]), np.array([0.4, -0.12, 0.3]), t0=1.0, duration=0.6,
                            height=0.05, floor_z=0.01)
    pose, twist = np.eye(4), np.zeros(6)
    ts = np.linspace(1.0, 1.6, 601)
    zs, xs = [], []
    for t in ts:
        swing.evaluate(t, pose, twist)
        np.testing.assert_allclose(pose[2, :3], [0, 0, 1], atol=1e-15)  # flat: rotation about z only
        zs.append(pose[2, 3])
        xs.append(pose[:3, 3].copy())
    assert max(zs) == pytest.approx(0.06, abs=1e-12)
    for t, where in ((1.0, swing.start), (1.6, swing.end)):
        swing.evaluate(t, pose, twist)
        np.testing.assert_allclose(pose[:2, 3], where[:2], atol=1e-12)
        assert pose[2, 3] == pytest.approx(0.01)
        assert math.atan2(pose[1, 0], pose[0, 0]) == pytest.approx(where[2])
        assert np.abs(twist).max() < 1e-12
    # the twist is the derivative of the pose
    swing.evaluate(1.3, pose, twist)
    p0 = pose[:3, 3].copy()
    swing.evaluate(1.3 + 1e-6, pose, twist)
    np.testing.assert_allclose((pose[:3, 3] - p0) / 1e-6, twist[:3], atol=1e-5)
    with pytest.raises(ValueError, match="duration"):
        SwingTrajectory(np.zeros(3), np.ones(3), 0.0, 0.0, 0.05)


def test_swing_target_sinks_below_the_floor_by_touchdown():
    """With ``sink`` the height target ends that far below the floor, at rest, and its vertical twist
    is still the derivative of the height (the foot lags the target: this makes it land on time)."""
    swing = SwingTrajectory(np.array([0.0, -0.1, 0.0]), np.array([0.3, -0.1, 0.0]), t0=0.0, duration=0.6,
                            height=0.05, floor_z=0.02, sink=0.01)
    pose, twist = np.eye(4), np.zeros(6)
    swing.evaluate(0.0, pose, twist)
    assert pose[2, 3] == pytest.approx(0.02) and np.abs(twist).max() < 1e-12
    swing.evaluate(0.6, pose, twist)
    assert pose[2, 3] == pytest.approx(0.01) and np.abs(twist).max() < 1e-12
    for t in (0.1, 0.45, 0.58):
        swing.evaluate(t, pose, twist)
        z0, vz = pose[2, 3], twist[2]
        swing.evaluate(t + 1e-6, pose, twist)
        assert (pose[2, 3] - z0) / 1e-6 == pytest.approx(vz, abs=1e-5)
    assert WalkTiming().swing_sink == pytest.approx(0.01)
    with pytest.raises(ValueError, match="sink"):
        SwingTrajectory(np.zeros(3), np.ones(3), 0.0, 0.6, 0.05, sink=-0.01)
    with pytest.raises(ValueError, match="swing_sink"):
        WalkTiming(swing_sink=0.05)


def test_load_share_is_the_vrp_position_between_the_feet():
    a, b = np.array([0.0, -0.1]), np.array([0.0, 0.1])
    assert load_share(np.array([0.0, 0.0]), a, b) == pytest.approx(0.5)
    assert load_share(np.array([0.05, 0.05]), a, b) == pytest.approx(0.75)
    assert load_share(np.array([0.0, 0.3]), a, b) == 1.0
    with pytest.raises(ValueError, match="coincide"):
        load_share(np.zeros(2), a, a)


def test_timing_is_validated():
    with pytest.raises(ValueError, match="step_time"):
        WalkTiming(step_time=1.2)
    with pytest.raises(ValueError, match="double_support"):
        WalkTiming(double_support=0.05)
    with pytest.raises(ValueError, match="alpha"):
        WalkTiming(alpha=0.0)
    refused = FootstepPlanner().plan(LEFT, RIGHT, np.array([1.4, 0.0, 0.0]),
                                     [np.array([[1.0, -0.5], [1.8, -0.5], [1.8, 0.5], [1.0, 0.5]])])
    with pytest.raises(ValueError, match="refused"):
        WalkPlan(refused, Z_COM)


def test_tracking_law_makes_the_dcm_error_decay_at_rate_k(plans):
    """The LIP driven by the law's force, from a 3 cm DCM error: the error shrinks as exp(-k t)."""
    plan = plans[0]
    mass, k, b = 76.0, 3.0, plan.b
    s = WalkSample()
    plan.sample(1.5, s)
    x = s.com + np.array([0.03, -0.02, 0.0])
    v = s.com_vel.copy()
    e0 = np.linalg.norm((x + b * v) - s.dcm)
    h, t = 1e-4, 1.5
    while t < 2.5 - 1e-12:
        plan.sample(t, s)
        force = dcm_tracking_force(x, v, s.dcm, s.dcm_vel, b, mass, k)
        acc = force / mass - np.array([0.0, 0.0, GRAVITY])
        x, v, t = x + h * v + 0.5 * h * h * acc, v + h * acc, t + h
    plan.sample(t, s)
    e1 = np.linalg.norm((x + b * v) - s.dcm)
    assert e1 / e0 == pytest.approx(math.exp(-k * 1.0), rel=0.05)
    # on the plan, the law asks for the plan's own VRP force and gravity
    plan.sample(2.0, s)
    f = dcm_tracking_force(s.com, s.com_vel, s.dcm, s.dcm_vel, b, mass, k)
    np.testing.assert_allclose(f, mass / b**2 * (s.com - s.vrp) + [0, 0, mass * GRAVITY], atol=1e-9)
    with pytest.raises(ValueError, match="gain"):
        dcm_tracking_force(s.com, s.com_vel, s.dcm, s.dcm_vel, b, mass, 0.0)


@pytest.mark.parametrize("index", range(5))
def test_compiled_sample_equals_the_reference(plans, index):
    """WalkPlan.sample (one compiled call) against sample_reference (numpy and SwingTrajectory.evaluate)
    on the 1 ms grid and between its points, past the end too: every field within 1e-12."""
    plan = plans[index]
    ts = np.concatenate([np.arange(0.0, plan.duration + 0.5, 1e-3), np.random.default_rng(index).uniform(
        0.0, plan.duration, 500), [plan.duration + 1e4]])
    a, b = WalkSample(), WalkSample()
    for t in ts:
        plan.sample(t, a)
        plan.sample_reference(t, b)
        for key in ("dcm", "dcm_vel", "vrp", "com", "com_vel", "foot_poses", "foot_twists", "load_share"):
            np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=0, atol=1e-12, err_msg=f"{key} at {t}")
        assert np.array_equal(a.swing, b.swing) and (a.phase, a.step, a.t) == (b.phase, b.step, b.t)


def test_compiled_swing_equals_evaluate():
    """controllers.swing.swing_into against SwingTrajectory.evaluate, before, along and after a turning swing."""
    from controllers.swing import swing_into

    sw = SwingTrajectory(np.array([0.1, 0.2, 3.0]), np.array([0.3, 0.1, -3.0]), 0.5, 0.6, 0.05, 0.01, 0.01)
    p = sw.params()
    for t in np.linspace(0.3, 1.3, 1001):
        pose_a, twist_a, pose_b, twist_b = np.empty((4, 4)), np.empty(6), np.empty((4, 4)), np.empty(6)
        swing_into(p, t, pose_a, twist_a)
        sw.evaluate(t, pose_b, twist_b)
        np.testing.assert_allclose(pose_a, pose_b, rtol=0, atol=1e-15)
        np.testing.assert_allclose(twist_a, twist_b, rtol=0, atol=1e-15)
