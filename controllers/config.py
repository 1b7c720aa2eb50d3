"""Gains and weights of the balancing controller: a validated, frozen configuration object."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class ControllerConfigError(ValueError):
    """A gain, weight or frame name of the controller configuration is invalid."""


def _vec3(name: str, value) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ControllerConfigError(f"{name} must be finite, got {value!r}")
    return arr


@dataclass(frozen=True)
class ContactModel:
    """Contact model of a flat rectangular foot (paper eq. 8; TORO_SPEC.md "Controller facts").

    Attributes:
        mu: Coulomb friction used by the controller (half the simulated 1.0, for margin: the
            controller is quasi-static and the real tangential forces overshoot the planned
            ones while the robot moves).
        mu_torsion: torsional friction, |tau_z| <= mu_torsion f_z [m].
        mu_torsion_single_support: the torsional friction of the stance foot in a walk's single
            support (a contact plan with one foot in the wrench distribution) [m]. 0.03: half of what
            the simulated sole holds (friction 1.0 over its 0.20 x 0.10 m, mean distance 0.059 m from
            the centre, pressed evenly), the same margin as ``mu``. With 0.02 (15 N m at the weight)
            the yaw moment a swing leg's late deceleration asks of the stance foot could not be met:
            the QP left it to the pelvis compliance, the pelvis and torso yawed up to 9 deg in the
            first stride of a 2.7 m walk, and walks with longer or turning steps drove the hip and
            knee drives to their limits and fell (benchmarks/bench_walking.py: all 7 falls of the
            200 walks); with 0.03 the pelvis yawed 0.3 deg and a stance sole turned at most 0.04 deg
            in a single support (``tests/test_gait.py``). Standing keeps ``mu_torsion``: 0.03 there
            let the soles slide 9 mm under a 32 N s lateral hip push (the survived push fell from 33.2
            to 31.2 N s, benchmarks/bench_push_limit.py); with two feet down a yaw moment comes from
            the feet's tangential forces.
        half_length: X, half the sole length along its x axis [m]; |tau_y| <= X f_z.
        half_width: Y, half the sole width along its y axis [m]; |tau_x| <= Y f_z.
        f_min: minimum normal force of a foot in contact [N] (unilaterality with margin). About
            10 % of the weight per foot: a foot the QP unloads to near zero slid and lifted
            under lateral pushes (benchmarks/bench_push_limit.py: 26 -> 30 N s survived).
        cop_margin: fraction of the sole half-sizes kept free of the CoP, in [0, 1).
        f_max: normal force bound of a fully loaded foot [N] while a contact plan ramps the loads
            (``controllers.FootTarget.load``: f_z <= load f_max; about twice the weight, so that a
            fully loaded foot is never bound by it). Without a plan no upper bound applies.
        touchdown_force: measured normal force [N] from which a planned stance foot that touches the
            ground counts as landed and enters the wrench distribution.
        touchdown_height: largest height error [m] of a landing foot against its target pose for the
            touchdown to count (a touch far above the planned ground, e.g. on the other foot, does not).
    """

    mu: float = 0.5
    mu_torsion: float = 0.02
    mu_torsion_single_support: float = 0.03
    half_length: float = 0.10
    half_width: float = 0.05
    f_min: float = 80.0
    cop_margin: float = 0.1
    f_max: float = 1500.0
    touchdown_force: float = 30.0
    touchdown_height: float = 0.02

    def __post_init__(self) -> None:
        for name in ("mu", "mu_torsion", "mu_torsion_single_support", "half_length", "half_width", "f_max",
                     "touchdown_force", "touchdown_height"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ControllerConfigError(f"ContactModel.{name} must be positive, got {v!r}")
        if not (np.isfinite(self.f_min) and self.f_min >= 0):
            raise ControllerConfigError(f"ContactModel.f_min must be >= 0 N, got {self.f_min!r}")
        if not 0 <= self.cop_margin < 1:
            raise ControllerConfigError(f"ContactModel.cop_margin must lie in [0, 1), got {self.cop_margin!r}")


@dataclass(frozen=True)
class BalancingConfig:
    """Configuration of :class:`controllers.BalancingController`.

    Gains are not published for TORO; the defaults follow the ranges of TORO_SPEC.md
    ("Controller facts": CoM 1-3 kN/m, pelvis 300-1000 Nm/rad, hand 500-1500 N/m and
    50-150 Nm/rad, null space 10-50 Nm/rad, damping ratio about 0.7).

    Attributes:
        actuated_joints: names of the joints the controller drives, in output order.
        feet: site names of the balancing end-effectors (the soles), right first.
        hands: site names of the interaction end-effectors (the TCPs).
        base_frame: the floating base body (the CoM frame takes its orientation).
        com_stiffness: translational CoM stiffness (3,) [N/m].
        com_damping: translational CoM damping (3,) [N s/m]. 400 in x and y (damping ratio 0.6 with
            the 76 kg robot): against 300 it raised the survived hip push from 22 to 23 N s
            sagittal and from 31 to 33 N s lateral (benchmarks/bench_push_limit.py) - damping
            acts on the DCM's velocity part, which a push changes at once.
        base_rot_stiffness: rotational stiffness of the CoM frame (pelvis orientation) (3,) [Nm/rad].
        base_rot_damping: (3,) [Nm s/rad].
        hand_stiffness: translational hand stiffness (3,) [N/m].
        hand_damping: (3,) [N s/m].
        hand_rot_stiffness: (3,) [Nm/rad].
        hand_rot_damping: (3,) [Nm s/rad].
        null_stiffness: null-space posture stiffness [Nm/rad], scalar or per actuated joint.
        null_damping: null-space damping [Nm s/rad], scalar or per actuated joint.
        joint_damping: extra joint damping applied outside the null space [Nm s/rad], scalar or
            per joint; it damps internal motions the Cartesian tasks do not see.
        force_weight: QP weight of the foot forces (Q, eq. 6).
        torque_weight: QP weight of the foot torques.
        soften_weight: weight of the equality residual in the fallback QP (eq. 7 softened).
        soften_moment_weights: relative weights (3,) of the moment rows (world x, y, z) of that
            residual, each in (0, 1]: when a push asks more of the feet than the contact model
            allows, the CoM force is kept and the pitch moment about C gives way (the trunk
            bends, a hip strategy) rather than both giving way alike. 0.01 about y raised the
            survived sagittal push by about 10 %; giving way in roll (about x) made lateral
            pushes fail earlier, hence 1 there (benchmarks/bench_push_limit.py).
        single_support_moment_weights: the same weights in a walk's single support (a contact plan
            with one foot in the wrench distribution), each in (0, 1]. There the CoP has only the
            stance sole's 10 cm width laterally, and an outward hip push at mid single support
            put it on the sole's edge for the rest of the step; with roll held (1) the DCM
            error stayed and the robot fell from 6.3 N s (the planned next step is on the other
            side and cannot catch it). 0.01 about x lets the trunk roll (a hip strategy in roll):
            lateral 10 N s survived, sagittal unchanged (benchmarks/bench_push_limit.py). Standing
            keeps ``soften_moment_weights``: there, with one foot lifted by a 32 N s lateral push,
            giving way in roll tipped the other sole 8 mm.
        dynamic_projector: use the dynamically consistent null-space projector (else the static one).
        max_hand_force: clamp of the hand compliance force (safety) [N].
        foot_stiffness, foot_damping, foot_rot_stiffness, foot_rot_damping: the Cartesian compliance
            (3,) each [N/m, N s/m, Nm/rad, Nm s/rad] of a foot that follows a target out of the
            wrench distribution (a swing foot, ``controllers.FootTarget.pose``). Stiffer than the
            hand: a swing foot must keep up with its trajectory (TORO_SPEC.md, one-foot probe:
            3000 N/m and 150 Nm/rad halved the lag of the hand's gains). Damping 400 N s/m (about
            critical for the leg's few kg at the sole): with 120 the swing foot lagged its path by up to
            3.6 cm and caught up with forces that drove the hip pitch drives (100 Nm) to their limits
            on 0.20 m steps (benchmarks/bench_walking.py).
        max_foot_force: clamp of that foot compliance force [N].
    """

    actuated_joints: tuple[str, ...]
    feet: tuple[str, ...] = ("r_sole", "l_sole")
    hands: tuple[str, ...] = ("r_hand_tcp",)
    base_frame: str = "pelvis"
    com_stiffness: np.ndarray = field(default_factory=lambda: np.array([1500.0, 1500.0, 3000.0]))
    com_damping: np.ndarray = field(default_factory=lambda: np.array([400.0, 400.0, 500.0]))
    base_rot_stiffness: np.ndarray = field(default_factory=lambda: np.array([600.0, 600.0, 400.0]))
    base_rot_damping: np.ndarray = field(default_factory=lambda: np.array([60.0, 60.0, 40.0]))
    hand_stiffness: np.ndarray = field(default_factory=lambda: np.array([1000.0, 1000.0, 1000.0]))
    hand_damping: np.ndarray = field(default_factory=lambda: np.array([60.0, 60.0, 60.0]))
    hand_rot_stiffness: np.ndarray = field(default_factory=lambda: np.array([80.0, 80.0, 80.0]))
    hand_rot_damping: np.ndarray = field(default_factory=lambda: np.array([4.0, 4.0, 4.0]))
    null_stiffness: float | np.ndarray = 30.0
    null_damping: float | np.ndarray = 3.0
    joint_damping: float | np.ndarray = 0.0
    force_weight: float = 1.0
    torque_weight: float = 20.0
    soften_weight: float = 1e4
    soften_moment_weights: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.01, 1.0]))
    single_support_moment_weights: np.ndarray = field(default_factory=lambda: np.array([0.01, 0.01, 1.0]))
    contact: ContactModel = field(default_factory=ContactModel)
    dynamic_projector: bool = True
    max_hand_force: float = 200.0
    foot_stiffness: np.ndarray = field(default_factory=lambda: np.array([3000.0, 3000.0, 3000.0]))
    foot_damping: np.ndarray = field(default_factory=lambda: np.array([400.0, 400.0, 400.0]))
    foot_rot_stiffness: np.ndarray = field(default_factory=lambda: np.array([150.0, 150.0, 150.0]))
    foot_rot_damping: np.ndarray = field(default_factory=lambda: np.array([6.0, 6.0, 6.0]))
    max_foot_force: float = 300.0

    def __post_init__(self) -> None:
        if len(self.actuated_joints) == 0 or len(set(self.actuated_joints)) != len(self.actuated_joints):
            raise ControllerConfigError("actuated_joints must be a non-empty list of distinct joint names")
        if len(self.feet) == 0:
            raise ControllerConfigError("at least one foot (balancing end-effector) is required")
        for name in ("com_stiffness", "com_damping", "base_rot_stiffness", "base_rot_damping", "hand_stiffness",
                     "hand_damping", "hand_rot_stiffness", "hand_rot_damping", "foot_stiffness", "foot_damping",
                     "foot_rot_stiffness", "foot_rot_damping"):
            arr = _vec3(name, getattr(self, name))
            if np.any(arr < 0):
                raise ControllerConfigError(f"{name} must be >= 0, got {arr}")
            object.__setattr__(self, name, arr)
        if np.any(self.com_stiffness <= 0) or np.any(self.base_rot_stiffness <= 0):
            raise ControllerConfigError("com_stiffness and base_rot_stiffness must be > 0: the CoM frame must be held")
        n = len(self.actuated_joints)
        for name in ("null_stiffness", "null_damping", "joint_damping"):
            raw = np.asarray(getattr(self, name), dtype=float)
            arr = np.full(n, float(raw)) if raw.ndim == 0 else raw.copy()
            if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ControllerConfigError(f"{name} must be >= 0, scalar or one per actuated joint ({n})")
            object.__setattr__(self, name, arr)
        for name in ("force_weight", "torque_weight", "soften_weight", "max_hand_force", "max_foot_force"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ControllerConfigError(f"{name} must be positive, got {v!r}")
        for name in ("soften_moment_weights", "single_support_moment_weights"):
            smw = _vec3(name, getattr(self, name))
            if np.any(smw <= 0) or np.any(smw > 1):
                raise ControllerConfigError(f"{name} must lie in (0, 1], got {smw}")
            object.__setattr__(self, name, smw)
