"""Compiled inner loop of :meth:`controllers.BalancingController.compute` (numba).

The controller runs at every 1 ms physics step, and its numerics are many small products
(6-vectors, 3x3 rotations, an 18 x 25 Jacobian stack): in numpy each costs a microsecond of call
overhead, more than its arithmetic. These kernels do the same maths in one compiled call per
tick; :mod:`controllers._dynamics` computes the kinematics, the Jacobians and the factors of M
before it, and piqp still solves the wrench QP when the closed form does not meet the contact
model. The reference form of every step
is the method of the same name in :mod:`controllers.balancing` (tests compare the two).

The kernels take their buffers, constants and state packed in two flat workspaces and one array per
contact pattern (a numba call costs about 0.1 us per argument); inside, named views of them
(:class:`Workspace`, :class:`IntWorkspace`, :class:`Pattern`) give every buffer its name.
Layout of the packed gains (float64), see :func:`pack_gains`::

    [0:3] com_stiffness   [3:6] com_damping   [6:9] base_rot_stiffness  [9:12] base_rot_damping
    [12:15] hand_stiffness [15:18] hand_damping [18:21] hand_rot_stiffness [21:24] hand_rot_damping
    [24] max_hand_force  [25] dynamic projector (1/0)  [26] closed-form tolerance
    [27:39] foot_stiffness, foot_damping, foot_rot_stiffness, foot_rot_damping  [39] max_foot_force
    [40] mass  [41] infeasibility margin (:data:`controllers.wrench_qp.INFEASIBLE_MARGIN`)
    [42 : 42 + n] null_stiffness, then null_damping (n), then joint_damping (n)

A compliance block (hand: offset 12, swing foot: offset 27) is stiffness, damping, rotational
stiffness, rotational damping (3 each) and the force cap.

Return codes of :func:`tick`: ``TICK_DONE`` (closed form met the contact model; torques written),
``TICK_NEEDS_QP`` (call a QP solver, then :func:`finish`), ``TICK_INFEASIBLE`` (as ``TICK_NEEDS_QP``,
and the QP has no solution: six free entries, so the closed form is eq. (7)'s only solution, and it
violates the contact model by more than the infeasibility margin: solve the softened problem),
``TICK_BAD_STATE``, ``TICK_BAD_TARGETS`` (non-finite input; nothing was written).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from controllers._dynamics import solve_lt_scaled

TICK_DONE, TICK_NEEDS_QP, TICK_BAD_STATE, TICK_BAD_TARGETS, TICK_INFEASIBLE = 0, 1, 2, 3, 4
N_GAINS_FIXED = 42
HAND_GAINS, FOOT_GAINS, MASS, INFEASIBLE = 12, 27, 40, 41  # offsets in the packed gains
_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


def pack_gains(config, closed_form_tol: float, mass: float, infeasible_margin: float) -> np.ndarray:
    """The configuration's gains, the robot's mass [kg] and the wrench QP's infeasibility margin [N or N m]
    in the layout of the module docstring, (42 + 3 n,)."""
    c = config
    return np.concatenate([c.com_stiffness, c.com_damping, c.base_rot_stiffness, c.base_rot_damping,
                           c.hand_stiffness, c.hand_damping, c.hand_rot_stiffness, c.hand_rot_damping,
                           [c.max_hand_force, 1.0 if c.dynamic_projector else 0.0, closed_form_tol],
                           c.foot_stiffness, c.foot_damping, c.foot_rot_stiffness, c.foot_rot_damping,
                           [c.max_foot_force, mass, infeasible_margin], c.null_stiffness, c.null_damping,
                           c.joint_damping]).astype(np.float64)


@njit(**_JIT)
def log3(rot: np.ndarray, out: np.ndarray) -> None:
    """out (3,) = log(rot), the rotation vector of a rotation matrix (3, 3) [rad]."""
    vx = rot[2, 1] - rot[1, 2]
    vy = rot[0, 2] - rot[2, 0]
    vz = rot[1, 0] - rot[0, 1]
    s2 = math.sqrt(vx * vx + vy * vy + vz * vz)  # 2 sin(theta)
    cos = 0.5 * (rot[0, 0] + rot[1, 1] + rot[2, 2] - 1.0)
    theta = math.atan2(0.5 * s2, cos)  # accurate at both ends, unlike acos near 0
    if theta < math.pi - 1e-3:
        # theta / (2 sin theta), its Taylor series near 0 where the quotient loses digits
        f = 0.5 + theta * theta / 12.0 if theta < 1e-4 else theta / s2
        out[0], out[1], out[2] = f * vx, f * vy, f * vz
        return
    # near pi the skew part vanishes: the axis from the symmetric part (1 - cos) a a^T
    one_c = 1.0 - cos
    best = 0
    for i in range(1, 3):
        if rot[i, i] > rot[best, best]:
            best = i
    ab = math.sqrt(max((rot[best, best] - cos) / one_c, 0.0))
    axis = np.empty(3)
    for i in range(3):
        axis[i] = ab if i == best else 0.5 * (rot[i, best] + rot[best, i]) / (one_c * ab)
    if axis[0] * vx + axis[1] * vy + axis[2] * vz < 0.0:  # the skew part's sign picks the direction
        theta = -theta
    for i in range(3):
        out[i] = theta * axis[i]


@njit(**_JIT)
def chol_solve(a: np.ndarray, b: np.ndarray) -> bool:
    """Solves a x = b for a symmetric positive definite a (n, n) in place: b (n,) becomes x.

    Only the lower triangle of a is read; a is overwritten by its Cholesky factor. False (and b
    unusable) when a is not positive definite, as LAPACK's dposv reports.
    """
    n = a.shape[0]
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        a[j, j] = d
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= a[i, k] * a[j, k]
            a[i, j] = t / d
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= a[i, k] * b[k]
        b[i] = t / a[i, i]
    for i in range(n - 1, -1, -1):
        t = b[i]
        for k in range(i + 1, n):
            t -= a[k, i] * b[k]
        b[i] = t / a[i, i]
    return True


@njit(**_JIT)
def _compliance(pose: np.ndarray, twist: np.ndarray, target: np.ndarray, target_twist: np.ndarray,
                gains: np.ndarray, g: int, out: np.ndarray) -> None:
    """out (6,): the spring-damper wrench of an end-effector at its origin, world axes
    (:meth:`BalancingController.hand_wrench`), with the compliance block of the gains at offset g
    (``HAND_GAINS`` or ``FOOT_GAINS``); the force clamped to the block's cap."""
    for a in range(3):
        out[a] = gains[g + a] * (pose[a, 3] - target[a, 3]) + gains[g + 3 + a] * (twist[a] - target_twist[a])
    norm = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
    if norm > gains[g + 12]:
        scale = gains[g + 12] / norm
        for a in range(3):
            out[a] *= scale
    err = np.empty((3, 3))
    for r in range(3):  # R R_d^T
        for s in range(3):
            err[r, s] = pose[r, 0] * target[s, 0] + pose[r, 1] * target[s, 1] + pose[r, 2] * target[s, 2]
    e = np.empty(3)
    log3(err, e)
    for a in range(3):
        out[3 + a] = gains[g + 6 + a] * e[a] + gains[g + 9 + a] * (twist[3 + a] - target_twist[3 + a])


@njit(**_JIT)
def _take_off(rhs: np.ndarray, w: np.ndarray, pose: np.ndarray, com: np.ndarray) -> None:
    """rhs -= Ad^T w: a world-axes wrench w (6,) at the frame origin moved to the CoM."""
    ax, ay, az = pose[0, 3] - com[0], pose[1, 3] - com[1], pose[2, 3] - com[2]
    fx, fy, fz = w[0], w[1], w[2]
    rhs[0] -= fx
    rhs[1] -= fy
    rhs[2] -= fz
    rhs[3] -= w[3] + ay * fz - az * fy
    rhs[4] -= w[4] + az * fx - ax * fz
    rhs[5] -= w[5] + ax * fy - ay * fx


@njit(**_JIT)
def tick(q: np.ndarray, v: np.ndarray, contacts: np.ndarray, jfull: np.ndarray, jcom: np.ndarray, com: np.ndarray,
         poses: np.ndarray, ld: np.ndarray, t_com: np.ndarray, t_com_vel: np.ndarray, t_base_rot: np.ndarray,
         t_base_omega: np.ndarray, t_com_acc: np.ndarray, t_hands: np.ndarray, t_hand_vels: np.ndarray,
         t_posture: np.ndarray, ws: np.ndarray, iws: np.ndarray, pat: np.ndarray) -> int:
    """One controller tick up to the wrench distribution, and the torques when the closed form holds.

    Args:
        q, v: pinocchio state (nq,), (nv,).
        contacts: (k,) bool, the feet in contact.
        jfull: pinocchio's joint Jacobians in world (data.J), (6, nv).
        jcom: CoM Jacobian (3, nv); com: CoM (3,) [m].
        poses: frame placements (E, 4, 4) of the E = k + h end-effectors, feet then hands.
        ld: the factors L^T D L of M (nv, nv) (:func:`controllers._dynamics.terms`), read only by
            the dynamically consistent projector.
        t_*: the targets; t_com_acc (3,) the CoM acceleration feedforward [m/s^2], t_hands (h, 4, 4),
            t_hand_vels (h, 6), t_posture (n,). The targets of feet out of the QP are in the
            workspace (``foot_target``, ``foot_twist``, ``foot_mode``).
        ws: the float workspace, :func:`ws_views` (outputs, gains, foot holds, Jacobian buffers).
        iws: the int workspace, :func:`iws_views` (joint indices, end-effector supports).
        pat: the contact pattern's constants, :func:`pattern_views` (Q, free entries, default
            shares, stacked inequalities).
    """
    k = contacts.shape[0]
    e_count = poses.shape[0]
    h = e_count - k
    n = t_posture.shape[0]
    nv = v.shape[0]
    s = 0.0
    for i in range(q.shape[0]):
        s += q[i]
    for i in range(nv):
        s += v[i]
    if not math.isfinite(s):
        return TICK_BAD_STATE
    s = t_posture.sum() + t_com.sum() + t_com_vel.sum() + t_base_rot.sum() + t_base_omega.sum() + t_com_acc.sum()
    s += t_hands.sum() + t_hand_vels.sum()
    wk = ws_views(ws, n, k, e_count, nv)
    for i in range(k):
        if wk.foot_mode[i] != 0.0:
            s += wk.foot_target[i].sum() + wk.foot_twist[i].sum()
    if not math.isfinite(s):
        return TICK_BAD_TARGETS
    iw = iws_views(iws, n, e_count, nv)
    pt = pattern_views(pat, k)

    # step 1: end-effector Jacobians, twists, and the joint part relative to the CoM (eq. 5)
    for e in range(e_count):
        px, py, pz = poses[e, 0, 3], poses[e, 1, 3], poses[e, 2, 3]
        for c in range(nv):
            if iw.masks[e, c] == 0:
                for r in range(6):
                    wk.j6[6 * e + r, c] = 0.0
                continue
            wx, wy, wz = jfull[3, c], jfull[4, c], jfull[5, c]
            wk.j6[6 * e, c] = jfull[0, c] + wy * pz - wz * py
            wk.j6[6 * e + 1, c] = jfull[1, c] + wz * px - wx * pz
            wk.j6[6 * e + 2, c] = jfull[2, c] + wx * py - wy * px
            wk.j6[6 * e + 3, c] = wx
            wk.j6[6 * e + 4, c] = wy
            wk.j6[6 * e + 5, c] = wz
    twists = np.zeros(6 * e_count)
    for r in range(6 * e_count):
        t = 0.0
        for c in range(nv):
            t += wk.j6[r, c] * v[c]
        twists[r] = t
        lin = r % 6
        for a in range(n):
            col = iw.idx[a]
            wk.jb[r, a] = wk.j6[r, col] - jcom[lin, col] if lin < 3 else wk.j6[r, col]
    for a in range(3):
        t = 0.0
        for c in range(nv):
            t += jcom[a, c] * v[c]
        wk.com_vel[a] = t
    # pelvis rotation from the free-flyer quaternion (x, y, z, w)
    qx, qy, qz, qw = q[3], q[4], q[5], q[6]
    rot = np.empty((3, 3))
    rot[0, 0] = 1 - 2 * (qy * qy + qz * qz)
    rot[0, 1] = 2 * (qx * qy - qz * qw)
    rot[0, 2] = 2 * (qx * qz + qy * qw)
    rot[1, 0] = 2 * (qx * qy + qz * qw)
    rot[1, 1] = 1 - 2 * (qx * qx + qz * qz)
    rot[1, 2] = 2 * (qy * qz - qx * qw)
    rot[2, 0] = 2 * (qx * qz - qy * qw)
    rot[2, 1] = 2 * (qy * qz + qx * qw)
    rot[2, 2] = 1 - 2 * (qx * qx + qy * qy)

    # step 2: CoM compliance F_c, and the feet's share m g0 - F_c
    err = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            err[r, c] = rot[r, 0] * t_base_rot[c, 0] + rot[r, 1] * t_base_rot[c, 1] + rot[r, 2] * t_base_rot[c, 2]
    e = np.empty(3)
    log3(err, e)
    for a in range(3):
        omega = rot[a, 0] * v[3] + rot[a, 1] * v[4] + rot[a, 2] * v[5]
        wk.f_c[a] = wk.gains[a] * (com[a] - t_com[a]) + wk.gains[3 + a] * (wk.com_vel[a] - t_com_vel[a])
        wk.f_c[3 + a] = wk.gains[6 + a] * e[a] + wk.gains[9 + a] * (omega - t_base_omega[a])
    for a in range(6):
        wk.rhs[a] = wk.mg0[a] - wk.f_c[a]
    for a in range(3):  # m a_ff: the feedforward of a CoM trajectory (zero: exactly the line above)
        wk.rhs[a] += wk.gains[MASS] * t_com_acc[a]

    # step 3: hand compliances; feet out of the QP follow their targets, or hold the pose where they
    # left the ground
    zero6 = np.zeros(6)
    for j in range(h):
        row = 6 * (k + j)
        out = wk.wrenches[row : row + 6]
        _compliance(poses[k + j], twists[row : row + 6], t_hands[j], t_hand_vels[j], wk.gains, HAND_GAINS, out)
        _take_off(wk.rhs, out, poses[k + j], com)
    for i in range(k):
        if contacts[i]:
            wk.hold_valid[i] = 0.0
            continue
        row = 6 * i
        if wk.foot_mode[i] != 0.0:
            wk.hold_valid[i] = 0.0
            _compliance(poses[i], twists[row : row + 6], wk.foot_target[i], wk.foot_twist[i], wk.gains, FOOT_GAINS,
                        wk.wrenches[row : row + 6])
            _take_off(wk.rhs, wk.wrenches[row : row + 6], poses[i], com)
            continue
        if wk.hold_valid[i] == 0.0:
            wk.hold[i] = poses[i]
            wk.hold_valid[i] = 1.0
        _compliance(poses[i], twists[row : row + 6], wk.hold[i], zero6, wk.gains, HAND_GAINS,
                    wk.wrenches[row : row + 6])
        _take_off(wk.rhs, wk.wrenches[row : row + 6], poses[i], com)

    # step 4: grasp map [[R, 0], [[p - c]x R, R]] of the soles, default distribution, closed form
    wk.grasp[:] = 0.0
    for i in range(k):
        col = 6 * i
        p0, p1, p2 = poses[i, 0, 3] - com[0], poses[i, 1, 3] - com[1], poses[i, 2, 3] - com[2]
        for c in range(3):
            r0, r1, r2 = poses[i, 0, c], poses[i, 1, c], poses[i, 2, c]
            for a in range(3):
                wk.grasp[a, col + c] = poses[i, a, c]
                wk.grasp[3 + a, col + 3 + c] = poses[i, a, c]
            wk.grasp[3, col + c] = p1 * r2 - p2 * r1
            wk.grasp[4, col + c] = p2 * r0 - p0 * r2
            wk.grasp[5, col + c] = p0 * r1 - p1 * r0
            wk.default[col + c] = pt.share[col + c] * poses[i, 2, c]  # R^T (0, 0, share): row 3 of R
            wk.default[col + 3 + c] = 0.0
    m = 6 * k
    n_free = 0
    for c in range(m):
        if pt.free[c] != 0.0:
            n_free += 1
    if n_free < 6:
        return TICK_NEEDS_QP
    x = wk.x
    x[:] = wk.default
    res = wk.rhs.copy()
    for a in range(6):
        for c in range(m):
            res[a] -= wk.grasp[a, c] * x[c]
    gram = np.zeros((6, 6))
    for a in range(6):
        for b in range(a + 1):
            t = 0.0
            for c in range(m):
                if pt.free[c] != 0.0:
                    t += wk.grasp[a, c] * wk.grasp[b, c] / pt.weights[c]
            gram[a, b] = t
    if not chol_solve(gram, res):
        return TICK_NEEDS_QP
    for c in range(m):
        if pt.free[c] != 0.0:
            t = 0.0
            for a in range(6):
                t += wk.grasp[a, c] * res[a]
            x[c] += t / pt.weights[c]
    worst = 0.0
    for r in range(pt.g_all.shape[0]):
        t = -pt.h_all[r]
        for c in range(m):
            t += pt.g_all[r, c] * x[c]
        worst = max(worst, t)
    if worst > wk.gains[26]:
        return TICK_INFEASIBLE if n_free == 6 and worst > wk.gains[INFEASIBLE] else TICK_NEEDS_QP
    finish(q, v, contacts, poses, ld, t_posture, ws, iws)
    return TICK_DONE


@njit(**_JIT)
def finish(q: np.ndarray, v: np.ndarray, contacts: np.ndarray, poses: np.ndarray, ld: np.ndarray,
           t_posture: np.ndarray, ws: np.ndarray, iws: np.ndarray) -> None:
    """Eq. (9) from the sole-frame foot wrenches in the workspace: tau = -J^T F - N tau_null, clipped.

    Arguments as in :func:`tick`, whose Jacobian stack and wrenches of this tick it reads.
    """
    k = contacts.shape[0]
    e_count = poses.shape[0]
    n = t_posture.shape[0]
    rows = 6 * e_count
    wk = ws_views(ws, n, k, e_count, v.shape[0])
    iw = iws_views(iws, n, e_count, v.shape[0])
    for i in range(k):  # sole-frame (f, tau) of the feet in contact to world axes
        if not contacts[i]:
            continue
        for a in range(3):
            f = 0.0
            t = 0.0
            for c in range(3):
                f += poses[i, a, c] * wk.x[6 * i + c]
                t += poses[i, a, c] * wk.x[6 * i + 3 + c]
            wk.wrenches[6 * i + a] = f
            wk.wrenches[6 * i + 3 + a] = t
    nul = wk.gains[N_GAINS_FIXED : N_GAINS_FIXED + n]
    dmp = wk.gains[N_GAINS_FIXED + n : N_GAINS_FIXED + 2 * n]
    jdmp = wk.gains[N_GAINS_FIXED + 2 * n : N_GAINS_FIXED + 3 * n]
    tau0 = np.empty(n)
    for a in range(n):
        t = 0.0
        for r in range(rows):
            t -= wk.wrenches[r] * wk.jb[r, a]
        wk.tau_raw[a] = t
        dq = v[iw.idx[a]]
        tau0[a] = nul[a] * (q[iw.idx[n + a]] - t_posture[a]) + dmp[a] * dq
    # N tau0 = tau0 - J^T (J W J^T)^-1 J W tau0, W the actuated block of M^-1 (or I). With
    # M^-1 = L^-1 D^-1 L^-T (controllers._dynamics), J W J^T = Z^T Z and J W tau0 = Z^T z0 for
    # [Z | z0] = D^-1/2 L^-T S^T [J^T | tau0], S^T placing the actuated entries among the nv
    if wk.gains[25] != 0.0:
        nv = v.shape[0]
        zj = np.zeros((nv, rows))
        z0 = np.zeros((nv, 1))
        for a in range(n):
            ia = iw.idx[a]
            for r in range(rows):
                zj[ia, r] = wk.jb[r, a]
            z0[ia, 0] = tau0[a]
        solve_lt_scaled(ld, iw.dof_parent, zj)
        solve_lt_scaled(ld, iw.dof_parent, z0)
        gram = np.dot(zj.T, zj)  # (6 E, 6 E); BLAS beats loops here (measured)
        y = np.dot(zj.T, z0)[:, 0]  # (6 E,) = J W tau0
    else:
        gram = np.dot(wk.jb, wk.jb.T)
        y = np.dot(wk.jb, tau0)
    x = y.copy()
    if not chol_solve(gram.copy(), x):  # a singular stack: least squares
        x = np.linalg.lstsq(gram, y)[0]
    y = x
    for a in range(n):
        t = 0.0
        for r in range(rows):
            t += y[r] * wk.jb[r, a]
        raw = wk.tau_raw[a] - (tau0[a] - t) - jdmp[a] * v[iw.idx[a]]
        wk.tau_raw[a] = raw
        wk.tau[a] = min(max(raw, wk.tau_lo[a]), wk.tau_up[a])


class Workspace(NamedTuple):
    """Views of the float workspace of the compiled tick (:func:`ws_views`), one flat array.

    Outputs of a tick: ``tau`` (n) and ``tau_raw`` (n, before the drive limits), ``f_c`` (6, the
    CoM compliance), ``wrenches`` (6 E, the stacked world-axes end-effector wrenches), ``x`` (6 k,
    the sole-frame foot wrenches), ``grasp`` (6, 6 k, the grasp map), ``rhs`` (6, the QP's
    right-hand side), ``default`` (6 k, the default distribution), ``com_vel`` (3).
    Constants written once: ``tau_lo``, ``tau_up`` (n each, the torque limits), ``mg0`` (6), ``gains``
    (:func:`pack_gains`). State: ``hold`` (k, 4, 4), the poses lifted feet hold, and ``hold_valid``
    (k, 1.0/0.0) whether each is set. Inputs of feet out of the QP: ``foot_target`` (k, 4, 4) and
    ``foot_twist`` (k, 6), the pose and twist a foot follows where ``foot_mode`` (k) is 1.0 (0.0:
    it holds its lift-off pose). Buffers: ``jb`` (6 E, n), the joint part of the stacked
    Jacobians in the CoM frame, and ``j6`` (6 E, nv), the world-aligned end-effector Jacobians
    (getFrameJacobian's LOCAL_WORLD_ALIGNED).
    """

    tau: np.ndarray
    tau_raw: np.ndarray
    f_c: np.ndarray
    wrenches: np.ndarray
    x: np.ndarray
    grasp: np.ndarray
    rhs: np.ndarray
    default: np.ndarray
    com_vel: np.ndarray
    tau_lo: np.ndarray
    tau_up: np.ndarray
    mg0: np.ndarray
    gains: np.ndarray
    hold: np.ndarray
    hold_valid: np.ndarray
    foot_target: np.ndarray
    foot_twist: np.ndarray
    foot_mode: np.ndarray
    jb: np.ndarray
    j6: np.ndarray


class IntWorkspace(NamedTuple):
    """Views of the int workspace (:func:`iws_views`): ``idx`` (2 n), the actuated joints' velocity
    then configuration indices; ``masks`` (E, nv), 1 where a velocity entry moves end-effector e;
    ``dof_parent`` (nv), the parent dof of each dof in the tree (-1 at the root), for M's factors."""

    idx: np.ndarray
    masks: np.ndarray
    dof_parent: np.ndarray


class Pattern(NamedTuple):
    """Views of a contact pattern's constants (:func:`pattern_views`): per QP entry ``weights`` (the
    diagonal of Q), ``free`` (1/0, not fixed by the bounds) and ``share`` (the default normal force
    m g / n_contact on each loaded foot's entries); the stacked inequalities ``g_all x <= h_all``."""

    weights: np.ndarray
    free: np.ndarray
    share: np.ndarray
    g_all: np.ndarray
    h_all: np.ndarray


@njit(**_JIT)
def _ws_sizes(n: int, k: int, e_count: int, nv: int) -> tuple:
    """Lengths of the :class:`Workspace` fields, in their order."""
    return (n, n, 6, 6 * e_count, 6 * k, 36 * k, 6, 6 * k, 3, n, n, 6, N_GAINS_FIXED + 3 * n, 16 * k, k,
            16 * k, 6 * k, k, 6 * e_count * n, 6 * e_count * nv)


@njit(**_JIT)
def bound_pattern(base: np.ndarray, out: np.ndarray, rows: np.ndarray, in_qp: np.ndarray, bounds: np.ndarray,
                  weight: float) -> None:
    """out = a contact pattern's array base (:class:`Pattern` layout) with per-foot normal force
    bounds (a contact plan): for each foot i in the QP, the stacked rows ``rows[:, i]`` of its f_z
    lower and upper bound get bounds[:, i] = (f_min, f_max) [N], its f_z entry is free unless the two
    are equal, its default share of the weight [N] is ``weight f_max / sum(f_max)``, and its entries'
    cost weights (Q) are scaled by ``max(f_max) / f_max``: a lightly loaded foot takes less of every
    wrench component (its CoP stays inside the sole), the most loaded foot keeps the weights of Q."""
    out[:] = base
    k = in_qp.shape[0]
    m = 6 * k
    total = 0.0
    most = 0.0
    for i in range(k):
        if in_qp[i]:
            total += bounds[1, i]
            most = max(most, bounds[1, i])
    for i in range(k):
        if not in_qp[i]:
            continue
        f_min, f_max = bounds[0, i], bounds[1, i]
        out[3 + rows[0, i], m] = -f_min
        out[3 + rows[1, i], m] = f_max
        out[1, 6 * i + 2] = 1.0 if f_min != f_max else 0.0
        for c in range(6):
            out[2, 6 * i + c] = weight * f_max / total
            out[0, 6 * i + c] = base[0, 6 * i + c] * (most / f_max)


def ws_size(n: int, k: int, e_count: int, nv: int) -> int:
    """Length of the float workspace for n joints, k feet, e_count end-effectors, nv velocities."""
    return int(sum(_ws_sizes(n, k, e_count, nv)))


@njit(**_JIT)
def ws_views(ws: np.ndarray, n: int, k: int, e_count: int, nv: int) -> Workspace:
    """The :class:`Workspace` views of the flat float workspace ws."""
    sizes = _ws_sizes(n, k, e_count, nv)
    offs = np.zeros(len(sizes) + 1, dtype=np.int64)
    for i in range(len(sizes)):
        offs[i + 1] = offs[i] + sizes[i]
    return Workspace(ws[offs[0] : offs[1]], ws[offs[1] : offs[2]], ws[offs[2] : offs[3]], ws[offs[3] : offs[4]],
                     ws[offs[4] : offs[5]], ws[offs[5] : offs[6]].reshape((6, 6 * k)), ws[offs[6] : offs[7]],
                     ws[offs[7] : offs[8]], ws[offs[8] : offs[9]], ws[offs[9] : offs[10]], ws[offs[10] : offs[11]],
                     ws[offs[11] : offs[12]], ws[offs[12] : offs[13]], ws[offs[13] : offs[14]].reshape((k, 4, 4)),
                     ws[offs[14] : offs[15]], ws[offs[15] : offs[16]].reshape((k, 4, 4)),
                     ws[offs[16] : offs[17]].reshape((k, 6)), ws[offs[17] : offs[18]],
                     ws[offs[18] : offs[19]].reshape((6 * e_count, n)),
                     ws[offs[19] : offs[20]].reshape((6 * e_count, nv)))


@njit(**_JIT)
def iws_views(iws: np.ndarray, n: int, e_count: int, nv: int) -> IntWorkspace:
    """The :class:`IntWorkspace` views of the flat int workspace iws."""
    masks_end = 2 * n + e_count * nv
    return IntWorkspace(iws[: 2 * n], iws[2 * n : masks_end].reshape((e_count, nv)), iws[masks_end : masks_end + nv])


@njit(**_JIT)
def pattern_views(pat: np.ndarray, k: int) -> Pattern:
    """The :class:`Pattern` views of a contact pattern's array (3 + m, 6 k + 1): rows 0-2 weights,
    free mask and shares; then the m stacked inequalities as rows [g_all | h_all]."""
    m = 6 * k
    return Pattern(pat[0, :m], pat[1, :m], pat[2, :m], pat[3:, :m], pat[3:, m])


#: Columns of a :class:`controllers.balancing.ContactPlan` row (one per foot): swing (0/1), load in [0, 1],
#: f_min [N], has_pose (0/1), has_twist (0/1), the pose (16, the 4 x 4 row by row), the twist (6).
PLAN_SWING, PLAN_LOAD, PLAN_F_MIN, PLAN_HAS_POSE, PLAN_HAS_TWIST, PLAN_POSE = range(6)
PLAN_TWIST = PLAN_POSE + 16
PLAN_WIDTH = PLAN_TWIST + 6
#: What :func:`plan_feet` returns first: the plan was applied, or the first problem found (the foot second).
PLAN_OK, PLAN_ALL_SWING, PLAN_BAD_LOAD, PLAN_BAD_F_MIN, PLAN_NEEDS_FORCES = range(5)


@njit(**_JIT)
def plan_feet(rows: np.ndarray, touching: np.ndarray, forces: np.ndarray, has_forces: bool, poses: np.ndarray,
              touchdown_force: float, touchdown_height: float, f_max_full: float, landed: np.ndarray,
              in_qp: np.ndarray, bounds: np.ndarray, mode: np.ndarray, target: np.ndarray,
              target_twist: np.ndarray) -> tuple[int, int]:
    """``BalancingController._plan`` compiled, for a :class:`~controllers.balancing.ContactPlan`'s rows
    (k, :data:`PLAN_WIDTH`): the feet in the wrench distribution (``in_qp``, (k,) bool), their normal force
    bounds (``bounds`` (2, k): f_min, f_max [N]), ``landed`` (k,) updated (touchdown: touching, the measured
    normal force ``forces`` (k,) [N] at least ``touchdown_force`` and the sole ``poses[i]`` (4, 4) within
    ``touchdown_height`` [m] of its target's height), and the feet's compliance targets (``mode`` (k,),
    ``target`` (k, 4, 4), ``target_twist`` (k, 6)). The same operations in the same order as the Python
    form (tests/test_contact_plan.py compares the two).

    Returns:
        (:data:`PLAN_OK`, -1), or the first problem (:data:`PLAN_ALL_SWING`, :data:`PLAN_BAD_LOAD`,
        :data:`PLAN_BAD_F_MIN`, :data:`PLAN_NEEDS_FORCES`) and its foot (the caller raises).
    """
    k = rows.shape[0]
    stands = False
    for i in range(k):
        if rows[i, PLAN_SWING] == 0.0:
            stands = True
            break
    if not stands:
        return PLAN_ALL_SWING, -1
    for i in range(k):
        load, f_min = rows[i, PLAN_LOAD], rows[i, PLAN_F_MIN]
        if not 0.0 <= load <= 1.0:
            return PLAN_BAD_LOAD, i
        if not (f_min >= 0.0 and math.isfinite(f_min)):
            return PLAN_BAD_F_MIN, i
        has_pose = rows[i, PLAN_HAS_POSE] != 0.0
        mode[i] = 1.0 if has_pose else 0.0
        if has_pose:
            for r in range(4):
                for c in range(4):
                    target[i, r, c] = rows[i, PLAN_POSE + 4 * r + c]
        for c in range(6):
            target_twist[i, c] = rows[i, PLAN_TWIST + c] if rows[i, PLAN_HAS_TWIST] != 0.0 else 0.0
        if rows[i, PLAN_SWING] != 0.0:
            landed[i] = False
        elif not landed[i] and touching[i]:
            if not has_forces:
                return PLAN_NEEDS_FORCES, i
            if forces[i] >= touchdown_force:
                landed[i] = not has_pose or abs(poses[i, 2, 3] - rows[i, PLAN_POSE + 11]) <= touchdown_height
        in_qp[i] = landed[i] and touching[i] and load > 0.0
        f_max = load * f_max_full
        bounds[1, i] = f_max
        bounds[0, i] = f_min if f_min < f_max else f_max
    return PLAN_OK, -1
