"""Compiled rigid-body terms of the controller's tick (numba): what pinocchio computed before.

Every tick the controller needs, at the configuration q of its pinocchio model: the end-effector
placements, the joint Jacobians in world (pinocchio's ``data.J``), the CoM and its Jacobian
(``jacobianCenterOfMass``), and products with M^-1 (``computeMinverse``). pinocchio's Python calls
cost about 15 us per tick for them, more than their arithmetic for a 33-dof tree. :func:`terms`
computes the same quantities in one compiled pass from constants read once from the same pinocchio
model (:func:`model_constants`: joint placements, axes, inertias, armature, frame placements), so
the model stays the one built from ``toro.xml``; tests compare every output with pinocchio.

M^-1 is never formed: :func:`terms` factors M = L^T D L along the kinematic tree (the sparse
factorization of Featherstone's "Rigid Body Dynamics Algorithms", Sec. 6.5; MuJoCo's ``mj_factorM``
is the same), and :func:`solve` applies M^-1 to a vector in O(nv depth).

Why not MuJoCo's own factor of its mass matrix (``mj_solveM``)? MuJoCo's M is that of the robot
with its finger joints free; the controller's model locks them (``Robot.pin_model``), and the
block of M^-1 for the body joints differs between the two (the fingers' inertia is no longer
rigidly attached to the hand).

Layout of the packed constants (:func:`model_constants`), per joint i of the model (universe 0
included) and per end-effector frame e::

    ints:   [4 i : 4 i + 4] kind (0 universe, 1 free flyer, 2 revolute), parent joint, idx_q, idx_v;
            then [4 nj + e] the frame's parent joint; then [4 nj + E + d] the parent dof of dof d (-1 root)
    floats: [28 i : 28 i + 28] placement in the parent (R row-major 9, p 3), axis in the joint frame (3),
            mass (1), CoM lever in the joint frame (3), rotational inertia about the CoM (9, joint frame);
            then [28 nj + 12 e : ...] the frame's placement in its joint (R 9, p 3); then armature (nv)
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numba import njit

UNIVERSE, FREE, REVOLUTE = 0, 1, 2
N_INT, N_FLOAT, N_FRAME = 4, 28, 12  # packed entries per joint, per joint, per frame
_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


def model_constants(model: pin.Model, frame_ids: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The model's constants in the layout of the module docstring: (ints, floats).

    Args:
        model: a pinocchio model whose first joint is a free flyer and the others revolute joints.
        frame_ids: the end-effector frames whose placements :func:`terms` writes, in order.

    Raises:
        ValueError: a joint of another kind (prismatic, spherical, ...).
    """
    nj, nv, n_e = model.njoints, model.nv, len(frame_ids)
    ints = np.zeros(N_INT * nj + n_e + nv, dtype=np.int64)
    floats = np.zeros(N_FLOAT * nj + N_FRAME * n_e + nv)
    data = model.createData()
    if nj < 2 or model.joints[1].nq != 7 or model.joints[1].nv != 6:
        raise ValueError("the compiled dynamics need a free flyer as the model's first joint")
    for i in range(1, nj):
        joint = model.joints[i]
        kind = FREE if i == 1 else REVOLUTE
        if kind == REVOLUTE and (joint.nq != 1 or joint.nv != 1):
            raise ValueError(f"joint {model.names[i]!r} ({joint.shortname()}) is neither the free flyer nor revolute; "
                             "the compiled dynamics handle a free-flying tree of revolute joints only")
        ints[N_INT * i : N_INT * i + 4] = kind, model.parents[i], joint.idx_q, joint.idx_v
        f = floats[N_FLOAT * i : N_FLOAT * (i + 1)]
        placement, inertia = model.jointPlacements[i], model.inertias[i]
        f[0:9], f[9:12] = placement.rotation.ravel(), placement.translation
        if kind == REVOLUTE:
            f[12:15] = _revolute_axis(model, data, i)
        f[15], f[16:19], f[19:28] = inertia.mass, inertia.lever, inertia.inertia.ravel()
    for e, fid in enumerate(frame_ids):
        frame = model.frames[fid]
        ints[N_INT * nj + e] = frame.parentJoint
        g = floats[N_FLOAT * nj + N_FRAME * e : N_FLOAT * nj + N_FRAME * (e + 1)]
        g[0:9], g[9:12] = frame.placement.rotation.ravel(), frame.placement.translation
    dof_parent = ints[N_INT * nj + n_e :]
    for i in range(1, nj):
        joint = model.joints[i]
        parent = model.parents[i]
        first = joint.idx_v
        dof_parent[first] = -1 if parent == 0 else model.joints[parent].idx_v + model.joints[parent].nv - 1
        for d in range(first + 1, first + joint.nv):
            dof_parent[d] = d - 1
    floats[N_FLOAT * nj + N_FRAME * n_e :] = model.armature
    return ints, floats


def _revolute_axis(model: pin.Model, data: pin.Data, i: int) -> np.ndarray:
    """The rotation axis of revolute joint i in its joint frame (unit (3,)), from the joint's motion at 1 rad."""
    q = pin.neutral(model)
    q[model.joints[i].idx_q] = 1.0
    pin.forwardKinematics(model, data, q)
    motion = model.jointPlacements[i].actInv(data.liMi[i])
    if np.linalg.norm(motion.translation) > 1e-12:
        raise ValueError(f"joint {model.names[i]!r} translates as it turns; not a revolute joint")
    return pin.log3(motion.rotation)


@njit(**_JIT)
def terms(q: np.ndarray, ints: np.ndarray, floats: np.ndarray, n_joints: int, jfull: np.ndarray, jcom: np.ndarray,
          com: np.ndarray, poses: np.ndarray, ld: np.ndarray) -> None:
    """The rigid-body terms at q (pinocchio convention), written into the outputs.

    Args:
        q: configuration (nq,), free flyer (x, y, z, qx, qy, qz, qw).
        ints, floats: :func:`model_constants`; n_joints: the model's njoints.
        jfull: out (6, nv): the joint Jacobians in world, at the world origin (pinocchio's ``data.J``).
        jcom: out (3, nv): the CoM Jacobian; com: out (3,): the CoM [m].
        poses: out (E, 4, 4): the end-effector frames' placements in world.
        ld: out (nv, nv): L^T D L = M (armature included), D on the diagonal and L below it (only
            the entries of a dof's ancestors are set; :func:`solve` reads just those).
    """
    nj = n_joints
    n_e = poses.shape[0]
    rot = np.zeros((nj, 3, 3))
    pos = np.zeros((nj, 3))
    axis = np.zeros((nj, 3))
    rj, rq, ri = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    lev = np.empty(3)
    for a in range(3):
        rot[0, a, a] = 1.0
    # forward kinematics: oMi = oMi[parent] * jointPlacement * joint motion
    for i in range(1, nj):
        b = N_INT * i
        kind, parent = ints[b], ints[b + 1]
        f = floats[N_FLOAT * i : N_FLOAT * (i + 1)]
        rp, pp = rot[parent], pos[parent]
        for r in range(3):
            for c in range(3):
                rj[r, c] = rp[r, 0] * f[c] + rp[r, 1] * f[3 + c] + rp[r, 2] * f[6 + c]
            pos[i, r] = pp[r] + rp[r, 0] * f[9] + rp[r, 1] * f[10] + rp[r, 2] * f[11]
        if kind == FREE:
            iq = ints[b + 2]
            _quat_matrix(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6], rq)
            for r in range(3):
                pos[i, r] += rj[r, 0] * q[iq] + rj[r, 1] * q[iq + 1] + rj[r, 2] * q[iq + 2]
        else:
            _axis_angle(f[12], f[13], f[14], q[ints[b + 2]], rq)
            for r in range(3):
                axis[i, r] = rj[r, 0] * f[12] + rj[r, 1] * f[13] + rj[r, 2] * f[14]
        for r in range(3):
            for c in range(3):
                rot[i, r, c] = rj[r, 0] * rq[0, c] + rj[r, 1] * rq[1, c] + rj[r, 2] * rq[2, c]
    # the end-effector frames
    fb = N_FLOAT * nj
    for e in range(n_e):
        j = ints[N_INT * nj + e]
        g = floats[fb + N_FRAME * e : fb + N_FRAME * (e + 1)]
        for r in range(3):
            for c in range(3):
                poses[e, r, c] = rot[j, r, 0] * g[c] + rot[j, r, 1] * g[3 + c] + rot[j, r, 2] * g[6 + c]
            poses[e, r, 3] = pos[j, r] + rot[j, r, 0] * g[9] + rot[j, r, 1] * g[10] + rot[j, r, 2] * g[11]
            poses[e, 3, r] = 0.0
        poses[e, 3, 3] = 1.0
    # motion subspaces in world at the world origin (data.J): revolute (p x a, a); free flyer
    # (R, 0) for the body-frame linear velocity and ([p]x R, R) for the angular one
    for i in range(1, nj):
        b = N_INT * i
        iv = ints[b + 3]
        p = pos[i]
        if ints[b] == FREE:
            for k in range(3):
                for r in range(3):
                    jfull[r, iv + k] = rot[i, r, k]
                    jfull[3 + r, iv + k] = 0.0
                    jfull[3 + r, iv + 3 + k] = rot[i, r, k]
                cx, cy, cz = rot[i, 0, k], rot[i, 1, k], rot[i, 2, k]
                jfull[0, iv + 3 + k] = p[1] * cz - p[2] * cy
                jfull[1, iv + 3 + k] = p[2] * cx - p[0] * cz
                jfull[2, iv + 3 + k] = p[0] * cy - p[1] * cx
        else:
            ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
            jfull[0, iv] = p[1] * az - p[2] * ay
            jfull[1, iv] = p[2] * ax - p[0] * az
            jfull[2, iv] = p[0] * ay - p[1] * ax
            jfull[3, iv], jfull[4, iv], jfull[5, iv] = ax, ay, az
    # composite inertias of the subtrees about ref (the base), world axes: mass, first moment h,
    # rotational inertia (the sum of R I R^T - m [c]x [c]x)
    ref = pos[1].copy()
    mass = np.zeros(nj)
    h = np.zeros((nj, 3))
    ibar = np.zeros((nj, 3, 3))
    for i in range(1, nj):
        f = floats[N_FLOAT * i : N_FLOAT * (i + 1)]
        m = f[15]
        for r in range(3):
            lev[r] = pos[i, r] - ref[r] + rot[i, r, 0] * f[16] + rot[i, r, 1] * f[17] + rot[i, r, 2] * f[18]
        for r in range(3):
            for s in range(3):
                ri[r, s] = rot[i, r, 0] * f[19 + s] + rot[i, r, 1] * f[22 + s] + rot[i, r, 2] * f[25 + s]
        cc = lev[0] * lev[0] + lev[1] * lev[1] + lev[2] * lev[2]
        for r in range(3):
            for s in range(3):
                t = rot[i, s, 0] * ri[r, 0] + rot[i, s, 1] * ri[r, 1] + rot[i, s, 2] * ri[r, 2]
                ibar[i, r, s] = t + m * ((cc if r == s else 0.0) - lev[r] * lev[s])
            h[i, r] = m * lev[r]
        mass[i] = m
    for i in range(nj - 1, 1, -1):
        parent = ints[N_INT * i + 1]
        mass[parent] += mass[i]
        for r in range(3):
            h[parent, r] += h[i, r]
            for s in range(3):
                ibar[parent, r, s] += ibar[i, r, s]
    total = mass[1]
    for r in range(3):
        com[r] = ref[r] + h[1, r] / total
    # CoM Jacobian and the mass matrix (CRBA): a dof's motion (v at ref, w) moves its subtree;
    # J_com[:, d] = (m v + w x h) / M, and M[d', d] = S_d' . (I_sub S_d) for d' on d's path
    ld[:, :] = 0.0
    dof_parent = ints[N_INT * nj + n_e :]
    arm = floats[fb + N_FRAME * n_e :]
    for i in range(1, nj):
        b = N_INT * i
        iv = ints[b + 3]
        count = 6 if ints[b] == FREE else 1
        m, hi, ii = mass[i], h[i], ibar[i]
        for d in range(iv, iv + count):
            wx, wy, wz = jfull[3, d], jfull[4, d], jfull[5, d]
            vx = jfull[0, d] + wy * ref[2] - wz * ref[1]  # the velocity of the point ref
            vy = jfull[1, d] + wz * ref[0] - wx * ref[2]
            vz = jfull[2, d] + wx * ref[1] - wy * ref[0]
            lx = m * vx + wy * hi[2] - wz * hi[1]  # linear momentum m v + w x h
            ly = m * vy + wz * hi[0] - wx * hi[2]
            lz = m * vz + wx * hi[1] - wy * hi[0]
            jcom[0, d], jcom[1, d], jcom[2, d] = lx / total, ly / total, lz / total
            # angular momentum about ref: h x v + Ibar w
            gx = hi[1] * vz - hi[2] * vy + ii[0, 0] * wx + ii[0, 1] * wy + ii[0, 2] * wz
            gy = hi[2] * vx - hi[0] * vz + ii[1, 0] * wx + ii[1, 1] * wy + ii[1, 2] * wz
            gz = hi[0] * vy - hi[1] * vx + ii[2, 0] * wx + ii[2, 1] * wy + ii[2, 2] * wz
            e = d
            while e >= 0:
                ex, ey, ez = jfull[3, e], jfull[4, e], jfull[5, e]
                ux = jfull[0, e] + ey * ref[2] - ez * ref[1]
                uy = jfull[1, e] + ez * ref[0] - ex * ref[2]
                uz = jfull[2, e] + ex * ref[1] - ey * ref[0]
                ld[d, e] = ux * lx + uy * ly + uz * lz + ex * gx + ey * gy + ez * gz
                e = dof_parent[e]
            ld[d, d] += arm[d]
    factor(ld, dof_parent)


@njit(**_JIT)
def factor(ld: np.ndarray, dof_parent: np.ndarray) -> None:
    """In place: the lower triangle of M (ancestor entries) becomes L^T D L = M's factors, D on the
    diagonal, L (unit lower, ancestor entries) below it; leaves are eliminated first, so L keeps the
    tree's sparsity."""
    for k in range(ld.shape[0] - 1, -1, -1):
        i = dof_parent[k]
        while i >= 0:
            a = ld[k, i] / ld[k, k]
            j = i
            while j >= 0:
                ld[i, j] -= a * ld[k, j]
                j = dof_parent[j]
            ld[k, i] = a
            i = dof_parent[i]


@njit(**_JIT)
def solve(ld: np.ndarray, dof_parent: np.ndarray, x: np.ndarray) -> None:
    """x <- M^-1 x in place, M = L^T D L factored by :func:`factor`."""
    n = ld.shape[0]
    for k in range(n - 1, -1, -1):
        i = dof_parent[k]
        while i >= 0:
            x[i] -= ld[k, i] * x[k]
            i = dof_parent[i]
    for k in range(n):
        x[k] /= ld[k, k]
    for k in range(n):
        i = dof_parent[k]
        while i >= 0:
            x[k] -= ld[k, i] * x[i]
            i = dof_parent[i]


@njit(**_JIT)
def solve_lt_scaled(ld: np.ndarray, dof_parent: np.ndarray, z: np.ndarray) -> None:
    """z (nv, c) <- D^-1/2 L^-T z in place, for M = L^T D L factored by :func:`factor`: then
    z^T z = z0^T M^-1 z0 for the original z0 (a Gram matrix of M^-1 without forming it)."""
    n, cols = z.shape
    for k in range(n - 1, -1, -1):
        i = dof_parent[k]
        while i >= 0:
            a = ld[k, i]
            for c in range(cols):
                z[i, c] -= a * z[k, c]
            i = dof_parent[i]
    for k in range(n):
        s = 1.0 / math.sqrt(ld[k, k])
        for c in range(cols):
            z[k, c] *= s


@njit(**_JIT)
def _quat_matrix(x: float, y: float, z: float, w: float, r: np.ndarray) -> None:
    """r (3, 3) = the rotation matrix of a unit quaternion given (x, y, z, w) (pinocchio's order)."""
    r[0, 0], r[0, 1], r[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    r[1, 0], r[1, 1], r[1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    r[2, 0], r[2, 1], r[2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)


@njit(**_JIT)
def _axis_angle(ax: float, ay: float, az: float, angle: float, r: np.ndarray) -> None:
    """r (3, 3) = the rotation matrix of angle [rad] about the unit axis (Rodrigues)."""
    s, c = math.sin(angle), math.cos(angle)
    t = 1.0 - c
    r[0, 0], r[0, 1], r[0, 2] = c + ax * ax * t, ax * ay * t - az * s, ax * az * t + ay * s
    r[1, 0], r[1, 1], r[1, 2] = ay * ax * t + az * s, c + ay * ay * t, ay * az * t - ax * s
    r[2, 0], r[2, 1], r[2, 2] = az * ax * t - ay * s, az * ay * t + ax * s, c + az * az * t
