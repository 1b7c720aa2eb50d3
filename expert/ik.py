"""Inverse kinematics of the manipulation chain in the manner of TRAC-IK (paper Sec. V-C, ref. [20]).

TRAC-IK (Beeson & Ames 2015) runs two solvers on the same problem and takes the first answer:

* a Newton solver on the pose error with joint limits (KDL's ``ChainIkSolverPos_NR_JL``): a
  pseudo-inverse step, clamped to the limits, restarted from a uniformly random configuration
  when it stalls (the clamping is what makes plain Newton get stuck at a limit);
* an SQP solve of the same least-squares problem with the joint limits as constraints, which
  moves *along* a limit instead of sticking to it, also with random restarts.

Here both work on the pose error ``e = log6(T(q)^-1 T_des)`` (6,) [m, rad] of the tip in its own
frame. The Newton step is a damped pseudo-inverse; joints that would leave their range stop at
the limit and the other joints take over the rest of the error (KDL's plain clamping would stall
there). The "SQP" is a bounded Gauss-Newton/trust-region method: each step solves the box QP

    min_dq 1/2 ||A dq + e||^2 + 1/2 mu ||dq||^2   s.t.  max(q_lo - q, -r) <= dq <= min(q_hi - q, r)

where ``A = de/dq ~ -J_local`` is the error Jacobian and ``r`` the trust radius, grown on good
steps and shrunk on bad ones.

What fails, and the design that follows from it. With the old solver (one attempt at a time)
about 77 % of the benchmark poses are solved by the attempt from the nominal seed; the rest need
random restarts, and the ~1 % not solved within 5 ms were the poses whose joint sample lies near
a limit (a joint within 2 % of its range in half of them, against a quarter of all poses; mostly
the waist and the forearm rotation), not singular ones: their solutions are a small part of the
joint space, and one restart in 10-20 finds them. So what counts is restarts per millisecond.
An iteration is ~2 us of pinocchio and ~15 us of Python/numpy overhead, so the restarts run as a
*batch* of ``_BATCH`` attempts stepped in lockstep: the pinocchio calls per attempt, the linear
algebra on stacks (K, 6, n), each attempt with its own stall test and its own random restart.
One attempt-iteration then costs ~7 us (Newton) / ~15 us (SQP) instead of ~18 / ~40 us. The
attempt from the seed stays a single, scalar one (it solves most poses in ~8 iterations, where a
batch would cost K times more). The batched SQP solves its box QPs with a vectorized active-set
method (:func:`_box_qp`); its seed attempt uses piqp, cheaper for one problem.

Why no threads: TRAC-IK races the two solvers in two threads. In Python the work per iteration is
pinocchio/numpy calls under the GIL, so two threads would only contend for it, and a process pool
costs more in IPC than the whole 1 ms budget (and the 2 cores are shared with the simulation).
So the race runs in one thread as two coroutines (generators) stepped in turn: Newton's attempt
from the seed goes first and alone (racing there would only double the time of the easy poses);
when it stalls, the solver furthest behind its share of the time so far (``_SHARE``) goes next:
the SQP's own attempt from the seed (often where Newton stalled at a limit) and Newton's batch,
then both batches. The first to reach the tolerance wins.

What the race buys (``benchmarks/bench_ik.py`` measures the race and each solver alone on the
same poses, by wall and by CPU-time clock): the SQP wins about 9 % of the poses that need more
than Newton's seed attempt (200 of 10,000), some of them by its own attempt from the seed, but on
one core its time is taken from Newton's batch, and Newton alone still solved a little more
(CPU-time clock, 10,000 poses: 99.9 % in 0.60 ms mean vs 99.6 % in 0.79 ms for the race). Pass
``methods=("newton",)`` where every microsecond counts; with two free cores and a compiled
implementation the race would be the better.

The chain is FK'd with a reduced pinocchio model that keeps only the chain joints (everything
else, the floating base included, locked), so one FK + Jacobian costs about 1.5 us.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import piqp
from scipy.linalg import lapack

#: Largest joint step of the Newton solver [rad]: its pseudo-inverse step is unbounded near
#: singularities; this keeps one bad step from throwing the chain across its range.
_NEWTON_MAX_STEP = 1.0
#: Damping of the Newton step and regularization of the SQP step, times the squared error.
_NEWTON_DAMPING = 0.1
_SQP_DAMPING = 1e-3
#: Initial / largest / smallest trust radius of the SQP solver [rad].
_SQP_RADIUS = (0.3, 1.0, 1e-7)
#: A solver restarts from a random configuration after this many iterations without a 30 %
#: fall of the error, or after this many iterations in one attempt: from a good start both
#: converge in about 8 iterations (90 % within 12), so a stalled attempt is most likely in a
#: local minimum at the joint limits. Tuned on the benchmark (3-5 and 15-40 are all within 0.5 %).
_PATIENCE = 3
_ATTEMPT_ITERS = 40
#: Random restarts stepped together by each solver (:meth:`IKSolver._newton_batch`, ``_sqp_batch``):
#: more amortize the overhead better, but a batch iteration takes K times longer, and a converging
#: attempt needs ~8 of them (32 -> about 2 ms; 16 and 32 measured within noise of each other).
_BATCH = 32
#: Solves of the active-set box-QP solver (:func:`_box_qp`) per SQP step. Its answer is exact when
#: the active set settles within them, else a feasible, inexact step that the trust region's ratio
#: test accepts or rejects; 4 measured better than 8 (98.9 % vs 96.9 % solved by the SQP alone on
#: 1000 benchmark poses): the cheaper steps pay for the inexact ones.
_QP_ITERS = 4
#: Shares of the time of the two solvers in the race after the seed's attempt. Two threads would
#: give 0.5 each; on one core a quarter measured better than a half (99.8 % vs 95.5 % solved in
#: 5 ms on 3000 benchmark poses, CPU-time clock) and than a tenth (the SQP then never wins).
_SHARE = {"newton": 0.75, "sqp": 0.25}


def _limit_step(dq: np.ndarray) -> np.ndarray:
    """``dq`` scaled down so that no joint moves more than ``_NEWTON_MAX_STEP`` [rad]."""
    if dq @ dq <= _NEWTON_MAX_STEP * _NEWTON_MAX_STEP:  # cheap test first: |dq|_inf <= |dq|_2
        return dq
    step = float(np.abs(dq).max())
    return dq * (_NEWTON_MAX_STEP / step) if step > _NEWTON_MAX_STEP else dq


def _dls_step(a: np.ndarray, e: np.ndarray, damp: float) -> np.ndarray:
    """Damped least-squares step ``dq = -(A^T A + damp I)^-1 A^T e`` for A (6, k), e (6,).

    Solved in the smaller of the two equivalent forms with LAPACK's Cholesky (``dposv``: a tenth
    of the overhead of ``numpy.linalg.solve`` at this size); least squares if that fails.
    """
    m, k = a.shape
    if k >= m:
        h = a @ a.T
        h.flat[:: m + 1] += damp  # + damp * I without allocating I
        x, info = lapack.dposv(h, e)[1:]
        if info == 0:
            return -a.T @ x
    else:
        h = a.T @ a
        h.flat[:: k + 1] += damp
        x, info = lapack.dposv(h, a.T @ e)[1:]
        if info == 0:
            return -x
    return -np.linalg.lstsq(a, e, rcond=1e-10)[0]


def _box_qp(p: np.ndarray, c: np.ndarray, x_l: np.ndarray, x_u: np.ndarray) -> np.ndarray:
    """Minimizers of ``1/2 x^T P x + c^T x`` subject to ``x_l <= x <= x_u``, for a stack of problems.

    An active-set method, vectorized over the stack: from the unconstrained minimizer, fix the
    free variables that leave their box at the bound they cross and solve again with them fixed;
    when the iterate is inside, free the fixed ones whose multiplier has the wrong sign; stop when
    neither happens (the KKT point) or after ``_QP_ITERS`` solves, returning the last iterate
    clipped into the box: feasible if not optimal, which the trust region around it tolerates.

    Args:
        p: Hessians (k, n, n), positive definite.
        c: linear terms (k, n).
        x_l, x_u: bounds (k, n), ``x_l <= 0 <= x_u`` (so x = 0 is feasible).

    Returns:
        The solutions (k, n), inside the bounds.
    """
    eye = np.eye(c.shape[1], dtype=bool)
    at_l = np.zeros(c.shape, dtype=bool)
    at_u = np.zeros(c.shape, dtype=bool)
    x = np.linalg.solve(p, -c[..., None])[..., 0]
    for i in range(_QP_ITERS):
        if i:
            free = ~(at_l | at_u)
            x_fix = np.where(at_l, x_l, np.where(at_u, x_u, 0.0))
            rhs = np.where(free, -(c + np.einsum("kij,kj->ki", p, x_fix)), x_fix)
            m = np.where(free[:, :, None] & free[:, None, :], p, eye)  # identity rows/columns for the fixed
            x = np.linalg.solve(m, rhs[..., None])[..., 0]
        free = ~(at_l | at_u)
        low, high = free & (x < x_l), free & (x > x_u)
        if low.any() or high.any():
            at_l |= low
            at_u |= high
            continue
        g = np.einsum("kij,kj->ki", p, x) + c  # = -multipliers: >= 0 where at x_l, <= 0 where at x_u
        wrong_l, wrong_u = at_l & (g < 0), at_u & (g > 0)
        if not (wrong_l.any() or wrong_u.any()):
            return x
        at_l &= ~wrong_l
        at_u &= ~wrong_u
    return np.minimum(np.maximum(x, x_l), x_u)


class _Attempts:
    """Progress of a batch of K restarting attempts, shared by the batched solvers: each attempt's
    best error so far, iterations without a 30 % improvement on it, and iterations in all."""

    def __init__(self, k: int) -> None:
        self.best = np.full(k, np.inf)
        self.stall = np.zeros(k, dtype=int)
        self.iters = np.zeros(k, dtype=int)

    def record(self, err: np.ndarray) -> None:
        """One iteration with errors ``err`` (K,)."""
        improved = err < 0.7 * self.best
        self.best = np.where(improved, err, self.best)
        self.stall = np.where(improved, 0, self.stall + 1)
        self.iters += 1

    def exhausted(self) -> np.ndarray:
        """(K,) attempts that stalled or ran out of iterations: due for a restart."""
        return (self.stall >= _PATIENCE) | (self.iters >= _ATTEMPT_ITERS)

    def restart(self, which: np.ndarray) -> int:
        """Starts the attempts ``which`` (K,) bool afresh; returns how many."""
        self.best[which] = np.inf
        self.stall[which] = 0
        self.iters[which] = 0
        return int(which.sum())


@dataclass(frozen=True)
class IKResult:
    """Result of one IK solve.

    Attributes:
        q: joint angles of the chain, (n,) [rad]; the best found when ``success`` is False. Always
            inside the joint limits.
        success: whether the pose error is below the tolerance.
        error: norm of the pose error ``log6(T(q)^-1 T_des)`` at ``q`` [m, rad mixed].
        iterations: iterations of both solvers together.
        time: duration of the solve on the clock of :meth:`IKSolver.solve` [s].
        solver: ``"newton"`` or ``"sqp"`` (the winner), ``""`` on failure.
        restarts: random restarts of both solvers together.
    """

    q: np.ndarray
    success: bool
    error: float
    iterations: int
    time: float
    solver: str
    restarts: int


@dataclass(frozen=True)
class IterationClock:
    """A clock for :meth:`IKSolver.solve` that advances only with the solvers' work: ``newton`` and
    ``sqp`` seconds per attempt-iteration (the defaults are the CPU times measured on the project's
    machine, see the module doc). The race then takes the same turns and gives the same answer on
    any machine and under any load, which is what makes the expert's episodes repeat; the wall clock
    (TRAC-IK's) lets the answer depend on how busy the machine is."""

    newton: float = 8e-6
    sqp: float = 15e-6

    def __post_init__(self) -> None:
        if not (self.newton > 0 and self.sqp > 0):
            raise ValueError("IterationClock costs must be positive [s per iteration]")


def _check_pose(pose: np.ndarray, name: str) -> np.ndarray:
    """A finite 4x4 homogeneous transform with an orthonormal rotation, as float64 (4, 4)."""
    t = np.asarray(pose, dtype=float)
    if t.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 matrix, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} contains NaN or inf")
    r = t[:3, :3]
    if np.abs(r.T @ r - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0 or np.abs(t[3] - (0, 0, 0, 1)).max() > 1e-9:
        raise ValueError(f"{name} is not a homogeneous transform (rotation must be orthonormal, det +1)")
    return t


class IKSolver:
    """IK of one serial chain of a pinocchio model, base frame fixed (TRAC-IK-like, see module doc).

    Args:
        pin_model: pinocchio model of the robot (e.g. ``Robot.pin_full``, floating base included).
        chain_joints: names of the chain's 1-DoF joints, in chain order (n,).
        tip_frame: name of the tip frame (e.g. the site ``r_hand_tcp``).
        base_frame: name of the base frame (e.g. ``pelvis``); it must not move with the chain.
        reference_q: configuration (pin_model.nq,) at which all other joints are locked;
            None takes ``pinocchio.neutral`` (it does not matter for the chain's FK as long as the
            locked joints are not between base and tip).

    Raises:
        ValueError: unknown joint or frame names, a joint that is not 1-DoF, a base frame that
            moves with the chain.

    Example:
        >>> ik = IKSolver(robot.pin_full, MANIPULATION_CHAIN.joints, "r_hand_tcp", "pelvis")
        >>> res = ik.solve(target_in_pelvis, q_seed, rng=np.random.default_rng(0))
    """

    def __init__(self, pin_model: pin.Model, chain_joints: Sequence[str], tip_frame: str, base_frame: str,
                 reference_q: np.ndarray | None = None) -> None:
        names = list(pin_model.names)
        missing = [j for j in chain_joints if j not in names]
        if missing:
            raise ValueError(f"joints not in the model: {missing}")
        for j in chain_joints:
            jm = pin_model.joints[pin_model.getJointId(j)]
            if jm.nq != 1 or jm.nv != 1:
                raise ValueError(f"chain joint {j!r} is not a 1-DoF joint")
        for f in (tip_frame, base_frame):
            if not pin_model.existFrame(f):
                raise ValueError(f"frame {f!r} not in the model")
        q_ref = pin.neutral(pin_model) if reference_q is None else np.asarray(reference_q, dtype=float)
        if q_ref.shape != (pin_model.nq,) or not np.all(np.isfinite(q_ref)):
            raise ValueError(f"reference_q must be finite with shape ({pin_model.nq},)")
        keep = set(chain_joints)
        lock = [pin_model.getJointId(n) for n in names[1:] if n not in keep]
        self.model = pin.buildReducedModel(pin_model, lock, q_ref)
        self.data = self.model.createData()
        self.chain_joints = tuple(chain_joints)
        # The reduced model orders its joints by the tree; map them back to the caller's order.
        red_names = list(self.model.names)[1:]
        self._perm = np.array([red_names.index(j) for j in chain_joints])
        self._inv_perm = np.argsort(self._perm)
        self.n = len(chain_joints)
        self.lower = self.model.lowerPositionLimit[self._perm].copy()
        self.upper = self.model.upperPositionLimit[self._perm].copy()
        if not (np.all(np.isfinite(self.lower) & np.isfinite(self.upper)) and np.all(self.lower < self.upper)):
            raise ValueError("every chain joint needs finite limits with lower < upper")
        self.tip_id = self.model.getFrameId(tip_frame)
        base_id = self.model.getFrameId(base_frame)
        if self.model.frames[base_id].parentJoint != 0:
            raise ValueError(f"base frame {base_frame!r} moves with the chain joints")
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        # Base fixed in the reduced model's world: targets in the base frame map to world once.
        self._o_m_base = self.data.oMf[base_id].copy()
        self._base_m_o = self._o_m_base.inverse()

    # ------------------------------------------------------------------ kinematics
    def _to_model_q(self, q: np.ndarray) -> np.ndarray:
        return q[self._inv_perm]

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Tip pose in the base frame, (4, 4), for chain angles ``q`` (n,) [rad]."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be finite (no NaN or inf) with shape ({self.n},)")
        pin.forwardKinematics(self.model, self.data, self._to_model_q(q))
        return (self._base_m_o * pin.updateFramePlacement(self.model, self.data, self.tip_id)).homogeneous

    def random_configuration(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Uniform joint samples inside the limits, (n,) or (size, n) [rad]."""
        shape = (self.n,) if size is None else (size, self.n)
        return self.lower + rng.random(shape) * (self.upper - self.lower)

    def _error(self, data: pin.Data, q_model: np.ndarray, o_m_des: pin.SE3) -> tuple[np.ndarray, pin.SE3]:
        """Pose error (6,) and the error transform ``T(q)^-1 T_des`` at model-ordered ``q``."""
        pin.forwardKinematics(self.model, data, q_model)
        i_m_d = pin.updateFramePlacement(self.model, data, self.tip_id).actInv(o_m_des)
        return pin.log6(i_m_d).vector, i_m_d

    def _error_jacobian(self, data: pin.Data, q_model: np.ndarray, i_m_d: pin.SE3) -> np.ndarray:
        """de/dq (6, n) in model order at ``q`` (the error transform from :meth:`_error` there).

        The exact derivative is ``-Jlog6(i_m_d^-1) J_local``; ``Jlog6 = I + O(e)``, so dropping it
        keeps Newton's convergence quadratic (the step's error stays O(e^2)) and saves a tenth of
        an iteration.
        """
        return -pin.computeFrameJacobian(self.model, data, q_model, self.tip_id, pin.LOCAL)

    # ------------------------------------------------------------------ the two solvers
    def _newton(self, q0: np.ndarray, o_m_des: pin.SE3, tol: float, rng: np.random.Generator,
                stats: list[int]) -> Generator[tuple[float, np.ndarray], None, None]:
        """Newton steps within the limits, then batched random restarts; yields (error, q) per step.

        The attempt from the seed runs alone (:meth:`_newton_seed`); when it stalls, the random
        restarts run as a batch of ``_BATCH`` attempts stepped in lockstep (:meth:`_newton_batch`),
        each with its own stall test and restart. Each yield is one iteration of the seed attempt or
        of the whole batch, with the least error in it and its q (model order).
        """
        yield from self._newton_seed(q0, o_m_des, tol, stats)
        yield from self._newton_batch(o_m_des, tol, rng, stats)

    def _newton_seed(self, q0: np.ndarray, o_m_des: pin.SE3, tol: float,
                     stats: list[int]) -> Generator[tuple[float, np.ndarray], None, None]:
        """One Newton attempt from ``q0`` (model order), until it converges or stalls."""
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        model, data, tip = self.model, self.model.createData(), self.tip_id  # own data: the solvers interleave
        q = np.minimum(np.maximum(q0, lo), hi)
        best_here, stall = math.inf, 0
        for _ in range(_ATTEMPT_ITERS):
            pin.computeJointJacobians(model, data, q)  # FK (oMi) and the joint Jacobians in one pass
            e = pin.log6(pin.updateFramePlacement(model, data, tip).actInv(o_m_des)).vector
            err = math.sqrt(e @ e)
            yield err, q
            if err < tol:
                return
            # Give up when the error stopped falling (a local minimum, or stuck at a limit).
            if err < 0.7 * best_here:
                best_here, stall = err, 0
            else:
                stall += 1
                if stall >= _PATIENCE:
                    break
            a = -pin.getFrameJacobian(model, data, tip, pin.LOCAL)  # de/dq, see _error_jacobian
            # Damped pseudo-inverse: the damping ~ error^2 vanishes at the solution (quadratic
            # convergence) and regularizes far from it, where the linearization is poor anyway.
            damp = 1e-10 + _NEWTON_DAMPING * err * err
            q_new = q + _limit_step(_dls_step(a, e, damp))
            out = (q_new < lo) | (q_new > hi)
            if out.any():
                # Joints that would leave their range stop at the limit and the others take over
                # the rest of the error; plain clamping (KDL's NR_JL) would leave it uncorrected and
                # stall at the limit. This doubles the success rate of one attempt on this chain.
                q_new = np.minimum(np.maximum(q_new, lo), hi)
                free = ~out
                if free.any():
                    q_new[free] = q[free] + _limit_step(_dls_step(a[:, free], e + a[:, out] @ (q_new[out] - q[out]),
                                                                  damp))
                q = np.minimum(np.maximum(q_new, lo), hi)
            else:
                q = q_new

    def _newton_batch(self, o_m_des: pin.SE3, tol: float, rng: np.random.Generator,
                      stats: list[int]) -> Generator[tuple[float, np.ndarray], None, None]:
        """``_BATCH`` Newton attempts from uniform random starts, stepped together, each restarting alone.

        The same step as :meth:`_newton_seed`, vectorized: the pinocchio calls run per attempt, the
        linear algebra on stacks (K, 6, n). Joints that leave their range stop at the limit and the
        other columns (the clamped ones zeroed) solve for the rest of the error.
        """
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        model, data, tip, n, k_n = self.model, self.model.createData(), self.tip_id, self.n, _BATCH
        cjj, ufp, gfj, log6, local = (pin.computeJointJacobians, pin.updateFramePlacement, pin.getFrameJacobian,
                                      pin.log6, pin.LOCAL)
        eye6 = np.eye(6)
        qs = lo + rng.random((k_n, n)) * (hi - lo)
        a = np.empty((k_n, 6, n))  # de/dq of each attempt
        e = np.empty((k_n, 6))
        book = _Attempts(k_n)
        stats[1] += k_n
        while True:
            for k in range(k_n):
                q = qs[k]
                cjj(model, data, q)
                e[k] = log6(ufp(model, data, tip).actInv(o_m_des)).vector
                a[k] = gfj(model, data, tip, local)
            a *= -1.0
            err = np.sqrt(np.einsum("ki,ki->k", e, e))
            i_best = int(err.argmin())
            stats[0] += k_n - 1  # the caller counts one per yield
            yield float(err[i_best]), qs[i_best]
            if err[i_best] < tol:
                return
            book.record(err)
            damp = 1e-10 + _NEWTON_DAMPING * err * err
            a_t = a.transpose(0, 2, 1)
            h = a @ a_t
            h += damp[:, None, None] * eye6
            dq = -(a_t @ np.linalg.solve(h, e[..., None]))[..., 0]
            dq *= np.minimum(1.0, _NEWTON_MAX_STEP / np.abs(dq).max(axis=1))[:, None]
            q_new = qs + dq
            out = (q_new < lo) | (q_new > hi)
            hit = out.any(axis=1)
            if hit.any():
                clamped = np.minimum(np.maximum(q_new, lo), hi)
                a_f = a * ~out[:, None, :]
                a_f_t = a_f.transpose(0, 2, 1)
                e_f = e + np.einsum("kij,kj->ki", a, np.where(out, clamped - qs, 0.0))
                h = a_f @ a_f_t
                h += damp[:, None, None] * eye6
                dq = -(a_f_t @ np.linalg.solve(h, e_f[..., None]))[..., 0]
                dq *= np.minimum(1.0, _NEWTON_MAX_STEP / np.maximum(np.abs(dq).max(axis=1), 1e-300))[:, None]
                q_new = np.where(hit[:, None], np.where(out, clamped, qs + dq), q_new)
            qs = np.minimum(np.maximum(q_new, lo), hi)
            restart = book.exhausted()
            if restart.any():
                m = book.restart(restart)
                qs[restart] = lo + rng.random((m, n)) * (hi - lo)
                stats[1] += m

    def _sqp(self, q0: np.ndarray, o_m_des: pin.SE3, tol: float, rng: np.random.Generator,
             stats: list[int]) -> Generator[tuple[float, np.ndarray], None, None]:
        """The SQP solver: the attempt from the seed alone, then batched random restarts.

        As :meth:`_newton`: :meth:`_sqp_seed` from ``q0`` (model order), then :meth:`_sqp_batch`.
        Yields (error, q) per iteration of the seed attempt or of the whole batch.
        """
        yield from self._sqp_seed(q0, o_m_des, tol)
        yield from self._sqp_batch(o_m_des, tol, rng, stats)

    def _sqp_seed(self, q0: np.ndarray, o_m_des: pin.SE3,
                  tol: float) -> Generator[tuple[float, np.ndarray], None, None]:
        """One bounded Gauss-Newton attempt from ``q0`` (model order), until it converges or stalls.

        Each step solves the box QP of the module docstring: the unconstrained minimizer (one
        Cholesky solve) when it respects the bounds, else piqp (which, warm, costs less than the
        batched active-set solver for a single problem).
        """
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        r0, r_max, r_min = _SQP_RADIUS
        data = self.model.createData()  # own scratch data: the two solvers interleave
        eye = np.eye(self.n)
        solver = piqp.DenseSolver()
        solver.settings.verbose = False
        solver.settings.eps_abs = 1e-10
        solver.settings.eps_rel = 1e-10
        is_setup = False
        q = np.minimum(np.maximum(q0, lo), hi)
        e, i_m_d = self._error(data, q, o_m_des)
        err = math.sqrt(e @ e)
        radius, best_here, stall, k = r0, math.inf, 0, 0
        while True:
            yield err, q
            if err < tol:
                return
            if err < 0.7 * best_here:
                best_here, stall = err, 0
            else:
                stall += 1
            k += 1
            if radius < r_min or stall >= _PATIENCE or k >= _ATTEMPT_ITERS:
                return
            a = self._error_jacobian(data, q, i_m_d)
            p = np.asfortranarray(a.T @ a + (1e-12 + _SQP_DAMPING * err * err) * eye)
            c = a.T @ e
            x_l = np.maximum(lo - q, -radius)
            x_u = np.minimum(hi - q, radius)
            # The unconstrained minimizer first (one Cholesky solve): when it respects the bounds
            # it is the QP's solution, and piqp is only needed when a bound is active.
            dq, info = lapack.dposv(p, -c)[1:]
            if info != 0 or np.any(dq < x_l) or np.any(dq > x_u):
                if is_setup:
                    solver.update(P=p, c=c, x_l=x_l, x_u=x_u)
                else:
                    solver.setup(p, c, x_l=x_l, x_u=x_u)
                    is_setup = True
                if solver.solve() != piqp.PIQP_SOLVED:
                    radius *= 0.25
                    continue
                dq = solver.result.x
            q_new = np.minimum(np.maximum(q + dq, lo), hi)
            e_new, i_m_d_new = self._error(data, q_new, o_m_des)
            err_new = math.sqrt(e_new @ e_new)
            # Trust-region ratio: actual vs predicted decrease of 1/2 ||e||^2.
            res = a @ dq + e
            predicted = 0.5 * (err * err - res @ res)
            actual = 0.5 * (err * err - err_new * err_new)
            ratio = actual / predicted if predicted > 0 else -1.0
            if ratio > 0.0:
                q, e, i_m_d, err = q_new, e_new, i_m_d_new, err_new
                if ratio > 0.75:
                    radius = min(2.0 * radius, r_max)
                elif ratio < 0.25:
                    radius *= 0.5
            else:
                radius *= 0.25


    def _sqp_batch(self, o_m_des: pin.SE3, tol: float, rng: np.random.Generator,
                   stats: list[int]) -> Generator[tuple[float, np.ndarray], None, None]:
        """Bounded Gauss-Newton QP steps in trust regions, ``_BATCH`` attempts stepped together.

        The attempts start from uniform random configurations; each restarts from a new one on its
        own when its trust region collapses, its error stalls or it runs long. Each step solves the
        box QP of the module docstring with :func:`_box_qp` for all attempts at once, then one
        pinocchio pass per attempt gives the error and the Jacobian at the trial point (kept when
        the trial is accepted). Yields the least error of the batch and its q per iteration.
        """
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        r0, r_max, r_min = _SQP_RADIUS
        model, data, tip, n, k_n = self.model, self.model.createData(), self.tip_id, self.n, _BATCH
        cjj, ufp, gfj, log6, local = (pin.computeJointJacobians, pin.updateFramePlacement, pin.getFrameJacobian,
                                      pin.log6, pin.LOCAL)
        eye = np.eye(n)

        def evaluate(qs: np.ndarray, e: np.ndarray, a: np.ndarray) -> np.ndarray:
            """Errors (k, 6) and de/dq (k, 6, n) at qs (k, n), written into e and a; returns ||e|| (k,)."""
            for k in range(qs.shape[0]):
                cjj(model, data, qs[k])
                e[k] = log6(ufp(model, data, tip).actInv(o_m_des)).vector
                a[k] = gfj(model, data, tip, local)
            a *= -1.0
            return np.sqrt(np.einsum("ki,ki->k", e, e))

        qs = lo + rng.random((k_n, n)) * (hi - lo)
        stats[1] += k_n
        e, a = np.empty((k_n, 6)), np.empty((k_n, 6, n))
        err = evaluate(qs, e, a)
        e_new, a_new = np.empty_like(e), np.empty_like(a)
        radius = np.full(k_n, r0)
        book = _Attempts(k_n)
        while True:
            i_best = int(err.argmin())
            stats[0] += k_n - 1  # the caller counts one per yield
            yield float(err[i_best]), qs[i_best]
            if err[i_best] < tol:
                return
            book.record(err)
            a_t = a.transpose(0, 2, 1)
            p = a_t @ a
            p += (1e-12 + _SQP_DAMPING * err * err)[:, None, None] * eye
            c = np.einsum("kji,kj->ki", a, e)  # A^T e
            dq = _box_qp(p, c, np.maximum(lo - qs, -radius[:, None]), np.minimum(hi - qs, radius[:, None]))
            q_new = np.minimum(np.maximum(qs + dq, lo), hi)
            err_new = evaluate(q_new, e_new, a_new)
            # Trust-region ratio: actual vs predicted decrease of 1/2 ||e||^2.
            res = np.einsum("kij,kj->ki", a, dq) + e
            predicted = 0.5 * (err * err - np.einsum("ki,ki->k", res, res))
            actual = 0.5 * (err * err - err_new * err_new)
            ratio = np.where(predicted > 0, actual / np.where(predicted > 0, predicted, 1.0), -1.0)
            accept = ratio > 0.0
            qs = np.where(accept[:, None], q_new, qs)
            e = np.where(accept[:, None], e_new, e)
            a = np.where(accept[:, None, None], a_new, a)
            err = np.where(accept, err_new, err)
            radius = np.where(ratio > 0.75, np.minimum(2.0 * radius, r_max),
                              np.where(ratio < 0.25, radius * np.where(accept, 0.5, 0.25), radius))
            restart = (radius < r_min) | book.exhausted()
            if restart.any():
                m = book.restart(restart)
                q_r = lo + rng.random((m, n)) * (hi - lo)
                e_r, a_r = np.empty((m, 6)), np.empty((m, 6, n))
                err_r = evaluate(q_r, e_r, a_r)
                qs[restart], e[restart], a[restart], err[restart] = q_r, e_r, a_r, err_r
                radius[restart] = r0
                stats[1] += m

    # ------------------------------------------------------------------ public API
    def solve(self, target: np.ndarray, q_seed: np.ndarray | None = None, tol: float = 1e-5,
              timeout: float = 0.005, rng: np.random.Generator | None = None,
              base_pose: np.ndarray | None = None, methods: Sequence[str] = ("newton", "sqp"),
              clock: Callable[[], float] | IterationClock = time.perf_counter) -> IKResult:
        """Joint angles that put the tip at ``target``.

        Args:
            target: desired tip pose, (4, 4): in the base frame, or in world if ``base_pose`` is given.
            q_seed: start configuration of the chain, (n,) [rad]; None takes the middle of the
                limits. Clamped into the limits.
            tol: success threshold on ``||log6(T(q)^-1 T_des)||`` [m, rad].
            timeout: wall-time budget [s]; the solve returns the best found when it runs out.
            rng: random generator for the restarts; None makes a fresh unseeded one.
            base_pose: pose of the base frame in world, (4, 4), if ``target`` is in world.
            methods: the solvers that race, a non-empty subset of ``("newton", "sqp")`` (one
                alone is for comparisons).
            clock: the clock of the timeout and of the time share [s]; wall time by default (as
                TRAC-IK). ``time.thread_time`` measures the solver's own CPU time, which makes
                benchmarks on a loaded machine comparable; an :class:`IterationClock` counts the
                solvers' iterations instead, so that the answer is repeatable.

        Returns:
            The :class:`IKResult`. With a seeded ``rng`` and one method the result is
            deterministic; the race's turns depend on measured time, so its answer can vary.

        Raises:
            ValueError: a target or base pose that is not a finite rigid transform, a seed of the
                wrong shape or with NaN, non-positive ``tol`` or ``timeout``.
        """
        counted = isinstance(clock, IterationClock)
        cost = {"newton": clock.newton, "sqp": clock.sqp} if counted else {}
        t_start = 0.0 if counted else clock()
        t_des = _check_pose(target, "target")
        if base_pose is not None:
            b = _check_pose(base_pose, "base_pose")
            t_des = np.linalg.solve(b, t_des)  # world -> base
        if q_seed is None:
            seed = 0.5 * (self.lower + self.upper)
        else:
            seed = np.asarray(q_seed, dtype=float)
            if seed.shape != (self.n,) or not np.all(np.isfinite(seed)):
                raise ValueError(f"q_seed must be finite (no NaN or inf) with shape ({self.n},)")
        if not (tol > 0 and math.isfinite(tol)):
            raise ValueError(f"tol must be positive, got {tol!r}")
        if not (timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"timeout must be positive, got {timeout!r}")
        if not methods or any(m not in ("newton", "sqp") for m in methods):
            raise ValueError(f"methods must be a non-empty subset of ('newton', 'sqp'), got {methods!r}")
        rng = np.random.default_rng() if rng is None else rng
        o_m_des = self._o_m_base * pin.SE3(t_des[:3, :3].copy(), t_des[:3, 3].copy())
        q0 = self._to_model_q(np.clip(seed, self.lower, self.upper))
        stats = [0, 0]  # iterations, restarts
        make = {"newton": self._newton, "sqp": self._sqp}
        solvers = {m: make[m](q0, o_m_des, tol, rng, stats) for m in methods}
        used = dict.fromkeys(solvers, 0.0)
        share = {m: _SHARE[m] for m in solvers}
        best_err, best_q = math.inf, q0
        deadline = t_start + timeout
        now = t_start if counted else clock()
        while now < deadline:
            # The seed's own attempt goes first and alone: from a good seed Newton converges in a
            # few iterations, and racing there would only double the time. From the first restart
            # on, the solver furthest behind its share of the time so far goes next.
            if stats[1] == 0 and "newton" in solvers:
                name = "newton"
            else:
                name = min(used, key=lambda m: used[m] / share[m])
            before = stats[0]
            err, q = next(solvers[name])
            stats[0] += 1
            after = now + cost[name] * (stats[0] - before) if counted else clock()
            used[name] += after - now
            now = after
            if err < best_err:
                best_err, best_q = err, q.copy()
            if err < tol:
                return IKResult(q=q[self._perm].copy(), success=True, error=err, iterations=stats[0],
                                time=now - t_start, solver=name, restarts=stats[1])
        return IKResult(q=best_q[self._perm].copy(), success=False, error=best_err, iterations=stats[0],
                        time=(now if counted else clock()) - t_start, solver="", restarts=stats[1])
