"""Scenes: tables with their stored semantic information, parametric objects, validation."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from toro_envs.scene import (
    TABLES,
    ObjectSpec,
    SceneConfig,
    build_scene,
    load_table,
    place_on_table,
)


@pytest.mark.parametrize("name", TABLES)
def test_table_semantics(name: str) -> None:
    info = load_table(name)
    assert info.base_candidates.shape[1] == 3 and len(info.base_candidates) >= 8
    # Every candidate base stands off the table and faces it (the table centre is in front).
    for x, y, yaw in info.base_candidates:
        assert not info.contains_xy(np.array([[x, y]]))[0]
        to_centre = -np.array([x, y]) / np.hypot(x, y)
        assert to_centre @ (np.cos(yaw), np.sin(yaw)) > 0.7
    assert info.contains_xy(info.marker_in_table[:2, 3][None])[0]
    # the tag's plate: 0.20 m square at the marker (0 on it, the clear distance beside it)
    tag = info.marker_in_table[:2, 3]
    assert np.allclose(info.tag_gap(np.array([tag, tag + (0.09, 0.0), tag + (0.25, 0.0), tag + (0.2, 0.2)])),
                       [0.0, 0.0, 0.15, np.hypot(0.1, 0.1)])
    assert not info.clear_of_tag(tag + (0.13, 0.0), 0.025)[0] and info.clear_of_tag(tag + (0.14, 0.0), 0.025)[0]


@pytest.mark.parametrize("name", TABLES)
@pytest.mark.parametrize("height", [0.80, 0.92, 1.0])
def test_table_height_and_objects_rest(name: str, height: float) -> None:
    scene = build_scene(SceneConfig(table=name, table_pose=(0.7, 0.1, 0.3), table_height=height))
    objs = (place_on_table("sphere", (0.04,), scene.table_frame, (-0.1, 0.1), mass=0.15, friction=0.8),
            place_on_table("box", (0.05, 0.06, 0.08), scene.table_frame, (0.0, -0.1), yaw=0.5),
            place_on_table("cylinder", (0.03, 0.12), scene.table_frame, (0.1, 0.0), lying=True))
    scene = build_scene(SceneConfig(table=name, table_pose=(0.7, 0.1, 0.3), table_height=height, objects=objs))
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[:] = m.qpos0
    for _ in range(300):  # objects settle; the robot is held in place
        d.qpos[:7] = m.key_qpos[0][:7]
        d.qvel[:6] = 0
        mujoco.mj_step(m, d)
    # Top surface at the requested height; objects rest on it where they were put.
    top = m.geom("table_top").id
    half_thickness = m.geom_size[top][2 if m.geom_type[top] == mujoco.mjtGeom.mjGEOM_BOX else 1]
    assert d.geom_xpos[top][2] + half_thickness == pytest.approx(height, abs=1e-6)
    for obj, body in zip(objs, scene.object_bodies, strict=True):
        np.testing.assert_allclose(d.body(body).xpos, obj.pose[:3, 3], atol=3e-3)
        assert d.body(body).xpos[2] > height
    # Legs reach the floor.
    low = min(d.geom_xpos[g][2] - m.geom_rbound[g] for g in range(m.ngeom) if m.geom(g).name.startswith("table_"))
    assert low <= 0.01
    # The stored candidate bases move with the table: same distance to its centre, yaw turned with it.
    centre = scene.table_frame[:2, 3]
    for w, loc in zip(scene.base_candidates_world(), scene.table.base_candidates, strict=True):
        assert np.hypot(*(w[:2] - centre)) == pytest.approx(np.hypot(*loc[:2]), abs=1e-9)
        assert np.cos(w[2] - loc[2] - 0.3) == pytest.approx(1.0, abs=1e-9)


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="valid tables"):
        load_table("kitchen")
    with pytest.raises(ValueError, match="valid kinds"):
        ObjectSpec("cone", (0.1,))
    with pytest.raises(ValueError, match="positive"):
        ObjectSpec("box", (0.1, -0.1, 0.1))
    with pytest.raises(ValueError, match="size"):
        ObjectSpec("cylinder", (0.1,))
    with pytest.raises(ValueError, match="mass"):
        ObjectSpec("sphere", (0.1,), mass=float("nan"))
    with pytest.raises(ValueError, match="table_height"):
        build_scene(SceneConfig(table="rect_table", table_height=3.0))
