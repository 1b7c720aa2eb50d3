"""AprilTags on the tables: the images, the stored semantics in the tag frame, detection in rendered views."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from expert.perception.tags import TagDetector, locate_table, square_corners
from toro_envs.scene import TABLES, ObjectSpec, SceneConfig, build_scene, load_table
from toro_envs.sensors import HeadCamera, camera_intrinsics, camera_pose, look_at, place_camera
from toro_envs.spatial import se2_to_matrix
from toro_envs.tags import tag_image

WIDTH, HEIGHT = 640, 480  # the Xtion's RGB


def _rotation_deg(a: np.ndarray, b: np.ndarray) -> float:
    rel = a[:3, :3].T @ b[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1.0, 1.0))))


def test_tag_image_has_black_square_and_white_margin():
    img = tag_image(7, px_per_cell=4)
    assert img.shape == (40, 40) and img.dtype == np.uint8
    assert np.all(img[:4] == 255) and np.all(img[:, -4:] == 255)  # one white cell around
    assert np.all(img[4:8, 4:36] == 0) and np.all(img[4:36, 4:8] == 0)  # one black cell inside it
    assert not np.array_equal(tag_image(7, 4), tag_image(8, 4))
    with pytest.raises(ValueError, match="tag id"):
        tag_image(587)


@pytest.mark.parametrize("name", TABLES)
def test_semantics_in_the_tag_frame_give_todays_world_values(name):
    """The YAML stores the bases in the tag frame; the table frame and world values are unchanged."""
    old_first = {"rect_table": [(-0.6, 0.0, 0.0), (0.6, -0.45, 3.1416), (-0.15, 0.85, -1.5708)],
                 "round_table": [(-0.65, 0.0, 0.0), (0.46, -0.46, 2.3562), (-0.601, 0.249, -0.3927)]}[name]
    info = load_table(name)
    rows = {tuple(r) for r in info.base_candidates}
    assert all(r in rows for r in old_first)
    np.testing.assert_array_equal(info.marker_in_table, se2_to_matrix(0.0, 0.0, 0.0, z=0.001))
    scene = build_scene(SceneConfig(table=name, table_pose=(0.4, -0.3, 0.5), table_height=0.9))
    world = scene.base_candidates_world()
    i = [tuple(r) for r in info.base_candidates].index(old_first[1])
    expect = scene.table_frame @ se2_to_matrix(*old_first[1])
    np.testing.assert_allclose(world[i, :2], expect[:2, 3], atol=1e-12)
    np.testing.assert_allclose(scene.marker_world[:3, 3], [0.4, -0.3, 0.901], atol=1e-12)
    tag = scene.model.geom("table_tag")
    assert tag.contype == 0 and tag.conaffinity == 0


def test_semantics_round_trip_through_a_turned_tag():
    """tag frame <-> table frame <-> world, with a tag that is off-centre and turned."""
    info = dataclasses.replace(load_table("rect_table"), marker_in_table=se2_to_matrix(0.12, -0.05, 0.7, z=0.001))
    frame = se2_to_matrix(1.3, 0.4, -2.0, z=0.88)
    tag_world = frame @ info.marker_in_table
    np.testing.assert_allclose(info.table_from_tag(tag_world), frame, atol=1e-12)
    in_tag = info.base_candidates_in_tag
    assert not np.allclose(in_tag, info.base_candidates)
    for row_tag, row_table in zip(in_tag, info.base_candidates, strict=True):
        via_tag = tag_world @ se2_to_matrix(*row_tag)
        via_table = frame @ se2_to_matrix(*row_table)
        # the same planar pose (the tag frame lies 1 mm above the table frame)
        np.testing.assert_allclose(via_tag[:2, [0, 1, 3]], via_table[:2, [0, 1, 3]], atol=1e-12)


def _rig(table):
    scene = build_scene(SceneConfig(table=table))
    data = mujoco.MjData(scene.model)
    mujoco.mj_resetDataKeyframe(scene.model, data, scene.model.key("stand").id)
    mujoco.mj_forward(scene.model, data)
    return scene, data, HeadCamera(scene.model, width=WIDTH, height=HEIGHT)


@pytest.fixture(scope="module")
def rect_scene():
    scene, data, camera = _rig("rect_table")
    yield scene, data, camera
    camera.close()


def _view(scene, data, camera, distance, angle_deg, azimuth_deg=0.0, aim=(0.0, 0.0, 0.0)):
    """Places the head camera ``distance`` from the tag, ``angle_deg`` off its normal; renders."""
    tag = scene.marker_world[:3, 3]
    t, p = np.radians(angle_deg), np.radians(azimuth_deg)
    eye = tag + distance * np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
    pose = look_at(eye, tag + np.asarray(aim), up=(-np.cos(p), -np.sin(p), 0.0))
    place_camera(scene.model, data, camera.cam_id, pose)
    np.testing.assert_allclose(camera_pose(data, camera.cam_id), pose, atol=1e-12)
    return camera.rgb(data), pose


@pytest.mark.parametrize(("table", "distance", "angle"), [("rect_table", 0.8, 45.0), ("rect_table", 1.5, 30.0),
                                                      ("round_table", 1.5, 0.0)])
def test_rendered_tag_gives_the_true_table_frame(table, distance, angle):
    scene, data, camera = _rig(table)
    rgb, pose = _view(scene, data, camera, distance, angle, azimuth_deg=20.0)
    camera.close()
    k = camera_intrinsics(scene.model, "head_rgbd", WIDTH, HEIGHT)
    loc = locate_table(TagDetector(), rgb, k, pose, scene.table)
    assert loc.found, loc.reason
    assert loc.reason == "" and loc.tag.ids_seen == (scene.table.tag_id,)
    assert np.linalg.norm(loc.pose[:3, 3] - scene.table_frame[:3, 3]) < 0.01
    assert _rotation_deg(loc.pose, scene.table_frame) < 1.0
    assert _rotation_deg(loc.tag.pose, scene.marker_world) < 5.0  # the full pose, tilt included
    np.testing.assert_allclose(loc.pose[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)  # fitted face up: level
    # the corners are in the order of square_corners: the fitted pose reprojects onto them
    cv = np.linalg.inv(pose @ np.diag([1.0, -1.0, -1.0, 1.0])) @ scene.table_frame @ scene.table.marker_in_table
    uvw = (square_corners(scene.table.tag_size) @ cv[:3, :3].T + cv[:3, 3]) @ k.T
    np.testing.assert_allclose(uvw[:, :2] / uvw[:, 2:], loc.tag.corners, atol=1.5)


def test_wrong_id_is_not_found(rect_scene):
    scene, data, camera = rect_scene
    rgb, pose = _view(scene, data, camera, 1.5, 30.0)
    k = camera_intrinsics(scene.model, "head_rgbd", WIDTH, HEIGHT)
    wrong = dataclasses.replace(scene.table, tag_id=scene.table.tag_id + 5)
    loc = locate_table(TagDetector(), rgb, k, pose, wrong)
    assert not loc.found and loc.pose is None and loc.tag.pose is None
    assert f"tag {wrong.tag_id} not in the image" in loc.reason and str(scene.table.tag_id) in loc.reason


def test_tag_cut_by_the_image_border_is_not_found(rect_scene):
    scene, data, camera = rect_scene
    # 1 m above the tag, looking 31 deg beside it: the tag (+-4 deg) straddles the image side (29 deg)
    rgb, pose = _view(scene, data, camera, 1.0, 0.0, aim=(0.0, 0.6, 0.0))
    k = camera_intrinsics(scene.model, "head_rgbd", WIDTH, HEIGHT)
    loc = locate_table(TagDetector(), rgb, k, pose, scene.table)
    assert not loc.found and loc.pose is None
    assert "partly visible" in loc.reason or "no tag36h11 tag" in loc.reason


def test_tag_at_the_image_border_is_partly_visible():
    """A tag whose black square reaches the image border is not trusted, even when decoded."""
    k = np.array([[300.0, 0, 100], [0, 300.0, 100], [0, 0, 1]])
    det = TagDetector()
    for cut, found in ((0, True), (6, False)):  # drop `cut` of the 8 px white margin on the left
        img = np.full((200, 200), 255, dtype=np.uint8)
        tag = tag_image(0, px_per_cell=8)[:, cut:]
        img[60:140, : tag.shape[1]] = tag
        result = det.detect(img, k, tag_id=0, tag_size=0.16)
        assert result.found == found
        if not found:
            assert result.reason == "tag 0 at the image border (partly visible)" and result.pose is None


def test_hidden_tag_and_no_table_are_not_found():
    # a box lying on the tag hides it
    cover = ObjectSpec("box", (0.3, 0.3, 0.05), pose=se2_to_matrix(0.6, 0.0, 0.0, z=0.92 + 0.026))
    for config in (SceneConfig(table="rect_table", objects=(cover,)), SceneConfig(table=None)):
        scene = build_scene(config)
        data = mujoco.MjData(scene.model)
        mujoco.mj_resetDataKeyframe(scene.model, data, scene.model.key("stand").id)
        mujoco.mj_forward(scene.model, data)
        camera = HeadCamera(scene.model, width=WIDTH, height=HEIGHT)
        pose = look_at((1.0, 0.0, 2.2), (0.6, 0.0, 0.92))
        place_camera(scene.model, data, camera.cam_id, pose)
        rgb = camera.rgb(data)
        camera.close()
        k = camera_intrinsics(scene.model, "head_rgbd", WIDTH, HEIGHT)
        det = TagDetector().detect(rgb, k, tag_id=0, tag_size=0.16, camera_pose=pose)
        assert not det.found and det.pose is None
        assert det.reason == "no tag36h11 tag in the image"


def test_bad_inputs_name_the_problem():
    det = TagDetector()
    k = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    with pytest.raises(ValueError, match="uint8"):
        det.detect(np.zeros((480, 640, 3), dtype=np.float32), k, 0, 0.16)
    with pytest.raises(ValueError, match="intrinsics"):
        det.detect(np.zeros((480, 640), dtype=np.uint8), np.eye(2), 0, 0.16)
    with pytest.raises(ValueError, match="tag_size"):
        det.detect(np.zeros((480, 640), dtype=np.uint8), k, 0, -1.0)
    with pytest.raises(ValueError, match="backend"):
        TagDetector("zbar")
