"""Inverse kinematics of the manipulation chain in the manner of TRAC-IK (paper Sec. V-C, ref. [20]).

TRAC-IK (Beeson & Ames 2015) runs two solvers on the same problem and takes the first answer:

* a Newton solver on the pose error with joint limits (KDL's ``ChainIkSolverPos_NR_JL``): a
  pseudo-inverse step, clamped to the limits, restarted from a uniformly random configuration
  when it stalls (the clamping is what makes plain Newton get stuck at a limit);
* an SQP solve of the same least-squares problem with the joint limits as constraints, which
  moves *along* a limit instead of sticking to it, also with random restarts.

Here both work on the pose error ``e = log6(T(q)^-1 T_des)`` (6,) [m, rad] of the tip in its own
frame. The "SQP" is a bounded Gauss-Newton/trust-region method: each step solves the box QP

    min_dq 1/2 ||A dq + e||^2 + 1/2 mu ||dq||^2   s.t.  max(q_lo - q, -r) <= dq <= min(q_hi - q, r)

with piqp, where ``A = de/dq = -Jlog6(T_des^-1 T) J_local`` is the exact error Jacobian and ``r``
the trust radius, grown on good steps and shrunk on bad ones.

Why no threads: TRAC-IK races the two solvers in two threads. In Python the work per iteration is
a few microseconds of pinocchio/numpy calls under the GIL, so two threads would only contend for
it, and a process pool costs more in IPC than the whole 1 ms budget (and the 2 cores are shared
with the simulation). So the race runs in one thread as two coroutines (generators) stepped in
turn: the attempt from the seed goes first and alone (from a good seed Newton converges in a
few iterations, and racing there would only double the time); from the first restart on, the
solver furthest behind its share of the time so far (``_SHARE``) goes next. The first to reach
the tolerance wins; each restarts on its own.

What the race buys on one core (``benchmarks/bench_ik.py`` measures the race and each solver
alone on the same poses): on this chain the SQP solves about twice as many hard (near-limit)
poses per attempt as Newton, but its iterations cost more and its attempts are longer, and this
Newton already handles the limits better than KDL's clamping (see :meth:`_newton`). Measured on
a loaded 2-core machine, Newton alone solved slightly more poses within 5 ms than the race
(about 99.3 % vs 98.3 %, CPU-time clock): pass ``methods=("newton",)`` where every microsecond
counts. With two free cores and a compiled implementation the race would be the better.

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
#: Shares of the time of the two solvers in the race after the seed's attempt. Two threads would
#: give 0.5 each; on one core the SQP pays for less than its time (module docstring), and a
#: quarter measured better than a half (98.3 % vs 97.9 % solved on 2000 benchmark poses).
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


@dataclass(frozen=True)
class IKResult:
    """Result of one IK solve.

    Attributes:
        q: joint angles of the chain, (n,) [rad]; the best found when ``success`` is False. Always
            inside the joint limits.
        success: whether the pose error is below the tolerance.
        error: norm of the pose error ``log6(T(q)^-1 T_des)`` at ``q`` [m, rad mixed].
        iterations: iterations of both solvers together.
        time: wall time of the solve [s].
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
        """Newton steps with clamping at the limits and random restarts; yields (error, q) per step."""
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        data = self.model.createData()  # own scratch data: the two solvers interleave
        q = np.minimum(np.maximum(q0, lo), hi)
        best_here, stall, k = math.inf, 0, 0
        while True:
            e, i_m_d = self._error(data, q, o_m_des)
            err = math.sqrt(e @ e)
            yield err, q
            if err < tol:
                return
            # Restart when the error stopped falling (a local minimum, or stuck at a clamped
            # limit) or the attempt is long: a fresh random start is cheaper than waiting.
            if err < 0.7 * best_here:
                best_here, stall = err, 0
            else:
                stall += 1
            k += 1
            if stall >= _PATIENCE or k >= _ATTEMPT_ITERS:
                q = lo + rng.random(self.n) * (hi - lo)
                best_here, stall, k = math.inf, 0, 0
                stats[1] += 1
                continue
            a = self._error_jacobian(data, q, i_m_d)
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

    def _sqp(self, q0: np.ndarray, o_m_des: pin.SE3, tol: float, rng: np.random.Generator,
             stats: list[int]) -> Generator[tuple[float, np.ndarray], None, None]:
        """Bounded Gauss-Newton QP steps in a trust region with restarts; yields (error, q) per step."""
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
                q = lo + rng.random(self.n) * (hi - lo)
                e, i_m_d = self._error(data, q, o_m_des)
                err = math.sqrt(e @ e)
                radius, best_here, stall, k = r0, math.inf, 0, 0
                stats[1] += 1
                continue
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

    # ------------------------------------------------------------------ public API
    def solve(self, target: np.ndarray, q_seed: np.ndarray | None = None, tol: float = 1e-5,
              timeout: float = 0.005, rng: np.random.Generator | None = None,
              base_pose: np.ndarray | None = None, methods: Sequence[str] = ("newton", "sqp"),
              clock: Callable[[], float] = time.perf_counter) -> IKResult:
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
                benchmarks on a loaded machine comparable.

        Returns:
            The :class:`IKResult`. With a seeded ``rng`` and one method the result is
            deterministic; the race's turns depend on measured time, so its answer can vary.

        Raises:
            ValueError: a target or base pose that is not a finite rigid transform, a seed of the
                wrong shape or with NaN, non-positive ``tol`` or ``timeout``.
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
        now = clock()
        while now < deadline:
            # The seed's own attempt goes first and alone: from a good seed Newton converges in a
            # few iterations, and racing there would only double the time. From the first restart
            # on, the solver furthest behind its share of the time so far goes next.
            if stats[1] == 0 and "newton" in solvers:
                name = "newton"
            else:
                name = min(used, key=lambda m: used[m] / share[m])
            err, q = next(solvers[name])
            stats[0] += 1
            after = clock()
            used[name] += after - now
            now = after
            if err < best_err:
                best_err, best_q = err, q.copy()
            if err < tol:
                return IKResult(q=q[self._perm].copy(), success=True, error=err, iterations=stats[0],
                                time=now - t_start, solver=name, restarts=stats[1])
        return IKResult(q=best_q[self._perm].copy(), success=False, error=best_err, iterations=stats[0],
                        time=clock() - t_start, solver="", restarts=stats[1])
