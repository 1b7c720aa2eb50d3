"""The wrench-distribution QP of the balancing controller (paper eqs. 6-8; Henze et al. 2016).

Variables: the stacked wrenches of the feet, each expressed in its sole frame at the sole centre,
``w_i = (f_x, f_y, f_z, tau_x, tau_y, tau_z)`` [N, N m], wrenches the ground exerts on the robot.

    minimize    (F - F_def)^T Q (F - F_def)                                         (6)
    subject to  sum_i G_i w_i = rhs      (G_i = Ad_i^T blockdiag(R_i, R_i), at C)     (7)
                per foot: f_z >= f_min, |f_x|, |f_y| <= mu/sqrt(2) f_z,
                |tau_x| <= Y f_z, |tau_y| <= X f_z, |tau_z| <= mu_t f_z              (8)

A foot out of contact has its wrench fixed to zero. :func:`build_wrench_qp` builds the problem
(inspectable in tests); :func:`solve_wrench_qp` solves it: first the equality-constrained
minimum in closed form (most ticks of quiet standing need nothing more), then piqp, then - if no
foot wrench can satisfy (7) - the closest feasible distribution with (7) softened.

With exactly as many free entries as equations (one foot in contact: its six wrench entries, the
other's fixed to zero), eq. (7) has one solution, the closed-form point; when it violates (8) by
more than :data:`INFEASIBLE_MARGIN`, no foot wrench meets (7) and (8) and the softened problem is
solved directly: piqp's hard attempt could only report it infeasible (in a walk it did, on every
such tick, after 8-53 iterations: 40 % of the solver's time on such a tick).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import piqp
from scipy.linalg.lapack import dposv

from controllers.config import ContactModel

WRENCH = 6
INFEASIBLE_MARGIN = 1e-6
"""[N or N m] A violation of (8) by the only solution of (7) above which the hard QP is known
infeasible without asking piqp (below it, piqp's tolerances might still accept the point; the
closed-form points of a walk's softened ticks violate (8) by 0.01-10 N)."""
_MAX = np.maximum.reduce  # without ndarray.max's Python wrapper (called every tick)


@dataclass
class WrenchQP:
    """``min 1/2 x^T P x + c^T x  s.t.  A x = b,  G x <= h,  x_l <= x <= x_u`` (dense).

    Attributes:
        P: (n, n) cost Hessian (2 Q).
        c: (n,) cost gradient at zero (-2 Q F_def).
        A: (6, n) grasp map to the CoM frame (eq. 7).
        b: (6,) required total wrench at C.
        G: (m, n) contact inequalities (eq. 8, without the normal-force bounds).
        h: (m,) right-hand sides (zeros).
        x_l: (n,) lower bounds (f_z >= f_min in contact, zero wrench out of contact).
        x_u: (n,) upper bounds.
        default: (n,) the default distribution F_def.
        weights: (n,) the diagonal of Q.
        stacked: optional ``(G_all, h_all)``: G and the finite bounds stacked into one inequality
            system ``G_all x <= h_all``, derived from G, h, x_l, x_u by :func:`build_wrench_qp` so
            that :meth:`violation` is one product per tick. Derived data: build a new problem
            rather than editing G or the bounds of one in place.
        single_support: a walk's single support (its G holds the single-support torsion bound, and
            :meth:`WrenchSolver.solve` softens it with the single-support moment weights).
    """

    P: np.ndarray
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    G: np.ndarray
    h: np.ndarray
    x_l: np.ndarray
    x_u: np.ndarray
    default: np.ndarray
    weights: np.ndarray
    stacked: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    single_support: bool = False

    def violation(self, x: np.ndarray) -> float:
        """Largest violation of the inequalities and bounds at x [N or N m] (0 when all hold)."""
        if self.stacked is not None:
            g_all, h_all = self.stacked
            return max(float(_MAX(g_all @ x - h_all)), 0.0)
        g = (self.G @ x - self.h).max() if self.h.size else 0.0  # ndarray.max: no np.max wrapper per tick
        return float(max(g, (self.x_l - x).max(), (x - self.x_u).max(), 0.0))


@dataclass
class WrenchSolution:
    """Result of :func:`solve_wrench_qp`.

    Attributes:
        x: the stacked foot wrenches, (6 k,).
        method: ``"closed_form"``, ``"qp"`` or ``"softened"`` (eq. 7 could not be met).
        residual: norm of ``A x - b`` (non-zero only when softened).
    """

    x: np.ndarray
    method: str
    residual: float

    @property
    def softened(self) -> bool:
        return self.method == "softened"


def contact_inequalities(contact: ContactModel, in_contact: np.ndarray, f_min: np.ndarray | None = None,
                         f_max: np.ndarray | None = None, single_support: bool = False) -> tuple[np.ndarray, ...]:
    """Contact model of eq. (8) for k feet: ``(G, h, x_l, x_u)``, G of shape (10 k, 6 k).

    f_min, f_max: per-foot normal force bounds (k,) [N] of the feet in contact (a contact plan's
    load ramp); None: ``contact.f_min`` and no upper bound. single_support: a walk's single support
    (the torsion bound is ``contact.mu_torsion_single_support``).
    """
    k = len(in_contact)
    mu = contact.mu / np.sqrt(2.0)  # inner pyramid of the friction cone
    shrink = 1.0 - contact.cop_margin
    row = np.zeros((10, WRENCH))
    torsion = contact.mu_torsion_single_support if single_support else contact.mu_torsion
    for i, (axis, coef) in enumerate(((0, mu), (1, mu), (3, contact.half_width * shrink),
                                      (4, contact.half_length * shrink), (5, torsion))):
        row[2 * i, axis], row[2 * i, 2] = 1.0, -coef
        row[2 * i + 1, axis], row[2 * i + 1, 2] = -1.0, -coef
    g = np.zeros((10 * k, WRENCH * k))
    x_l = np.full(WRENCH * k, -np.inf)
    x_u = np.full(WRENCH * k, np.inf)
    for i in range(k):
        g[10 * i : 10 * i + 10, WRENCH * i : WRENCH * i + WRENCH] = row
        if in_contact[i]:
            x_l[WRENCH * i + 2] = contact.f_min if f_min is None else f_min[i]
            if f_max is not None:
                x_u[WRENCH * i + 2] = f_max[i]
        else:
            x_l[WRENCH * i : WRENCH * i + WRENCH] = 0.0
            x_u[WRENCH * i : WRENCH * i + WRENCH] = 0.0
    return g, np.zeros(10 * k), x_l, x_u


_CACHE: dict = {}  # contact pattern -> constant parts of the QP (they change only with the pattern)


def build_wrench_qp(grasp_map: np.ndarray, rhs: np.ndarray, default: np.ndarray, weights: np.ndarray,
                    contact: ContactModel, in_contact: np.ndarray, f_min: np.ndarray | None = None,
                    f_max: np.ndarray | None = None, single_support: bool = False) -> WrenchQP:
    """Builds the QP of eqs. (6)-(8).

    Args:
        grasp_map: (6, 6 k) maps the sole-frame foot wrenches to the total wrench at C.
        rhs: (6,) the wrench the feet must provide at C: ``m g0 - F_c - Ad_int^T F_int``.
        default: (6 k,) the default distribution F_def.
        weights: (6 k,) diagonal of Q.
        contact: the foot contact model.
        in_contact: (k,) bool, which feet carry load.
        f_min, f_max: per-foot normal force bounds (k,) [N], see :func:`contact_inequalities`.
        single_support: a walk's single support, see :func:`contact_inequalities`.
    """
    bounds = tuple(None if b is None else np.asarray(b, dtype=float).tobytes() for b in (f_min, f_max))
    key = (contact, tuple(bool(c) for c in in_contact), weights.tobytes(), bounds, single_support)
    cached = _CACHE.get(key)
    if cached is None:
        g, h, x_l, x_u = contact_inequalities(contact, np.asarray(in_contact, dtype=bool), f_min, f_max, single_support)
        eye = np.eye(len(x_l))
        lo, up = np.isfinite(x_l), np.isfinite(x_u)
        stacked = (np.vstack([g, -eye[lo], eye[up]]), np.concatenate([h, -x_l[lo], x_u[up]]))
        cached = (g, h, x_l, x_u, np.diag(2.0 * weights), stacked)
        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[key] = cached
    g, h, x_l, x_u, p, stacked = cached
    return WrenchQP(P=p, c=-2.0 * weights * default, A=grasp_map, b=rhs, G=g, h=h, x_l=x_l, x_u=x_u,
                    default=default, weights=weights, stacked=stacked, single_support=single_support)


def _same(a: tuple | None, b: tuple | None) -> bool:
    """Whether two tuples hold the very same objects (identity, not equality)."""
    return a is not None and b is not None and all(x is y for x, y in zip(a, b, strict=True))


class WrenchSolver:
    """Solves :class:`WrenchQP` problems tick after tick, reusing piqp's workspaces.

    Args:
        tol: accepted constraint violation of a closed-form solution [N or N m].
        soften_weight: weight of the equality residual when eq. (7) has to be softened.
        soften_moment_weights: relative weight of the three moment rows of that residual, scalar or
            (3,) (the force rows have 1). Below 1, a demand that the contacts cannot meet is met in
            its force (the CoM is caught) at the cost of its moment (the trunk rotates: a hip
            strategy).
        single_support_moment_weights: those weights for a walk's single support (``solve(...,
            single_support=True)``); None: ``soften_moment_weights``.
    """

    def __init__(self, tol: float = 1e-9, soften_weight: float = 1e4,
                 soften_moment_weights: float | np.ndarray = 1.0,
                 single_support_moment_weights: float | np.ndarray | None = None) -> None:
        self.tol = tol
        self.soften_weight = soften_weight
        self.soften_moment_weights = np.broadcast_to(np.asarray(soften_moment_weights, dtype=float), (3,)).copy()
        single = soften_moment_weights if single_support_moment_weights is None else single_support_moment_weights
        self.single_support_moment_weights = np.broadcast_to(np.asarray(single, dtype=float), (3,)).copy()
        self._qp: piqp.DenseSolver | None = None
        self._soft: piqp.DenseSolver | None = None
        self._shape: tuple[int, int] | None = None
        self._soft_shape: tuple[int, int] | None = None
        # free-entry mask of the last bounds seen: build_wrench_qp reuses the bound arrays of a
        # contact pattern, so the mask changes only with the pattern
        self._free: tuple | None = None
        # the arrays of the problem piqp holds (P, G, h, bounds): while the same ones come (one
        # contact pattern), an update passes only what changes tick by tick
        self._fixed: tuple | None = None
        self._soft_fixed: tuple | None = None
        self._minus_inf = np.zeros(0)

    @staticmethod
    def _new() -> piqp.DenseSolver:
        s = piqp.DenseSolver()
        s.settings.eps_abs = 1e-9
        s.settings.eps_rel = 1e-10
        s.settings.max_iter = 100
        return s

    def solve(self, qp: WrenchQP, closed_form: bool = True, single_support: bool | None = None,
              feasible: bool | None = None) -> WrenchSolution:
        """Closed form if it meets the inequalities, else piqp, else the softened problem.

        Args:
            qp: the problem.
            closed_form: False skips the closed-form try (the caller already found it infeasible).
            single_support: a walk's single support: a softened problem weights its moment rows by
                ``single_support_moment_weights``; None: the problem's own ``qp.single_support``.
            feasible: False: the caller knows that no x meets (7) and (8) (the only solution of (7)
                violates (8) by more than :data:`INFEASIBLE_MARGIN`): the softened problem at once;
                None or True: the hard QP is tried first, as without the argument.
        """
        if single_support is None:
            single_support = qp.single_support
        if feasible is False:
            return self._softened(qp, single_support)
        if closed_form:
            x = self._closed_form(qp)
            if x is not None:
                worst = qp.violation(x)
                if worst <= self.tol:
                    return WrenchSolution(x, "closed_form", 0.0)
                if self._free[3] == qp.A.shape[0] and worst > INFEASIBLE_MARGIN:  # x is (7)'s only solution
                    return self._softened(qp, single_support)
        shape = (qp.A.shape[0], qp.G.shape[0])
        a = np.asfortranarray(qp.A)
        fixed = (qp.P, qp.G, qp.h, qp.x_l, qp.x_u)
        if self._qp is None or self._shape != shape:
            self._qp = self._new()
            self._qp.setup(np.asfortranarray(qp.P), qp.c, a, qp.b, np.asfortranarray(qp.G), self._h_l(qp), qp.h,
                           qp.x_l, qp.x_u)
            self._shape = shape
        elif _same(fixed, self._fixed):  # the contact pattern's arrays: only the grasp map and demand changed
            # and the last scaling serves (15 % faster on recorded Balance-v0 problems, same accuracy)
            self._qp.settings.preconditioner_reuse_on_update = True
            self._qp.update(c=qp.c, A=a, b=qp.b)
        elif _same(fixed[1:3], self._fixed[1:3] if self._fixed else None):
            # the same pattern with this tick's weights and normal force bounds (a contact plan's load ramp)
            self._qp.settings.preconditioner_reuse_on_update = True
            self._qp.update(P=np.asfortranarray(qp.P), c=qp.c, A=a, b=qp.b, x_l=qp.x_l, x_u=qp.x_u)
        else:
            self._qp.settings.preconditioner_reuse_on_update = False
            self._qp.update(P=np.asfortranarray(qp.P), c=qp.c, A=a, b=qp.b, G=np.asfortranarray(qp.G),
                            h_l=self._h_l(qp), h_u=qp.h, x_l=qp.x_l, x_u=qp.x_u)
        self._fixed = fixed  # holding the arrays keeps their identities unique
        status = self._qp.solve()
        if status == piqp.PIQP_SOLVED:
            return WrenchSolution(np.array(self._qp.result.x), "qp", 0.0)
        return self._softened(qp, single_support)

    def _h_l(self, qp: WrenchQP) -> np.ndarray:
        """The (absent) lower bounds of G x <= h: -inf, one array per length."""
        if self._minus_inf.shape != qp.h.shape:
            self._minus_inf = np.full_like(qp.h, -np.inf)
        return self._minus_inf

    def _closed_form(self, qp: WrenchQP) -> np.ndarray | None:
        """Equality-constrained minimum of eq. (6) s.t. (7) and the zero wrenches of lifted feet.

        With W = Q^-1 on the free entries a (those not fixed by the bounds) and x0 the default
        distribution (fixed entries at their bound): x = x0 + W a^T (a W a^T)^-1 (b - A x0).
        None when there are fewer free entries than equations or a W a^T is singular.
        """
        cache = self._free
        if cache is not None and cache[0] is qp.x_l and cache[1] is qp.x_u:  # same bound arrays as last tick
            free, n_free = cache[2], cache[3]
        else:
            free = qp.x_l != qp.x_u  # entries not fixed by the bounds
            n_free = int(np.count_nonzero(free))
            self._free = (qp.x_l, qp.x_u, free, n_free)  # holding the arrays keeps their identity unique
        if n_free == 0 or n_free < qp.A.shape[0]:
            return None  # nothing free, or fewer free entries than equations: leave it to the QP
        if n_free == free.size:  # both feet in contact: no fancy indexing
            a, winv = qp.A, 1.0 / qp.weights
            x = qp.default.copy()
        else:
            a, winv = qp.A[:, free], 1.0 / qp.weights[free]
            x = qp.x_l.copy()
            x[free] = qp.default[free]
        r = qp.b - qp.A @ x
        # a W a^T is 6x6 SPD: LAPACK's Cholesky solve directly (np.linalg.solve's wrapper costs more)
        _, y, info = dposv(((a * winv) @ a.T).T, r, lower=1, overwrite_a=1)  # symmetric: .T is F-ordered
        if info != 0:
            return None
        if n_free == free.size:
            x += winv * (y @ a)
        else:
            x[free] += winv * (y @ a)
        return x

    def _softened(self, qp: WrenchQP, single_support: bool = False) -> WrenchSolution:
        """Closest feasible distribution: eq. (7) moved into the cost with a large weight,
        ``min (6) + (A x - b)^T S (A x - b)``, S = soften_weight diag(1, 1, 1, m_x, m_y, m_z) (m: the
        single-support weights in a walk's single support)."""
        rows = np.full(qp.A.shape[0], self.soften_weight)
        rows[3:] *= self.single_support_moment_weights if single_support else self.soften_moment_weights
        ats = qp.A.T * rows
        p = np.asfortranarray(qp.P + 2.0 * ats @ qp.A)
        c = qp.c - 2.0 * ats @ qp.b
        fixed = (qp.G, qp.h, qp.x_l, qp.x_u)
        if self._soft is None or self._soft_shape != qp.G.shape:
            self._soft = self._new()
            self._soft.setup(p, c, None, None, np.asfortranarray(qp.G), self._h_l(qp), qp.h, qp.x_l, qp.x_u)
            self._soft_shape = qp.G.shape
        elif _same(fixed, self._soft_fixed):
            self._soft.settings.preconditioner_reuse_on_update = True
            self._soft.update(P=p, c=c)
        else:
            self._soft.settings.preconditioner_reuse_on_update = False
            self._soft.update(P=p, c=c, G=np.asfortranarray(qp.G), h_l=self._h_l(qp), h_u=qp.h, x_l=qp.x_l,
                              x_u=qp.x_u)
        self._soft_fixed = fixed
        status = self._soft.solve()
        if status == piqp.PIQP_SOLVED:
            x = np.array(self._soft.result.x)
        else:  # even the bounds are contradictory: fall back to the lower bounds (finite by design)
            x = np.where(np.isfinite(qp.x_l), qp.x_l, 0.0)
        return WrenchSolution(x, "softened", float(np.linalg.norm(qp.A @ x - qp.b)))
