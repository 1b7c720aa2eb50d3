"""The synthetic single-view cloud generator and its Xtion noise model."""

from __future__ import annotations

import numpy as np
import pytest

from expert.perception import synthetic as syn

TZ = 0.75


def test_noise_formulas_match_the_data_sheet() -> None:
    n = syn.XtionNoise()
    assert n.axial_sigma(1.0) == pytest.approx(0.0012 + 0.0019 * 0.6**2)
    assert n.axial_sigma(2.0, np.radians(60.0)) > n.axial_sigma(2.0, 0.0)
    assert n.lateral_sigma(1.0) == pytest.approx(0.8 / 577.0)
    z = np.array([0.9, 1.0, 1.5])
    q = n.quantize(z)
    # one disparity unit is 3 mm deep at 1 m and grows with z^2
    assert np.all(np.abs(q - z) <= 0.5 * 0.003 * z**2 + 1e-9)
    assert n.quantize(1.0015) != n.quantize(0.9985)


def test_camera_intrinsics_from_field_of_view() -> None:
    cam = syn.head_camera(np.array([0.0, 0.0, TZ]))
    k = cam.intrinsics
    assert k[0, 0] == pytest.approx(160.0 / np.tan(np.radians(29.0)))
    assert k[1, 1] == pytest.approx(120.0 / np.tan(np.radians(22.5)))
    assert np.linalg.norm(cam.position - [0.0, 0.0, TZ]) == pytest.approx(1.0)
    # optical axis (pose z) looks down at the target
    assert cam.pose[2, 2] == pytest.approx(-np.sin(np.radians(50.0)))


def test_noise_free_points_lie_on_the_surfaces() -> None:
    objs = [
        syn.on_table("sphere", [0.04], [0.0, -0.1], TZ),
        syn.on_table("box", [0.08, 0.06, 0.1], [0.0, 0.1], TZ),
    ]
    sc = syn.make_scene(objs, rng=None, table_z=TZ)
    for i, o in enumerate(objs):
        p = sc.points[sc.labels == i]
        assert len(p) > 200
        assert np.max(np.abs(o.truth().signed_distance(p))) < 2e-4  # the mesh facets only
    table = sc.points[sc.labels == -1]
    assert np.max(np.abs(table[:, 2] - TZ)) < 1e-5


def test_single_view_only_the_near_side() -> None:
    obj = syn.on_table("sphere", [0.05], [0.0, 0.0], TZ)
    c = obj.pose[:3, 3]
    exact = syn.make_scene([obj], rng=None, table_z=TZ)
    cam = exact.camera.position
    dist = np.linalg.norm(cam - c)

    def facing(points):
        return (points - c) @ (cam - c) / dist

    # a cap seen from one side: from a camera at distance D a sphere shows the cap beyond r^2 / D
    assert np.all(facing(exact.points[exact.labels == 0]) > 0.05**2 / dist - 1e-4)
    noisy = syn.make_scene([obj], rng=1, table_z=TZ)
    assert np.mean(facing(noisy.points[noisy.labels == 0]) > 0.0) > 0.98


def test_noise_level_on_a_plane_at_1m() -> None:
    # a camera looking straight down at the table from 1 m: the depth noise is the axial sigma
    # plus the quantisation (uniform over a 3 mm step: 3 mm / sqrt(12))
    cam = syn.Camera(pose=syn.look_at([0.0, 0.0, TZ + 1.0], [0.0, 0.0, TZ], up=[1.0, 0.0, 0.0]))
    sc = syn.make_scene([], rng=2, camera=cam, table_z=TZ, table_size=(3.0, 3.0))
    dz = sc.points[:, 2] - TZ
    n = syn.XtionNoise()
    expected = np.hypot(n.axial_sigma(1.0), 0.003 / np.sqrt(12.0))
    assert np.std(dz) == pytest.approx(expected, rel=0.15)
    assert abs(np.mean(dz)) < 3e-4


def test_seeded_and_different_seeds_differ() -> None:
    objs = [syn.on_table("cylinder", [0.03, 0.1], [0.0, 0.0], TZ)]
    a = syn.make_scene(objs, rng=5, table_z=TZ)
    b = syn.make_scene(objs, rng=5, table_z=TZ)
    c = syn.make_scene(objs, rng=6, table_z=TZ)
    np.testing.assert_array_equal(a.points, b.points)
    assert a.points.shape != c.points.shape or not np.array_equal(a.points, c.points)
    assert a.organized.shape == (240, 320, 3)


@pytest.mark.parametrize(
    "shape, deform, lo",
    [
        ("ellipsoid", [1.08, 0.96, 0.96], 0.002),
        ("bent_cylinder", [0.004], 0.002),
        ("rounded_box", [0.006], 0.0015),
    ],
)
def test_imperfect_shapes_deviate_from_their_primitive(shape: str, deform: list, lo: float) -> None:
    size = {"ellipsoid": [0.04], "bent_cylinder": [0.03, 0.15], "rounded_box": [0.08, 0.06, 0.08]}[shape]
    obj = syn.on_table(shape, size, [0.0, 0.0], TZ, deform=deform)
    assert obj.kind in ("sphere", "cylinder", "box")
    sc = syn.make_scene([obj], rng=None, table_z=TZ)
    d = np.abs(obj.truth().signed_distance(sc.points[sc.labels == 0]))
    assert lo < d.max() < 0.01


def test_random_objects_rest_on_the_table() -> None:
    rng = np.random.default_rng(0)
    for shape in syn.SHAPES:
        for _ in range(5):
            o = syn.random_object(rng, shape, np.zeros(2), TZ)
            bottom, _ = o.truth().height_range(np.eye(4))
            if shape != "ellipsoid":  # the ellipsoid rests on its own lowest point
                assert bottom == pytest.approx(TZ, abs=1e-9)
