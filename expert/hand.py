"""The robot's right hand as the expert sees it, read once from the MJCF (``assets/toro/toro.xml``).

One reader for everything the expert takes from the hand model, so that the planners and the
simulated hand cannot disagree:

* its dimensions, the custom numerics ``hand_*`` (read by :func:`toro_envs.robot.hand_parameters`),
  from which :meth:`expert.grasps.HandSpec.from_hand` builds the grasp planner's hand;
* its collision geoms in the TCP frame at a finger closure (:meth:`HandModel.geoms`), which
  :class:`expert.selection.HandSpheres` covers with spheres;
* the thumb's closing plane beside the fingers (:meth:`HandModel.thumb_geometry`), by which the
  expert shifts grasps so that the thumb lands on the object.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from toro_envs import constants as C
from toro_envs.robot import TORO_XML, hand_parameters

__all__ = ["HAND_BODIES_PREFIX", "HandGeoms", "HandModel"]

#: Name prefixes of the right hand's bodies: palm and wrist first, then the digits in
#: ``constants.FINGERS`` order (thumb, index ... little).
HAND_BODIES_PREFIX = ("r_hand",) + tuple(f"r_{f}" for f in C.FINGERS)


def _finger_of(body: str) -> int:
    """Digit index of a hand body: 0 palm/wrist, 1 thumb, 2-5 index ... little."""
    for i, name in enumerate(HAND_BODIES_PREFIX[1:], start=1):
        if body.startswith(name):
            return i
    return 0


def _set_closure(m: mujoco.MjModel, d: mujoco.MjData, closure: float) -> None:
    """Right-hand finger joints at a closure level in [0, 1] of the synchronized closure."""
    s = float(np.clip(closure, 0.0, 1.0))
    for j in range(m.njnt):
        name = m.joint(j).name
        if name.startswith(HAND_BODIES_PREFIX[1:]) and name.endswith("_flex"):
            d.qpos[m.jnt_qposadr[j]] = s * m.jnt_range[j, 1]
    for e in range(m.neq):  # distal joints coupled to their flexion joint: q1 = c1 q2 (+ c0)
        if m.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT:
            continue
        j1, j2 = m.eq_obj1id[e], m.eq_obj2id[e]
        if not m.joint(j1).name.startswith(HAND_BODIES_PREFIX[1:]):
            continue
        c = m.eq_data[e]
        d.qpos[m.jnt_qposadr[j1]] = c[0] + c[1] * d.qpos[m.jnt_qposadr[j2]]


@dataclass(frozen=True)
class HandGeoms:
    """The right hand's collision geoms and its TCP site at one finger closure.

    Poses are in the world frame of the model at its reference configuration (only the hand's
    pose relative to the TCP matters: express a point ``p`` in the TCP frame as
    ``(p - tcp_pos) @ tcp_rot``).

    Attributes:
        tcp_rot: orientation of the TCP site ``r_hand_tcp``, (3, 3).
        tcp_pos: position of the TCP site, (3,) [m].
        names: geom names, (G,).
        types: MuJoCo geom types (``mujoco.mjtGeom``), (G,).
        sizes: MuJoCo geom sizes, (G, 3) [m].
        rot: geom orientations, (G, 3, 3).
        pos: geom positions, (G, 3) [m].
        finger: digit of each geom, (G,): 0 palm and wrist, 1 thumb, 2-5 index ... little.
    """

    tcp_rot: np.ndarray
    tcp_pos: np.ndarray
    names: tuple[str, ...]
    types: np.ndarray
    sizes: np.ndarray
    rot: np.ndarray
    pos: np.ndarray
    finger: np.ndarray

    def y_tcp(self, name: str) -> float:
        """The named geom's centre along y_tcp of the TCP frame [m]."""
        if name not in self.names:
            raise ValueError(f"{name!r} is not a collision geom of the right hand; it has {list(self.names)}")
        return float((self.pos[self.names.index(name)] - self.tcp_pos) @ self.tcp_rot[:, 1])


@dataclass(frozen=True, eq=False)
class HandModel:
    """The right hand of a compiled robot model: its dimensions at once, its geometry on demand.

    Attributes:
        model: the compiled MuJoCo model (read only: never stepped).
        dimensions: the custom numerics ``hand_*`` (``constants.HAND_NUMERICS``) [m].
    """

    model: mujoco.MjModel
    dimensions: dict[str, float]

    @classmethod
    def from_mjcf(cls, model: mujoco.MjModel | str | Path | None = None) -> HandModel:
        """Reads the hand of a robot model.

        Args:
            model: a compiled model, or the path of an MJCF file; None reads the shipped
                ``toro_assets/toro/toro.xml``.

        Raises:
            FileNotFoundError: the MJCF file does not exist.
            ValueError: the model lacks one of the ``hand_*`` numerics.
        """
        if not isinstance(model, mujoco.MjModel):
            path = TORO_XML if model is None else Path(model)
            if not path.is_file():
                raise FileNotFoundError(
                    f"the hand model {path} does not exist: install the robot model (assets/toro/toro.xml) "
                    "or pass a compiled MjModel; the grasp planner alone can take HandSpec(max_opening=..., ...)"
                )
            model = mujoco.MjModel.from_xml_path(str(path))
        return cls(model, hand_parameters(model))

    def geoms(self, closure: float = 0.0) -> HandGeoms:
        """The right hand's collision geoms (``contype`` != 0) at a finger closure.

        Args:
            closure: level in [0, 1] of the synchronized closure (0: open, the model's qpos0;
                1: every flexion joint at its closed limit, the coupled distal joints as the
                model's equality constraints tie them).

        Raises:
            ValueError: the model has no TCP site ``r_hand_tcp`` or no right-hand collision geom.
        """
        m = self.model
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, C.CHAIN_TIP) < 0:
            raise ValueError(f"the model has no site {C.CHAIN_TIP!r}: it holds no TORO right hand")
        d = mujoco.MjData(m)
        _set_closure(m, d, closure)
        mujoco.mj_kinematics(m, d)
        tcp = m.site(C.CHAIN_TIP).id
        ids, bodies = [], []
        for g in range(m.ngeom):
            body = m.body(m.geom_bodyid[g]).name
            if m.geom_contype[g] != 0 and body.startswith(HAND_BODIES_PREFIX):
                ids.append(g)
                bodies.append(body)
        if not ids:
            raise ValueError(f"the model has no collision geom on a body named {HAND_BODIES_PREFIX}")
        return HandGeoms(
            tcp_rot=d.site_xmat[tcp].reshape(3, 3).copy(),
            tcp_pos=d.site_xpos[tcp].copy(),
            names=tuple(m.geom(g).name for g in ids),
            types=m.geom_type[ids].copy(),
            sizes=m.geom_size[ids].copy(),
            rot=d.geom_xmat[ids].reshape(-1, 3, 3).copy(),
            pos=d.geom_xpos[ids].copy(),
            finger=np.array([_finger_of(b) for b in bodies]),
        )

    def thumb_geometry(self) -> tuple[float, float]:
        """The thumb's closing plane and its offset from the fingers, in the open hand [m].

        Returns:
            (y_tcp of the thumb's distal link (negative: on the -y_tcp side of the TCP), half its
            distance along y_tcp from the middle of the four fingers' distal links).
        """
        g = self.geoms(0.0)
        fingers = np.mean([g.y_tcp(f"r_{f}_dist_col") for f in C.FINGERS[1:]])
        thumb = g.y_tcp("r_thumb_dist_col")
        return thumb, 0.5 * (fingers - thumb)
