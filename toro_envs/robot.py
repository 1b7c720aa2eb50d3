"""The robot description: one loader for MuJoCo AND pinocchio, and the state conversions.

Both models are built from the same file, ``assets/toro/toro.xml`` (DESIGN.md, single sources of
truth). pinocchio's MJCF parser ignores equality constraints, tendons and actuators, so the coupled
finger joints come in as independent revolute joints: :meth:`Robot.pin_model` can lock them
(``buildReducedModel``) for the balancing controller, which must not see them.

Conventions (DESIGN.md):
    * MuJoCo free-joint quaternion is (w, x, y, z); pinocchio's is (x, y, z, w).
    * MuJoCo free-joint linear velocity is in the world frame, its angular velocity in the body
      frame; pinocchio's are both in the body frame: ``v_pin = blockdiag(R^T, I) qvel``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from importlib.resources import files
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
from numba import njit

from toro_envs import constants as C

ASSETS = Path(str(files("toro_assets")))
TORO_XML = ASSETS / "toro" / "toro.xml"
TORO_SCENE_XML = ASSETS / "toro" / "scene.xml"


def hand_parameters(model: mujoco.MjModel | None = None) -> dict[str, float]:
    """Hand figures stored in the model (custom numerics ``hand_*``), in meters.

    Args:
        model: a compiled model that contains TORO; None loads ``toro.xml``.

    Returns:
        ``{"hand_max_opening": ..., "hand_finger_width": ..., "hand_palm_width": ...,
        "hand_tcp_depth": ..., "hand_length": ...}``.

    Raises:
        ValueError: a numeric is missing or does not hold exactly one value.
    """
    m = model if model is not None else mujoco.MjModel.from_xml_path(str(TORO_XML))
    present = {m.numeric(i).name: m.numeric(i).data for i in range(m.nnumeric)}
    missing = [name for name in C.HAND_NUMERICS if name not in present]
    if missing:
        raise ValueError(f"the model has no custom numeric {missing}; a hand model must declare each of "
                         f"{list(C.HAND_NUMERICS)} in <custom><numeric name=... data=.../></custom>")
    for name in C.HAND_NUMERICS:
        if present[name].size != 1:
            raise ValueError(f"custom numeric {name!r} must hold one value, has {present[name].size}")
    return {name: float(present[name][0]) for name in C.HAND_NUMERICS}


#: The robot's own geoms that may touch each other (issue 14), as explicit MuJoCo contact pairs: the
#: feet and shanks with each other (a swing foot passing the stance leg) and each forearm and palm
#: with the torso, the pelvis and both thighs. In ``toro.xml`` every robot geom has contype 2 and
#: conaffinity 1, so no two of them collide by their bits; explicit pairs collide whatever the bits.
#: They are added where the scene is compiled (:func:`add_self_contacts`), not in ``toro.xml``, whose
#: hash the shipped reachability map is checked against. The fingers are left out (their pad
#: contacts are for grasping; a hand reaches the thighs with its palm first in the postures used).
SELF_CONTACT_PAIRS: tuple[tuple[str, str], ...] = (
    ("l_foot_col", "r_foot_col"), ("l_foot_col", "r_shank_col"), ("r_foot_col", "l_shank_col"),
    ("l_shank_col", "r_shank_col"),
    *((f"{s}_{part}_col", other) for s in C.SIDES for part in ("forearm", "palm")
      for other in ("torso_col", "pelvis_col", "r_thigh_col", "l_thigh_col")),
)
#: Friction of a self-contact pair (MuJoCo's pair order: two tangential, spin, two rolling; condim 3
#: uses the tangential ones): the robot's shells sliding on each other (an estimate; the soles' 1.0
#: is rubber on the floor).
SELF_CONTACT_FRICTION = (0.5, 0.5, 0.005, 0.0001, 0.0001)


def add_self_contacts(spec: mujoco.MjSpec) -> None:
    """Adds :data:`SELF_CONTACT_PAIRS` to a scene's spec as contact pairs (condim 3) named ``self:A:B``.

    Raises:
        ValueError: a geom of the pairs is not in the spec (a model without TORO's collision geoms).
    """
    names = {g.name for g in spec.geoms}
    missing = sorted({g for pair in SELF_CONTACT_PAIRS for g in pair} - names)
    if missing:
        raise ValueError(f"the self-contact pairs need TORO's collision geoms {missing}, not in this model")
    for a, b in SELF_CONTACT_PAIRS:
        spec.add_pair(name=f"self:{a}:{b}", geomname1=a, geomname2=b, condim=3, friction=SELF_CONTACT_FRICTION)


def joint_speed_limits(model: mujoco.MjModel, joints: tuple[str, ...]) -> np.ndarray:
    """Speed limits of the named joints, (len(joints),), [rad/s] (custom numerics ``vmax_*``)."""
    return np.array([model.numeric(f"vmax_{j}").data[0] for j in joints])


@dataclass
class StateMap:
    """MuJoCo (qpos, qvel) of a model that contains TORO <-> pinocchio (q, v) of a TORO model.

    The MuJoCo model may be a whole scene (tables, objects with their own free joints); the
    pinocchio model may be the full robot or a reduced one. Index arrays are built once, by joint
    name.

    Attributes:
        qpos_root: address of the free joint in ``qpos`` (7 entries, quaternion w-first).
        qvel_root: address of the free joint in ``qvel`` (6 entries).
        qpos_idx: MuJoCo ``qpos`` addresses of pinocchio's revolute joints, (nq_pin - 7,).
        qvel_idx: MuJoCo ``qvel`` addresses of pinocchio's revolute joints, (nv_pin - 6,).
    """

    mj_model: mujoco.MjModel
    pin_model: pin.Model
    qpos_root: int = field(init=False)
    qvel_root: int = field(init=False)
    qpos_idx: np.ndarray = field(init=False)
    qvel_idx: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        m, pm = self.mj_model, self.pin_model
        names = list(pm.names)[1:]
        if names[0] != C.FREE_JOINT:
            raise ValueError(f"pinocchio model must start with the free joint {C.FREE_JOINT!r}, got {names[0]!r}")
        root = m.joint(C.FREE_JOINT)
        self.qpos_root, self.qvel_root = int(root.qposadr[0]), int(root.dofadr[0])
        qi, vi = [], []
        for name in names[1:]:
            j = pm.joints[pm.getJointId(name)]
            if j.nq != 1 or j.nv != 1:
                raise ValueError(f"joint {name!r} is not a 1-DoF joint; only revolute joints are mapped")
            jm = m.joint(name)
            qi.append(int(jm.qposadr[0]))
            vi.append(int(jm.dofadr[0]))
        self.qpos_idx = np.array(qi, dtype=np.intp)
        self.qvel_idx = np.array(vi, dtype=np.intp)

    def q_from_mj(self, qpos: np.ndarray) -> np.ndarray:
        """pinocchio configuration (nq_pin,) from MuJoCo ``qpos``."""
        a = self.qpos_root
        q = np.empty(self.pin_model.nq)
        q[0:3] = qpos[a : a + 3]
        q[3:6] = qpos[a + 4 : a + 7]
        q[6] = qpos[a + 3]
        q[7:] = qpos[self.qpos_idx]
        return q

    def from_mj(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) in pinocchio's convention from MuJoCo ``qpos``, ``qvel``: :meth:`q_from_mj` and
        :meth:`v_from_mj` in one compiled call (the controller reads the state every 1 ms)."""
        q = np.empty(self.pin_model.nq)
        v = np.empty(self.pin_model.nv)
        self.from_mj_into(qpos, qvel, q, v)
        return q, v

    def from_mj_into(self, qpos: np.ndarray, qvel: np.ndarray, q: np.ndarray, v: np.ndarray) -> None:
        """:meth:`from_mj` written into the caller's q (nq_pin,) and v (nv_pin,) (no allocation)."""
        mj_to_pin_into(qpos, qvel, self.qpos_root, self.qvel_root, self.qpos_idx, self.qvel_idx, q, v)

    def v_from_mj(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """pinocchio velocity (nv_pin,) from MuJoCo ``qpos``, ``qvel`` (linear part to the body frame)."""
        a, b = self.qpos_root, self.qvel_root
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, qpos[a + 3 : a + 7])
        v = np.empty(self.pin_model.nv)
        v[0:3] = rot.reshape(3, 3).T @ qvel[b : b + 3]
        v[3:6] = qvel[b + 3 : b + 6]
        v[6:] = qvel[self.qvel_idx]
        return v

    def to_mj(self, q: np.ndarray, v: np.ndarray | None, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Writes pinocchio (q, v) into MuJoCo ``qpos``/``qvel`` (in place; other entries untouched)."""
        a, b = self.qpos_root, self.qvel_root
        qpos[a : a + 3] = q[0:3]
        qpos[a + 3] = q[6]
        qpos[a + 4 : a + 7] = q[3:6]
        qpos[self.qpos_idx] = q[7:]
        if v is not None:
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, qpos[a + 3 : a + 7])
            qvel[b : b + 3] = rot.reshape(3, 3) @ v[0:3]
            qvel[b + 3 : b + 6] = v[3:6]
            qvel[self.qvel_idx] = v[6:]

    def velocity_transform(self, qpos: np.ndarray) -> np.ndarray:
        """T (nv_pin, nv_mj) with ``v_pin = T qvel``; MuJoCo quantities follow as J_mj = J_pin T,
        M_mj = T^T M_pin T, bias_mj = T^T bias_pin (restricted to the robot's dofs)."""
        a, b = self.qpos_root, self.qvel_root
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, qpos[a + 3 : a + 7])
        t = np.zeros((self.pin_model.nv, self.mj_model.nv))
        t[0:3, b : b + 3] = rot.reshape(3, 3).T
        t[3:6, b + 3 : b + 6] = np.eye(3)
        t[np.arange(6, self.pin_model.nv), self.qvel_idx] = 1.0
        return t


@cache
def _pin_full() -> pin.Model:
    return pin.buildModelFromMJCF(str(TORO_XML))


@cache
def _pin_reduced() -> pin.Model:
    full = _pin_full()
    lock = [full.getJointId(j) for s in C.SIDES for j in C.FINGER_JOINTS[s]]
    return pin.buildReducedModel(full, lock, pin.neutral(full))


class Robot:
    """TORO's description, loaded once: MuJoCo scene model, pinocchio models and name maps.

    Args:
        mj_model: a compiled MuJoCo model that contains TORO (e.g. a scene); None loads
            ``assets/toro/scene.xml``.

    Example:
        >>> robot = Robot()
        >>> pm = robot.pin_model(lock_fingers=True)   # 6 + 27 velocity dofs
        >>> smap = robot.state_map(pm)
    """

    def __init__(self, mj_model: mujoco.MjModel | None = None) -> None:
        self.mj_model = mj_model if mj_model is not None else mujoco.MjModel.from_xml_path(str(TORO_SCENE_XML))
        m = self.mj_model
        self.body_joint_ids = np.array([m.joint(j).id for j in C.BODY_JOINTS])
        self.body_actuator_ids = np.array([m.actuator(j).id for j in C.BODY_JOINTS])
        self.neck_actuator_ids = np.array([m.actuator(j).id for j in C.NECK_JOINTS])
        self.finger_actuator_ids = {s: np.array([m.actuator(a).id for a in C.FINGER_ACTUATORS[s]])
                                    for s in C.SIDES}
        self.torque_limits = m.actuator_ctrlrange[self.body_actuator_ids, 1].copy()
        self.stand_key = m.key(C.KEYFRAME).id

    @property
    def pin_full(self) -> pin.Model:
        """pinocchio model of the whole robot (fingers as free revolute joints); parsed once per process."""
        return _pin_full()

    def pin_model(self, lock_fingers: bool = True) -> pin.Model:
        """pinocchio model; with ``lock_fingers`` the finger joints are locked open (reference 0).

        The models are shared (built once per process): treat them as read-only.
        """
        return _pin_reduced() if lock_fingers else _pin_full()

    def state_map(self, pin_model: pin.Model) -> StateMap:
        """The conversion between this MuJoCo model and ``pin_model``."""
        return StateMap(self.mj_model, pin_model)

    def stand_qpos(self) -> np.ndarray:
        """``qpos`` of the ``stand`` keyframe, (nq_mj,)."""
        return self.mj_model.key_qpos[self.stand_key].copy()


@njit(cache=True, nogil=True)
def mj_to_pin_into(qpos: np.ndarray, qvel: np.ndarray, a: int, b: int, qpos_idx: np.ndarray, qvel_idx: np.ndarray,
               q: np.ndarray, v: np.ndarray) -> None:
    """:meth:`StateMap.from_mj` into q (nq,), v (nv,): quaternion to (x, y, z, w) last, and the
    free joint's world-frame linear velocity to the body frame (R^T of the unit quaternion)."""
    w, x, y, z = qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]
    q[0], q[1], q[2] = qpos[a], qpos[a + 1], qpos[a + 2]
    q[3], q[4], q[5], q[6] = x, y, z, w
    for i in range(qpos_idx.shape[0]):
        q[7 + i] = qpos[qpos_idx[i]]
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    r10, r11, r12 = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    r20, r21, r22 = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    lx, ly, lz = qvel[b], qvel[b + 1], qvel[b + 2]
    v[0] = r00 * lx + r10 * ly + r20 * lz
    v[1] = r01 * lx + r11 * ly + r21 * lz
    v[2] = r02 * lx + r12 * ly + r22 * lz
    v[3], v[4], v[5] = qvel[b + 3], qvel[b + 4], qvel[b + 5]
    for i in range(qvel_idx.shape[0]):
        v[6 + i] = qvel[qvel_idx[i]]
