"""Passivity-based whole-body balancing controller (paper Sec. V; Henze, Roa, Ott 2016).

The controller is a pure object: :meth:`BalancingController.compute` reads a robot state (pinocchio
convention) and targets and returns joint torques. It never steps, forwards or writes a simulator.

Coordinates. The base of the dynamics is the CoM frame C: origin at the CoM x_c, orientation of the
pelvis. With v_c = (xdot_c, omega) the end-effector twists are (eqs. 4-5)

    v_i = Ad_i v_c + J_i qdot,   Ad_i = [[I, -[p_i - x_c]x], [0, I]],
    J_i = [[J_i,lin - J_com], [J_i,ang]]   (joint columns; J_com the CoM Jacobian's joint part),

so gravity acts on x_c alone: (m g0, 0) in eq. (3), no joint gravity torque.

Control law.
    1. CoM compliance (a 6-D spring-damper on C):
           F_c = [K_c (x_c - x_c^d) + D_c (xdot_c - xdot_c^d);  K_r e_R + D_r (omega - omega^d)],
       e_R = log(R R_d^T) the pelvis orientation error in world axes.
    2. Interaction compliance for each hand: F_int = [K_h (p - p_d) + D_h (pdot - pdot_d); ...].
    3. Wrench distribution (eqs. 6-8, :mod:`controllers.wrench_qp`): foot wrenches F_bal with
           Ad_bal^T F_bal + Ad_int^T F_int = m g0 - F_c                                   (7)
       and the contact model of each foot.
    4. Joint torques (eq. 9, with the paper's sign typo fixed as in TORO_SPEC.md):
           tau = -J^T F - N tau_null,   tau_null = K_n (q - q_d) + D_n qdot,
       F = (F_bal, F_int) the wrenches the environment exerts on the robot, N the (dynamically
       consistent or static) null-space projector of the stacked J.
    5. Torques clipped to the drive limits; the CoM validity check (is the CoM inside the support
       polygon with a margin) is :func:`controllers.support.com_is_valid` for the planner.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from controllers.config import BalancingConfig
from controllers.wrench_qp import WRENCH, WrenchQP, WrenchSolution, WrenchSolver, build_wrench_qp

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def skew(p: np.ndarray) -> np.ndarray:
    """Cross-product matrix [p]x, (3, 3)."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def rotation_error(rot: np.ndarray, rot_d: np.ndarray) -> np.ndarray:
    """Orientation error log(R R_d^T) in world axes, (3,) [rad]: zero when R == R_d."""
    return pin.log3(rot @ rot_d.T)


@dataclass
class RobotState:
    """What the controller reads.

    Attributes:
        q: pinocchio configuration (nq,), free-flyer quaternion (x, y, z, w).
        v: pinocchio velocity (nv,), free-flyer linear and angular velocity in the base frame.
        contacts: (k,) bool, which feet are in contact (order of ``config.feet``).
    """

    q: np.ndarray
    v: np.ndarray
    contacts: np.ndarray


@dataclass
class Targets:
    """The planner-controller interface (paper Sec. V-C): Cartesian goals for C and the hands,
    and a joint posture for the null space.

    Attributes:
        com: desired CoM position in world, (3,) [m].
        base_rot: desired orientation of the CoM frame (pelvis) in world, (3, 3).
        hands: desired TCP poses in world, one (4, 4) per hand of ``config.hands``.
        posture: desired joint angles of the actuated joints (null space), (n,) [rad].
        com_vel: desired CoM velocity, (3,) [m/s].
        base_omega: desired angular velocity of C in world, (3,) [rad/s].
        hand_vels: desired hand twists (linear, angular) in world, one (6,) per hand.
    """

    com: np.ndarray
    base_rot: np.ndarray
    hands: tuple[np.ndarray, ...]
    posture: np.ndarray
    com_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    hand_vels: tuple[np.ndarray, ...] | None = None

    def validate(self, n_hands: int, n_joints: int) -> None:
        """Raises ValueError naming the first target of wrong shape or with NaN/inf."""
        if len(self.hands) != n_hands:
            raise ValueError(f"targets.hands must hold {n_hands} pose(s), got {len(self.hands)}")
        if self.hand_vels is not None and len(self.hand_vels) != n_hands:
            raise ValueError(f"targets.hand_vels must hold {n_hands} twist(s), got {len(self.hand_vels)}")
        checks = [("com", self.com, (3,)), ("base_rot", self.base_rot, (3, 3)), ("posture", self.posture,
                  (n_joints,)), ("com_vel", self.com_vel, (3,)), ("base_omega", self.base_omega, (3,))]
        checks += [(f"hands[{i}]", h, (4, 4)) for i, h in enumerate(self.hands)]
        checks += [(f"hand_vels[{i}]", h, (6,)) for i, h in enumerate(self.hand_vels or ())]
        total = 0.0
        for name, value, shape in checks:
            if np.shape(value) != shape:
                raise ValueError(f"targets.{name} must have shape {shape}, got {np.shape(value)}")
            total += np.sum(value)  # NaN or inf anywhere makes the sum non-finite (one check per tick)
        if not np.isfinite(total):
            for name, value, _ in checks:
                if not np.all(np.isfinite(value)):
                    raise ValueError(f"targets.{name} contains NaN or inf")
            raise ValueError("targets overflow: their entries are too large to be finite")


@dataclass
class ControllerInfo:
    """Diagnostics of the last :meth:`BalancingController.compute` call.

    Attributes:
        com: CoM position (3,) [m]; com_vel: (3,) [m/s].
        f_c: CoM compliance wrench (6,); f_int: hand compliance wrenches (h, 6).
        foot_wrenches: sole-frame foot wrenches (k, 6) from the QP.
        qp: the wrench-distribution problem of this tick; solution: its solution.
        tau_unclipped: torques before the drive limits (n,); saturated: whether any was clipped.
    """

    com: np.ndarray
    com_vel: np.ndarray
    f_c: np.ndarray
    f_int: np.ndarray
    foot_wrenches: np.ndarray
    qp: WrenchQP
    solution: WrenchSolution
    tau_unclipped: np.ndarray
    saturated: bool


class BalancingController:
    """The balancing controller of the paper, Sec. V.

    Args:
        model: pinocchio model of the robot (free-flyer first); joints not in
            ``config.actuated_joints`` (e.g. a servo-driven neck, locked fingers) are passive for
            the controller and get no torque.
        config: gains, weights and frame names.
        torque_limits: drive limits of the actuated joints, (n,) [N m]; None: ``model.effortLimit``.

    Example:
        >>> ctrl = BalancingController(pin_model, BalancingConfig(actuated_joints=BODY_JOINTS))
        >>> tau = ctrl.compute(RobotState(q, v, np.array([True, True])), targets)
    """

    def __init__(self, model: pin.Model, config: BalancingConfig, torque_limits: np.ndarray | None = None) -> None:
        self.model = model
        self.config = config
        self.data = model.createData()
        if model.joints[1].nv != 6:
            raise ValueError("the pinocchio model must have a free-flyer as its first joint")
        for name in config.actuated_joints:
            if not model.existJointName(name):
                raise ValueError(f"actuated joint {name!r} is not in the pinocchio model")
        self.v_idx = np.array([model.joints[model.getJointId(j)].idx_v for j in config.actuated_joints])
        self.q_idx = np.array([model.joints[model.getJointId(j)].idx_q for j in config.actuated_joints])
        self.foot_ids = [self._frame(name) for name in config.feet]
        self.hand_ids = [self._frame(name) for name in config.hands]
        self.n = len(config.actuated_joints)
        self.mass = float(sum(inertia.mass for inertia in model.inertias))
        self.g0 = np.concatenate([-model.gravity.linear, np.zeros(3)])  # (0, 0, 9.81, 0, 0, 0)
        limits = model.effortLimit[self.v_idx] if torque_limits is None else np.asarray(torque_limits, float)
        if limits.shape != (self.n,) or np.any(limits <= 0):
            raise ValueError(f"torque_limits must be {self.n} positive numbers")
        self.torque_limits = limits
        k = len(self.foot_ids)
        self.qp_weights = np.tile([config.force_weight] * 3 + [config.torque_weight] * 3, k)
        self.solver = WrenchSolver(soften_weight=config.soften_weight)
        self._foot_hold: list[pin.SE3 | None] = [None] * k
        self._block = np.ix_(self.v_idx, self.v_idx)
        self._lower = np.tril_indices(self.n, -1)
        self.last: ControllerInfo | None = None

    def _frame(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise ValueError(f"frame {name!r} is not in the pinocchio model")
        return self.model.getFrameId(name)

    # --- step 1: kinematics in the CoM frame ------------------------------------------------
    def kinematics(self, q: np.ndarray) -> None:
        """Joint Jacobians, CoM and its Jacobian, and the end-effector placements at q.

        Only the frames the controller uses are updated (one joint-Jacobian pass in all).
        """
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.jacobianCenterOfMass(m, d, False)
        for fid in (*self.foot_ids, *self.hand_ids):
            pin.updateFramePlacement(m, d, fid)

    def ee_jacobians(self, fid: int) -> tuple[np.ndarray, np.ndarray]:
        """(J6, J_i): the frame's world-aligned Jacobian (6, nv) and its joint part in the CoM
        frame (6, n), eq. (5)."""
        j6 = pin.getFrameJacobian(self.model, self.data, fid, LWA)
        ji = j6[:, self.v_idx]
        ji[:3] -= self.data.Jcom[:, self.v_idx]
        return j6, ji

    def adjoint_transpose(self, p: np.ndarray) -> np.ndarray:
        """Ad_i^T (6, 6): a world-axes wrench at p to the same wrench at the CoM."""
        at = np.eye(6)
        at[3:, :3] = skew(p - self.data.com[0])
        return at

    # --- steps 2-3: compliances ---------------------------------------------------------------
    def com_wrench(self, com: np.ndarray, com_vel: np.ndarray, rot: np.ndarray, omega: np.ndarray,
                   t: Targets) -> np.ndarray:
        """F_c (6,): the CoM-frame spring-damper wrench."""
        c = self.config
        return np.concatenate([c.com_stiffness * (com - t.com) + c.com_damping * (com_vel - t.com_vel),
                               c.base_rot_stiffness * rotation_error(rot, t.base_rot)
                               + c.base_rot_damping * (omega - t.base_omega)])

    def hand_wrench(self, pose: pin.SE3, twist: np.ndarray, target: np.ndarray,
                    target_twist: np.ndarray) -> np.ndarray:
        """F_int (6,) of one interaction end-effector (world axes, at its origin)."""
        c = self.config
        f = c.hand_stiffness * (pose.translation - target[:3, 3]) + c.hand_damping * (twist[:3] - target_twist[:3])
        norm = np.sqrt(f @ f)
        if norm > c.max_hand_force:
            f *= c.max_hand_force / norm
        tau = c.hand_rot_stiffness * rotation_error(pose.rotation, target[:3, :3]) \
            + c.hand_rot_damping * (twist[3:] - target_twist[3:])
        return np.concatenate([f, tau])

    # --- step 4: wrench distribution ----------------------------------------------------------
    def wrench_problem(self, rhs: np.ndarray, contacts: np.ndarray) -> WrenchQP:
        """The QP of eqs. (6)-(8) for the current foot placements (sole-frame variables)."""
        k = len(self.foot_ids)
        grasp = np.zeros((6, WRENCH * k))
        default = np.zeros(WRENCH * k)
        n_contact = max(int(np.count_nonzero(contacts)), 1)
        com = self.data.com[0]
        for i, fid in enumerate(self.foot_ids):
            pose = self.data.oMf[fid]
            r = pose.rotation
            # Ad_i^T blockdiag(R_i, R_i) = [[R, 0], [[p - c]x R, R]]
            col = WRENCH * i
            grasp[:3, col : col + 3] = r
            grasp[3:, col + 3 : col + 6] = r
            grasp[3:, col : col + 3] = skew(pose.translation - com) @ r
            if contacts[i]:  # default: the weight shared equally, as a pure normal force
                default[col : col + 3] = r.T @ (self.mass * self.g0[:3] / n_contact)
        return build_wrench_qp(grasp, rhs, default, self.qp_weights, self.config.contact, contacts)

    # --- step 5: torques ----------------------------------------------------------------------
    def project_null(self, jac: np.ndarray, tau0: np.ndarray) -> np.ndarray:
        """N tau0 (n,) of eq. (9) for the stacked J (r, n), without forming N.

        Dynamically consistent: N = I - J^T (J W J^T)^-1 J W with W the actuated block of M^-1
        (the joint accelerations a joint torque causes on the floating base); static: W = I.
        Both leave no static wrench at the end-effectors (J^+T N = 0 in their metric).
        """
        if self.config.dynamic_projector:
            w = self._minv
            wt = w @ tau0
            wjt = w @ jac.T
            return tau0 - jac.T @ np.linalg.solve(jac @ wjt, jac @ wt)
        return tau0 - jac.T @ np.linalg.solve(jac @ jac.T, jac @ tau0)

    def _update_minv(self, q: np.ndarray) -> None:
        minv = pin.computeMinverse(self.model, self.data, q)[self._block]  # upper triangle is valid
        minv[self._lower] = minv.T[self._lower]
        self._minv = minv

    def compute(self, state: RobotState, targets: Targets) -> np.ndarray:
        """Joint torques of the actuated joints, (n,) [N m], always finite and within the limits.

        Raises:
            ValueError: a state or target of wrong shape or with NaN/inf.
        """
        m, d, c = self.model, self.data, self.config
        q, v = state.q, state.v
        contacts = np.asarray(state.contacts, dtype=bool)
        if q.shape != (m.nq,) or v.shape != (m.nv,) or not np.isfinite(q.sum() + v.sum()):
            raise ValueError(f"state.q must be finite with shape ({m.nq},) and state.v with shape ({m.nv},)")
        if contacts.shape != (len(self.foot_ids),):
            raise ValueError(f"state.contacts must have shape ({len(self.foot_ids)},)")
        targets.validate(len(self.hand_ids), self.n)

        self.kinematics(q)
        if c.dynamic_projector:
            self._update_minv(q)
        com = d.com[0].copy()
        com_vel = d.Jcom @ v
        base_rot = d.oMi[1].rotation
        f_c = self.com_wrench(com, com_vel, base_rot, base_rot @ v[3:6], targets)

        rhs = self.mass * self.g0 - f_c
        comp_rows, comp_wrenches, contact_rows = [], [], []
        hand_vels = targets.hand_vels or (None,) * len(self.hand_ids)
        for fid, target, tvel in zip(self.hand_ids, targets.hands, hand_vels, strict=True):
            j6, ji = self.ee_jacobians(fid)
            w = self.hand_wrench(d.oMf[fid], j6 @ v, target, _ZERO6 if tvel is None else tvel)
            rhs -= self.adjoint_transpose(d.oMf[fid].translation) @ w
            comp_rows.append(ji)
            comp_wrenches.append(w)
        f_int = np.array(comp_wrenches).reshape(-1, 6)
        for i, fid in enumerate(self.foot_ids):
            j6, ji = self.ee_jacobians(fid)
            if contacts[i]:
                self._foot_hold[i] = None
                contact_rows.append((i, ji))
            else:  # a foot out of contact holds the pose where it left the ground, like a hand
                if self._foot_hold[i] is None:
                    self._foot_hold[i] = d.oMf[fid].homogeneous.copy()
                w = self.hand_wrench(d.oMf[fid], j6 @ v, self._foot_hold[i], _ZERO6)
                rhs -= self.adjoint_transpose(d.oMf[fid].translation) @ w
                comp_rows.append(ji)
                comp_wrenches.append(w)

        qp = self.wrench_problem(rhs, contacts)
        sol = self.solver.solve(qp)
        foot_w = sol.x.reshape(-1, WRENCH)
        tau = np.zeros(self.n)
        for i, ji in contact_rows:
            r = d.oMf[self.foot_ids[i]].rotation
            tau -= ji.T @ np.concatenate([r @ foot_w[i, :3], r @ foot_w[i, 3:]])
        for ji, w in zip(comp_rows, comp_wrenches, strict=True):
            tau -= ji.T @ w

        jac = np.vstack([ji for _, ji in contact_rows] + comp_rows)
        dq = v[self.v_idx]
        tau_null = c.null_stiffness * (q[self.q_idx] - targets.posture) + c.null_damping * dq
        tau -= self.project_null(jac, tau_null) + c.joint_damping * dq
        clipped = np.clip(tau, -self.torque_limits, self.torque_limits)
        self.last = ControllerInfo(com=com, com_vel=com_vel, f_c=f_c, f_int=f_int, foot_wrenches=foot_w, qp=qp,
                                   solution=sol, tau_unclipped=tau, saturated=bool(np.any(clipped != tau)))
        return clipped


_ZERO6 = np.zeros(6)
