"""Reachability and capability maps of TORO's waist + right arm (reachability/, issue 7).

Two maps are used: the prebuilt one shipped in ``assets/maps/`` (the one ``CapabilityMap.load()``
gives, checked against forward kinematics, pinocchio IK and the paper's observation), and a small
one built here on a coarse grid (builder determinism, files, errors).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from reachability import (
    BatchChainFK,
    BuildSettings,
    CapabilityMap,
    ChainIK,
    ChainMismatchError,
    IKSettings,
    MapFileError,
    MapNotFoundError,
    StaleMapError,
    body_model_from_mjcf,
    build_map,
)
from reachability.build import TORO_LINKS, TORO_OBSTACLES
from reachability.kinematics import Chain
from reachability.maps import FORMAT_VERSION, MANIPULATION_CHAIN, random_poses, shipped_map_path, toro_model_path
from reachability.orientations import N_DIRECTIONS, N_ROLLS, OrientationSet, staggered_directions

MODEL = toro_model_path()
SMALL = BuildSettings(resolution=0.10, samples=400_000, copies=8, seed=3)


@pytest.fixture(scope="module")
def pm() -> pin.Model:
    return pin.buildModelFromMJCF(str(MODEL))


@pytest.fixture(scope="module")
def kin(pm) -> BatchChainFK:
    return BatchChainFK(pm, MANIPULATION_CHAIN)


@pytest.fixture(scope="module")
def body(pm, kin):
    return body_model_from_mjcf(str(MODEL), pm, kin, TORO_LINKS, TORO_OBSTACLES)


@pytest.fixture(scope="module")
def shipped() -> CapabilityMap:
    return CapabilityMap.load()


@pytest.fixture(scope="module")
def small(pm) -> CapabilityMap:
    return build_map(pm, MANIPULATION_CHAIN, MODEL, settings=SMALL, workers=1, progress=False)


def collision_free_samples(kin, body, rng, n):
    q = kin.sample(rng, 2 * n)
    q = q[~body.collides(kin.joint_frames(q))]
    assert len(q) >= n
    return q[:n]


# ----------------------------------------------------------------------------- building blocks


def test_vectorized_fk_matches_pinocchio(pm, kin):
    rng = np.random.default_rng(11)
    q = kin.sample(rng, 30)
    poses = kin.fk(q)
    data = pm.createData()
    base, tip = pm.getFrameId(MANIPULATION_CHAIN.base), pm.getFrameId(MANIPULATION_CHAIN.tip)
    for i in range(len(q)):
        qf = pin.randomConfiguration(pm)  # every other joint anywhere: they must not matter
        qf[kin.idx_q] = q[i]
        pin.framesForwardKinematics(pm, data, qf)
        ref = data.oMf[base].actInv(data.oMf[tip]).homogeneous
        np.testing.assert_allclose(poses[i], ref, atol=1e-12)


def test_chain_must_be_the_path_from_base_to_tip(pm):
    with pytest.raises(ValueError, match="not the chain"):
        BatchChainFK(pm, Chain(MANIPULATION_CHAIN.joints[1:], "pelvis", "r_hand_tcp"))
    with pytest.raises(ValueError, match="not in the pinocchio model"):
        BatchChainFK(pm, Chain(("nope",), "pelvis", "r_hand_tcp"))


def test_orientation_bins_are_nearest_direction_and_roll_sector():
    o = OrientationSet.default()
    assert o.size == 2400 and o.n_directions == 200 and o.n_rolls == 12
    np.testing.assert_array_equal(o.bins(o.rotations()), np.arange(o.size))
    rot = Rotation.random(20000, random_state=5).as_matrix()
    b = o.bins(rot)
    a, x = rot[:, :, 2], rot[:, :, 0]
    d = b // o.n_rolls
    # Direction: the table's pick is the nearest direction up to its cell size (<= 1.5 deg).
    best = np.max(a @ o.directions.T, axis=1)
    got = np.sum(a * o.directions[d], axis=1)
    assert np.all(np.arccos(np.clip(got, -1, 1)) - np.arccos(np.clip(best, -1, 1)) < math.radians(1.6))
    assert np.mean(got >= best - 1e-12) > 0.95
    # Roll: recomputed from the definition e1 = normalize(h - (h.a) a), theta = atan2(x.e2, x.e1).
    h = np.eye(3)[o.helper[d]]
    e1 = h - np.sum(h * a, axis=1, keepdims=True) * a
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(a, e1)
    theta = np.arctan2(np.sum(x * e2, axis=1), np.sum(x * e1, axis=1))
    sector = np.floor((theta + math.pi) / (2 * math.pi / o.n_rolls)).astype(int) % o.n_rolls
    edge = np.abs(((theta + math.pi) / (2 * math.pi / o.n_rolls)) % 1.0 - 0.5) > 0.5 - 1e-6
    np.testing.assert_array_equal((b % o.n_rolls)[~edge], sector[~edge])


def test_body_model_is_placed_like_mujoco(pm, kin, body):
    mj = mujoco.MjModel.from_xml_path(str(MODEL))
    data = mujoco.MjData(mj)
    stand = mj.key("stand").id
    rng = np.random.default_rng(2)
    pel = mj.body("pelvis").id
    for _ in range(5):
        q = kin.sample(rng, 1)[0]
        data.qpos[:] = mj.key_qpos[stand]
        for name, v in zip(MANIPULATION_CHAIN.joints, q, strict=True):
            data.qpos[mj.joint(name).qposadr[0]] = v
        mujoco.mj_kinematics(mj, data)
        frames = kin.joint_frames(q[None])
        shapes = list(body.obstacles) + [p for lk in body.links for p in lk.shapes]
        for shape in shapes:
            c = shape.center if shape.anchor < 0 else frames[shape.anchor][0][:, :, 0] @ shape.center + \
                frames[shape.anchor][1][:, 0]
            g = mj.geom(shape.name).id
            ref = data.xmat[pel].reshape(3, 3).T @ (data.geom_xpos[g] - data.xpos[pel])
            np.testing.assert_allclose(c, ref, atol=1e-9, err_msg=shape.name)


def test_body_model_flags_arm_through_the_body(pm, kin, body):
    stand = np.array(pm.referenceConfigurations["stand"])[kin.idx_q]
    assert not body.collides(kin.joint_frames(stand[None]))[0]
    rng = np.random.default_rng(4)
    q = kin.sample(rng, 20000)
    frames = kin.joint_frames(q)
    hit = body.collides(frames)
    assert 0.05 < hit.mean() < 0.5  # the arm is mostly free, but not always
    # Every configuration that puts the TCP deep inside the torso box (so the palm, 6 cm from
    # the TCP, is inside too) is flagged. The torso turns with the waist (chain joint 0).
    torso = next(o for o in body.obstacles if o.name == "torso_col")
    assert torso.anchor == 0
    tips = kin.fk(q)[:, :3, 3]
    rot0, pos0 = frames[0][0].transpose(2, 0, 1), frames[0][1].T
    loc = (np.einsum("nji,nj->ni", rot0, tips - pos0) - torso.center) @ torso.rotation
    deep = np.all(np.abs(loc) < torso.half - 0.07, axis=1)
    assert deep.sum() > 0 and hit[deep].all()
    # Excluding the body changes the verdicts of exactly those configurations.
    free = body_model_from_mjcf(str(MODEL), pm, kin, TORO_LINKS, ())
    assert free.collides(frames).sum() < hit.sum()


# ----------------------------------------------------------------------------- the shipped map


def test_shipped_map_is_for_the_chain_and_model(shipped):
    assert shipped.chain == MANIPULATION_CHAIN
    assert shipped.resolution == pytest.approx(0.05)
    assert shipped.orientations.size == N_DIRECTIONS * N_ROLLS == 2400
    assert shipped.source == shipped_map_path()
    assert shipped_map_path().stat().st_size <= 20e6  # the goal of issue 16 item 5


def test_shipped_map_has_the_staggered_grid(shipped):
    st = shipped.stagger
    assert st is not None and st.stagger is None and st.resolution == shipped.resolution
    # Voxels shifted by half a voxel along every axis against the primary grid.
    np.testing.assert_allclose(((st.origin - shipped.origin) / shipped.resolution) % 1.0, 0.5, atol=1e-9)
    np.testing.assert_allclose(st.orientations.directions, staggered_directions(N_DIRECTIONS))
    # 12 sectors shifted by half a sector, stored as pairs of 24: bits 2j - 1 and 2j are equal.
    assert st.orientations.n_rolls == 2 * N_ROLLS
    b = st.bits().reshape(*st.shape, N_DIRECTIONS, 2 * N_ROLLS)
    np.testing.assert_array_equal(b[..., 0::2], np.roll(b, 1, axis=4)[..., 0::2])
    # Both grids see the same workspace (their occupied boxes differ by less than a voxel or two).
    for a, c in zip(shipped.workspace_bounds(), st.workspace_bounds(), strict=True):
        assert np.all(np.abs(a - c) <= 2 * shipped.resolution)


def test_reachable_means_reachable_in_both_grids(shipped):
    rng = np.random.default_rng(8)
    lo, hi = shipped.workspace_bounds()
    poses = random_poses(rng, 100_000, lo, hi)
    by_grid = shipped.grid_verdicts(poses)
    assert by_grid.shape == (len(poses), 2)
    ok = shipped.is_reachable(poses)
    np.testing.assert_array_equal(ok, by_grid.all(axis=1))
    np.testing.assert_array_equal(shipped.is_reachable_numpy(poses), ok)
    # The staggered grid alone, as a map of its own, gives the same second column.
    np.testing.assert_array_equal(shipped.stagger.is_reachable(poses), by_grid[:, 1])
    # Each grid rejects some poses the other accepts (the overlap of the two bins is what is kept).
    assert (by_grid[:, 0] & ~by_grid[:, 1]).sum() > 100 and (by_grid[:, 1] & ~by_grid[:, 0]).sum() > 100


def test_fk_poses_of_fresh_samples_are_reachable(shipped, kin, body):
    rng = np.random.default_rng(20240607)  # not the build seed stream
    q = collision_free_samples(kin, body, rng, 20000)
    frac = shipped.is_reachable(kin.fk(q)).mean()
    assert frac >= 0.95, frac


def test_poses_three_metres_away_are_never_reachable(shipped):
    rng = np.random.default_rng(1)
    n = 5000
    poses = random_poses(rng, n, -np.ones(3), np.ones(3))
    d = rng.normal(size=(n, 3))
    poses[:, :3, 3] = 3.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    assert not shipped.is_reachable(poses).any()
    assert np.all(shipped.capability(poses[:, :3, 3]) == 0.0)
    assert np.all(shipped.cube_query(poses[:200]).reachable == 0)


def test_map_agrees_with_pinocchio_ik(shipped, pm, kin, body):
    rng = np.random.default_rng(99)
    lo, hi = shipped.workspace_bounds()
    n = 200  # the benchmark runs 1000
    poses = random_poses(rng, n, lo, hi)
    ik = ChainIK(pm, kin, body)
    ik_ok = ik.reachable(poses, rng)
    map_ok = shipped.is_reachable(poses)
    # The map answers for a pair of overlapping bins (5 cm voxel x 14 deg direction cell x 30 deg
    # roll sector in each grid): exact poses near the workspace's boundary in a reachable pair can
    # be out of reach. The benchmark measures the agreement on 1000 poses (README); the shipped map
    # agrees on 0.93 of these 200 (14 disagreements, 5 of them IK-reachable poses it misses).
    agreement = np.mean(ik_ok == map_ok)
    assert agreement >= 0.90, (agreement, ik_ok.sum(), map_ok.sum(), (ik_ok & map_ok).sum())
    # Most IK-reachable poses are reported reachable (misses come from the finite sampling and,
    # near the boundary, from the pair of bins that must both be hit: 5 % of 460 IK-reachable
    # design poses; 5 of these 30).
    assert (ik_ok & map_ok).sum() >= 0.8 * ik_ok.sum() > 0
    # Random poses are mostly out of reach; check the map's positives separately, so that a map
    # that says "no" everywhere fails: a pose at a random point of a reachable bin's voxel with
    # the bin's representative orientation, where the map accepts it, is confirmed by IK in about
    # 60 % of the bins (many set bins lie at the boundary, where only part of a bin is reachable;
    # a map with random bits would be confirmed far less often).
    b = shipped.bits()
    idx = np.argwhere(b)
    sel = idx[rng.choice(len(idx), 200, replace=False)]
    pos = np.zeros((200, 4, 4))
    pos[:, :3, :3] = shipped.orientations.rotations()[sel[:, 3]]
    pos[:, :3, 3] = shipped.origin + (sel[:, :3] + rng.uniform(0.1, 0.9, (200, 3))) * shipped.resolution
    pos[:, 3, 3] = 1.0
    assert shipped.grid_verdicts(pos)[:, 0].all()
    pos = pos[shipped.is_reachable(pos)][:40]
    assert len(pos) == 40
    assert ik.reachable(pos, rng).mean() >= 0.5


def test_capability_higher_at_chest_than_at_hip_height(shipped):
    # In front of the robot, on the right arm's side; chest = 0.30 m above the pelvis origin.
    xs, ys = np.meshgrid([0.30, 0.35, 0.40, 0.45], [-0.30, -0.20, -0.10])
    front = np.stack([xs.ravel(), ys.ravel()], axis=1)
    hip = np.column_stack([front, np.zeros(len(front))])
    chest = np.column_stack([front, np.full(len(front), 0.30)])
    c_hip, c_chest = shipped.capability(hip), shipped.capability(chest)
    assert np.all((c_hip >= 0) & (c_hip <= 1)) and np.all((c_chest >= 0) & (c_chest <= 1))
    assert c_hip.mean() > 0.2  # hip height is reachable, with medium dexterity
    assert c_chest.mean() > c_hip.mean() + 0.05


def _grid_bits_of(grid: CapabilityMap, poses: np.ndarray) -> np.ndarray:
    """The bit (N,) of each pose's voxel and orientation bin in one grid, from its unpacked bits and
    float32 entries as the queries read them (indices clamped into the grid)."""
    p32 = poses.astype(np.float32)
    vox = np.clip(np.floor((p32[:, :3, 3] - grid.origin) / grid.resolution).astype(int), 0, np.array(grid.shape) - 1)
    return grid.bits()[vox[:, 0], vox[:, 1], vox[:, 2], grid.orientations.bins(p32[:, :3, :3])]


def test_queries_match_a_per_pose_loop(shipped):
    rng = np.random.default_rng(8)
    lo, hi = shipped.workspace_bounds()
    poses = random_poses(rng, 300, lo, hi)
    cap = shipped.capability_grid()
    bits = [g.bits() for g in (shipped, shipped.stagger)]
    for p in poses:
        want = True
        for g, gb in zip((shipped, shipped.stagger), bits, strict=True):
            v = np.floor((p[:3, 3] - g.origin) / g.resolution).astype(int)
            want &= bool(gb[tuple(v) + (int(g.orientations.bins(p[None, :3, :3])[0]),)])
        assert shipped.is_reachable(p)[0] == want
        v = np.floor((p[:3, 3] - shipped.origin) / shipped.resolution).astype(int)
        assert shipped.capability(p[:3, 3])[0] == pytest.approx(cap[tuple(v)])
    # A vectorized call equals single calls.
    many = shipped.is_reachable(poses)
    assert [shipped.is_reachable(p)[0] for p in poses] == many.tolist()


def test_fast_reachability_layout_matches_the_bits(shipped):
    # is_reachable reads its own layout (one word of roll bits per occupied voxel and direction,
    # float32 entries, the helper-axis directions recomputed): it must give the bit of the pose's
    # voxel and orientation bin for every kind of pose, those near +/-x (helper axis y), in the
    # lower hemisphere, with z = -0.0, next to voxel faces, and outside the grid.
    rng = np.random.default_rng(12)
    lo, hi = shipped.workspace_bounds()
    poses = random_poses(rng, 60_000, lo - 0.3, hi + 0.3)
    near_x = Rotation.from_rotvec(rng.normal(scale=0.3, size=(10_000, 3))) * Rotation.from_euler("y", 90, degrees=True)
    poses[:10_000, :3, :3] = near_x.as_matrix() * np.where(rng.random(10_000) < 0.5, 1.0, -1.0)[:, None, None]
    poses[10_000:12_000, :3, :3] = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi, (2000, 1))).as_matrix()
    poses[10_000:11_000, 2, 2] *= -1.0  # improper, but the verdict reads only z and R[0:2, 0:2]
    horizontal = Rotation.from_euler("zx", np.column_stack([rng.uniform(-180, 180, 500), np.full(500, 90.0)]),
                                     degrees=True).as_matrix()
    horizontal[:, 2, 2] = -0.0  # approach in the equator plane, on the lower hemisphere's side
    poses[11_000:11_500, :3, :3] = horizontal
    # 10 um off voxel faces (exactly on a face, float32 rounding may pick either voxel).
    poses[12_000:13_000, :3, 3] = shipped.origin + rng.integers(0, 20, (1000, 3)) * shipped.resolution + \
        rng.choice([-1e-5, 1e-5], (1000, 3))
    by_grid = np.stack([_grid_bits_of(g, poses) for g in (shipped, shipped.stagger)], axis=1)
    np.testing.assert_array_equal(shipped.grid_verdicts(poses), by_grid)
    ref = by_grid.all(axis=1)
    got = shipped.is_reachable(poses)
    assert ref[:10_000].sum() > 100 and ref.sum() > 1000
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(shipped.is_reachable(poses[::-1]), ref[::-1])  # other chunk borders
    # The helper-axis directions are the ones near +/-x, and the fast path's direction is the
    # orientation set's.
    d = shipped.orientations.bins(poses[:10_000, :3, :3].astype(np.float32)) // shipped.orientations.n_rolls
    assert shipped.orientations.helper[d].mean() > 0.3


def _rolled_to(poses: np.ndarray, targets: np.ndarray, row: int) -> np.ndarray:
    """Poses turned about their own z axis so that atan2(R[row, 1], R[row, 0]) is ``targets``."""
    out = poses.copy()
    a = np.arctan2(poses[:, row, 1], poses[:, row, 0]) - targets
    out[:, :3, :3] = poses[:, :3, :3] @ Rotation.from_euler("z", a[:, None]).as_matrix()
    return out


def test_compiled_queries_equal_the_numpy_reference(shipped):
    # The compiled is_reachable / capability must give exactly the numpy reference's answers: the
    # poses of the exactness test above (near +/-x, lower hemisphere, z = -0.0, next to voxel
    # faces, outside the grid), rolls at and around the sector borders (where the compiled path
    # defers to the reference when the two sectors' bits differ), axis-aligned rotations with
    # signed zeros, non-rotations, and chunk borders.
    rng = np.random.default_rng(21)
    lo, hi = shipped.workspace_bounds()
    o = shipped.orientations
    poses = random_poses(rng, 120_000, lo - 0.3, hi + 0.3)
    near_x = Rotation.from_rotvec(rng.normal(scale=0.3, size=(10_000, 3))) * Rotation.from_euler("y", 90, degrees=True)
    poses[:10_000, :3, :3] = near_x.as_matrix() * np.where(rng.random(10_000) < 0.5, 1.0, -1.0)[:, None, None]
    poses[10_000:11_000, 2, 2] *= -1.0
    horizontal = Rotation.from_euler("zx", np.column_stack([rng.uniform(-180, 180, 500), np.full(500, 90.0)]),
                                     degrees=True).as_matrix()
    horizontal[:, 2, 2] = -0.0
    poses[11_000:11_500, :3, :3] = horizontal
    poses[12_000:13_000, :3, 3] = shipped.origin + rng.integers(0, 20, (1000, 3)) * shipped.resolution + \
        rng.choice([-1e-5, 1e-5, 0.0], (1000, 3))
    # Rolls next to the sector borders t_j = pi - j / scale (and the unscaled multiples of 30 deg),
    # offsets from 0 to 2e-5 rad, through either pair of entries the roll may read.
    inside = random_poses(rng, 40_000, lo, hi)
    j = rng.integers(0, o.n_rolls + 1, 40_000)
    borders = np.where(rng.random(40_000) < 0.5, math.pi - j / o._roll_scale, math.pi - j * 2 * math.pi / o.n_rolls)
    off = rng.choice([0.0, 1e-8, 1e-7, 5e-7, 1e-6, 3e-6, 4e-6, 5e-6, 1e-5, 2e-5], 40_000) * rng.choice([-1, 1], 40_000)
    targets = np.clip(borders + off, -math.pi, math.pi)
    rows = rng.integers(0, 2, 40_000)
    inside[rows == 0] = _rolled_to(inside[rows == 0], targets[rows == 0], 0)
    inside[rows == 1] = _rolled_to(inside[rows == 1], targets[rows == 1], 1)
    # Axis-aligned rotations (all 48 signed permutations, entries +/-0.0 included).
    perms = np.array([np.eye(3)[list(p)] for p in __import__("itertools").permutations(range(3))])
    signs = np.array([[a, b, c] for a in (1, -1) for b in (1, -1) for c in (1, -1)], dtype=float)
    axis = (perms[:, None] * signs[None, :, :, None]).reshape(-1, 3, 3)
    axis = np.where(axis == 0, np.where(rng.random(axis.shape) < 0.5, 0.0, -0.0), axis)
    aligned = random_poses(rng, 4800, lo, hi)
    aligned[:, :3, :3] = axis[np.arange(4800) % len(axis)]
    # Not rotations: zero approach, zero roll entries, tiny and huge entries.
    odd = random_poses(rng, 400, lo, hi)
    odd[:100, :3, 2] = 0.0
    odd[100:200, :2, :2] = 0.0
    odd[200:300, :3, :3] *= 1e-38
    odd[300:, :3, :3] *= 1e30
    everything = np.concatenate([poses, inside, aligned, odd])
    with np.errstate(all="ignore"):  # the reference's warnings on the non-rotations
        ref = shipped.is_reachable_numpy(everything)
        assert ref[120_000:160_000].sum() > 1000
        np.testing.assert_array_equal(shipped.is_reachable(everything), ref)
        np.testing.assert_array_equal(shipped.is_reachable(everything[::-1]), ref[::-1])
        np.testing.assert_array_equal(shipped.is_reachable(everything[7:1100]), ref[7:1100])  # other chunk borders
        np.testing.assert_array_equal(shipped.is_reachable(np.ascontiguousarray(everything[::3])), ref[::3])
        assert [shipped.is_reachable(p)[0] for p in everything[:: 997]] == ref[::997].tolist()
    # Capability: the same points, also far outside the grid and beyond float32's range.
    pts = np.concatenate([everything[:, :3, 3], rng.uniform(-1e6, 1e6, (1000, 3)),
                          [[1e39, 0.0, 0.0], [0.0, -1e39, 0.0]]])
    with np.errstate(invalid="ignore", over="ignore"):
        np.testing.assert_array_equal(shipped.capability(pts), shipped.capability_numpy(pts))
    np.testing.assert_array_equal(shipped.capability(everything[:5000]), shipped.capability_numpy(everything[:5000]))


def test_compiled_reachability_for_other_roll_counts():
    # 8 rolls (2 per quadrant: the compiled path's general band loop), 24 (6 per quadrant: the
    # staggered grid's own loop) and 6 (not a multiple of 4: the numpy path) on a random map.
    rng = np.random.default_rng(5)
    for n_rolls in (8, 24, 6):
        o = OrientationSet.default(60, n_rolls)
        bits = rng.random((6, 5, 4, o.size)) < 0.4
        bits[[0, -1]] = bits[:, [0, -1]] = bits[:, :, [0, -1]] = False
        cmap = CapabilityMap.from_bits(np.array([-0.1, -0.1, -0.1]), 0.05, bits, o, MANIPULATION_CHAIN, "x")
        poses = random_poses(rng, 20_000, np.full(3, -0.12), np.full(3, 0.22))
        np.testing.assert_array_equal(cmap.is_reachable(poses), cmap.is_reachable_numpy(poses))
        p32 = poses.astype(np.float32)
        vox = np.clip(np.floor((p32[:, :3, 3] - cmap.origin) / cmap.resolution).astype(int), 0,
                      np.array(cmap.shape) - 1)
        ref = cmap.bits()[vox[:, 0], vox[:, 1], vox[:, 2], o.bins(p32[:, :3, :3])]
        np.testing.assert_array_equal(cmap.is_reachable(poses), ref)


def test_compiled_queries_raise_like_the_reference(shipped):
    pose = np.eye(4)
    pose[:3, 3] = [0.4, -0.2, 0.1]
    many = np.repeat(pose[None], 3000, axis=0)
    for i, e, v in ((2500, (0, 3), np.nan), (1200, (1, 1), np.inf), (10, (2, 2), 1e39), (2999, (0, 1), -np.inf)):
        bad = many.copy()
        bad[i][e] = v
        with pytest.raises(ValueError) as compiled, np.errstate(over="ignore"):
            shipped.is_reachable(bad)
        with pytest.raises(ValueError) as reference, np.errstate(over="ignore"):
            shipped.is_reachable_numpy(bad)
        assert str(compiled.value) == str(reference.value)
    # Entries a verdict does not read may be anything, as in the reference.
    bad = many.copy()
    bad[:, 3, :3] = np.nan
    bad[:, 2, 0] = np.inf
    np.testing.assert_array_equal(shipped.is_reachable(bad), shipped.is_reachable_numpy(bad))
    pts = np.zeros((100, 3))
    pts[40, 1] = np.nan
    with pytest.raises(ValueError) as compiled:
        shipped.capability(pts)
    with pytest.raises(ValueError) as reference:
        shipped.capability_numpy(pts)
    assert str(compiled.value) == str(reference.value)


def test_cube_query_matches_brute_force(shipped):
    rng = np.random.default_rng(9)
    targets = random_poses(rng, 25, np.array([0.1, -0.5, -0.2]), np.array([0.6, 0.1, 0.5]))
    cube = 0.20
    res = shipped.cube_query(targets, cube)
    centers = shipped.voxel_centers().reshape(-1, 3)
    bits = shipped.bits().reshape(len(centers), -1)
    cap = shipped.capability_grid().ravel()
    for i, t in enumerate(targets):
        inside = np.all(np.abs(centers - t[:3, 3]) <= cube / 2, axis=1)
        b = int(shipped.orientations.bins(t[None, :3, :3])[0])
        # Voxel centres beyond the grid count with capability 0: a 20 cm cube spans 4-5 per axis.
        n_all = np.prod([len(np.arange(np.ceil((t[a, 3] - cube / 2 - shipped.origin[a]) / shipped.resolution - 0.5),
                                       np.floor((t[a, 3] + cube / 2 - shipped.origin[a]) / shipped.resolution - 0.5)
                                       + 1)) for a in range(3)])
        assert res.voxels[i] == n_all
        assert res.reachable[i] == bits[inside, b].sum()
        assert res.capability[i] == pytest.approx(cap[inside].sum() / n_all, abs=1e-6)
    assert np.all(res.dexterity == res.reachable * res.capability)
    assert res.reachable.max() > 0


def test_nan_and_bad_shapes_raise(shipped):
    pose = np.eye(4)
    pose[:3, 3] = [0.4, -0.2, 0.1]
    bad = pose.copy()
    bad[0, 3] = np.nan
    for fn in (shipped.is_reachable, shipped.cube_query):
        with pytest.raises(ValueError, match="NaN"):
            fn(np.stack([pose, bad]))
    bad_rot = pose.copy()
    bad_rot[1, 1] = np.inf
    with pytest.raises(ValueError):
        shipped.is_reachable(bad_rot)
    with pytest.raises(ValueError, match="NaN"):
        shipped.capability(np.array([[0.4, np.nan, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        shipped.is_reachable(np.eye(3))
    with pytest.raises(ValueError, match="shape"):
        shipped.capability(np.zeros((4, 2)))


def test_pictures(shipped, tmp_path):
    from reachability.plots import write_figures

    paths = write_figures(shipped, tmp_path)
    assert len(paths) == 3
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000


# ----------------------------------------------------------------------------- building, files, errors


def test_build_is_deterministic_and_independent_of_workers(pm, small):
    tiny = BuildSettings(resolution=0.10, samples=100_000, copies=4, seed=5, chunk=2048)
    a = build_map(pm, MANIPULATION_CHAIN, MODEL, settings=tiny, workers=1, progress=False)
    b = build_map(pm, MANIPULATION_CHAIN, MODEL, settings=tiny, workers=2, progress=False)
    assert a.shape == b.shape and np.array_equal(a.origin, b.origin)
    assert np.array_equal(a.bits(), b.bits())
    assert a.stagger.shape == b.stagger.shape and np.array_equal(a.stagger.bits(), b.stagger.bits())
    other = build_map(pm, MANIPULATION_CHAIN, MODEL, settings=BuildSettings(**{**tiny.__dict__, "seed": 6}), workers=1,
                      progress=False)
    assert not (other.shape == a.shape and np.array_equal(other.bits(), a.bits()))
    # The small map: a coarse grid still shows capability falling off towards the boundary.
    assert 0 < small.capability_grid().max() <= 1
    assert 0.02 < small.build_info["coverage"] < small.build_info["coverage_primary_grid"] <= 1.0


def test_build_bins_every_sample_in_both_grids(pm, kin, body):
    # A map of one chunk's samples: each of them is reachable in both grids (the builder's bins
    # are the queries' bins), and the staggered grid's 24 sectors come in pairs.
    tiny = BuildSettings(resolution=0.05, samples=2048, copies=1, seed=11, chunk=2048)
    cmap = build_map(pm, MANIPULATION_CHAIN, MODEL, settings=tiny, workers=1, progress=False)
    rng = np.random.default_rng(np.random.SeedSequence(11, spawn_key=(0,)))
    q_rest = rng.uniform(kin.lower[1:], kin.upper[1:], size=(2048, kin.nq - 1))
    q0 = rng.uniform(kin.lower[0], kin.upper[0], size=(1, 2048))
    q = np.concatenate([q0.T, q_rest], axis=1)
    q = q[~body.collides(kin.joint_frames(q))]
    poses = kin.fk(q)
    assert cmap.grid_verdicts(poses).mean() > 0.99  # float32 binning: a sample on a bin border may differ
    st = cmap.stagger.bits().reshape(*cmap.stagger.shape, N_DIRECTIONS, 2 * N_ROLLS)
    np.testing.assert_array_equal(st[..., 0::2], np.roll(st, 1, axis=4)[..., 0::2])
    assert cmap.stagger.bits().sum() == 2 * cmap.stagger.bits()[..., 0::2].sum()


def test_ik_completion_fills_holes_that_ik_reaches(pm, kin, body, small):
    filled = build_map(pm, MANIPULATION_CHAIN, MODEL, settings=BuildSettings(**{**SMALL.__dict__, "ik_fill": 20}),
                       workers=1, progress=False)
    info = filled.build_info["ik_fill"]
    assert info["tried"] == 20 and info["candidates"] > 20 and 0 < info["solved"] <= 20
    assert filled.shape == small.shape
    new = filled.bits() & ~small.bits()
    assert np.all(filled.bits() >= small.bits()) and new.sum() == info["solved"]
    # Every added bin holds a collision-free IK solution at its voxel centre and representative
    # orientation (found again here from other random starts, so with more of them).
    ik = ChainIK(pm, kin, body, settings=IKSettings(restarts=40))
    rng = np.random.default_rng(0)
    for i, j, k, o in np.argwhere(new)[:5]:
        target = np.eye(4)
        target[:3, :3] = filled.orientations.rotations()[o]
        target[:3, 3] = filled.origin + (np.array([i, j, k]) + 0.5) * filled.resolution
        q = ik.solve(target, rng)
        assert q is not None
        np.testing.assert_allclose(kin.fk(q[None])[0][:3, 3], target[:3, 3], atol=2e-3)


def test_save_load_round_trip(small, tmp_path):
    path = small.save(tmp_path / "m.npz")
    back = CapabilityMap.load(path)
    assert back.shape == small.shape and back.resolution == small.resolution
    np.testing.assert_array_equal(back.origin, small.origin)
    np.testing.assert_array_equal(back.bits(), small.bits())
    np.testing.assert_array_equal(back.orientations.directions, small.orientations.directions)
    np.testing.assert_array_equal(back.stagger.origin, small.stagger.origin)
    np.testing.assert_array_equal(back.stagger.bits(), small.stagger.bits())
    np.testing.assert_array_equal(back.stagger.orientations.directions, small.stagger.orientations.directions)
    assert back.chain == small.chain and back.model_sha256 == small.model_sha256
    assert back.build_info == small.build_info
    rng = np.random.default_rng(3)
    poses = random_poses(rng, 2000, *small.workspace_bounds())
    np.testing.assert_array_equal(back.is_reachable(poses), small.is_reachable(poses))
    np.testing.assert_array_equal(back.capability(poses[:, :3, 3]), small.capability(poses[:, :3, 3]))
    with np.load(path, allow_pickle=False) as z:  # plain arrays only
        assert set(z.files) >= {"origin", "bits", "directions", "chain", "model_sha256"}


def test_stale_hash_gives_an_error_naming_the_build_command(small, tmp_path):
    path = small.save(tmp_path / "m.npz")
    edited = tmp_path / "toro_edited.xml"
    shutil.copy(MODEL, edited)
    with edited.open("a") as f:
        f.write("<!-- edited -->\n")
    with pytest.raises(StaleMapError, match="python -m reachability.build") as err:
        CapabilityMap.load(path, model_path=edited)
    assert "stale" in str(err.value) and str(path) in str(err.value)
    assert CapabilityMap.load(path, model_path=edited, check_model=False).shape == small.shape


def test_other_chain_gives_an_error(small, tmp_path):
    path = small.save(tmp_path / "m.npz")
    left_arm = tuple(j.replace("r_", "l_") for j in MANIPULATION_CHAIN.joints[1:])
    left = Chain(("waist",) + left_arm, "pelvis", "l_hand_tcp")
    with pytest.raises(ChainMismatchError, match="chain"):
        CapabilityMap.load(path, chain=left)


def test_corrupt_and_missing_files_give_clear_errors(small, tmp_path):
    with pytest.raises(MapNotFoundError, match="python -m reachability.build"):
        CapabilityMap.load(tmp_path / "absent.npz")
    with pytest.raises(FileNotFoundError):
        CapabilityMap.load(tmp_path / "absent.npz")
    good = small.save(tmp_path / "m.npz").read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good[: len(good) // 2])
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a map at all" * 100)
    for p in (truncated, garbage):
        with pytest.raises(MapFileError, match="python -m reachability.build"):
            CapabilityMap.load(p)
    # A well-formed npz with the wrong content.
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, origin=np.zeros(3))
    with pytest.raises(MapFileError, match="lacks"):
        CapabilityMap.load(wrong)
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:
        fields = {k: z[k] for k in z.files}
    fields["bits"] = fields["bits"][:, :10]
    inconsistent = tmp_path / "inconsistent.npz"
    np.savez(inconsistent, **fields)
    with pytest.raises(MapFileError, match="inconsistent"):
        CapabilityMap.load(inconsistent)
    # A map of the earlier format (one grid, format 1), and a staggered grid with a key missing.
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:
        fields = {k: z[k] for k in z.files}
    old = tmp_path / "old.npz"
    np.savez(old, **{**{k: v for k, v in fields.items() if not k.startswith("stagger_")},
                     "format_version": np.int64(1)})
    with pytest.raises(MapFileError, match=f"format 1, this code reads {FORMAT_VERSION}.*python -m reachability.build"):
        CapabilityMap.load(old)
    part = tmp_path / "part.npz"
    np.savez(part, **{k: v for k, v in fields.items() if k != "stagger_bits"})
    with pytest.raises(MapFileError, match="lacks.*stagger_bits.*python -m reachability.build"):
        CapabilityMap.load(part)
    fields["stagger_bits"] = fields["stagger_bits"][:, :7]
    np.savez(inconsistent, **fields)
    with pytest.raises(MapFileError, match="inconsistent arrays \\(staggered grid\\)"):
        CapabilityMap.load(inconsistent)


def test_cli_builds_a_loadable_map(tmp_path):
    out = tmp_path / "cli.npz"
    cmd = [sys.executable, "-m", "reachability.build", "--samples", "50000", "--copies", "4", "--resolution", "0.1",
           "--workers", "1", "--quiet", "--out", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    assert run.returncode == 0, run.stderr
    assert '"coverage"' in run.stdout
    assert CapabilityMap.load(out).resolution == pytest.approx(0.1)
