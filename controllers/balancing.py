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

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pinocchio as pin

from controllers import _dynamics, _kernels
from controllers.config import BalancingConfig
from controllers.wrench_qp import INFEASIBLE_MARGIN, WRENCH, WrenchQP, WrenchSolution, WrenchSolver, build_wrench_qp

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
        foot_forces: measured normal forces of the feet (k,) [N] (TORO's ankle force/torque
            sensors; in simulation the contact forces), or None. Needed only under a contact plan
            while a foot lands (touchdown detection, :class:`FootTarget`).
    """

    q: np.ndarray
    v: np.ndarray
    contacts: np.ndarray
    foot_forces: np.ndarray | None = None


@dataclass
class FootTarget:
    """One foot's part of a contact plan for one tick (walking). The defaults are a standing foot.

    Under a plan a foot is in the wrench distribution only while it is planned in stance, has
    landed, the simulator (or robot) reports its contact, and its load is above zero. It has landed
    from the start; a planned swing un-lands it, and it lands again on the first tick it is planned
    in stance, touches, carries at least ``ContactModel.touchdown_force`` (``RobotState.foot_forces``)
    and is within ``ContactModel.touchdown_height`` of its target pose's height: touchdown is
    detected from force and position, not from the clock.

    Attributes:
        swing: planned in swing: out of the wrench distribution even while it still touches.
        load: load bound in [0, 1]: the foot's normal force f_z <= load ``ContactModel.f_max``; a plan
            ramps it to zero before lift-off and up after touchdown, so loads change continuously.
            The default distribution shares the weight in proportion to the loads, and a lightly
            loaded foot's QP weights grow as 1 / load (relative to the most loaded foot), so that it
            takes less of every wrench component. At 0 the foot is out of the wrench distribution.
        f_min: its minimum normal force [N] in the distribution (None: ``ContactModel.f_min``),
            lowered to the load bound where that is smaller.
        pose: target pose (4, 4) of the sole in world while the foot is out of the distribution
            (swing, or landing before touchdown); None: it holds the pose where it left the ground.
        twist: feedforward twist (6,) of that target (linear, angular; world axes); None: zero.
    """

    swing: bool = False
    load: float = 1.0
    f_min: float | None = None
    pose: np.ndarray | None = None
    twist: np.ndarray | None = None


@dataclass(frozen=True)
class ContactPlan:
    """A contact plan for one tick as one array: the same plan as a tuple of :class:`FootTarget` (one per
    foot of ``config.feet``, the same rules), in the form the compiled contact plan reads
    (:func:`controllers._kernels.plan_feet`), so that a walk's compiled tick can write it and the
    controller read it without Python per foot. ``Targets.feet`` takes either; a walk keeps one and
    rewrites its values in place every tick.

    Attributes:
        values: (k, :data:`controllers._kernels.PLAN_WIDTH`) float64, one row per foot: swing (0 or 1),
            load in [0, 1], f_min [N] (a :class:`FootTarget`'s None is ``ContactModel.f_min`` here),
            has_pose and has_twist (0 or 1), the pose (4, 4) row by row, the twist (6,) (columns
            :data:`controllers._kernels.PLAN_SWING` ...).
    """

    values: np.ndarray

    def __post_init__(self) -> None:
        v = self.values
        if not (type(v) is np.ndarray and v.ndim == 2 and v.shape[1] == _kernels.PLAN_WIDTH
                and v.dtype == np.float64 and v.flags.c_contiguous):
            raise ValueError(f"ContactPlan.values must be a contiguous float64 array (k, {_kernels.PLAN_WIDTH}), "
                             f"got {getattr(v, 'shape', v)!r}")

    @classmethod
    def from_feet(cls, feet: tuple[FootTarget, ...], f_min: float) -> ContactPlan:
        """The plan of these foot targets (``f_min``: ``ContactModel.f_min`` [N], for a foot's None)."""
        rows = np.zeros((len(feet), _kernels.PLAN_WIDTH))
        for i, f in enumerate(feet):
            rows[i, : _kernels.PLAN_POSE] = (float(f.swing), f.load, f_min if f.f_min is None else f.f_min,
                                             f.pose is not None, f.twist is not None)
            if f.pose is not None:
                rows[i, _kernels.PLAN_POSE : _kernels.PLAN_TWIST] = np.asarray(f.pose, dtype=float).reshape(16)
            if f.twist is not None:
                rows[i, _kernels.PLAN_TWIST :] = np.asarray(f.twist, dtype=float).reshape(6)
        return cls(rows)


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
        com_acc: CoM acceleration feedforward (3,) [m/s^2]: the feet provide m (g + com_acc) minus
            the compliance wrench, so that a walking controller's desired CoM force (e.g. a DCM
            tracking law's) is realized by the wrench distribution.
        feet: the contact plan, one :class:`FootTarget` per foot of ``config.feet`` or a
            :class:`ContactPlan`; None (standing): every foot the simulator reports in contact is in the
            wrench distribution.
    """

    com: np.ndarray
    base_rot: np.ndarray
    hands: tuple[np.ndarray, ...]
    posture: np.ndarray
    com_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    hand_vels: tuple[np.ndarray, ...] | None = None
    com_acc: np.ndarray = field(default_factory=lambda: np.zeros(3))
    feet: tuple[FootTarget, ...] | ContactPlan | None = None

    def validate(self, n_hands: int, n_joints: int) -> None:
        """Raises ValueError naming the first target of wrong shape or with NaN/inf."""
        # Fast path, every tick: numpy arrays of the right shapes whose sum is finite (NaN or inf
        # anywhere makes the sum non-finite). Anything else goes through the full check, which
        # names the offending target.
        hands, vels = self.hands, self.hand_vels
        if len(hands) == n_hands and (vels is None or len(vels) == n_hands):
            total = 0.0
            ok = True
            for value, shape in ((self.com, _S3), (self.base_rot, _S33), (self.posture, (n_joints,)),
                                 (self.com_vel, _S3), (self.base_omega, _S3), (self.com_acc, _S3)):
                if type(value) is not np.ndarray or value.shape != shape:
                    ok = False
                    break
                total += _SUM(value, None)
            if ok:
                for value in hands:
                    if type(value) is not np.ndarray or value.shape != _S44:
                        ok = False
                        break
                    total += _SUM(value, None)
            if ok and vels is not None:
                for value in vels:
                    if type(value) is not np.ndarray or value.shape != _S6:
                        ok = False
                        break
                    total += _SUM(value, None)
            if ok and math.isfinite(total):
                return
        self._validate_full(n_hands, n_joints)

    def _validate_full(self, n_hands: int, n_joints: int) -> None:
        if len(self.hands) != n_hands:
            raise ValueError(f"targets.hands must hold {n_hands} pose(s), got {len(self.hands)}")
        if self.hand_vels is not None and len(self.hand_vels) != n_hands:
            raise ValueError(f"targets.hand_vels must hold {n_hands} twist(s), got {len(self.hand_vels)}")
        checks = [("com", self.com, (3,)), ("base_rot", self.base_rot, (3, 3)), ("posture", self.posture,
                  (n_joints,)), ("com_vel", self.com_vel, (3,)), ("base_omega", self.base_omega, (3,)),
                  ("com_acc", self.com_acc, (3,))]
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


_S3, _S6, _S33, _S44 = (3,), (6,), (3, 3), (4, 4)
_SUM = np.add.reduce  # without ndarray.sum's Python wrapper (called every tick)


@dataclass
class ControllerInfo:
    """Diagnostics of the last :meth:`BalancingController.compute` call.

    Attributes:
        com: CoM position (3,) [m]; com_vel: (3,) [m/s].
        f_c: CoM compliance wrench (6,); f_int: hand compliance wrenches (h, 6).
        foot_wrenches: sole-frame foot wrenches (k, 6) from the QP.
        qp: the wrench-distribution problem of this tick (a property); solution: its solution.
        qp_source: that problem, or a function without arguments that builds it (from copies of its
            tick's buffers; :attr:`qp` calls it once, on first access, and keeps the result). It holds
            no reference to the controller: a kept info does not keep the controller alive.
        tau_unclipped: torques before the drive limits (n,); saturated: whether any was clipped.
        in_qp: (k,) bool, the feet in the wrench distribution this tick.
    """

    com: np.ndarray
    com_vel: np.ndarray
    f_c: np.ndarray
    f_int: np.ndarray
    foot_wrenches: np.ndarray
    qp_source: WrenchQP | Callable[[], WrenchQP] = field(repr=False)
    solution: WrenchSolution
    tau_unclipped: np.ndarray
    saturated: bool
    in_qp: np.ndarray | None = None

    @property
    def qp(self) -> WrenchQP:
        """The wrench-distribution problem of this tick. Built on first access from copies of the
        tick's buffers (``qp_source`` a function of them): the walking loop reads ``com`` and
        ``in_qp`` every tick, and assembling the QP's matrices then cost more than the rest of the
        tick's Python (benchmarks/bench_controller_speed.py, the DCM walk)."""
        if callable(self.qp_source):
            self.qp_source = self.qp_source()
        return self.qp_source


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
        self.solver = WrenchSolver(soften_weight=config.soften_weight,
                                   soften_moment_weights=config.soften_moment_weights,
                                   single_support_moment_weights=config.single_support_moment_weights)
        self._block = np.ix_(self.v_idx, self.v_idx)
        self._lower = np.tril_indices(self.n, -1)
        # Buffers of the compiled tick (controllers._kernels), allocated once.
        self._k, self._h = k, len(self.hand_ids)
        n_ee = k + self._h
        self._ee_ids = (*self.foot_ids, *self.hand_ids)
        self._nq, self._nv = model.nq, model.nv
        self._ws = np.zeros(_kernels.ws_size(self.n, k, n_ee, model.nv))
        self._views = wk = _kernels.ws_views(self._ws, self.n, k, n_ee, model.nv)
        self._tau, self._x, self._foot_hold = wk.tau, wk.x, wk.hold
        wk.tau_lo[:], wk.tau_up[:], wk.mg0[:] = -self.torque_limits, self.torque_limits, self.mass * self.g0
        wk.gains[:] = _kernels.pack_gains(config, self.solver.tol, self.mass, INFEASIBLE_MARGIN)
        self._iws = np.zeros(2 * self.n + n_ee * model.nv + model.nv, dtype=np.int64)
        iw = _kernels.iws_views(self._iws, self.n, n_ee, model.nv)
        iw.idx[:] = np.concatenate([self.v_idx, self.q_idx])
        for e, fid in enumerate(self._ee_ids):  # the velocity entries that move each end-effector
            for jid in model.supports[model.frames[fid].parentJoint]:
                if jid > 0:
                    joint = model.joints[jid]
                    iw.masks[e, joint.idx_v : joint.idx_v + joint.nv] = 1
        # the rigid-body terms of a tick (controllers._dynamics, the same as pinocchio's), written in place
        self._dyn_ints, self._dyn_floats = _dynamics.model_constants(model, self._ee_ids)
        iw.dof_parent[:] = self._dyn_ints[-model.nv :]
        self._poses = np.zeros((n_ee, 4, 4))
        self._terms = (np.zeros((6, model.nv)), np.zeros((3, model.nv)), np.zeros(3), self._poses,
                       np.zeros((model.nv, model.nv)))
        self._terms_args = (self._dyn_ints, self._dyn_floats, model.njoints, *self._terms)
        self._landed = np.ones(k, dtype=bool)  # contact plan: which feet have landed (FootTarget)
        self._planned = False  # whether the last tick ran under a contact plan
        self._bounds = np.zeros((2, k))  # the plan's normal force bounds of this tick (f_min, f_max) [N]
        self._in_qp = np.zeros(k, dtype=bool)  # the plan's feet in the wrench distribution this tick
        self._no_forces = np.zeros(k)  # ContactPlan: the compiled plan's foot forces argument without forces
        self._zero_vels = np.zeros((self._h, WRENCH))
        self._hand_stack, self._vel_stack = np.zeros((self._h, 4, 4)), np.zeros((self._h, WRENCH))  # h > 1
        self._target_shapes = ((3,), (3,), (3, 3), (3,), (3,), (self.n,))
        self._patterns: dict[bytes, dict] = {}
        self._tick: tuple | None = None
        self._last: ControllerInfo | None = None
        self._targets_key: tuple | None = None  # the target objects of the last tick
        self._targets_arrays: tuple = ()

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
        # jacobianCenterOfMass(q) runs the forward kinematics and fills the joint Jacobians (data.J)
        # on its way: the same as computeJointJacobians + jacobianCenterOfMass, in one pass.
        pin.jacobianCenterOfMass(m, d, q, False)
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
        out = np.empty(6)
        out[:3] = c.com_stiffness * (com - t.com) + c.com_damping * (com_vel - t.com_vel)
        out[3:] = c.base_rot_stiffness * rotation_error(rot, t.base_rot) + c.base_rot_damping * (omega - t.base_omega)
        return out

    def hand_wrench(self, pose: pin.SE3, twist: np.ndarray, target: np.ndarray,
                    target_twist: np.ndarray) -> np.ndarray:
        """F_int (6,) of one interaction end-effector (world axes, at its origin)."""
        c = self.config
        return _spring_damper(pose, twist, target, target_twist, (c.hand_stiffness, c.hand_damping,
                              c.hand_rot_stiffness, c.hand_rot_damping), c.max_hand_force)

    def foot_wrench(self, pose: pin.SE3, twist: np.ndarray, target: np.ndarray,
                    target_twist: np.ndarray) -> np.ndarray:
        """The compliance wrench (6,) of a foot that follows a :class:`FootTarget` pose out of the
        wrench distribution (world axes, at the sole), with the foot gains of the configuration."""
        c = self.config
        return _spring_damper(pose, twist, target, target_twist, (c.foot_stiffness, c.foot_damping,
                              c.foot_rot_stiffness, c.foot_rot_damping), c.max_foot_force)

    # --- step 4: wrench distribution ----------------------------------------------------------
    def wrench_problem(self, rhs: np.ndarray, contacts: np.ndarray, bounds: np.ndarray | None = None) -> WrenchQP:
        """The QP of eqs. (6)-(8) for the current foot placements (sole-frame variables).

        bounds: under a contact plan, the feet's normal force bounds (2, k) [N] (f_min, f_max); the
        default distribution then shares the weight in proportion to f_max, and each foot's cost
        weights are scaled by max(f_max) / f_max over the feet in contact.
        """
        k = len(self.foot_ids)
        grasp = np.zeros((6, WRENCH * k))
        default = np.zeros(WRENCH * k)
        n_contact = max(int(np.count_nonzero(contacts)), 1)
        if bounds is None:
            shares = np.full(k, 1.0 / n_contact)
        else:  # no foot in contact: no share is used
            shares = bounds[1] * contacts / (float(bounds[1] @ contacts) or 1.0)
        com = self.data.com[0]
        for i, fid in enumerate(self.foot_ids):
            pose = self.data.oMf[fid]
            r = pose.rotation
            # Ad_i^T blockdiag(R_i, R_i) = [[R, 0], [[p - c]x R, R]]
            col = WRENCH * i
            grasp[:3, col : col + 3] = r
            grasp[3:, col + 3 : col + 6] = r
            grasp[3:, col : col + 3] = skew(pose.translation - com) @ r
            if contacts[i]:  # default: the weight shared (equally without a plan), as a pure normal force
                default[col : col + 3] = r.T @ (self.mass * self.g0[:3] * shares[i])
        if bounds is None:
            return build_wrench_qp(grasp, rhs, default, self.qp_weights, self.config.contact, contacts)
        scale = np.where(contacts, bounds[1][contacts].max() / bounds[1], 1.0) if contacts.any() else np.ones(k)
        return build_wrench_qp(grasp, rhs, default, self.qp_weights * np.repeat(scale, WRENCH), self.config.contact,
                               contacts, *bounds, single_support=_single_support(contacts, bounded=True))

    # --- step 5: torques ----------------------------------------------------------------------
    def project_null(self, jac: np.ndarray, tau0: np.ndarray) -> np.ndarray:
        """N tau0 (n,) of eq. (9) for the stacked J (r, n), without forming N.

        Dynamically consistent: N = I - J^T (J W J^T)^-1 J W with W the actuated block of M^-1
        (the joint accelerations a joint torque causes on the floating base), M^-1 of the last
        :meth:`compute` (or :meth:`_update_minv`); static: W = I. Both leave no static wrench at
        the end-effectors (J^+T N = 0 in their metric). This is the reference form;
        :meth:`compute` evaluates the same expression with fewer operations.
        """
        if self.config.dynamic_projector:
            minv = self.data.Minv[self._block]  # upper triangle is valid
            minv[self._lower] = minv.T[self._lower]
            wt = minv @ tau0
            wjt = minv @ jac.T
            return tau0 - jac.T @ np.linalg.solve(jac @ wjt, jac @ wt)
        return tau0 - jac.T @ np.linalg.solve(jac @ jac.T, jac @ tau0)

    def _update_minv(self, q: np.ndarray) -> None:
        """M^-1 at q into ``self.data.Minv`` (upper triangle) for :meth:`project_null`."""
        pin.computeMinverse(self.model, self.data, q)

    def compute(self, state: RobotState, targets: Targets) -> np.ndarray:
        """Joint torques of the actuated joints, (n,) [N m], always finite and within the limits.

        The steps are those of the methods above (kinematics, :meth:`com_wrench`,
        :meth:`hand_wrench`, :meth:`wrench_problem`, eq. 9 with :meth:`project_null`), assembled
        with the end-effector Jacobians stacked once: rows ``6 i : 6 i + 6`` of the stack are the
        feet, then the hands. Every foot has a row block, whether its wrench comes from the QP (in
        contact) or from its compliance (lifted: toward its :class:`FootTarget` pose, or holding
        its lift-off pose), so eq. (9) is one product ``tau = -J^T F`` over the stack and the
        null-space projector always sees the same J.

        The kinematics, the Jacobians and the factors of M (pinocchio's quantities of the methods
        above, from the same model) are one compiled call (:mod:`controllers._dynamics`), the
        arithmetic after them another (:mod:`controllers._kernels`), and piqp solves the wrench QP on
        the ticks where its closed-form minimum violates the contact model.

        Raises:
            ValueError: a state or target of wrong shape or with NaN/inf, or a bad contact plan.
        """
        m = self.model
        q, v = state.q, state.v
        contacts = state.contacts
        if not (isinstance(contacts, np.ndarray) and contacts.dtype == bool):
            contacts = np.asarray(contacts, dtype=bool)
        if (type(q) is not np.ndarray or type(v) is not np.ndarray or q.shape != (self._nq,)
                or v.shape != (self._nv,) or q.dtype != np.float64 or v.dtype != np.float64):
            q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
            if q.shape != (self._nq,) or v.shape != (self._nv,):
                raise ValueError(f"state.q must be finite with shape ({m.nq},) and state.v with shape ({m.nv},)")
        if contacts.shape != (self._k,):
            raise ValueError(f"state.contacts must have shape ({self._k},)")
        t = self._kernel_targets(targets)

        jac, jcom, com, poses, ld = self._terms  # :meth:`kinematics` and M's factors, compiled
        _dynamics.terms(q, *self._terms_args)
        bounds = None
        if targets.feet is not None:
            if type(targets.feet) is ContactPlan:
                contacts, bounds = self._plan_rows(targets.feet, state, contacts)
            else:
                contacts, bounds = self._plan(targets.feet, state, contacts)
        elif self._planned:
            self._end_plan()
        pattern = self._patterns.get(contacts.tobytes() + (b"" if bounds is None else b"b")) \
            or self._pattern(contacts, bounds is not None)
        pat = pattern["pat"] if bounds is None else self._bounded_pattern(pattern, contacts, bounds)
        code = _kernels.tick(q, v, contacts, jac, jcom, com, poses, ld, *t, self._ws, self._iws, pat)
        qp = None
        if code == _kernels.TICK_NEEDS_QP or code == _kernels.TICK_INFEASIBLE:
            wk = self._views
            qp = self._qp_from_buffers(pattern, pat, wk.default, wk.grasp, wk.rhs)
            solution = self.solver.solve(qp, closed_form=False,
                                         feasible=False if code == _kernels.TICK_INFEASIBLE else None)
            self._x[:] = solution.x
            _kernels.finish(q, v, contacts, poses, ld, t[-1], self._ws, self._iws)
        elif code == _kernels.TICK_BAD_STATE:
            raise ValueError(f"state.q must be finite with shape ({m.nq},) and state.v with shape ({m.nv},)")
        elif code == _kernels.TICK_BAD_TARGETS:
            targets._validate_full(self._h, self.n)  # names the target
            self._validate_feet(targets.feet or ())
            raise ValueError("targets contain NaN or inf")
        else:
            solution = None
        self._tick = (com.copy(), pattern, pat, solution, contacts.copy(), qp)
        self._last = None
        return self._tau.copy()

    # --- walking: the contact plan ------------------------------------------------------------
    def _plan(self, feet: tuple[FootTarget, ...], state: RobotState,
              touching: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The feet in the wrench distribution under a contact plan (:class:`FootTarget`), and their
        normal force bounds (2, k) [N] (f_min, f_max); writes the targets of the feet out of it.

        Args:
            feet: the plan, one per foot.
            state: the state (its ``foot_forces`` for touchdown).
            touching: (k,) which feet the simulator reports in contact.
        """
        k, cm, wk = self._k, self.config.contact, self._views
        if len(feet) != k:
            raise ValueError(f"targets.feet must hold {k} FootTarget(s), one per config.feet, got {len(feet)}")
        for f in feet:  # all(f.swing ...) without a generator: this runs every tick
            if not f.swing:
                break
        else:
            raise ValueError("targets.feet plans every foot in swing: at least one foot must stand")
        in_qp, bounds, landed = self._in_qp, self._bounds, self._landed
        mode, target, target_twist = wk.foot_mode, wk.foot_target, wk.foot_twist
        f_min_default, f_max_full = cm.f_min, cm.f_max
        for i, f in enumerate(feet):
            load = f.load
            if not 0.0 <= load <= 1.0:  # NaN fails too
                raise ValueError(f"targets.feet[{i}].load must lie in [0, 1], got {f.load!r}")
            f_min = f_min_default if f.f_min is None else f.f_min
            if not (f_min >= 0.0 and math.isfinite(f_min)):
                raise ValueError(f"targets.feet[{i}].f_min must be a finite force >= 0 N or None, got {f.f_min!r}")
            # shapes here, finiteness in the kernel (TICK_BAD_TARGETS names them through _validate_feet)
            pose, twist = f.pose, f.twist
            if pose is None:
                mode[i] = 0.0
            else:
                mode[i] = 1.0
                target[i] = pose if type(pose) is np.ndarray and pose.shape == _S44 else \
                    _finite(pose, _S44, f"targets.feet[{i}].pose")
            if twist is None:
                target_twist[i] = 0.0
            else:
                target_twist[i] = twist if type(twist) is np.ndarray and twist.shape == _S6 else \
                    _finite(twist, _S6, f"targets.feet[{i}].twist")
            if f.swing:
                landed[i] = False
            elif not landed[i]:
                landed[i] = self._touchdown(i, state, touching, pose)
            in_qp[i] = landed[i] and touching[i] and load > 0.0
            f_max = load * f_max_full
            bounds[1, i] = f_max
            bounds[0, i] = f_min if f_min < f_max else f_max
        self._planned = True
        return in_qp, bounds

    def _plan_rows(self, plan: ContactPlan, state: RobotState, touching: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_plan` for a :class:`ContactPlan`: one compiled call (:func:`controllers._kernels.plan_feet`),
        the same errors."""
        k, cm, wk = self._k, self.config.contact, self._views
        rows = plan.values
        if len(rows) != k:
            raise ValueError(f"targets.feet must hold {k} foot row(s), one per config.feet, got {len(rows)}")
        forces = state.foot_forces
        has_forces = forces is not None and np.shape(forces) == (k,)
        forces = np.asarray(forces, dtype=float) if has_forces else self._no_forces
        code, i = _kernels.plan_feet(rows, touching, forces, has_forces, self._poses, cm.touchdown_force,
                                     cm.touchdown_height, cm.f_max, self._landed, self._in_qp, self._bounds,
                                     wk.foot_mode, wk.foot_target, wk.foot_twist)
        if code != _kernels.PLAN_OK:
            if code == _kernels.PLAN_ALL_SWING:
                raise ValueError("targets.feet plans every foot in swing: at least one foot must stand")
            if code == _kernels.PLAN_BAD_LOAD:
                raise ValueError(f"targets.feet[{i}].load must lie in [0, 1], got {rows[i, _kernels.PLAN_LOAD]!r}")
            if code == _kernels.PLAN_BAD_F_MIN:
                raise ValueError(f"targets.feet[{i}].f_min must be a finite force >= 0 N, "
                                 f"got {rows[i, _kernels.PLAN_F_MIN]!r}")
            raise ValueError(f"a landing foot needs state.foot_forces, the measured normal forces ({k},) [N], "
                             "to detect its touchdown")
        self._planned = True
        return self._in_qp, self._bounds

    def _validate_feet(self, feet: tuple[FootTarget, ...] | ContactPlan) -> None:
        """Raises ValueError naming a foot target with NaN or inf."""
        if type(feet) is ContactPlan:
            feet = tuple(FootTarget(pose=r[_kernels.PLAN_POSE : _kernels.PLAN_TWIST].reshape(4, 4)
                                    if r[_kernels.PLAN_HAS_POSE] else None,
                                    twist=r[_kernels.PLAN_TWIST :] if r[_kernels.PLAN_HAS_TWIST] else None)
                         for r in feet.values)
        for i, f in enumerate(feet):
            if f.pose is not None:
                _finite(f.pose, _S44, f"targets.feet[{i}].pose")
            if f.twist is not None:
                _finite(f.twist, _S6, f"targets.feet[{i}].twist")

    def needs_foot_forces(self, feet: tuple[FootTarget, ...] | ContactPlan | None) -> bool:
        """Whether a tick under this plan may detect a touchdown (a foot planned in stance that has
        not landed), so that its state must carry ``foot_forces``."""
        if type(feet) is ContactPlan:
            feet = feet.values
            if len(feet) != self._k:
                return False
            landed = self._landed
            for i in range(self._k):
                if not (feet[i, _kernels.PLAN_SWING] or landed[i]):
                    return True
            return False
        if feet is None or len(feet) != self._k:
            return False  # no plan, or a malformed one that compute() rejects by name
        landed = self._landed
        for i, f in enumerate(feet):
            if not (f.swing or landed[i]):
                return True
        return False

    def _touchdown(self, i: int, state: RobotState, touching: np.ndarray, target: np.ndarray | None) -> bool:
        """Whether foot i lands this tick: it touches, carries ``touchdown_force`` and is within
        ``touchdown_height`` of its target height (any height without a target)."""
        if not touching[i]:
            return False
        cm = self.config.contact
        forces = state.foot_forces
        if forces is None or np.shape(forces) != (self._k,):
            raise ValueError(f"a landing foot needs state.foot_forces, the measured normal forces ({self._k},) [N], "
                             "to detect its touchdown")
        if not float(forces[i]) >= cm.touchdown_force:
            return False
        return target is None or abs(self._poses[i, 2, 3] - float(target[2][3])) <= cm.touchdown_height

    def _end_plan(self) -> None:
        """Back to standing: every foot landed, none follows a target."""
        self._landed[:] = True
        self._views.foot_mode[:] = 0.0
        self._planned = False

    def _bounded_pattern(self, pattern: dict, in_qp: np.ndarray, bounds: np.ndarray) -> np.ndarray:
        """The pattern's constants (:class:`controllers._kernels.Pattern` layout) with this tick's
        normal force bounds, free entries and load-proportional default shares (one array per
        pattern, rewritten every tick)."""
        live = pattern["live"]
        _kernels.bound_pattern(pattern["pat"], live, pattern["bound_rows"], in_qp, bounds, self.mass * self.g0[2])
        return live

    def _kernel_targets(self, t: Targets) -> tuple[np.ndarray, ...]:
        """The targets as the kernel's float arrays, shapes checked (finiteness: in the kernel).

        Returns: (com, com_vel, base_rot, base_omega, com_acc, hands (h, 4, 4), hand_vels (h, 6),
        posture).
        """
        hands, vels = t.hands, t.hand_vels
        arrays = (t.com, t.com_vel, t.base_rot, t.base_omega, t.com_acc, t.posture)
        last = self._targets_key
        if (last is not None and arrays[0] is last[0] and arrays[1] is last[1] and arrays[2] is last[2]
                and arrays[3] is last[3] and arrays[4] is last[4] and arrays[5] is last[5] and hands is last[6]
                and vels is last[7]):
            if self._h > 1:  # the same arrays as last tick, whose values may differ: copied into the stacks
                _copy_rows(hands, self._hand_stack)
                if vels is not None:
                    _copy_rows(vels, self._vel_stack)
            return self._targets_arrays  # the same arrays as last tick (their values may differ: views)
        ok = len(hands) == self._h and (vels is None or len(vels) == self._h)
        if ok:
            for value, shape in zip(arrays, self._target_shapes, strict=True):
                if type(value) is not np.ndarray or value.shape != shape or value.dtype != np.float64:
                    ok = False
                    break
        if ok:
            for value in hands:
                if type(value) is not np.ndarray or value.shape != _S44 or value.dtype != np.float64:
                    ok = False
                    break
        if ok and vels is not None:
            for value in vels:
                if type(value) is not np.ndarray or value.shape != _S6 or value.dtype != np.float64:
                    ok = False
                    break
        if not ok:  # lists, other dtypes or wrong shapes: the full check names a wrong one
            t.validate(self._h, self.n)
            arrays = tuple(np.asarray(a, dtype=float) for a in arrays)
            hands = tuple(np.asarray(a, dtype=float) for a in hands)
            vels = None if vels is None else tuple(np.asarray(a, dtype=float) for a in vels)
        hand_arr = hands[0][None] if self._h == 1 else _copy_rows(hands, self._hand_stack)
        if vels is None:
            vel_arr = self._zero_vels
        else:
            vel_arr = vels[0][None] if self._h == 1 else _copy_rows(vels, self._vel_stack)
        com, com_vel, base_rot, base_omega, com_acc, posture = arrays
        out = com, com_vel, base_rot, base_omega, com_acc, hand_arr, vel_arr, posture
        # reusable next tick only if every array is the caller's own (not a converted copy); with several
        # hands the stacks are refreshed from the caller's arrays every tick
        self._targets_key = (*arrays, hands, vels) if ok else None
        self._targets_arrays = out
        return out

    @property
    def last_com(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The CoM (3,) [m] and CoM velocity (3,) [m/s] of the last :meth:`compute`, as ``last.com``
        and ``last.com_vel`` without assembling the rest of :attr:`last` (the walking loop reads them
        every tick); copies, None before the first."""
        if self._tick is None:
            return None
        return self._tick[0].copy(), self._views.com_vel.copy()

    @property
    def last_in_qp(self) -> np.ndarray | None:
        """``last.in_qp`` (k,) bool of the last :meth:`compute` without assembling :attr:`last`; None before
        the first."""
        return None if self._tick is None else self._tick[4].copy()

    @property
    def last_method(self) -> str | None:
        """``last.solution.method`` of the last :meth:`compute` (``"closed_form"``, ``"qp"`` or
        ``"softened"``) without assembling :attr:`last`; None before the first."""
        if self._tick is None:
            return None
        solution = self._tick[3]
        return "closed_form" if solution is None else solution.method

    @property
    def last(self) -> ControllerInfo | None:
        """Diagnostics of the last :meth:`compute` (copies; None before the first)."""
        if self._tick is None:
            return None
        if self._last is None:
            com, pattern, pat, solution, in_qp, qp = self._tick
            wk = self._views
            if solution is None:
                solution = WrenchSolution(wk.x.copy(), "closed_form", 0.0)
            if qp is None:  # the buffers the QP is built from, copied now: the next tick rewrites them
                qp = partial(_wrench_qp_from_buffers, pattern, pat if pat is pattern["pat"] else pat.copy(),
                             wk.default.copy(), wk.grasp.copy(), wk.rhs.copy(), self.qp_weights)
            k = self._k
            self._last = ControllerInfo(com=com, com_vel=wk.com_vel.copy(), f_c=wk.f_c.copy(),
                                        f_int=wk.wrenches[WRENCH * k :].reshape(self._h, WRENCH).copy(),
                                        foot_wrenches=wk.x.reshape(k, WRENCH).copy(),
                                        qp_source=qp, solution=solution,
                                        tau_unclipped=wk.tau_raw.copy(), saturated=bool((wk.tau_raw != wk.tau).any()),
                                        in_qp=in_qp)
        return self._last

    def _pattern(self, contacts: np.ndarray, bounded: bool = False) -> dict:
        """Constant parts of the wrench QP for one contact pattern (they change only with it).

        bounded: under a contact plan: every foot in contact gets an upper normal force bound, and
        ``bound_rows`` (2, k) holds the rows of the stacked inequalities that carry each foot's
        f_z lower and upper bound (filled per tick by :meth:`_bounded_pattern`); with one foot in
        contact it is a walk's single support (``single_support``: its torsion bound and softening
        weights, :class:`controllers.config.ContactModel`, :class:`controllers.config.BalancingConfig`).
        """
        key = contacts.tobytes() + (b"b" if bounded else b"")
        pattern = self._patterns.get(key)
        if pattern is None:
            k, m = self._k, WRENCH * self._k
            n_contact = max(int(np.count_nonzero(contacts)), 1)
            f_max = np.full(k, self.config.contact.f_max) if bounded else None
            single = _single_support(contacts, bounded)
            qp0 = build_wrench_qp(np.zeros((6, m)), np.zeros(6), np.zeros(m), self.qp_weights, self.config.contact,
                                  contacts, f_max=f_max, single_support=single)
            # F_def: each foot in contact carries m g / n_contact as a pure normal force, which in
            # its sole frame is R_i^T (0, 0, m g / n) = (m g / n) (row 3 of R_i)
            share = np.where(contacts, self.mass * self.g0[2] / n_contact, 0.0)
            g_all, h_all = qp0.stacked
            pat = np.zeros((3 + len(h_all), m + 1))  # layout: controllers._kernels.Pattern
            pat[0, :m] = self.qp_weights
            pat[1, :m] = qp0.x_l != qp0.x_u  # free entries (a lifted foot's are fixed to zero)
            pat[2, :m] = np.repeat(share, WRENCH)
            pat[3:, :m], pat[3:, m] = g_all, h_all
            pattern = {"contacts": contacts.copy(), "qp0": qp0, "pat": pat, "single_support": single}
            if bounded:  # stacked rows: G (10 k), then -I on the finite x_l, then I on the finite x_u
                lo, up = np.isfinite(qp0.x_l), np.isfinite(qp0.x_u)
                fz = WRENCH * np.arange(k) + 2
                pattern["bound_rows"] = np.array([qp0.G.shape[0] + np.cumsum(lo)[fz] - 1,
                                                  qp0.G.shape[0] + lo.sum() + np.cumsum(up)[fz] - 1])
                pattern["live"] = pat.copy()
            self._patterns[key] = pattern
        return pattern

    def _qp_from_buffers(self, pattern: dict, pat: np.ndarray, default: np.ndarray, grasp: np.ndarray,
                         rhs: np.ndarray) -> WrenchQP:
        """The wrench QP of a tick from the kernel's buffers (:func:`_wrench_qp_from_buffers`)."""
        return _wrench_qp_from_buffers(pattern, pat, default, grasp, rhs, self.qp_weights)


def _wrench_qp_from_buffers(pattern: dict, pat: np.ndarray, default: np.ndarray, grasp: np.ndarray,
                            rhs: np.ndarray, qp_weights: np.ndarray) -> WrenchQP:
    """The wrench QP of a tick from its default distribution, grasp map and right-hand side (the
    kernel's buffers or copies of them), the constant parts of the contact pattern and the bounds of
    its constants ``pat``, and the controller's weights ``qp_weights`` (6 k,); every array copied. A
    function, not a method: a kept :class:`ControllerInfo` builds its QP with it lazily and must not
    keep the controller alive."""
    qp0 = pattern["qp0"]
    default = default.copy()
    x_l, x_u, stacked, weights, p = qp0.x_l, qp0.x_u, qp0.stacked, qp_weights, qp0.P
    if pat is not pattern["pat"]:  # this tick's normal force bounds and weights (a contact plan)
        m = len(qp_weights)
        weights = pat[0, :m].copy()
        p = np.diag(2.0 * weights)
        x_l, x_u = x_l.copy(), x_u.copy()
        for i in np.flatnonzero(pattern["contacts"]):
            x_l[WRENCH * i + 2] = -pat[3 + pattern["bound_rows"][0, i], m]
            x_u[WRENCH * i + 2] = pat[3 + pattern["bound_rows"][1, i], m]
        stacked = (pat[3:, :m].copy(), pat[3:, m].copy())  # pat is rewritten every tick
    return WrenchQP(P=p, c=-2.0 * weights * default, A=grasp.copy(), b=rhs.copy(), G=qp0.G, h=qp0.h,
                    x_l=x_l, x_u=x_u, default=default, weights=weights, stacked=stacked,
                    single_support=pattern["single_support"])


def _copy_rows(rows: tuple[np.ndarray, ...], out: np.ndarray) -> np.ndarray:
    """out[j] = rows[j] for each j; returns out (a stack of the targets of several hands, no allocation)."""
    for j, row in enumerate(rows):
        out[j] = row
    return out


def _single_support(contacts: np.ndarray, bounded: bool) -> bool:
    """Whether a tick is a walk's single support: under a contact plan (``bounded``) with exactly one
    foot in the wrench distribution (``contacts`` (k,) bool). There the stance foot's torsion bound is
    :attr:`ContactModel.mu_torsion_single_support` and a softened problem weights its moment rows by
    :attr:`BalancingConfig.single_support_moment_weights`."""
    return bounded and int(np.count_nonzero(contacts)) == 1


def _spring_damper(pose: pin.SE3, twist: np.ndarray, target: np.ndarray, target_twist: np.ndarray,
                   gains: tuple[np.ndarray, ...], max_force: float) -> np.ndarray:
    """A Cartesian spring-damper wrench (6,) at the frame origin, world axes, its force clamped to
    max_force [N]; gains: (stiffness, damping, rotational stiffness, rotational damping), (3,) each."""
    k, d, kr, dr = gains
    out = np.empty(6)
    f = out[:3]
    f[:] = k * (pose.translation - target[:3, 3]) + d * (twist[:3] - target_twist[:3])
    norm = math.sqrt(f @ f)
    if norm > max_force:
        f *= max_force / norm
    out[3:] = kr * rotation_error(pose.rotation, target[:3, :3]) + dr * (twist[3:] - target_twist[3:])
    return out


def _finite(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    """value as a float array of the given shape; ValueError naming it if it is not, or not finite."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape or not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite with shape {shape}, got shape {arr.shape}"
                         + ("" if arr.shape != shape else " with NaN or inf"))
    return arr


_S6, _S44 = (6,), (4, 4)
