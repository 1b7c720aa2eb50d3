"""Self-contacts (issue 14): the robot's feet, shanks, forearms and palms collide with its own legs and
trunk through explicit contact pairs added where the scene is compiled, and a sole touching the
robot itself is no floor contact for the controller."""

from __future__ import annotations

import mujoco
import numpy as np

from toro_envs import constants as C
from toro_envs.robot import SELF_CONTACT_PAIRS
from toro_envs.scene import SceneConfig, build_scene
from toro_envs.wbc import WholeBodyControl


def _pairs(model: mujoco.MjModel) -> set[frozenset[str]]:
    return {frozenset((model.geom(int(model.pair_geom1[i])).name, model.geom(int(model.pair_geom2[i])).name))
            for i in range(model.npair)}


def test_self_contact_pairs_are_in_every_scene_and_clear_when_standing():
    wanted = {frozenset(p) for p in SELF_CONTACT_PAIRS}
    assert len(wanted) == len(SELF_CONTACT_PAIRS) == 20
    assert {frozenset(("l_foot_col", "r_foot_col")), frozenset(("r_palm_col", "l_thigh_col")),
            frozenset(("l_forearm_col", "torso_col"))} <= wanted
    for config in (SceneConfig(table=None), SceneConfig(table="rect_table")):
        model = build_scene(config).model
        assert _pairs(model) == wanted
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key(C.KEYFRAME).id)
        mujoco.mj_forward(model, data)
        for a, b in SELF_CONTACT_PAIRS:  # the stand posture touches none of them
            assert mujoco.mj_geomDistance(model, data, model.geom(a).id, model.geom(b).id, 1.0, None) > 0.05, (a, b)


def test_a_foot_pressed_on_the_other_foot_is_no_floor_contact():
    """In the air with the right leg rolled inward, the right sole presses on the left foot (a real
    MuJoCo contact with a normal force); neither sole counts as in contact and neither carries a
    sole force. Standing on the floor both do."""
    model = build_scene(SceneConfig(table=None)).model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(C.KEYFRAME).id)
    wbc = WholeBodyControl(model, data)
    mujoco.mj_forward(model, data)
    assert wbc.contacts().all() and np.all(wbc.sole_forces() > 100.0)
    data.qpos[2] += 0.3  # the whole robot 30 cm up
    data.qpos[model.joint("r_hip_roll").qposadr[0]] += 0.2  # the right foot into the left one
    mujoco.mj_forward(model, data)
    feet = {model.geom("l_foot_col").id, model.geom("r_foot_col").id}
    foot_on_foot = [i for i in range(data.ncon) if set(data.contact.geom[i]) == feet]
    assert foot_on_foot, "the right foot should press on the left one"
    normal = 0.0
    for i in foot_on_foot:
        force = np.zeros(6)
        mujoco.mj_contactForce(model, data, i, force)
        normal += force[0]
    assert normal > 100.0
    assert not wbc.contacts().any()
    assert np.all(wbc.sole_forces() == 0.0)
    assert not wbc.state().contacts.any()
