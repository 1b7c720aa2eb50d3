"""Forward kinematics of one serial chain, vectorized over many configurations.

pinocchio computes one configuration per call; building a map needs tens of millions. The chain's
constant data (joint placements, revolute axes, the base and tip frame placements) are read once
from a pinocchio model, and the product of per-joint transforms is then evaluated in numpy for a
whole batch at once. The test suite checks the result against ``pinocchio.forwardKinematics``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class Chain:
    """A kinematic chain: the joints that move it, the frame it is based on and the tip frame.

    The project's one chain type. It lives here, in the lowest layer that needs it: a map file
    stores its chain (:meth:`as_strings`), and ``reachability`` may not import ``toro_envs``
    (DESIGN.md), while ``toro_envs`` and ``expert`` may import ``reachability``. TORO's
    manipulation chain is :data:`reachability.maps.MANIPULATION_CHAIN`.

    Attributes:
        joints: names of the chain's revolute joints, from the base outwards.
        base: name of the pinocchio frame (body) the map is expressed in.
        tip: name of the pinocchio frame (site) whose pose the map describes.
    """

    joints: tuple[str, ...]
    base: str
    tip: str

    def as_strings(self) -> np.ndarray:
        """The chain as a string array, (len(joints) + 2,): base, tip, joints... (for .npz files)."""
        return np.array([self.base, self.tip, *self.joints])

    @classmethod
    def from_strings(cls, arr: np.ndarray) -> Chain:
        """Inverse of :meth:`as_strings`."""
        names = [str(s) for s in arr]
        return cls(joints=tuple(names[2:]), base=names[0], tip=names[1])


def _matmul_sparse(a: np.ndarray, b: list[list[float | np.ndarray]]) -> np.ndarray:
    """Stack (3, 3, N) times a matrix whose entries are (N,) arrays or constant floats."""
    out = np.empty_like(a)
    for i in range(3):
        for j in range(3):
            acc = None
            for k in range(3):
                bkj = b[k][j]
                if isinstance(bkj, float):
                    if bkj == 0.0:
                        continue
                    term = a[i, k] if bkj == 1.0 else a[i, k] * bkj
                else:
                    term = a[i, k] * bkj
                acc = term.copy() if acc is None else acc + term
            out[i, j] = 0.0 if acc is None else acc
    return out


def _matmul_const(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Stack (3, 3, N) times one constant 3x3 matrix ``b``."""
    out = np.empty_like(a)
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
    return out


def _matvec(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Stack (3, 3, N) times one constant vector ``v`` (3,): (3, N)."""
    return a[:, 0] * v[0] + a[:, 1] * v[1] + a[:, 2] * v[2]


class BatchChainFK:
    """Vectorized forward kinematics of ``chain`` in ``model``, poses in the base frame.

    The other joints of the model are irrelevant: the chain's joints must be exactly the joints
    on the kinematic path from the base frame's joint to the tip frame's joint (as for TORO's
    waist + right arm from ``pelvis`` to ``r_hand_tcp``), so nothing else moves the tip relative to
    the base.

    Args:
        model: pinocchio model that contains the chain (e.g. ``buildModelFromMJCF``).
        chain: the joints, base frame and tip frame.

    Raises:
        ValueError: unknown names, a joint that is not revolute, or joints that are not the path
            from base to tip.
    """

    def __init__(self, model: pin.Model, chain: Chain) -> None:
        self.chain = chain
        for name in chain.joints:
            if not model.existJointName(name):
                raise ValueError(f"joint {name!r} is not in the pinocchio model")
        for name in (chain.base, chain.tip):
            if not model.existFrame(name):
                raise ValueError(f"frame {name!r} is not in the pinocchio model")
        self.joint_ids = [model.getJointId(n) for n in chain.joints]
        base_frame = model.frames[model.getFrameId(chain.base)]
        tip_frame = model.frames[model.getFrameId(chain.tip)]
        # The path from the base frame's joint to the tip frame's joint must be the chain.
        support = list(model.supports[tip_frame.parentJoint])
        if base_frame.parentJoint not in support:
            raise ValueError(f"tip {chain.tip!r} is not below base {chain.base!r}")
        path = support[support.index(base_frame.parentJoint) + 1 :]
        if path != self.joint_ids:
            names = [model.names[j] for j in path]
            raise ValueError(f"joints from {chain.base!r} to {chain.tip!r} are {names}, not the chain {chain.joints}")

        q0 = pin.neutral(model)
        self.axes = np.zeros((len(self.joint_ids), 3))
        self.idx_q = np.array([model.joints[j].idx_q for j in self.joint_ids])
        for k, j in enumerate(self.joint_ids):
            jm = model.joints[j]
            if jm.nq != 1 or jm.nv != 1:
                raise ValueError(f"joint {model.names[j]!r} is not a 1-DoF joint")
            jd = jm.createData()
            jm.calc(jd, q0)
            s = np.asarray(jd.S).reshape(6)
            if np.linalg.norm(s[:3]) > 1e-12 or abs(np.linalg.norm(s[3:]) - 1.0) > 1e-9:
                raise ValueError(f"joint {model.names[j]!r} is not revolute (motion subspace {s})")
            self.axes[k] = s[3:]
        self.lower = model.lowerPositionLimit[self.idx_q].copy()
        self.upper = model.upperPositionLimit[self.idx_q].copy()
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            raise ValueError("chain joints need finite position limits to be sampled")

        # Per joint k: placement in the parent (rotation P_k, translation t_k), and the Rodrigues
        # terms of its rotation folded into P_k: P_k Rot(a, q) = A_k + sin q B_k + (1 - cos q) C_k.
        first = base_frame.placement.inverse()
        self._t = np.zeros((len(self.joint_ids), 3))
        self._abc = np.zeros((len(self.joint_ids), 3, 3, 3))
        for k, j in enumerate(self.joint_ids):
            m = model.jointPlacements[j]
            if k == 0:
                m = first * m
            kk = pin.skew(self.axes[k])
            self._t[k] = m.translation
            self._abc[k] = np.stack([m.rotation, m.rotation @ kk, m.rotation @ kk @ kk])
        self.tip_rotation = tip_frame.placement.rotation.copy()
        self.tip_translation = tip_frame.placement.translation.copy()

    @property
    def nq(self) -> int:
        """Number of chain joints."""
        return len(self.joint_ids)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Configurations drawn uniformly inside the joint limits, (n, nq), [rad]."""
        return rng.uniform(self.lower, self.upper, size=(n, self.nq))

    def joint_frames(
        self, q: np.ndarray, dtype: type = np.float64, first: int = 0
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Frames of the chain joints (after their rotation), component-major.

        The layout is "structure of arrays" (components first, samples last) because every
        product is then a few multiply-adds on contiguous (N,) vectors, several times faster in
        numpy than ``matmul`` on (N, 3, 3) stacks.

        Args:
            q: configurations of joints ``first, first + 1, ...``, (N, nq - first), [rad].
            dtype: float type of the result (float32 halves the memory traffic of map builds).
            first: the first joint to move; with ``first > 0`` the frames are expressed in the
                frame of joint ``first - 1`` instead of the base frame.

        Returns:
            one ``(R, p)`` per chain joint from ``first`` on: rotations (3, 3, N), origins (3, N).
        """
        qt = np.ascontiguousarray(np.asarray(q).T, dtype=dtype)
        s, c1 = np.sin(qt), 1.0 - np.cos(qt)
        n = qt.shape[1]
        frames: list[tuple[np.ndarray, np.ndarray]] = []
        rot = pos = None
        for k in range(first, self.nq):
            local = self._local(k, s[k - first], c1[k - first], dtype)
            if rot is None:
                pos = np.repeat(self._t[k].astype(dtype)[:, None], n, axis=1)
                rot = np.empty((3, 3, n), dtype=dtype)
                for i in range(3):
                    for j in range(3):
                        rot[i, j] = local[i][j]
            else:
                pos = pos + _matvec(rot, self._t[k].astype(dtype))
                rot = _matmul_sparse(rot, local)
            frames.append((rot, pos))
        return frames

    def first_joint(self, q0: np.ndarray, dtype: type = np.float64) -> list[list[float | np.ndarray]]:
        """Rotation entries of the first joint's frame in the base frame for angles ``q0`` (N,).

        Constant entries are floats (see :meth:`_local`); the origin is :attr:`first_origin`.
        """
        q0 = np.asarray(q0, dtype=dtype)
        return self._local(0, np.sin(q0), 1.0 - np.cos(q0), dtype)

    @property
    def first_rotation(self) -> np.ndarray:
        """Orientation (3, 3) of the first joint's frame at angle 0 in the base frame."""
        return self._abc[0][0].copy()

    @property
    def first_origin(self) -> np.ndarray:
        """Origin of the first joint in the base frame, (3,), [m]; it does not move with the joint."""
        return self._t[0].copy()

    def _local(self, k: int, s: np.ndarray, c1: np.ndarray, dtype: type) -> list[list[float | np.ndarray]]:
        """Entries of joint k's transform rotation P_k Rot(a_k, q): floats where constant.

        Axis-aligned joints with aligned placements (most of TORO's) have four varying entries
        out of nine; keeping the constant ones as Python floats skips their multiplications.
        """
        a, b, cc = self._abc[k]
        out: list[list[float | np.ndarray]] = []
        for i in range(3):
            row: list[float | np.ndarray] = []
            for j in range(3):
                bij = b[i, j] if abs(b[i, j]) > 1e-15 else 0.0
                cij = cc[i, j] if abs(cc[i, j]) > 1e-15 else 0.0
                aij = a[i, j] if abs(a[i, j]) > 1e-15 else 0.0
                if bij == 0.0 and cij == 0.0:
                    row.append(float(aij))
                    continue
                e = dtype(aij) + dtype(bij) * s if bij != 0.0 else np.full_like(s, aij)
                if cij != 0.0:
                    e = e + dtype(cij) * c1
                row.append(e)
            out.append(row)
        return out

    def tip_from_frame(self, rot: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip rotation (3, 3, N) and position (3, N) from the last joint's frame (same layout)."""
        rt = self.tip_rotation.astype(rot.dtype)
        return _matmul_const(rot, rt), pos + _matvec(rot, self.tip_translation.astype(rot.dtype))

    def tip_soa(self, q: np.ndarray, dtype: type = np.float64) -> tuple[np.ndarray, np.ndarray]:
        """Tip rotations (3, 3, N) and positions (3, N) [m] in the base frame for ``q`` (N, nq)."""
        return self.tip_from_frame(*self.joint_frames(q, dtype)[-1])

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Tip poses in the base frame, (N, 4, 4), for configurations ``q`` (N, nq) [rad]."""
        rot, pos = self.tip_soa(q)
        out = np.zeros((rot.shape[2], 4, 4))
        out[:, :3, :3] = rot.transpose(2, 0, 1)
        out[:, :3, 3] = pos.T
        out[:, 3, 3] = 1.0
        return out

    def reach_bound(self) -> tuple[np.ndarray, float]:
        """A ball that contains every tip position: centre (3,) and radius [m].

        The centre is the first joint's origin; the radius adds the lengths of all later joint
        offsets and of the tip offset (triangle inequality).
        """
        radius = np.linalg.norm(self._t[1:], axis=1).sum() + np.linalg.norm(self.tip_translation)
        return self._t[0].copy(), float(radius)
