"""Numerical inverse kinematics of a chain with pinocchio, as an independent check of a map.

Damped least squares on the tip frame's 6D error (``log6``) with the joint limits enforced by
clipping, restarted from random configurations; a solution counts only when the body model says
it is collision-free, as the map's samples are. This is slow (a Python loop per pose) and is meant
for tests and benchmarks, not for online queries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from reachability.collision import BodyModel
from reachability.kinematics import BatchChainFK


@dataclass
class IKSettings:
    """Settings of :class:`ChainIK`.

    Attributes:
        restarts: random initial configurations tried per pose.
        iterations: damped least squares steps per start.
        damping: damping lambda of the least squares step.
        max_step: largest joint step per iteration (2-norm), [rad]; keeps far targets stable.
        stall_pos: a start still this far from the target after a third of its iterations is
            abandoned for the next one, [m].
        tol_pos: position tolerance, [m].
        tol_rot: orientation tolerance (angle of the rotation error), [rad].
    """

    restarts: int = 10
    iterations: int = 200
    damping: float = 5e-3
    max_step: float = 0.5
    stall_pos: float = 0.05
    tol_pos: float = 1e-3
    tol_rot: float = 1e-2


class ChainIK:
    """Inverse kinematics of ``kin``'s chain on a pinocchio model reduced to the chain's joints.

    Args:
        model: the full pinocchio model.
        kin: the chain's kinematics (names, limits).
        body: body model for the collision test of solutions; None accepts any solution.
        q_ref: posture of the locked joints (model.nq,); None: neutral. The base frame's pose does
            not matter (the error is computed relative to the base frame).
        settings: solver settings.
    """

    def __init__(
        self,
        model: pin.Model,
        kin: BatchChainFK,
        body: BodyModel | None = None,
        q_ref: np.ndarray | None = None,
        settings: IKSettings | None = None,
    ) -> None:
        q_ref = pin.neutral(model) if q_ref is None else np.asarray(q_ref, dtype=float)
        lock = [j for j in range(1, model.njoints) if j not in kin.joint_ids]
        self.model = pin.buildReducedModel(model, lock, q_ref)
        self.data = self.model.createData()
        self.kin = kin
        self.body = body
        self.settings = settings or IKSettings()
        self.tip = self.model.getFrameId(kin.chain.tip)
        self.base = self.model.getFrameId(kin.chain.base)
        self.idx_q = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in kin.chain.joints])
        if self.model.nq != kin.nq:
            raise ValueError(f"reduced model has nq={self.model.nq}, expected the chain's {kin.nq}")

    def _q_full(self, q: np.ndarray) -> np.ndarray:
        out = np.empty(self.model.nq)
        out[self.idx_q] = q
        return out

    def tip_in_base(self, q: np.ndarray) -> pin.SE3:
        """Tip pose in the base frame for chain configuration ``q`` (nq,)."""
        pin.framesForwardKinematics(self.model, self.data, self._q_full(q))
        return self.data.oMf[self.base].actInv(self.data.oMf[self.tip])

    def solve(self, target_in_base: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """A collision-free chain configuration (nq,) [rad] that reaches the pose, or None.

        Args:
            target_in_base: tip pose in the base frame, (4, 4).
            rng: source of the random restarts.
        """
        s = self.settings
        target = pin.SE3(np.asarray(target_in_base, dtype=float))
        m, d = self.model, self.data
        lo, hi = m.lowerPositionLimit, m.upperPositionLimit
        eye6 = np.eye(6) * s.damping**2
        for _ in range(s.restarts):
            q = rng.uniform(lo, hi)
            for it in range(s.iterations):
                pin.framesForwardKinematics(m, d, q)
                cur = d.oMf[self.base].actInv(d.oMf[self.tip])
                err = pin.log6(cur.actInv(target)).vector  # in the tip frame
                if np.linalg.norm(err[:3]) < s.tol_pos and np.linalg.norm(err[3:]) < s.tol_rot:
                    qc = q[self.idx_q]
                    if self.body is None or not self.body.collides(self.kin.joint_frames(qc[None]))[0]:
                        return qc
                    break  # a colliding solution: try another start
                if it == s.iterations // 3 and np.linalg.norm(err[:3]) > s.stall_pos:
                    break  # far off after a third of the budget: a local minimum, restart
                pin.computeJointJacobians(m, d, q)
                jac = pin.getFrameJacobian(m, d, self.tip, pin.LOCAL)
                # The base frame hangs from a locked joint, so the world-relative Jacobian is the
                # base-relative one.
                dq = jac.T @ np.linalg.solve(jac @ jac.T + eye6, err)
                norm = np.linalg.norm(dq)
                if norm > s.max_step:
                    dq *= s.max_step / norm
                q = np.clip(q + dq, lo, hi)
        return None

    def reachable(self, targets_in_base: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Whether IK finds a collision-free solution for each pose (N, 4, 4): (N,) bool."""
        return np.array([self.solve(t, rng) is not None for t in np.asarray(targets_in_base)], dtype=bool)
