"""Geometric invariants of the parametric grasp planner (expert.grasps, issue 6).

The checks recompute the geometry independently of the planner: surface normals from numerical
gradients of each primitive's signed distance function, extents from support functions, the
support plane from the primitive's corners or rim, so that a wrong convention in the planner
cannot be repeated by the test.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import pytest

from expert.grasps import CLOSURE_SIGNATURE, GraspSet, HandSpec, plan_grasps
from expert.perception import Primitive

MODEL = Path(__file__).resolve().parents[1] / "assets" / "toro" / "toro.xml"

# The i-limb values the model is specified to carry (TORO_SPEC.md, the hand-frame convention).
HAND = HandSpec(max_opening=0.11, finger_width=0.018, palm_width=0.085, tcp_depth=0.04, hand_length=0.19)
FAR_BELOW = np.array([0.0, 0.0, 1.0, 100.0])  # a support plane 100 m down: no filtering


@dataclass
class LocalPrimitive:
    """Any object with the attributes of expert.perception.Primitive (plan_grasps takes duck types);
    unlike Primitive it accepts invalid kinds and sizes, so that plan_grasps' own checks are tested."""

    kind: str
    pose: np.ndarray
    size: np.ndarray = field(default_factory=lambda: np.zeros(1))


PRIMITIVE_TYPES = [LocalPrimitive, Primitive]


def make(kind: str, pose: np.ndarray, size, cls=LocalPrimitive):
    return cls(kind=kind, pose=np.asarray(pose, dtype=float), size=np.asarray(size, dtype=float))


def random_pose(rng: np.random.Generator, upright: bool = False) -> np.ndarray:
    """Random rigid transform; upright: yaw only (keeps world z, so the default plane moves along)."""
    if upright:
        a = rng.uniform(-math.pi, math.pi)
        rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    else:
        q = rng.normal(size=4)
        w, x, y, z = q / np.linalg.norm(q)
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = rng.uniform(-1.0, 1.0, 3) + [0, 0, 0.8]
    return pose


def random_size(rng: np.random.Generator, kind: str) -> np.ndarray:
    if kind == "sphere":
        return np.array([rng.uniform(0.01, 0.06)])
    if kind == "cylinder":
        return np.array([rng.uniform(0.01, 0.06), rng.uniform(0.02, 0.30)])
    return rng.uniform(0.02, 0.30, 3)


# ------------------------------ independent geometry ----------------------------------------


def sdf(kind: str, size: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Signed distance of points p (M, 3) in the primitive frame, (M,) [m]."""
    if kind == "sphere":
        return np.linalg.norm(p, axis=1) - size[0]
    if kind == "box":
        q = np.abs(p) - size / 2
    else:
        q = np.stack([np.hypot(p[:, 0], p[:, 1]) - size[0], np.abs(p[:, 2]) - size[1] / 2], axis=1)
    return np.minimum(q.max(axis=1), 0) + np.linalg.norm(np.maximum(q, 0), axis=1)


def sdf_normal(kind: str, size: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Outward unit normals by central differences of the signed distance, (M, 3)."""
    eps = 1e-7
    grad = np.stack([sdf(kind, size, p + eps * e) - sdf(kind, size, p - eps * e) for e in np.eye(3)], axis=1)
    return grad / np.linalg.norm(grad, axis=1, keepdims=True)


def extent(kind: str, size: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Width of the primitive along unit directions d (M, 3) in its frame: h(d) + h(-d), (M,)."""
    if kind == "sphere":
        return np.full(len(d), 2 * size[0])
    if kind == "box":
        return np.abs(d) @ size
    return 2 * (size[0] * np.sqrt(np.clip(1 - d[:, 2] ** 2, 0, None)) + np.abs(d[:, 2]) * size[1] / 2)


def lowest_z(kind: str, pose: np.ndarray, size: np.ndarray) -> float:
    """Lowest world z of the primitive, by brute-force sampling of corners / rim / sphere."""
    rot, t = pose[:3, :3], pose[:3, 3]
    if kind == "sphere":
        return t[2] - size[0]
    if kind == "box":
        corners = np.array(np.meshgrid(*[[-0.5, 0.5]] * 3)).reshape(3, -1).T * size
        return float((corners @ rot.T + t)[:, 2].min())
    a = np.linspace(0, 2 * math.pi, 20001)
    rim = np.stack([size[0] * np.cos(a), size[0] * np.sin(a), np.zeros_like(a)], axis=1)
    pts = np.concatenate([rim + [0, 0, size[1] / 2], rim - [0, 0, size[1] / 2]])
    return float((pts @ rot.T + t)[:, 2].min())


def to_local(pose: np.ndarray, p: np.ndarray) -> np.ndarray:
    return (p - pose[:3, 3]) @ pose[:3, :3]


def check_invariants(
    kind: str, pose: np.ndarray, size: np.ndarray, g: GraspSet, hand: HandSpec, plane_z: float | None
) -> None:
    """Every geometric promise of the planner, for one grasp set."""
    n = len(g)
    assert g.poses.shape == (n, 4, 4) and g.pregrasp_poses.shape == (n, 4, 4)
    assert g.widths.shape == (n,) and g.approach.shape == (n, 3) and g.regions.shape == (n,)
    assert np.all(np.isfinite(g.poses))
    rot = g.poses[:, :3, :3]
    np.testing.assert_allclose(
        np.einsum("nji,njk->nik", rot, rot), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)
    np.testing.assert_allclose(g.poses[:, 3], np.broadcast_to([0, 0, 0, 1], (n, 4)))
    x, y, z = rot[:, :, 0], rot[:, :, 1], rot[:, :, 2]
    tcp = g.poses[:, :3, 3]
    np.testing.assert_allclose(g.approach, z, atol=1e-12)

    # The contact point lies on the surface and the approach is anti-parallel to its normal.
    contact_local = to_local(pose, g.contact_points)
    np.testing.assert_allclose(sdf(kind, size, contact_local), 0.0, atol=1e-9)
    normal = sdf_normal(kind, size, contact_local) @ pose[:3, :3].T
    np.testing.assert_allclose(np.einsum("ni,ni->n", z, normal), -1.0, atol=1e-6)
    # Closure signature: the TCP frame is the contact frame (z = n, x = closing) turned by it.
    contact_frame = np.stack([x, np.cross(normal, x), normal], axis=2)
    np.testing.assert_allclose(contact_frame @ CLOSURE_SIGNATURE, rot, atol=1e-6)

    # TCP on the inward normal, palm touching large objects, small ones centred in the hand.
    x_local, n_local = x @ pose[:3, :3], normal @ pose[:3, :3]
    depth = np.minimum(hand.tcp_depth, extent(kind, size, n_local) / 2)
    np.testing.assert_allclose(tcp, g.contact_points + depth[:, None] * z, atol=1e-9)
    assert np.all(sdf(kind, size, to_local(pose, tcp)) <= 1e-9)

    # Width: the extent along the closing direction, never more than the maximum opening.
    np.testing.assert_allclose(g.widths, extent(kind, size, x_local), atol=1e-9)
    assert np.all(g.widths <= hand.max_opening + 1e-9)

    # Finger contacts keep the safe edge distance from every edge.
    tips = to_local(pose, tcp[:, None, :] + 0.5 * g.widths[:, None, None] * np.stack([x, -x], axis=1))
    tcp_local = to_local(pose, tcp)
    y_local = y @ pose[:3, :3]
    safe = hand.safe_edge_distance - 1e-9
    if kind == "box":
        for side in range(2):
            tip = tips[:, side]
            # The tip lies on the face crossed by the closing axis ...
            np.testing.assert_allclose(sdf(kind, size, tip), 0.0, atol=1e-9)
            jx = np.argmax(np.abs(x_local), axis=1)
            iz = np.argmax(np.abs(n_local), axis=1)
            ky = np.argmax(np.abs(y_local), axis=1)
            rows = np.arange(n)
            # ... with its patch (finger_width along y) and its depth away from the face edges.
            assert np.all(size[ky] / 2 - np.abs(tip[rows, ky]) - hand.finger_width / 2 >= safe)
            assert np.all(size[iz] / 2 - np.abs(tip[rows, iz]) >= safe)
            assert np.all(np.abs(tip[rows, jx]) - size[jx] / 2 >= -1e-9)
    elif kind == "cylinder":
        side = g.regions == "side"
        assert np.all(np.abs(n_local[side, 2]) < 1e-9) and np.all(
            np.abs(np.abs(n_local[~side, 2]) - 1) < 1e-9
        )
        # Side: the patch spans finger_width along the axis; caps: contact depth below the rim.
        assert np.all(size[1] / 2 - np.abs(tcp_local[side, 2]) - hand.finger_width / 2 >= safe)
        assert np.all(size[1] / 2 - np.abs(tcp_local[~side, 2]) >= safe)
        assert np.all(np.abs(np.abs(y_local[side, 2]) - 1) < 1e-9)

    # Pre-grasp: the TCP retreated along -z by the retreat distance, same orientation.
    np.testing.assert_allclose(g.pregrasp_poses[:, :3, :3], rot, atol=1e-12)
    np.testing.assert_allclose(g.pregrasp_poses[:, :3, 3], tcp - hand.pregrasp_distance * z, atol=1e-12)

    if plane_z is not None:
        # No approach from inside the table: the palm's whole retreat path and both fingertips
        # stay above the support plane by the clearance.
        palm = tcp - hand.tcp_depth * z
        pre_palm = palm - hand.pregrasp_distance * z
        tips_world = tcp[:, None, :] + 0.5 * g.widths[:, None, None] * np.stack([x, -x], axis=1)
        floor = plane_z + hand.support_clearance - 1e-9
        for centre in (palm, pre_palm):  # both side edges of the palm, at grasp and pre-grasp
            for side in (1, -1):
                assert np.all((centre + side * 0.5 * hand.palm_width * y)[:, 2] >= floor)
        assert np.all(tips_world[..., 2] >= floor)


# ------------------------------------- tests ------------------------------------------------


@pytest.mark.parametrize("kind", ["sphere", "cylinder", "box"])
@pytest.mark.parametrize("mode", [{}, {"count": 137}, {"spacing": (0.013, 0.5)}])
def test_invariants_random_sizes_and_poses(kind: str, mode: dict) -> None:
    rng = np.random.default_rng(zlib.crc32(f"{kind}{mode}".encode()))
    nonempty = 0
    for trial in range(30):
        pose, size = random_pose(rng), random_size(rng, kind)
        g = plan_grasps(make(kind, pose, size), HAND, **mode)
        if len(g) == 0:
            assert g.reason, f"empty set without a reason for {kind} {size}"
            continue
        nonempty += 1
        assert g.reason == "" and g.kind == kind
        check_invariants(kind, pose, size, g, HAND, plane_z=lowest_z(kind, pose, size))
        if "count" in mode:
            assert len(g) == mode["count"]
        if trial % 3 == 0:  # also with an arbitrary tilted table below the object
            normal = rng.normal(size=3) * [0.3, 0.3, 1] + [0, 0, 2]
            normal /= np.linalg.norm(normal)
            point = pose[:3, 3] - 0.2 * normal
            g2 = plan_grasps(make(kind, pose, size), HAND, support_plane=[*normal, -normal @ point], **mode)
            if len(g2):
                palm = g2.poses[:, :3, 3] - HAND.tcp_depth * g2.approach
                pre = palm - HAND.pregrasp_distance * g2.approach
                assert np.all((palm - point) @ normal >= HAND.support_clearance - 1e-9)
                assert np.all((pre - point) @ normal >= HAND.support_clearance - 1e-9)
    assert nonempty >= 10, "random sizes should give mostly graspable primitives"


@pytest.mark.parametrize("cls", PRIMITIVE_TYPES)
@pytest.mark.parametrize(
    ("kind", "size"), [("sphere", [0.035]), ("cylinder", [0.03, 0.18]), ("box", [0.05, 0.07, 0.16])]
)
@pytest.mark.parametrize("count", [1, 2, 7, 200, 1001])
def test_count_is_exact(cls, kind: str, size, count: int) -> None:
    pose = np.eye(4)
    pose[:3, 3] = [0.5, 0.1, 0.75]
    g = plan_grasps(make(kind, pose, size, cls), HAND, count=count)
    assert len(g) == count
    check_invariants(kind, pose, np.asarray(size), g, HAND, plane_z=lowest_z(kind, pose, np.asarray(size)))


def _rotation_gaps(dense: GraspSet, picked: GraspSet) -> np.ndarray:
    """For each dense grasp, the rotation angle to the nearest picked grasp, (N,) [rad]."""
    tr = dense.poses[:, :3, :3].reshape(-1, 9) @ picked.poses[:, :3, :3].reshape(-1, 9).T
    return np.arccos(np.clip((tr.max(axis=1) - 1) / 2, -1, 1))


def test_count_spreads_uniformly() -> None:
    """Count mode covers the valid grasps evenly: no big holes."""
    # Free sphere: the approach directions cover the whole sphere at the density of 400 points.
    free = plan_grasps(make("sphere", np.eye(4), [0.04]), HAND, count=400, support_plane=FAR_BELOW)
    probe = np.random.default_rng(1).normal(size=(20000, 3))
    probe /= np.linalg.norm(probe, axis=1, keepdims=True)
    gap = np.arccos(np.clip(probe @ free.approach.T, -1, 1).max(axis=1))
    assert gap.max() < 2.0 * math.sqrt(4 * math.pi / 400)
    # Resting sphere (valid set depends on direction and roll): in orientation space, the holes
    # of the count-mode set are smaller than those of a random subset of the valid grasps.
    sphere = make("sphere", np.eye(4), [0.04])
    g = plan_grasps(sphere, HAND, count=400)
    dense = plan_grasps(sphere, HAND, spacing=(0.01, 0.15))
    rng = np.random.default_rng(0)
    random = dense.subset(rng.choice(len(dense), 400, replace=False))
    ours, theirs = _rotation_gaps(dense, g), _rotation_gaps(dense, random)
    assert ours.max() < theirs.max() and ours.mean() < theirs.mean()
    # Box: tracks share the count in proportion to their usable lengths.
    box = make("box", np.eye(4), [0.06, 0.06, 0.20])
    g = plan_grasps(box, HAND, count=600, support_plane=FAR_BELOW)
    regions, counts = np.unique(g.regions, return_counts=True)
    by_region = dict(zip(regions.tolist(), counts.tolist(), strict=True))
    # Side faces: usable 0.2 - fw - 2 safe along z, one closing axis fits; top/bottom: along x or y.
    side_len = 2 * (0.20 / 2 - HAND.finger_width / 2 - HAND.safe_edge_distance) * 2
    cap_len = 2 * (0.06 / 2 - HAND.finger_width / 2 - HAND.safe_edge_distance) * 4
    total = 4 * side_len + 2 * cap_len
    for name in ("face_+x", "face_-x", "face_+y", "face_-y"):
        assert abs(by_region[name] - 600 * side_len / total) <= 3
    for name in ("face_+z", "face_-z"):
        assert abs(by_region[name] - 600 * cap_len / total) <= 3


def _sorted_steps(values: np.ndarray) -> np.ndarray:
    return np.diff(np.unique(np.round(values, 9)))


def test_spacing_box_positions_exact() -> None:
    linear = 0.017
    ext = np.array([0.07, 0.09, 0.25])
    g = plan_grasps(make("box", np.eye(4), ext), HAND, spacing=(linear, 1.0), support_plane=FAR_BELOW)
    assert len(g) > 0
    x = np.round(g.poses[:, :3, 0], 6)
    keys = {(r, tuple(v)) for r, v in zip(g.regions, x, strict=True)}
    for region, xv in keys:
        sel = (g.regions == region) & np.all(x == np.array(xv), axis=1)
        y = g.poses[sel, :3, 1]
        along = np.abs(y[0])  # the face axis the positions run along (y_tcp)
        pos = g.poses[sel, :3, 3] @ along
        steps = _sorted_steps(pos)
        if steps.size:
            np.testing.assert_allclose(steps, linear, atol=1e-9)
        # Centred on the face.
        assert abs(pos.min() + pos.max()) < 1e-9
    # The faces whose closing span exceeds the opening (0.25 m along z) give no grasp closing along z.
    assert np.all(np.abs(g.poses[:, 2, 0]) < 1e-9)


def test_spacing_cylinder_heights_and_angles() -> None:
    linear, angular = 0.021, 0.4
    r, h = 0.03, 0.2
    g = plan_grasps(
        make("cylinder", np.eye(4), [r, h]), HAND, spacing=(linear, angular), support_plane=FAR_BELOW
    )
    side = g.regions == "side"
    heights = g.poses[side, 2, 3]
    np.testing.assert_allclose(_sorted_steps(heights), linear, atol=1e-9)
    assert abs(heights.min() + heights.max()) < 1e-9
    psi = np.arctan2(g.contact_points[side, 1], g.contact_points[side, 0])
    k = math.ceil(2 * math.pi / angular)
    steps = _sorted_steps(np.mod(psi, 2 * math.pi))
    np.testing.assert_allclose(steps, 2 * math.pi / k, atol=1e-7)
    assert steps.size == k - 1 and 2 * math.pi / k <= angular
    # Both thumb sides at every (angle, height), and both caps, each rolled k times.
    assert side.sum() == 2 * k * (
        math.floor((h - HAND.finger_width - 2 * HAND.safe_edge_distance) / linear) + 1
    )
    for cap in ("cap_top", "cap_bottom"):
        rolls = np.arctan2(g.poses[g.regions == cap, 1, 0], g.poses[g.regions == cap, 0, 0])
        np.testing.assert_allclose(_sorted_steps(np.mod(rolls, 2 * math.pi)), 2 * math.pi / k, atol=1e-7)


def test_spacing_sphere_directions_and_rolls() -> None:
    angular = 0.45
    g = plan_grasps(
        make("sphere", np.eye(4), [0.045]), HAND, spacing=(0.01, angular), support_plane=FAR_BELOW
    )
    dirs, inverse = np.unique(np.round(g.approach, 9), axis=0, return_inverse=True)
    # Neighbouring approach directions about `angular` apart (Fibonacci spiral).
    cos = dirs @ dirs.T
    np.fill_diagonal(cos, -1)
    nearest = np.arccos(np.clip(cos.max(axis=1), -1, 1))
    assert abs(np.median(nearest) - angular) < 0.15 * angular
    # Rolls about each approach evenly spaced at 2 pi / ceil(2 pi / angular).
    k = math.ceil(2 * math.pi / angular)
    for d in range(0, len(dirs), 7):
        x = g.poses[inverse.ravel() == d, :3, 0]
        assert len(x) == k
        ref = x[0]
        ang = np.arctan2(np.cross(ref, x) @ -dirs[d], x @ ref)
        np.testing.assert_allclose(_sorted_steps(np.mod(ang, 2 * math.pi)), 2 * math.pi / k, atol=1e-7)


@pytest.mark.parametrize(
    ("kind", "size"),
    [("sphere", [0.04]), ("cylinder", [0.03, 0.15]), ("cylinder", [0.05, 0.04]), ("box", [0.06, 0.09, 0.16]),
     ("box", [0.05, 0.2, 0.04])],
)
def test_count_and_spacing_sample_one_construction(kind: str, size) -> None:
    """Both modes choose samples of the same grasps: per region the same widths and TCP depths,
    TCPs within the fine grid's extent (plus one step), and for a box the same orientations."""
    linear = 0.005
    prim = make(kind, np.eye(4), size)
    grid = plan_grasps(prim, HAND, spacing=(linear, 0.1), support_plane=FAR_BELOW)
    seq = plan_grasps(prim, HAND, count=3000, support_plane=FAR_BELOW)
    assert len(seq) == 3000 and set(grid.regions) == set(seq.regions)
    for region in set(grid.regions):
        a, b = grid.subset(grid.regions == region), seq.subset(seq.regions == region)
        np.testing.assert_array_equal(np.unique(np.round(a.widths, 12)), np.unique(np.round(b.widths, 12)))
        depth = [np.linalg.norm(g.poses[:, :3, 3] - g.contact_points, axis=1) for g in (a, b)]
        np.testing.assert_allclose(np.unique(np.round(depth[1], 9)), np.unique(np.round(depth[0], 9)))
        lo, hi = a.poses[:, :3, 3].min(axis=0), a.poses[:, :3, 3].max(axis=0)
        tcp = b.poses[:, :3, 3]
        assert np.all(tcp >= lo - linear - 1e-9) and np.all(tcp <= hi + linear + 1e-9)
        if kind == "box":
            orient = [{tuple(r) for r in np.round(g.poses[:, :3, :3].reshape(-1, 9), 9)} for g in (a, b)]
            assert orient[0] == orient[1]


@pytest.mark.parametrize("kind", ["sphere", "cylinder", "box"])
@pytest.mark.parametrize("mode", [{}, {"count": 80}])
def test_grasps_move_with_the_primitive(kind: str, mode: dict) -> None:
    rng = np.random.default_rng(7)
    size = {"sphere": [0.04], "cylinder": [0.035, 0.2], "box": [0.06, 0.09, 0.14]}[kind]
    base = random_pose(rng)
    # A table plane below the object, moved rigidly with it.
    plane = np.array([0.1, -0.2, 1.0, 0.0])
    plane[:3] /= np.linalg.norm(plane[:3])
    plane[3] = -plane[:3] @ (base[:3, 3] - [0, 0, 0.05])
    g0 = plan_grasps(make(kind, base, size), HAND, support_plane=plane, **mode)
    assert len(g0) > 0
    for _ in range(3):
        t = random_pose(rng)
        n_new = t[:3, :3] @ plane[:3]
        p_new = t[:3, :3] @ (-plane[3] * plane[:3]) + t[:3, 3]
        g1 = plan_grasps(make(kind, t @ base, size), HAND, support_plane=[*n_new, -n_new @ p_new], **mode)
        assert len(g1) == len(g0)
        np.testing.assert_allclose(g1.poses, t @ g0.poses, atol=1e-9)
        np.testing.assert_allclose(g1.pregrasp_poses, t @ g0.pregrasp_poses, atol=1e-9)
        np.testing.assert_array_equal(g1.regions, g0.regions)
    # With the default (horizontal) table, yaw and translation move the grasps along too.
    t = random_pose(rng, upright=True)
    ga = plan_grasps(make(kind, base, size), HAND, **mode)
    gb = plan_grasps(make(kind, t @ base, size), HAND, **mode)
    np.testing.assert_allclose(gb.poses, t @ ga.poses, atol=1e-9)


def test_support_plane_removes_grasps_from_below() -> None:
    sphere = make("sphere", np.eye(4), [0.04])
    free = plan_grasps(sphere, HAND, support_plane=FAR_BELOW)
    resting = plan_grasps(sphere, HAND)
    assert 0 < len(resting) < len(free)
    # From below only as far as the retreat path clears the table: sin(elevation) at most
    # (centre height - clearance) / (palm-to-centre + retreat) = 0.03 / 0.14.
    assert np.all(resting.approach[:, 2] <= 0.03 / 0.14 + 1e-9)
    assert resting.approach[:, 2].min() < -0.9  # ... and from above
    assert free.approach[:, 2].max() > 0.9  # ... while the free sphere has grasps from below
    # A resting box: no grasp on the bottom face and none with a finger under the box.
    box = plan_grasps(make("box", np.eye(4), [0.06, 0.07, 0.08]), HAND)
    assert "face_-z" not in set(box.regions)
    assert np.all(np.abs(box.poses[box.regions != "face_+z", 2, 0]) < 1e-9)
    # A table above the object blocks everything, with a reason.
    blocked = plan_grasps(sphere, HAND, support_plane=[0, 0, 1, -1.0])
    assert len(blocked) == 0 and "support plane" in blocked.reason
    assert len(plan_grasps(sphere, HAND, count=10, support_plane=[0, 0, 1, -1.0])) == 0


@dataclass
class LocalPlane:
    """Stand-in with the attributes of expert.perception.Plane: normal . x + offset = 0."""

    normal: np.ndarray
    offset: float


def test_support_plane_object_equals_coefficients() -> None:
    cyl = make("cylinder", random_pose(np.random.default_rng(3)), [0.03, 0.15])
    normal = np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0])
    offset = -(normal @ cyl.pose[:3, 3]) + 0.12
    a = plan_grasps(cyl, HAND, support_plane=LocalPlane(normal, offset))
    b = plan_grasps(cyl, HAND, support_plane=[*(2 * normal), 2 * offset])  # scale does not matter
    assert 0 < len(a) == len(b)
    np.testing.assert_allclose(a.poses, b.poses)


def test_small_sphere_is_centred_in_the_hand() -> None:
    pose = np.eye(4)
    pose[:3, 3] = [0.3, -0.2, 0.9]
    g = plan_grasps(make("sphere", pose, [0.025]), HAND)
    np.testing.assert_allclose(g.poses[:, :3, 3], np.broadcast_to(pose[:3, 3], (len(g), 3)), atol=1e-12)
    np.testing.assert_allclose(g.widths, 0.05)


@pytest.mark.parametrize(
    ("kind", "size", "words"),
    [
        ("sphere", [0.07], "maximum opening"),
        ("cylinder", [0.06, 0.1], "maximum opening"),
        ("box", [0.2, 0.15, 0.12], "maximum opening"),
        ("box", [0.02, 0.02, 0.02], "safe edge"),
        ("cylinder", [0.03, 0.02], "safe edge"),
    ],
)
def test_unusable_primitive_gives_empty_set_with_reason(kind: str, size, words: str) -> None:
    for mode in ({}, {"count": 20}, {"spacing": (0.01, 0.3)}):
        g = plan_grasps(make(kind, np.eye(4), size), HAND, **mode)
        assert len(g) == 0 and words in g.reason
        assert g.poses.shape == (0, 4, 4) and g.widths.shape == (0,)


def test_large_box_with_one_thin_direction_is_graspable() -> None:
    # A tray: too large for the hand in x and y, but the fingers close across its 5 cm height
    # when it is held up (on the table a finger would have to go under it).
    tray = make("box", np.eye(4), [0.3, 0.25, 0.05])
    g = plan_grasps(tray, HAND, support_plane=FAR_BELOW)
    assert len(g) > 0
    np.testing.assert_allclose(g.widths, 0.05)
    assert set(g.regions) <= {"face_+x", "face_-x", "face_+y", "face_-y"}
    on_table = plan_grasps(tray, HAND)
    assert len(on_table) == 0 and "support plane" in on_table.reason


@pytest.mark.parametrize(
    ("kind", "size"),
    [
        ("sphere", [-0.03]),
        ("sphere", [np.nan]),
        ("sphere", [0.0]),
        ("box", [0.05, -0.01, 0.05]),
        ("box", [0.05, np.inf, 0.05]),
        ("box", [0.05, 0.05]),
        ("cylinder", [0.03, np.nan]),
        ("cylinder", [0.03]),
        ("cone", [0.03, 0.1]),
    ],
)
def test_invalid_input_raises(kind: str, size) -> None:
    with pytest.raises(ValueError):
        plan_grasps(make(kind, np.eye(4), size), HAND)


def test_invalid_arguments_raise() -> None:
    sphere = make("sphere", np.eye(4), [0.03])
    bad_pose = np.eye(4)
    bad_pose[0, 0] = 2.0
    for kwargs in (
        {"count": -1},
        {"count": 2.5},
        {"spacing": (0.0, 0.3)},
        {"spacing": (0.01, np.nan)},
        {"count": 3, "spacing": (0.01, 0.3)},
        {"support_plane": [0, 0, 0, 1]},
    ):
        with pytest.raises(ValueError):
            plan_grasps(sphere, HAND, **kwargs)
    with pytest.raises(ValueError):
        plan_grasps(make("sphere", bad_pose, [0.03]), HAND)
    with pytest.raises(ValueError):
        HandSpec(max_opening=-0.1, finger_width=0.018, palm_width=0.085, tcp_depth=0.04, hand_length=0.19)


def test_subset_keeps_fields_together() -> None:
    g = plan_grasps(make("cylinder", np.eye(4), [0.03, 0.15]), HAND)
    idx = np.arange(0, len(g), 3)
    s = g.subset(idx)
    assert len(s) == len(idx)
    np.testing.assert_array_equal(s.poses, g.poses[idx])
    np.testing.assert_array_equal(s.regions, g.regions[idx])
    assert g.subset(np.zeros(len(g), dtype=bool)).reason


# ------------------------------- the hand of the model --------------------------------------


def test_ilimb_reads_the_model() -> None:
    hand = HandSpec.ilimb()
    model = mujoco.MjModel.from_xml_path(str(MODEL))
    assert hand.max_opening == pytest.approx(float(model.numeric("hand_max_opening").data[0]))
    assert hand.tcp_depth == pytest.approx(float(model.numeric("hand_tcp_depth").data[0]))
    assert hand.finger_width == pytest.approx(float(model.numeric("hand_finger_width").data[0]))
    assert HandSpec.ilimb(pregrasp_distance=0.2).pregrasp_distance == 0.2
    with pytest.raises(ValueError):
        HandSpec.ilimb(max_opening=0.5)


def test_model_hand_follows_the_frame_convention() -> None:
    """The TCP site of the model is the frame the planner assumes (palm, thumb, fingers)."""
    hand = HandSpec.ilimb()
    model = mujoco.MjModel.from_xml_path(str(MODEL))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    site = model.site("r_hand_tcp").id
    rot, pos = data.site_xmat[site].reshape(3, 3), data.site_xpos[site]

    def in_tcp(p: np.ndarray) -> np.ndarray:
        return (p - pos) @ rot

    palm = model.geom("r_palm_col").id
    palm_centre = in_tcp(data.geom_xpos[palm])
    palm_axes = data.geom_xmat[palm].reshape(3, 3).T @ rot  # palm box axes in the TCP frame
    # Half-thickness of the palm box along z_tcp: its surface facing the object.
    half = np.abs(palm_axes[:, 2]) @ model.geom_size[palm]
    assert palm_centre[2] + half == pytest.approx(-hand.tcp_depth, abs=2e-3)
    thumb = in_tcp(data.xpos[model.body("r_thumb_base").id])
    index = in_tcp(data.xpos[model.body("r_index_prox").id])
    assert thumb[0] < 0 < index[0]  # thumb proximal, fingers distal along x_tcp


def test_ilimb_errors_are_clear(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="HandSpec"):
        HandSpec.ilimb(tmp_path / "missing.xml")
    xml = tmp_path / "hand.xml"
    xml.write_text(
        '<mujoco><custom><numeric name="hand_max_opening" data="0.1"/></custom><worldbody/></mujoco>'
    )
    with pytest.raises(ValueError, match="hand_finger_width"):
        HandSpec.ilimb(xml)
    numerics = "".join(
        f'<numeric name="hand_{n}" data="{v}"/>'
        for n, v in [
            ("max_opening", 0.1),
            ("finger_width", 0.02),
            ("palm_width", 0.08),
            ("tcp_depth", 0.03),
            ("length", 0.18),
        ]
    )
    xml.write_text(f"<mujoco><custom>{numerics}</custom><worldbody/></mujoco>")
    hand = HandSpec.ilimb(xml)
    assert (hand.max_opening, hand.tcp_depth, hand.hand_length) == (0.1, 0.03, 0.18)
