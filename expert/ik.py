"""Inverse kinematics of the manipulation chain in the manner of TRAC-IK (paper Sec. V-C, ref. [20]).

A Newton solver on the pose error with joint limits (KDL's ``ChainIkSolverPos_NR_JL``, one of
TRAC-IK's two solvers), restarted from uniformly random configurations when it stalls. It works on
the pose error ``e = log6(T(q)^-1 T_des)`` (6,) [m, rad] of the tip in its own frame; the step is a
damped pseudo-inverse, and joints that would leave their range stop at the limit while the other
joints take over the rest of the error (KDL's plain clamping would stall there).

What fails, and the design that follows from it. About 77 % of the benchmark poses are solved by
the attempt from the nominal seed; the rest need random restarts, and the poses left unsolved
are those whose joint sample lies near a limit (mostly the waist and the forearm rotation), not
singular ones: their solutions are a small part of the joint space, and one restart in 10-20
finds them. So what counts is restarts per millisecond. An iteration is ~2 us of pinocchio and
~15 us of Python/numpy overhead, so the restarts run as a *batch* of ``_BATCH`` attempts stepped
in lockstep: the pinocchio calls per attempt, the linear algebra on stacks (K, 6, n), each
attempt with its own stall test and its own random restart; one attempt-iteration then costs
~7 us instead of ~18 us. The attempt from the seed stays a single, scalar one (it solves most
poses in ~8 iterations, where a batch would cost K times more).

Why no SQP race. TRAC-IK races this solver against an SQP that moves along the limits instead of
stopping at them. Here the race (in one thread: two threads would only contend for the GIL) was
measured and did not pay. On the TRAC-IK protocol Newton alone solved more poses in less time
(``benchmarks/bench_ik.py``, 10,000 poses, CPU-time clock: 99.91 % in 0.60 ms mean against 99.63 %
in 0.79 ms for the race, whose SQP had a quarter of the time). In the expert end to end
(``python -m expert.evaluate --episodes 40 --seed 0``, the two run side by side) both succeeded in
all 40 episodes, with the same outcome in each, 55 IK failures of candidate grasps for Newton
alone against 57 for the race, and 1.80 s against 1.85 s of planning per episode. So the solver is
Newton alone, with its batched restarts.

Budgets. A solve stops at ``max_iterations`` attempt-iterations (an iteration of the seed's
attempt counts one, one of the batch ``_BATCH``), or at ``timeout`` on ``clock``, whichever
comes first. An iteration budget alone makes the answer a function of the inputs and the rng's
state, whatever the machine's load: that is what the expert uses, so that its episodes repeat.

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
from scipy.linalg import lapack

#: Largest joint step of the Newton solver [rad]: its pseudo-inverse step is unbounded near
#: singularities; this keeps one bad step from throwing the chain across its range.
_NEWTON_MAX_STEP = 1.0
#: Damping of the Newton step, times the squared error.
_NEWTON_DAMPING = 0.1
#: An attempt restarts from a random configuration after this many iterations without a 30 %
#: fall of the error, or after this many iterations in one attempt: from a good start Newton
#: converges in about 8 iterations (90 % within 12), so a stalled attempt is most likely in a
#: local minimum at the joint limits. Tuned on the benchmark (3-5 and 15-40 are all within 0.5 %).
_PATIENCE = 3
_ATTEMPT_ITERS = 40
#: Random restarts stepped together (:meth:`IKSolver._newton_batch`): more amortize the overhead
#: better, but a batch iteration takes K times longer, and a converging attempt needs ~8 of them
#: (32 -> about 2 ms; 16 and 32 measured within noise of each other).
_BATCH = 32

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



class _Attempts:
    """Progress of a batch of K restarting attempts (:meth:`IKSolver._newton_batch`): each attempt's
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
        iterations: attempt-iterations of the solve (one per iteration of the seed's attempt,
            ``_BATCH`` per iteration of the batch of restarts).
        time: duration of the solve on the clock of :meth:`IKSolver.solve` [s].
        restarts: random restarts.
    """

    q: np.ndarray
    success: bool
    error: float
    iterations: int
    time: float
    restarts: int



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

    # ------------------------------------------------------------------ the solver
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
        model, data, tip = self.model, self.data, self.tip_id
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
            # de/dq: the exact derivative is -Jlog6(i_m_d^-1) J_local; Jlog6 = I + O(e), so dropping
            # it keeps the convergence quadratic (the step's error stays O(e^2)) and saves a tenth
            # of an iteration.
            a = -pin.getFrameJacobian(model, data, tip, pin.LOCAL)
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


    # ------------------------------------------------------------------ public API
    def solve(self, target: np.ndarray, q_seed: np.ndarray | None = None, tol: float = 1e-5,
              timeout: float | None = 0.005, rng: np.random.Generator | None = None,
              base_pose: np.ndarray | None = None, max_iterations: int | None = None,
              clock: Callable[[], float] = time.perf_counter) -> IKResult:
        """Joint angles that put the tip at ``target``.

        Args:
            target: desired tip pose, (4, 4): in the base frame, or in world if ``base_pose`` is given.
            q_seed: start configuration of the chain, (n,) [rad]; None takes the middle of the
                limits. Clamped into the limits.
            tol: success threshold on ``||log6(T(q)^-1 T_des)||`` [m, rad].
            timeout: time budget on ``clock`` [s] (wall time by default, as TRAC-IK); None: none.
            rng: random generator for the restarts; None makes a fresh unseeded one.
            base_pose: pose of the base frame in world, (4, 4), if ``target`` is in world.
            max_iterations: budget of attempt-iterations (see :class:`IKResult`); None: none.
                With it alone (``timeout=None``) and a seeded ``rng`` the answer is repeatable on
                any machine and under any load.
            clock: the clock of the timeout and of ``IKResult.time`` [s]; ``time.thread_time``
                measures the solver's own CPU time, which makes benchmarks on a loaded machine
                comparable.

        Returns:
            The :class:`IKResult`; the best configuration found when no budget was enough.

        Raises:
            ValueError: a target or base pose that is not a finite rigid transform, a seed of the
                wrong shape or with NaN, non-positive ``tol``, ``timeout`` or ``max_iterations``,
                or neither budget.
        """
        t_start = clock()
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
        if timeout is not None and not (timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"timeout must be positive or None, got {timeout!r}")
        if max_iterations is not None and not (isinstance(max_iterations, (int, np.integer)) and max_iterations > 0):
            raise ValueError(f"max_iterations must be a positive integer or None, got {max_iterations!r}")
        if timeout is None and max_iterations is None:
            raise ValueError("give a timeout, max_iterations or both: a solve without a budget may never end")
        rng = np.random.default_rng() if rng is None else rng
        o_m_des = self._o_m_base * pin.SE3(t_des[:3, :3].copy(), t_des[:3, 3].copy())
        q0 = self._to_model_q(np.clip(seed, self.lower, self.upper))
        stats = [0, 0]  # attempt-iterations, restarts
        steps = self._newton(q0, o_m_des, tol, rng, stats)
        best_err, best_q = math.inf, q0
        deadline = math.inf if timeout is None else t_start + timeout
        budget = math.inf if max_iterations is None else max_iterations
        while True:
            err, q = next(steps)
            stats[0] += 1
            if err < tol:
                return IKResult(q=q[self._perm].copy(), success=True, error=err, iterations=stats[0],
                                time=clock() - t_start, restarts=stats[1])
            if err < best_err:
                best_err, best_q = err, q.copy()
            if stats[0] >= budget or (timeout is not None and clock() >= deadline):
                return IKResult(q=best_q[self._perm].copy(), success=False, error=best_err, iterations=stats[0],
                                time=clock() - t_start, restarts=stats[1])
