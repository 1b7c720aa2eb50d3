"""DCM walking trajectories and the DCM tracking law (Englsberger, Ott, Albu-Schaeffer, T-RO 2015).

With the CoM ``x`` at a constant height ``z_com`` above the floor and ``b = sqrt(z_com / g)``, the
divergent component of motion (DCM) is ``xi = x + b xdot`` and the virtual repellent point (VRP)
``r_vrp = xi - b xidot``; the CoM follows the DCM, ``xdot = -(x - xi) / b``, and the total force on
the robot is ``F = m / b^2 (x - r_vrp)`` (the VRP lies ``z_com`` above the floor, so the vertical
part balances gravity).

The plan (:class:`WalkPlan`) puts one VRP on each stance sole's centre raised by ``z_com``, and a
last one between the final feet. For a constant VRP ``r_i`` the DCM is
``xi(t) = r_i + exp((t - t_{i+1}) / b) (xi_{i+1} - r_i)``; the end-of-step DCMs come from the
closed-form backward recursion ``xi_i = r_i + exp(-T_i / b) (xi_{i+1} - r_i)`` from the last VRP
(where the DCM comes to rest). Each VRP switch ``t_i`` has a double-support phase around it,
``[t_i - alpha T_ds, t_i + (1 - alpha) T_ds]``, on which the DCM is the cubic polynomial joining
its values and velocities on the neighbouring exponentials (continuous double support): DCM and DCM
velocity are continuous, so the VRP is too. The walk starts from standing (a cubic from the DCM at
the CoM at rest to the first single support: the VRP shifts from the CoM toward the first stance
foot) and stops with the DCM at rest between the feet.

The CoM is the exact solution of ``xdot = -(x - xi) / b`` on every piece (a polynomial plus
exponentials), continuous from the CoM at rest, so :meth:`WalkPlan.sample` is a closed-form O(1)
evaluation: no integration, no search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from controllers.footsteps import FootstepPlan
from controllers.swing import SWING_PARAMS, SwingTrajectory, load_share, load_share_of, pose_matrix, swing_into

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2]."""

LOOKUP_STEP = 1e-3
"""Time grid of the segment lookup table [s] (the 1 kHz control tick)."""

_TAU_MAX = 40.0
"""Longest time into a piece the evaluation uses, in units of b (e^40 stays finite; e^-40 is rest)."""

STEP_TIME_RANGE = (0.6, 1.0)
DOUBLE_SUPPORT_RANGE = (0.1, 0.3)
"""Allowed step and double-support durations [s] (estimates for TORO, TORO_SPEC.md Walking)."""

ALPHA_RANGE = (0.2, 0.8)
"""Allowed fraction of the double support before the VRP switch (the VRP stays on the soles)."""


@dataclass(frozen=True)
class WalkTiming:
    """Timing of a walk. The defaults are measured on the model (benchmarks/bench_walking.py).

    Attributes:
        step_time: one step, single plus double support [s], in [0.6, 1.0]. 0.7 s: with 0.20 m steps
            0.26 m/s on the 2 m straight walk; 0.6 s and 1.0 s walk too (tests/test_gait.py).
        double_support: both feet down between touchdown and the next lift-off [s], in [0.1, 0.3].
            0.1 s: the swing gets the rest of the step, so the swing leg accelerates less (its peak
            acceleration goes as 1 / single_support^2). With 0.2 s and 0.20 m steps of 0.8 s the
            swing leg's deceleration moved the stance sole's centre of pressure onto its heel edge
            late in single support and the hip pitch drives (100 Nm) saturated; the walk fell.
        alpha: fraction of each double support before its VRP switch, in [0.2, 0.8] (nearer 0 or 1
            the cubic's VRP overshoots the soles by up to 9 cm at 0 or 1; 2 cm at 0.1 or 0.9).
        start_time: from standing still to the first lift-off (the DCM shifts onto the first stance
            foot) [s], in [0.3, 3.0].
        settle_time: after the last touchdown's double support, while the CoM comes to rest between
            the feet [s], >= 0.
        swing_height: sole clearance above the floor at mid-swing [m], in [0, 0.15].
        swing_sink: depth below the floor at which the swing foot's height target ends [m], in
            [0, 0.03] (:class:`~controllers.swing.SwingTrajectory`: sunk over the swing's last 10 %).
            0.01: the landing sole carries 10 % of the weight 16-31 ms before the planned touchdown
            (1 m straight, 180 deg in place; ``benchmarks/bench_walking.py``'s touchdown delay); with 0
            it was up to 50 ms late (the foot lags its target through the foot compliance), which
            shortened the load transfer of the double support.
    """

    step_time: float = 0.7
    double_support: float = 0.1
    alpha: float = 0.5
    start_time: float = 1.0
    settle_time: float = 1.5
    swing_height: float = 0.05
    swing_sink: float = 0.01

    def __post_init__(self) -> None:
        checks = (("step_time", *STEP_TIME_RANGE), ("double_support", *DOUBLE_SUPPORT_RANGE), ("alpha", *ALPHA_RANGE),
                  ("start_time", 0.3, 3.0), ("settle_time", 0.0, math.inf), ("swing_height", 0.0, 0.15),
                  ("swing_sink", 0.0, 0.03))
        for name, low, high in checks:
            value = getattr(self, name)
            if not (math.isfinite(value) or high == math.inf) or not (low <= value <= high):
                raise ValueError(f"WalkTiming.{name} must lie in [{low}, {high}], got {value!r}")

    @property
    def single_support(self) -> float:
        """Swing time [s]."""
        return self.step_time - self.double_support


#: Layout of :attr:`WalkSample.values`: (start, stop) of each field, flattened (C order).
SAMPLE_FIELDS = {"dcm": (0, 3), "dcm_vel": (3, 6), "vrp": (6, 9), "com": (9, 12), "com_vel": (12, 15),
                 "foot_poses": (15, 47), "foot_twists": (47, 59), "load_share": (59, 61)}
SAMPLE_SIZE = 61
_SAMPLE_SHAPES = {"foot_poses": (2, 4, 4), "foot_twists": (2, 6)}


def _sample_values() -> np.ndarray:
    """A fresh :attr:`WalkSample.values`: at rest, feet at the origin, even shares."""
    v = np.zeros(SAMPLE_SIZE)
    v[slice(*SAMPLE_FIELDS["foot_poses"])] = np.tile(np.eye(4), (2, 1, 1)).ravel()
    v[slice(*SAMPLE_FIELDS["load_share"])] = 0.5
    return v


@dataclass
class WalkSample:
    """The plan at one time; :meth:`WalkPlan.sample` fills one in place (no allocation per tick).

    The arrays are views of one buffer, :attr:`values` (layout :data:`SAMPLE_FIELDS`), so that the
    compiled evaluation takes the sample as one argument; write them in place (``s.com[:] = ...``).

    Attributes:
        t: time since the start of the walk [s].
        step: index of the step swinging now or last (-1 before the first lift-off).
        phase: "start", "single", "double" or "stand" (after the last double support).
        values: every float of the sample, (:data:`SAMPLE_SIZE`,).
        dcm, dcm_vel: desired DCM (3,) [m] and its velocity (3,) [m/s], world frame.
        vrp: desired VRP (3,) [m] (``z_com`` above the floor).
        com, com_vel: CoM (3,) [m] and velocity (3,) [m/s] integrated from the DCM.
        foot_poses: desired sole poses (2, 4, 4), ``SIDES`` order (left, right).
        foot_twists: desired sole twists (2, 6) = (v, omega) in world [m/s, rad/s].
        load_share: each foot's share of the normal load (2,) in [0, 1], summing to 1.
        swing: planned swing flag per foot (2,) (True: the foot is off the floor by plan).
    """

    t: float = 0.0
    step: int = -1
    phase: str = "start"
    values: np.ndarray = field(default_factory=_sample_values, repr=False)
    swing: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))
    dcm: np.ndarray = field(init=False)
    dcm_vel: np.ndarray = field(init=False)
    vrp: np.ndarray = field(init=False)
    com: np.ndarray = field(init=False)
    com_vel: np.ndarray = field(init=False)
    foot_poses: np.ndarray = field(init=False)
    foot_twists: np.ndarray = field(init=False)
    load_share: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if not (type(self.values) is np.ndarray and self.values.shape == (SAMPLE_SIZE,)
                and self.values.dtype == np.float64 and self.values.flags.c_contiguous):
            raise ValueError(f"WalkSample.values must be a contiguous float64 array ({SAMPLE_SIZE},), "
                             f"got {self.values!r}")
        for name, (a, b) in SAMPLE_FIELDS.items():
            view = self.values[a:b]
            setattr(self, name, view.reshape(_SAMPLE_SHAPES[name]) if name in _SAMPLE_SHAPES else view)


def dcm_recursion(vrps: np.ndarray, durations: np.ndarray, b: float) -> np.ndarray:
    """End-of-interval DCMs by the closed-form backward recursion (Englsberger 2015).

    Args:
        vrps: the constant VRPs ``r_0 .. r_n``, (n + 1, 3) [m]; the walk comes to rest at ``r_n``.
        durations: how long each of ``r_0 .. r_{n-1}`` is active, (n,) [s] (``T_0`` is not needed:
            nothing comes before ``r_0``).
        b: DCM time constant [s].

    Returns:
        ``xi_eos`` (n + 1, 3): the DCM at the end of each VRP's interval, ``xi_eos[n-1] =
        xi_eos[n] = r_n`` and ``xi_eos[i] = r_{i+1} + exp(-T_{i+1} / b) (xi_eos[i+1] - r_{i+1})``.
    """
    vrps = np.asarray(vrps, dtype=float)
    durations = np.asarray(durations, dtype=float)
    n = len(durations)
    if vrps.ndim != 2 or len(vrps) != n + 1 or n < 1:
        raise ValueError(f"dcm_recursion needs vrps (n + 1, 3) and durations (n,) with n >= 1, got "
                         f"{vrps.shape}, {durations.shape}")
    xi = np.empty_like(vrps)
    xi[n] = xi[n - 1] = vrps[n]
    for i in range(n - 2, -1, -1):
        xi[i] = vrps[i + 1] + math.exp(-durations[i + 1] / b) * (xi[i + 1] - vrps[i + 1])
    return xi


def hermite_cubic(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, duration: float) -> np.ndarray:
    """Coefficients (4, 3) of the cubic ``c0 + c1 tau + c2 tau^2 + c3 tau^3`` with these end values and slopes."""
    T = duration
    c2 = (3.0 * (p1 - p0) - (2.0 * v0 + v1) * T) / T**2
    c3 = (2.0 * (p0 - p1) + (v0 + v1) * T) / T**3
    return np.stack([p0, v0, c2, c3])


def _com_polynomial(coef: np.ndarray, b: float) -> np.ndarray:
    """The polynomial CoM (4, 3) driven by a polynomial DCM (4, 3): ``(1 + b d/dt)^-1 p = p - b p' + b^2 p'' - ...``."""
    c0, c1, c2, c3 = coef
    return np.stack([c0 - b * c1 + 2 * b**2 * c2 - 6 * b**3 * c3, c1 - 2 * b * c2 + 6 * b**2 * c3,
                     c2 - 3 * b * c3, c3])


def dcm_tracking_force(com: np.ndarray, com_vel: np.ndarray, dcm_ref: np.ndarray, dcm_vel_ref: np.ndarray,
                       b: float, mass: float, gain: float) -> np.ndarray:
    """Desired total contact force on the CoM (3,) [N] from the DCM tracking law (Englsberger 2015).

    ``xi = x + b xdot`` (measured), ``r_vrp,cmd = xi + k b (xi - xi_d) - b xidot_d`` and
    ``F = m / b^2 (x - r_vrp,cmd) + m g e_z``; the DCM error then decays as ``exp(-k t)``.

    Args:
        com, com_vel: measured CoM (3,) [m] and CoM velocity (3,) [m/s], world frame.
        dcm_ref, dcm_vel_ref: the plan's DCM (3,) [m] and DCM velocity (3,) [m/s] at this time.
        b: DCM time constant sqrt(z_com / g) [s].
        mass: robot mass [kg].
        gain: DCM feedback gain k [1/s], > 0 (e.g. 3).
    """
    if not (b > 0.0 and mass > 0.0 and gain > 0.0):
        raise ValueError(f"dcm_tracking_force needs b, mass and gain > 0, got b={b!r}, mass={mass!r}, gain={gain!r}")
    com = np.asarray(com, dtype=float)
    xi = com + b * np.asarray(com_vel, dtype=float)
    vrp_cmd = xi + gain * b * (xi - dcm_ref) - b * np.asarray(dcm_vel_ref, dtype=float)
    force = mass / b**2 * (com - vrp_cmd)
    force[2] += mass * GRAVITY
    return force


@dataclass
class _Piece:
    """One piece of the plan in time: its DCM ``poly(tau) + exp e^(tau/b)`` and its contacts.

    ``pair`` is (a, b): in single support (stance, swing); in double support the share of foot b
    comes from the VRP's place between the soles (:func:`controllers.swing.load_share`).
    """

    t0: float
    kind: str
    step: int
    feet: np.ndarray
    pair: tuple[int, int]
    poly: np.ndarray
    exp: np.ndarray
    swing: SwingTrajectory | None = None


def _constant(point: np.ndarray) -> np.ndarray:
    """Polynomial coefficients (4, 3) of a constant DCM."""
    return np.stack([point, np.zeros(3), np.zeros(3), np.zeros(3)])


class WalkPlan:
    """The timed walk of a footstep plan: DCM, VRP, CoM, swing feet and contact schedule in time.

    Args:
        footsteps: an ``ok`` :class:`~controllers.footsteps.FootstepPlan`.
        com_height: CoM height above the floor while walking, z_com [m].
        timing: the :class:`WalkTiming`.
        com_xy: CoM floor position at the start, (2,) [m] (the robot at rest; default between the
            feet).
        floor_z: height of the sole frames on the floor [m].

    Raises:
        ValueError: a refused footstep plan, a non-positive CoM height, or bad ``com_xy``.
    """

    def __init__(self, footsteps: FootstepPlan, com_height: float, timing: WalkTiming | None = None,
                 com_xy: np.ndarray | None = None, floor_z: float = 0.0) -> None:
        if not footsteps.ok:
            raise ValueError(f"cannot time a refused footstep plan: {footsteps.reason}")
        if not (math.isfinite(com_height) and com_height > 0.0):
            raise ValueError(f"com_height must be a positive height above the floor [m], got {com_height!r}")
        self.footsteps = footsteps
        self.timing = timing if timing is not None else WalkTiming()
        self.com_height = float(com_height)
        self.floor_z = float(floor_z)
        self.b = math.sqrt(self.com_height / GRAVITY)
        self.feet = footsteps.feet()
        start_xy = self.feet[0, :, :2].mean(axis=0) if com_xy is None else np.asarray(com_xy, dtype=float)
        if start_xy.shape != (2,) or not np.all(np.isfinite(start_xy)):
            raise ValueError(f"com_xy must be a finite floor position (2,), got {com_xy!r}")
        self.com_start = np.array([start_xy[0], start_xy[1], self.floor_z + self.com_height])
        self._build_segments()
        self._stack_coefficients()
        self._build_lookup()

    # ------------------------------------------------------------------ construction
    def _vrp(self, xy: np.ndarray) -> np.ndarray:
        return np.array([xy[0], xy[1], self.floor_z + self.com_height])

    def _build_segments(self) -> None:
        """The pieces of the plan in time, each with its DCM and CoM coefficients and its contacts."""
        tm, b = self.timing, self.b
        steps = self.footsteps.steps
        n = len(steps)
        # r_1..r_n on the stance soles of steps 1..n, then the rest point between the final feet
        stance = [1 - s.foot for s in steps]
        self.vrps = np.array([self._vrp(self.feet[k, stance[k], :2]) for k in range(n)]
                             + [self._vrp(self.feet[n, :, :2].mean(axis=0))])
        lift_off = tm.start_time + tm.step_time * np.arange(n)
        touchdown = lift_off + tm.single_support
        switch = touchdown + tm.alpha * tm.double_support  # VRP r_k -> r_{k+1}
        # xi_eos[k]: the DCM at the end of r_{k+1}'s interval (its switch); durations between switches
        self.dcm_eos = dcm_recursion(self.vrps, np.full(n, tm.step_time), b) if n else self.vrps.copy()

        def on_step(k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
            """DCM and velocity at time t on the exponential of step k's VRP."""
            xi = self.vrps[k] + math.exp((t - switch[k]) / b) * (self.dcm_eos[k] - self.vrps[k])
            return xi, (xi - self.vrps[k]) / b

        rest = (self.vrps[-1], np.zeros(3))
        end = on_step(0, lift_off[0]) if n else rest
        pair = (1 - stance[0], stance[0]) if n else (1, 0)
        pieces = [self._cubic(0.0, tm.start_time, (self.com_start, np.zeros(3)), end, "start", -1, self.feet[0], pair)]
        for k in range(n):
            xi0, _ = on_step(k, lift_off[k])
            swing = SwingTrajectory(self.feet[k, steps[k].foot], steps[k].pose, lift_off[k], tm.single_support,
                                    tm.swing_height, self.floor_z, tm.swing_sink)
            pieces.append(_Piece(lift_off[k], "single", k, self.feet[k], (stance[k], steps[k].foot),
                                 _constant(self.vrps[k]), xi0 - self.vrps[k], swing))
            end = on_step(k + 1, lift_off[k + 1]) if k + 1 < n else rest
            pieces.append(self._cubic(touchdown[k], tm.double_support, on_step(k, touchdown[k]), end, "double", k,
                                      self.feet[k + 1], (stance[k], steps[k].foot)))
        t_end = tm.start_time + n * tm.step_time
        pieces.append(_Piece(t_end, "stand", n - 1, self.feet[n], pieces[-1].pair, _constant(self.vrps[-1]),
                             np.zeros(3)))
        self.duration = t_end + tm.settle_time
        self._store(pieces)

    @staticmethod
    def _cubic(t0: float, duration: float, start: tuple, end: tuple, kind: str, step: int, feet: np.ndarray,
               pair: tuple[int, int]) -> _Piece:
        """A double-support piece: the cubic DCM between two (DCM, velocity) states."""
        return _Piece(t0, kind, step, feet, pair, hermite_cubic(start[0], start[1], end[0], end[1], duration),
                      np.zeros(3))

    def _store(self, pieces: list[_Piece]) -> None:
        """Stack the pieces into arrays and chain the CoM through them (continuous, from rest)."""
        b = self.b
        m = len(pieces)
        self._t0 = np.array([p.t0 for p in pieces])
        self._poly = np.stack([p.poly for p in pieces])
        self._exp = np.stack([p.exp for p in pieces])
        self._com_poly = np.stack([_com_polynomial(p.poly, b) for p in pieces])
        self._com_decay = np.empty((m, 3))
        self._kind = [p.kind for p in pieces]
        self._step = [p.step for p in pieces]
        self._swing = [p.swing for p in pieces]
        self._pair = [p.pair for p in pieces]
        self._centres = np.stack([p.feet[:, :2] for p in pieces])
        # the swings and contact pairs as arrays, for the compiled sample (sample_into, PIECE_INDEX)
        self._index = np.array([(-1 if p.swing is None else p.pair[1], *p.pair) for p in pieces], dtype=np.int64)
        self._swing_params = np.stack([np.zeros(SWING_PARAMS) if p.swing is None else p.swing.params()
                                       for p in pieces])
        self._poses = np.empty((m, 2, 4, 4))
        for i, p in enumerate(pieces):
            for f in range(2):
                x, y, yaw = p.feet[f]
                pose_matrix(x, y, self.floor_z, yaw, self._poses[i, f])
        com = self.com_start.copy()
        for i in range(m):
            # x = q(tau) + a/2 e^{tau/b} + d e^{-tau/b}; d makes x continuous at the piece's start
            self._com_decay[i] = com - self._com_poly[i, 0] - 0.5 * self._exp[i]
            if i + 1 < m:
                tau = self._t0[i + 1] - self._t0[i]
                powers = tau ** np.arange(4)
                com = powers @ self._com_poly[i] + 0.5 * self._exp[i] * math.exp(tau / b) \
                    + self._com_decay[i] * math.exp(-tau / b)

    def _stack_coefficients(self) -> None:
        """One (6, 6) matrix per piece: [dcm, com] = [1, tau, tau^2, tau^3, e^(tau/b), e^(-tau/b)] @ C."""
        m = len(self._t0)
        self._coef = np.zeros((m, 6, 6))
        self._coef[:, :4, :3] = self._poly
        self._coef[:, 4, :3] = self._exp
        self._coef[:, :4, 3:] = self._com_poly
        self._coef[:, 4, 3:] = 0.5 * self._exp
        self._coef[:, 5, 3:] = self._com_decay
        # scratch of sample(): the basis, its time derivative and the two products
        self._basis = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 1.0])
        self._slope = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        self._value = np.empty(6)
        self._rate = np.empty(6)

    def _build_lookup(self) -> None:
        grid = np.arange(int(math.ceil(self.duration / LOOKUP_STEP)) + 1) * LOOKUP_STEP
        self._lookup = (np.searchsorted(self._t0, grid, side="right") - 1).astype(np.int64)
        # one row of floats per piece (PIECE_TABLE), so that the compiled sample takes the plan as three arrays
        m = len(self._t0)
        self._table = np.concatenate([self._t0[:, None], self._coef.reshape(m, -1), self._poses.reshape(m, -1),
                                      self._swing_params, self._centres.reshape(m, -1)], axis=1)
        assert self._table.shape[1] == PIECE_WIDTH
        #: The plan's arguments of the compiled sample (:func:`sample_into`): b, lookup, table, index.
        self.sample_args = (self.b, self._lookup, self._table, self._index)

    # ------------------------------------------------------------------ evaluation
    def piece_at(self, t: float) -> int:
        """Index of the plan piece at time ``t`` [s] (O(1): a table on the 1 ms grid)."""
        cell = min(max(int(t / LOOKUP_STEP), 0), len(self._lookup) - 1)
        i = int(self._lookup[cell])
        while i + 1 < len(self._t0) and t >= self._t0[i + 1]:
            i += 1
        return i

    def sample(self, t: float, out: WalkSample | None = None) -> WalkSample:
        """The plan at time ``t`` [s] (clamped to >= 0; after ``duration`` the robot stands).

        One compiled call (:func:`sample_into`) per tick; :meth:`sample_reference` is the same
        evaluation in numpy (tests/test_dcm.py compares the two).

        Args:
            t: time since the start of the walk [s].
            out: a :class:`WalkSample` to fill in place (reuse one per tick); None makes a new one.
        """
        out = WalkSample() if out is None else out
        t = max(float(t), 0.0)
        i = sample_into(t, *self.sample_args, out.values, out.swing)
        out.t = t
        out.phase = self._kind[i]
        out.step = self._step[i]
        return out

    def sample_reference(self, t: float, out: WalkSample | None = None) -> WalkSample:
        """:meth:`sample` in numpy and the swings' :meth:`~controllers.swing.SwingTrajectory.evaluate`
        (the reference form of the compiled evaluation)."""
        out = WalkSample() if out is None else out
        t = max(float(t), 0.0)
        i = self.piece_at(t)
        b = self.b
        tau = min(t - self._t0[i], _TAU_MAX * b)  # only the last piece lasts: its exp term is 0, e^(tau/b) finite
        basis, slope = self._basis, self._slope
        grow, decay = math.exp(tau / b), math.exp(-tau / b)
        basis[1], basis[2], basis[3], basis[4], basis[5] = tau, tau * tau, tau * tau * tau, grow, decay
        slope[2], slope[3], slope[4], slope[5] = 2.0 * tau, 3.0 * tau * tau, grow / b, -decay / b
        np.dot(basis, self._coef[i], out=self._value)
        np.dot(slope, self._coef[i], out=self._rate)
        out.dcm[:] = self._value[:3]
        out.com[:] = self._value[3:]
        out.dcm_vel[:] = self._rate[:3]
        out.com_vel[:] = self._rate[3:]
        np.multiply(out.dcm_vel, -b, out=out.vrp)
        out.vrp += out.dcm
        out.t = t
        out.phase = self._kind[i]
        out.step = self._step[i]
        out.foot_poses[:] = self._poses[i]
        out.foot_twists[:] = 0.0
        out.swing[:] = False
        swing = self._swing[i]
        if swing is not None:
            foot = self._pair[i][1]
            swing.evaluate(t, out.foot_poses[foot], out.foot_twists[foot])
            out.swing[foot] = True
            out.load_share[foot] = 0.0
            out.load_share[1 - foot] = 1.0
        else:
            a_idx, b_idx = self._pair[i]
            share = load_share(out.vrp, self._centres[i, a_idx], self._centres[i, b_idx])
            out.load_share[b_idx] = share
            out.load_share[a_idx] = 1.0 - share
        return out

    def vrp_waypoints(self) -> np.ndarray:
        """The constant VRPs of the steps and the final rest point, (n + 1, 3) [m]."""
        return self.vrps.copy()


#: Columns of a plan's piece table (``WalkPlan._table``, one row per piece): t0 [s], the (6, 6) coefficients
#: (``_stack_coefficients``), the two sole poses (2, 4, 4), the swing's row (:data:`SWING_PARAMS`, zeros
#: without a swing) and the two sole centres (2, 2) [m]; (start, stop) per block.
PIECE_TABLE = {"t0": (0, 1), "coef": (1, 37), "poses": (37, 69), "swing": (69, 69 + SWING_PARAMS),
               "centres": (69 + SWING_PARAMS, 73 + SWING_PARAMS)}
PIECE_WIDTH = 73 + SWING_PARAMS
#: Columns of a plan's piece index (``WalkPlan._index``): the swing foot (-1: none) and the contact pair (a, b).
PIECE_INDEX = ("swing_foot", "pair_a", "pair_b")
_COEF, _POSES, _SWING, _CENTRES = (PIECE_TABLE[k][0] for k in ("coef", "poses", "swing", "centres"))
_DCM, _DCM_VEL, _VRP, _COM, _COM_VEL, _FOOT_POSES, _FOOT_TWISTS, _SHARE = (
    SAMPLE_FIELDS[k][0] for k in ("dcm", "dcm_vel", "vrp", "com", "com_vel", "foot_poses", "foot_twists",
                                  "load_share"))


@njit(cache=True, nogil=True)
def sample_into(t: float, b: float, lookup: np.ndarray, table: np.ndarray, index: np.ndarray, values: np.ndarray,
                 swing: np.ndarray) -> int:
    """:meth:`WalkPlan.sample_reference` compiled: the plan's piece at time t >= 0 [s] (returned) and
    its values written into a sample's ``values`` (:data:`SAMPLE_FIELDS`) and ``swing`` (the plan's
    arrays: ``WalkPlan.sample_args``, :data:`PIECE_TABLE`, :data:`PIECE_INDEX`)."""
    cell = min(max(int(t / LOOKUP_STEP), 0), lookup.shape[0] - 1)
    i = lookup[cell]
    while i + 1 < table.shape[0] and t >= table[i + 1, 0]:
        i += 1
    tau = min(t - table[i, 0], _TAU_MAX * b)
    grow, decay = math.exp(tau / b), math.exp(-tau / b)
    basis = (1.0, tau, tau * tau, tau * tau * tau, grow, decay)
    slope = (0.0, 1.0, 2.0 * tau, 3.0 * tau * tau, grow / b, -decay / b)
    for c in range(6):
        value = 0.0
        rate = 0.0
        for r in range(6):
            coef = table[i, _COEF + 6 * r + c]
            value += basis[r] * coef
            rate += slope[r] * coef
        if c < 3:
            values[_DCM + c], values[_DCM_VEL + c] = value, rate
        else:
            values[_COM + c - 3], values[_COM_VEL + c - 3] = value, rate
    for a in range(3):
        values[_VRP + a] = values[_DCM_VEL + a] * -b + values[_DCM + a]
    for j in range(32):
        values[_FOOT_POSES + j] = table[i, _POSES + j]
    for j in range(12):
        values[_FOOT_TWISTS + j] = 0.0
    swing[:] = False
    foot = index[i, 0]
    if foot >= 0:
        poses = values[_FOOT_POSES : _FOOT_POSES + 32].reshape(2, 4, 4)
        twists = values[_FOOT_TWISTS : _FOOT_TWISTS + 12].reshape(2, 6)
        swing_into(table[i, _SWING : _SWING + SWING_PARAMS], t, poses[foot], twists[foot])
        swing[foot] = True
        values[_SHARE + foot] = 0.0
        values[_SHARE + 1 - foot] = 1.0
    else:
        a, f = index[i, 1], index[i, 2]
        ax, ay = table[i, _CENTRES + 2 * a], table[i, _CENTRES + 2 * a + 1]
        bx, by = table[i, _CENTRES + 2 * f], table[i, _CENTRES + 2 * f + 1]
        if (bx - ax) ** 2 + (by - ay) ** 2 <= 0.0:
            raise ValueError("the two sole centres coincide; the feet must be apart to share a load")
        s = load_share_of(values[_VRP], values[_VRP + 1], ax, ay, bx, by)
        values[_SHARE + f] = s
        values[_SHARE + a] = 1.0 - s
    return i
