"""The one reader of the hand model (expert.hand) against the MJCF itself, read here with MuJoCo."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from expert.grasps import HandSpec
from expert.hand import HandModel
from expert.selection import HandSpheres
from toro_envs import constants as C
from toro_envs.robot import TORO_XML, hand_parameters


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(TORO_XML))


@pytest.fixture(scope="module")
def hand(model: mujoco.MjModel) -> HandModel:
    return HandModel.from_mjcf(model)


def _open_hand(model: mujoco.MjModel) -> tuple[mujoco.MjData, np.ndarray, np.ndarray]:
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    tcp = model.site("r_hand_tcp").id
    return d, d.site_xmat[tcp].reshape(3, 3), d.site_xpos[tcp]


def test_dimensions_are_the_numerics(model: mujoco.MjModel, hand: HandModel) -> None:
    direct = {n: float(model.numeric(n).data[0]) for n in C.HAND_NUMERICS}
    assert hand.dimensions == direct == hand_parameters()
    spec = HandSpec.from_hand(hand, safe_edge_distance=0.008)
    assert (spec.max_opening, spec.finger_width, spec.palm_width, spec.tcp_depth, spec.hand_length) == tuple(
        direct[n] for n in ("hand_max_opening", "hand_finger_width", "hand_palm_width", "hand_tcp_depth",
                            "hand_length"))
    assert spec.safe_edge_distance == 0.008
    assert HandSpec.ilimb() == HandSpec.from_hand(hand)
    with pytest.raises(ValueError, match="unknown HandSpec field"):
        HandSpec.from_hand(hand, pregrasp=0.1)


def test_thumb_geometry_is_the_open_hand_of_the_model(model: mujoco.MjModel, hand: HandModel) -> None:
    d, rot, pos = _open_hand(model)

    def y_of(geom: str) -> float:
        return float((d.geom_xpos[model.geom(geom).id] - pos) @ rot[:, 1])

    thumb = y_of("r_thumb_dist_col")
    fingers = np.mean([y_of(f"r_{f}_dist_col") for f in C.FINGERS[1:]])
    assert hand.thumb_geometry() == (thumb, 0.5 * (fingers - thumb))  # bit for bit
    assert -0.04 < thumb < -0.025


def test_open_geoms_are_the_models_and_closure_moves_only_fingers(model: mujoco.MjModel, hand: HandModel) -> None:
    d, rot, pos = _open_hand(model)
    g = hand.geoms(0.0)
    np.testing.assert_array_equal(g.tcp_rot, rot)
    np.testing.assert_array_equal(g.tcp_pos, pos)
    ids = [model.geom(n).id for n in g.names]
    np.testing.assert_array_equal(g.pos, d.geom_xpos[ids])
    assert "r_palm_col" in g.names and "r_thumb_dist_col" in g.names
    assert all(model.geom_contype[i] != 0 for i in ids)
    assert set(g.finger.tolist()) == {0, 1, 2, 3, 4, 5}
    closed = hand.geoms(1.0)
    moved = np.linalg.norm(closed.pos - g.pos, axis=1) > 1e-6
    distal = np.array([n.endswith("_dist_col") for n in g.names])
    assert not moved[g.finger == 0].any() and moved[distal].all()


def test_hand_spheres_come_from_the_reader(hand: HandModel) -> None:
    s = HandSpheres.from_model(hand, margin=0.0)
    g = hand.geoms(0.0)
    # Every sphere lies in a geom of its digit (capsule axis points, box cell centres).
    in_tcp = (g.pos - g.tcp_pos) @ g.tcp_rot
    for f in range(6):
        mine = s.finger == f
        near = np.linalg.norm(s.centers[mine][:, None] - in_tcp[g.finger == f][None], axis=2).min(axis=1)
        assert mine.any() and near.max() < 0.06
    np.testing.assert_array_equal(HandSpheres.from_model(hand).radii, s.radii + 0.005)
    np.testing.assert_array_equal(HandSpheres.from_model().centers, s.centers)


def test_reader_errors_are_clear(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        HandModel.from_mjcf(tmp_path / "missing.xml")
    xml = tmp_path / "hand.xml"
    xml.write_text('<mujoco><custom><numeric name="hand_max_opening" data="0.1 0.2"/></custom><worldbody/></mujoco>')
    with pytest.raises(ValueError, match="hand_tcp_depth"):
        HandModel.from_mjcf(xml)
    numerics = "".join(f'<numeric name="{n}" data="0.1"/>' for n in C.HAND_NUMERICS[1:])
    xml.write_text(f'<mujoco><custom><numeric name="hand_max_opening" data="0.1 0.2"/>{numerics}</custom>'
                   "<worldbody/></mujoco>")
    with pytest.raises(ValueError, match="one value"):
        HandModel.from_mjcf(xml)
    xml.write_text(f'<mujoco><custom><numeric name="hand_max_opening" data="0.1"/>{numerics}</custom>'
                   "<worldbody/></mujoco>")
    bare = HandModel.from_mjcf(xml)  # dimensions only: enough for the grasp planner
    assert HandSpec.from_hand(bare).tcp_depth == 0.1
    with pytest.raises(ValueError, match="r_hand_tcp"):
        bare.geoms()
