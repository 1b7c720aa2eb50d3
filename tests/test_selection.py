"""Grasp selection (Sec. III-C) and base placement (Sec. IV, Algorithm 1), on real and hand-made maps."""

from __future__ import annotations

import numpy as np
import pytest

from expert.base_placement import GRASP_LEVER, base_dexterity, cube_from_walk_errors, hip_frames, rank_bases
from expert.grasps import HandSpec, plan_grasps
from expert.perception.primitives import Plane, Primitive
from expert.selection import HandSpheres, SelectionWeights, best_first, closeness, hand_collisions, select_grasps
from reachability import CapabilityMap, OrientationSet
from toro_envs.spatial import se2_to_matrix


@pytest.fixture(scope="module")
def spheres() -> HandSpheres:
    return HandSpheres.from_model()


def _table_plane(height: float = 0.9, half: float = 0.5) -> Plane:
    contour = np.array([[-half, -half, height], [half, -half, height], [half, half, height], [-half, half, height]])
    pose = np.eye(4)
    pose[2, 3] = height
    return Plane(normal=np.array([0.0, 0, 1]), offset=-height, pose=pose, contour=contour, inlier_count=1000,
                 rms=0.001)


def _pose(pos, rot=None) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = np.eye(3) if rot is None else rot
    t[:3, 3] = pos
    return t


def test_hand_spheres_cover_the_open_hand(spheres: HandSpheres) -> None:
    # Palm behind the TCP along -z, fingers ahead along +x, thumb behind along -x.
    assert spheres.centers[:, 2].min() < -0.04 and spheres.centers[:, 0].max() > 0.1
    assert spheres.centers[:, 0].min() < -0.05
    assert np.all(spheres.radii > 0.005)


def test_table_collisions_by_height_and_contour(spheres: HandSpheres) -> None:
    plane = _table_plane()
    down = np.diag([1.0, -1.0, -1.0])  # palm facing down (z_tcp = -z)
    above = _pose([0.0, 0.0, 1.05], down)
    into = _pose([0.0, 0.0, 0.905], down)  # TCP at the table top: the open thumb is in it
    beside = _pose([0.0, 0.8, 0.905], down)  # same height, but off the table's contour
    hit = hand_collisions(spheres, np.stack([above, into, beside]), plane=plane)["table"]
    np.testing.assert_array_equal(hit, [False, True, False])


def test_neighbour_and_obstacle_collisions(spheres: HandSpheres) -> None:
    down = np.diag([1.0, -1.0, -1.0])
    poses = np.stack([_pose([0.0, 0.0, 1.1], down), _pose([0.5, 0.0, 1.1], down)])
    neighbour = Primitive(kind="sphere", pose=_pose([0.55, 0.0, 1.1]), size=np.array([0.04]))
    out = hand_collisions(spheres, poses, neighbours=[neighbour], obstacles=np.array([[0.0, 0.0, 1.16]]))
    np.testing.assert_array_equal(out["neighbours"], [False, True])
    np.testing.assert_array_equal(out["obstacles"], [True, False])  # a point just behind the palm


def test_closeness_and_quality_weights() -> None:
    cur = _pose([0.0, 0.0, 1.0])
    near, far = _pose([0.05, 0.0, 1.0]), _pose([0.8, 0.0, 1.0])
    c = closeness(cur, np.stack([cur, near, far]))
    assert c[0] == pytest.approx(1.0) and c[0] > c[1] > c[2] >= 0
    flipped = _pose([0.0, 0.0, 1.0], np.diag([1.0, -1.0, -1.0]))  # half a turn
    assert closeness(cur, flipped[None])[0] == pytest.approx(0.5)
    with pytest.raises(ValueError):
        SelectionWeights(capability=-1)


def _uniform_map(reach_box: tuple[np.ndarray, np.ndarray], orientation_fraction: float = 1.0) -> CapabilityMap:
    """A hand-made map: 5 cm voxels; inside the box every orientation (or a fraction) reachable."""
    oset = OrientationSet.default()
    origin = np.array([-1.0, -1.0, -1.0])
    shape = (40, 40, 40)
    centers = origin + (np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1) + 0.5) * 0.05
    inside = np.all((centers >= reach_box[0]) & (centers <= reach_box[1]), axis=-1)
    bits = np.zeros((*shape, oset.size), dtype=bool)
    bits[inside, : int(round(orientation_fraction * oset.size))] = True
    from reachability.kinematics import Chain

    chain = Chain(joints=("j",), base="pelvis", tip="tcp")
    return CapabilityMap.from_bits(origin, 0.05, bits, oset, chain, model_sha256="handmade")


def test_rank_bases_prefers_the_frame_that_sees_the_grasps_in_its_workspace() -> None:
    cmap = _uniform_map((np.array([0.2, -0.4, -0.3]), np.array([0.6, 0.0, 0.1])))
    grasps = np.stack([_pose([1.4, 0.2, 0.9]), _pose([1.45, 0.25, 0.95]), _pose([1.4, 0.3, 0.9])])
    bases = np.array([[0.0, 0.0, 0.0],     # grasps 1.4 m ahead: outside the workspace
                      [1.0, 0.4, 0.0],     # grasps 0.4 m ahead and to the right: inside
                      [1.4, 1.0, -np.pi / 2],  # facing -y, grasps 0.7 m ahead: outside
                      [1.0, 0.6, 0.0]])    # inside but nearer the workspace's edge
    hips = hip_frames(bases, 1.09)
    d = rank_bases(cmap, grasps, hips, cube=0.2)
    assert d[0] == 0 and d[2] == 0
    assert int(np.argmax(d)) == 1 and d[1] > d[3] > 0
    # Eq. (1)-(2) spelled out for one frame: r_i * c_i summed.
    dij = base_dexterity(cmap, grasps, hips, cube=0.2)
    q = cmap.cube_query(np.einsum("ij,njk->nik", np.linalg.inv(hips[1]), grasps), cube=0.2)
    np.testing.assert_allclose(dij[1], q.reachable * q.capability)
    assert d[1] == pytest.approx(dij[1].sum())
    # A cube of one voxel only looks at the grasp's own voxel.
    one = rank_bases(cmap, grasps, hips, cube=0.05)
    assert int(np.argmax(one)) in (1, 3) and np.all(one <= d)


def test_cube_from_walk_errors_covers_the_p95_error_and_one_voxel() -> None:
    # 20 walks: 1, 2, ... 20 mm; p95 of 1..20 mm (linear interpolation) is 19.05 mm; no yaw error
    errors = np.stack([np.arange(1, 21) * 1e-3, np.zeros(20)], axis=1)
    assert cube_from_walk_errors(errors, resolution=0.0) == pytest.approx(0.04)  # 2 x 19.05 mm, up to 1 cm
    # a yaw error sweeps the grasp by the lever: 0.01 rad x 0.6 m = 6 mm more on each side
    errors[:, 1] = 0.01
    assert cube_from_walk_errors(errors, resolution=0.0) == pytest.approx(
        np.ceil(2 * (0.01905 + GRASP_LEVER * 0.01) / 0.01) * 0.01)
    # never below one voxel of the map: a smaller cube may hold no voxel centre
    assert cube_from_walk_errors(np.array([[0.001, 0.0]]), resolution=0.05) == pytest.approx(0.05)
    for bad in (np.zeros((0, 2)), np.zeros((3, 3)), np.array([[np.nan, 0.0]]), np.array([[-0.01, 0.0]])):
        with pytest.raises(ValueError, match="walk errors"):
            cube_from_walk_errors(bad, resolution=0.05)


def test_best_first_ranks_valid_grasps_and_breaks_ties_by_index() -> None:
    """Only valid grasps, highest quality first, equal qualities in index order; none valid: empty."""
    valid = np.array([True, False, True, True, True, True])
    quality = np.array([0.5, 0.9, 0.7, 0.5, 0.1, 0.7])
    assert best_first(valid, quality).tolist() == [2, 5, 0, 3, 4]
    assert best_first(np.zeros(3, bool), np.ones(3)).tolist() == []


def test_select_grasps_filters_and_orders(spheres: HandSpheres) -> None:
    cmap = CapabilityMap.load()
    hand = HandSpec.ilimb()
    base = se2_to_matrix(0.0, 0.0, 0.0, z=1.09)
    obj = Primitive(kind="sphere", pose=_pose([0.40, -0.20, 0.94]), size=np.array([0.04]))
    plane = _table_plane(0.90)
    grasps = plan_grasps(obj, hand, support_plane=plane)
    tcp = _pose([0.25, -0.3, 0.85], np.diag([1.0, -1.0, -1.0]))
    sel = select_grasps(grasps, cmap, base, tcp, spheres, plane=plane)
    assert len(sel.order) > 0, sel.reason
    valid = sel.collision_free & sel.reachable
    assert set(sel.order) == set(np.flatnonzero(valid))
    q = sel.quality[sel.order]
    assert np.all(np.diff(q) <= 1e-12)
    np.testing.assert_allclose(q, 0.7 * sel.capability[sel.order] + 0.3 * sel.closeness[sel.order])
    # Grasps from the side near the table collide; none of the chosen hands goes below the top.
    assert sel.collisions["table"] > 0
    chosen = spheres.in_world(grasps.poses[sel.order])
    assert np.all(chosen[..., 2] - spheres.radii > 0.90 - 1e-9)
    # Far from the robot nothing is reachable, and the result says why.
    far = Primitive(kind="sphere", pose=_pose([2.5, 0.0, 0.94]), size=np.array([0.04]))
    sel_far = select_grasps(plan_grasps(far, hand, support_plane=plane), cmap, base, tcp, spheres, plane=plane)
    assert len(sel_far.order) == 0 and "reachable" in sel_far.reason


def test_closing_sweep_reaches_past_the_tcp_and_stops_at_the_object() -> None:
    """The closing thumb's arc reaches about 3-4 cm past the TCP along the approach (the open
    hand only about 1 cm); a digit that touches the object stops there."""
    open_hand = HandSpheres.from_model()
    sweep = HandSpheres.closing_sweep()
    assert (open_hand.centers[:, 2] + open_hand.radii).max() < 0.02
    assert (sweep.centers[:, 2] + sweep.radii).max() > 0.035
    assert set(np.unique(sweep.finger)) == {0, 1, 2, 3, 4, 5} and sweep.level.max() == 1.0
    down = _pose([0.0, 0.0, 1.0], np.diag([1.0, -1.0, -1.0]))
    far = Primitive(kind="sphere", pose=_pose([0.0, 0.0, 5.0]), size=np.array([0.03]))
    assert sweep.reached(down[None], far).all()  # nothing in the way: the whole sweep
    ball = Primitive(kind="sphere", pose=_pose([0.0, 0.0, 1.0]), size=np.array([0.035]))
    reached = sweep.reached(down[None], ball)[0]
    assert not reached.all() and reached[sweep.finger == 0].all()
    for f in range(1, 6):  # per digit, the levels reached are the first ones
        lv = sweep.level[(sweep.finger == f) & reached]
        assert lv.max() < 1.0 and np.all(sweep.level[(sweep.finger == f) & ~reached] > lv.max())
