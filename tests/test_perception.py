"""parse_scene on single-view clouds ray cast with the Xtion noise model (expert.perception)."""

from __future__ import annotations

import numpy as np
import pytest

from expert.perception import ParsedScene, Primitive, parse_scene
from expert.perception import synthetic as syn
from expert.perception.scene import interpenetration

TZ = 0.75
SIZE_TOL = 0.005  # the bound: size within 5 mm at 1 m range


def _render(objects: list[syn.SyntheticObject], seed: int, target=None, **cam) -> syn.SyntheticScene:
    """Camera 1 m from ``target`` (default: the first object's centre), 50 deg below horizontal."""
    target = objects[0].pose[:3, 3] if target is None else np.asarray(target, float)
    camera = syn.head_camera(target, distance=1.0, **{"pitch_deg": 50.0, **cam})
    return syn.make_scene(objects, rng=seed, camera=camera, table_z=TZ)


def _nearest(res: ParsedScene, obj: syn.SyntheticObject) -> Primitive:
    assert res.objects, res.reason
    return min(res.objects, key=lambda o: np.linalg.norm(o.center - obj.pose[:3, 3]))


def _size_error(found: Primitive, obj: syn.SyntheticObject) -> float:
    a, b = found.size.copy(), obj.size.copy()
    if found.kind == "box":  # the footprint's x/y order is a convention of each side
        a[:2], b[:2] = np.sort(a[:2]), np.sort(b[:2])
    return float(np.max(np.abs(a - b)))


SINGLE = {
    "sphere": lambda: syn.on_table("sphere", [0.04], [0.0, 0.0], TZ),
    "box": lambda: syn.on_table("box", [0.09, 0.06, 0.11], [0.0, 0.0], TZ, yaw=0.4),
    "cylinder_upright": lambda: syn.on_table("cylinder", [0.033, 0.12], [0.0, 0.0], TZ),
    "cylinder_lying": lambda: syn.on_table("cylinder", [0.03, 0.16], [0.0, 0.0], TZ, yaw=0.7, lying=True),
}


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("name", list(SINGLE))
def test_each_kind_classified_and_sized_at_1m(name: str, seed: int) -> None:
    obj = SINGLE[name]()
    sc = _render([obj], seed, yaw_deg=15.0 * seed)
    res = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert res.reason is None
    assert len(res.objects) == 1, [(o.kind, o.size) for o in res.objects]
    found = res.objects[0]
    assert found.kind == obj.kind
    assert _size_error(found, obj) < SIZE_TOL, (found.size, obj.size)
    assert np.linalg.norm(found.center - obj.pose[:3, 3]) < 0.01
    # the plane is the table top, its normal up
    assert res.plane is not None and res.plane.normal[2] > 0.999
    assert abs(res.plane.height(np.array([[0.0, 0.0, TZ]]))[0]) < 0.003
    # the shape explains its own points: few of them are left as obstacles
    own = sc.points[sc.labels == 0]
    assert len(found.points) > 0.85 * len(own)
    assert found.inlier_ratio > 0.8 and found.residual < 0.004
    if found.kind == "cylinder":
        axis_true, axis = obj.pose[:3, 2], found.pose[:3, 2]
        assert abs(axis_true @ axis) > 0.99
    if found.kind == "box":
        # plane-aligned: box z along the table normal, yaw equal modulo the box's symmetry
        assert found.pose[2, 2] > 0.999
        dyaw = np.arctan2(found.pose[1, 0], found.pose[0, 0]) - 0.4
        assert min(abs(np.mod(dyaw + np.pi / 4, np.pi / 2) - np.pi / 4), 1.0) < 0.05


@pytest.mark.parametrize("name", ["sphere", "box", "cylinder_lying"])
def test_without_viewpoint(name: str) -> None:
    obj = SINGLE[name]()
    sc = _render([obj], 5, yaw_deg=-20.0)
    res = parse_scene(sc.points)
    assert [o.kind for o in res.objects] == [obj.kind]
    assert _size_error(res.objects[0], obj) < SIZE_TOL


def test_organized_cloud_with_holes_and_nans() -> None:
    obj = SINGLE["sphere"]()
    sc = _render([obj], 3)
    res = parse_scene(sc.organized, viewpoint=sc.camera.position)
    assert res.dropped == int(np.sum(~np.isfinite(sc.organized[..., 0])))
    assert res.dropped > 0
    assert [o.kind for o in res.objects] == ["sphere"]
    assert _size_error(res.objects[0], obj) < SIZE_TOL


def test_two_objects_side_by_side() -> None:
    objs = [
        syn.on_table("sphere", [0.035], [0.0, -0.07], TZ),
        syn.on_table("box", [0.08, 0.06, 0.10], [0.0, 0.05], TZ, yaw=0.2),
    ]
    sc = _render(objs, 11, target=[0.0, 0.0, TZ])
    res = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert sorted(o.kind for o in res.objects) == ["box", "sphere"]
    for obj in objs:
        found = _nearest(res, obj)
        assert found.kind == obj.kind
        assert _size_error(found, obj) < SIZE_TOL


def test_three_touching_objects_are_separated() -> None:
    # gaps of 1 cm are below the 3 cm pre-clustering distance: one cluster, separated by fitting
    # one shape after the other
    objs = [
        syn.on_table("cylinder", [0.03, 0.10], [0.0, -0.095], TZ),
        syn.on_table("sphere", [0.035], [0.0, -0.02], TZ),
        syn.on_table("box", [0.07, 0.06, 0.08], [0.0, 0.06], TZ),
    ]
    sc = _render(objs, 12, target=[0.0, 0.0, TZ])
    res = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert len(res.clusters) < 3  # the pre-clustering alone did not separate them
    assert sorted(o.kind for o in res.objects) == ["box", "cylinder", "sphere"]
    for obj in objs:
        found = _nearest(res, obj)
        assert found.kind == obj.kind
        assert np.linalg.norm(found.center - obj.pose[:3, 3]) < 0.01
        assert _size_error(found, obj) < SIZE_TOL


def test_one_on_top_of_another() -> None:
    base = syn.on_table("box", [0.16, 0.14, 0.06], [0.0, 0.0], TZ, yaw=0.3)
    top = syn.on_table("cylinder", [0.03, 0.08], [0.01, 0.0], TZ, base=TZ + 0.06)
    sc = _render([base, top], 13, target=[0.0, 0.0, TZ + 0.05])
    res = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert len(res.clusters) == 1
    assert sorted(o.kind for o in res.objects) == ["box", "cylinder"]
    box, cyl = _nearest(res, base), _nearest(res, top)
    assert box.kind == "box" and cyl.kind == "cylinder"
    assert _size_error(box, base) < SIZE_TOL
    assert _size_error(cyl, top) < SIZE_TOL
    # physically plausible: the cylinder stands on the box, not on the table
    bottom, _ = cyl.height_range(res.plane.pose)
    assert abs(bottom - 0.06) < 0.004


def test_too_large_object_is_rejected_by_the_constraints() -> None:
    big = syn.on_table("box", [0.38, 0.12, 0.10], [0.0, 0.0], TZ, yaw=0.5)  # BSdiameter 0.41 m
    sc = _render([big], 14, target=[0.0, 0.0, TZ])
    res = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert res.objects == []
    assert "no acceptable shape" in res.reason
    assert any("bs_diameter" in why or "extent" in why for _, why in res.rejected)
    assert len(res.obstacles) >= int(np.sum(sc.labels == 0)) * 0.9  # its points stay as obstacles
    # the same cloud with constraints that admit it: the constraint was what refused the box
    loose = {"object": {"constraints": {"bs_diameter": ["2cm", "80cm"], "extents": {"x": ["2cm", "50cm"]}}}}
    res = parse_scene(sc.points, loose, viewpoint=sc.camera.position)
    assert [o.kind for o in res.objects] == ["box"]
    assert _size_error(res.objects[0], big) < 0.01


def test_candidate_shapes_restrict_the_result() -> None:
    obj = SINGLE["sphere"]()
    sc = _render([obj], 15)
    res = parse_scene(sc.points, {"object": {"shapes": ["box", "cylinder"]}}, viewpoint=sc.camera.position)
    assert all(o.kind != "sphere" for o in res.objects)


def test_floating_shape_is_implausible() -> None:
    obj = syn.on_table("sphere", [0.04], [0.0, 0.0], TZ, base=TZ + 0.10)  # 10 cm in the air
    sc = _render([obj], 16)
    res = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert res.objects == []
    assert any("floats" in why for _, why in res.rejected)


def test_deterministic() -> None:
    obj = SINGLE["box"]()
    sc = _render([obj], 17)
    a = parse_scene(sc.points, viewpoint=sc.camera.position)
    b = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert [o.kind for o in a.objects] == [o.kind for o in b.objects]
    np.testing.assert_allclose(a.objects[0].size, b.objects[0].size, atol=1e-9)
    np.testing.assert_allclose(a.objects[0].pose, b.objects[0].pose, atol=1e-9)


# ------------------------------------------------------------------------------ degenerate input
def test_empty_cloud() -> None:
    res = parse_scene(np.zeros((0, 3)))
    assert res.objects == [] and res.plane is None and "empty" in res.reason


def test_all_nan_cloud() -> None:
    res = parse_scene(np.full((500, 3), np.nan))
    assert res.objects == [] and res.dropped == 500 and "not finite" in res.reason


def test_no_plane() -> None:
    rng = np.random.default_rng(0)
    blob = rng.uniform(-0.15, 0.15, size=(3000, 3)) + [0.0, 0.0, 1.0]
    res = parse_scene(blob)
    assert res.plane is None and res.objects == [] and res.reason.startswith("no plane")


@pytest.mark.parametrize(
    "cloud",
    [
        np.tile([[0.1, 0.2, 0.3]], (2000, 1)),  # one point repeated
        np.column_stack([np.linspace(0, 1, 2000), np.zeros(2000), np.zeros(2000)]),  # a line
        np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),  # two points
    ],
)
def test_degenerate_clouds_give_a_reason(cloud: np.ndarray) -> None:
    res = parse_scene(cloud)
    assert res.objects == [] and isinstance(res.reason, str) and res.reason


def test_nothing_on_the_plane() -> None:
    sc = syn.make_scene([], rng=0, camera=syn.head_camera(np.array([0.0, 0.0, TZ])), table_z=TZ)
    res = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert res.plane is not None and res.objects == []
    assert res.reason.startswith("nothing on the plane")


def test_bad_point_array_shape_raises() -> None:
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        parse_scene(np.zeros((10, 2)))


def test_malformed_description_raises_naming_the_key() -> None:
    with pytest.raises(ValueError, match="object.shapes"):
        parse_scene(np.zeros((10, 3)), {"object": {"shapes": ["cone"]}})


# ------------------------------------------------------------------------------------ primitives
def test_primitive_signed_distance_and_extents() -> None:
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 3.0]
    s = Primitive("sphere", pose, [0.05])
    b = Primitive("box", pose, [0.2, 0.1, 0.04])
    c = Primitive("cylinder", pose, [0.03, 0.1])
    p = np.array([[1.1, 2.0, 3.0], [1.0, 2.0, 3.0]])
    np.testing.assert_allclose(s.signed_distance(p), [0.05, -0.05])
    np.testing.assert_allclose(b.signed_distance(p), [0.0, -0.02], atol=1e-12)
    np.testing.assert_allclose(c.signed_distance(p), [0.07, -0.03])
    np.testing.assert_allclose(c.extents, [0.06, 0.06, 0.1])
    assert b.bounding_sphere_diameter == pytest.approx(np.sqrt(0.2**2 + 0.1**2 + 0.04**2))
    with pytest.raises(ValueError, match="allowed"):
        Primitive("cone", pose, [0.1])


def test_interpenetration() -> None:
    a = Primitive("box", np.eye(4), [0.1, 0.1, 0.1])
    moved = np.eye(4)
    moved[0, 3] = 0.05
    b = Primitive("box", moved, [0.1, 0.1, 0.1])
    far = np.eye(4)
    far[0, 3] = 0.2
    assert interpenetration(a, b, 0.003) == pytest.approx(0.5, abs=0.1)
    assert interpenetration(a, Primitive("sphere", far, [0.05]), 0.003) == 0.0


def test_a_failing_fitter_drops_only_its_candidate(monkeypatch) -> None:
    from expert.perception import scene

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("singular matrix")

    monkeypatch.setitem(scene._FITTERS, "box", broken)
    obj = SINGLE["sphere"]()
    sc = _render([obj], 18)
    res = parse_scene(sc.points, viewpoint=sc.camera.position)
    assert [o.kind for o in res.objects] == ["sphere"]
    assert any("box fit failed: LinAlgError" in why for _, why in res.rejected)


def test_sparse_cloud_with_the_sparse_description() -> None:
    from expert.perception.description import SPARSE_DESCRIPTION, packaged

    obj = SINGLE["box"]()
    sc = _render([obj], 19)
    keep = np.random.default_rng(0).random(len(sc.points)) < 0.1  # about 4000 points
    res = parse_scene(sc.points[keep], packaged(SPARSE_DESCRIPTION), viewpoint=sc.camera.position)
    assert [o.kind for o in res.objects] == ["box"]
    assert _size_error(res.objects[0], obj) < 0.008
