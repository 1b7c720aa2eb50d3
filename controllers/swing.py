"""Swing-foot trajectories and the contact schedule of a walk.

A swing lifts the foot off its old pose, carries it at up to ``height`` above the floor along the
straight floor line to its landing pose (yaw interpolated) and puts it down flat, with zero velocity
and acceleration at lift-off and touchdown. Its time law is the quintic smoothstep
``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` of the normalized time ``u`` in [0, 1]; the height adds the bump
``64 u^3 (1 - u)^3`` (1 at mid-swing, flat at both ends), less ``sink s((u - SINK_START) / (1 -
SINK_START))`` over the swing's last part: the target ends ``sink`` below the floor, so that the
foot, which follows it through a compliance and lags it, reaches the floor near the planned
touchdown. Measured as the first tick at which the landing sole carries 10 % of the weight
(``benchmarks/bench_walking.py``'s touchdown delay, 1 m straight and 180 deg in place): with no sink
+18 ... +50 ms late walking straight (-26 ... +14 ms turning in place); with 1 cm sunk along the
whole swing (``s(u)``) 66-75 ms early, the foot pressed on the floor with up to 17 % of the weight
while still outside the wrench distribution; sunk over the last 10 % -16 ... -31 ms. Because the
floor path depends on ``s`` only, its footprint (:func:`swing_footprint`) can be checked against
obstacles without the timing.

Load shares: in single support the stance foot carries everything (1) and the swing foot nothing
(0); in double support the share of a foot is the fraction that puts the centre of pressure at the
VRP, with each foot pressing at its sole centre (:func:`load_share`). At touchdown the VRP is
still on the old stance foot and at lift-off it has reached the new one, so the shares ramp
continuously from 0 after touchdown and to 0 before lift-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.footprints import SOLE_SIZE, convex_polygon, rectangle_corners, wrap_angle

SIDES = ("left", "right")
"""Foot order of every per-foot array of the walking code (index 0 left, 1 right)."""

SINK_START = 0.9
"""Normalized swing time from which the height target sinks below the floor (module docstring) [1]."""

SWING_FOOTPRINT_SAMPLES = 9
"""Sole poses sampled along a swing for its floor footprint (including both ends)."""


def _smoothstep(u: float) -> tuple[float, float]:
    """Quintic smoothstep s(u) and ds/du on [0, 1] (zero first and second derivatives at both ends)."""
    u2 = u * u
    return u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - u) ** 2


def _bump(u: float) -> tuple[float, float]:
    """Height profile h(u) = 64 u^3 (1 - u)^3 (peak 1 at u = 0.5) and dh/du."""
    w = u * (1.0 - u)
    return 64.0 * w**3, 192.0 * w * w * (1.0 - 2.0 * u)


def swing_path_se2(start: np.ndarray, end: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Floor poses (K, 3) of the swing foot at path parameters ``s`` (K,) in [0, 1].

    The position runs on the straight line from ``start`` to ``end`` and the yaw turns the short
    way round, both linear in ``s``.
    """
    s = np.asarray(s, dtype=float)[:, None]
    start = np.asarray(start, dtype=float)
    delta = np.asarray(end, dtype=float) - start
    delta[2] = wrap_angle(delta[2])
    return start + s * delta


def swing_footprint(start: np.ndarray, end: np.ndarray, size=SOLE_SIZE,
                    samples: int = SWING_FOOTPRINT_SAMPLES) -> np.ndarray:
    """Convex floor footprint (V, 2) [m] swept by the sole between two planar poses (3,).

    The convex hull of the sole rectangles at ``samples`` evenly spaced path parameters; it covers
    the whole swing (the sole's height is ignored, so an obstacle above the floor counts too).
    """
    poses = swing_path_se2(start, end, np.linspace(0.0, 1.0, samples))
    return convex_polygon(np.concatenate([rectangle_corners(p, size) for p in poses]), "swing footprint")


def pose_matrix(x: float, y: float, z: float, yaw: float, out: np.ndarray) -> np.ndarray:
    """Write the 4x4 homogeneous pose of a flat foot (rotation about z only) into ``out``."""
    c, s = np.cos(yaw), np.sin(yaw)
    out[:] = 0.0
    out[0, 0] = c
    out[0, 1] = -s
    out[1, 0] = s
    out[1, 1] = c
    out[2, 2] = 1.0
    out[3, 3] = 1.0
    out[0, 3] = x
    out[1, 3] = y
    out[2, 3] = z
    return out


@dataclass(frozen=True)
class SwingTrajectory:
    """One swing of one foot, from its lift-off pose to its landing pose.

    Attributes:
        start: planar pose of the sole at lift-off, (3,) [m, m, rad].
        end: planar pose of the sole at touchdown, (3,) [m, m, rad].
        t0: lift-off time [s].
        duration: swing (single-support) time [s], > 0.
        height: clearance of the sole above the floor at mid-swing [m], >= 0.
        floor_z: height of the sole frame on the floor [m].
        sink: depth below the floor at which the height target ends [m], >= 0 (module docstring).
    """

    start: np.ndarray
    end: np.ndarray
    t0: float
    duration: float
    height: float
    floor_z: float = 0.0
    sink: float = 0.0

    def __post_init__(self) -> None:
        if not (self.duration > 0.0 and np.isfinite(self.duration)):
            raise ValueError(f"swing duration must be positive [s], got {self.duration!r}")
        if not (self.height >= 0.0 and np.isfinite(self.height)):
            raise ValueError(f"swing height must be >= 0 [m], got {self.height!r}")
        if not (self.sink >= 0.0 and np.isfinite(self.sink)):
            raise ValueError(f"swing sink must be >= 0 [m] (a depth below the floor), got {self.sink!r}")
        for name in ("start", "end"):
            pose = np.asarray(getattr(self, name), dtype=float)
            if pose.shape != (3,) or not np.all(np.isfinite(pose)):
                raise ValueError(f"swing {name} must be a finite planar pose (x, y, yaw), got {pose!r}")
            object.__setattr__(self, name, pose)
        delta = self.end - self.start
        delta[2] = float(wrap_angle(delta[2]))
        object.__setattr__(self, "_delta", delta)

    def evaluate(self, t: float, pose: np.ndarray, twist: np.ndarray) -> None:
        """Write the sole's desired pose (4, 4) and twist (6,) = (v, omega) in world at time ``t`` [s].

        Before lift-off the foot rests at ``start``, after touchdown at ``end`` (``sink`` below the floor).
        """
        u = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        s, ds = _smoothstep(u)
        h, dh = _bump(u)
        k, dk = _smoothstep(max(u - SINK_START, 0.0) / (1.0 - SINK_START))
        dk /= 1.0 - SINK_START
        d = self._delta
        x, y, yaw = self.start + s * d
        pose_matrix(x, y, self.floor_z + self.height * h - self.sink * k, yaw, pose)
        rate = 1.0 / self.duration
        twist[:] = 0.0
        twist[0] = d[0] * ds * rate
        twist[1] = d[1] * ds * rate
        twist[2] = (self.height * dh - self.sink * dk) * rate
        twist[5] = d[2] * ds * rate

    def params(self) -> np.ndarray:
        """The swing as the compiled evaluation's row (:data:`SWING_PARAMS` floats): start (x, y, yaw)
        [m, m, rad], the wrapped change start -> end (3) [m, m, rad], t0 and duration [s], height,
        floor_z and sink [m]."""
        return np.array([*self.start, *self._delta, self.t0, self.duration, self.height, self.floor_z, self.sink])

    def footprint(self, size=SOLE_SIZE, samples: int = SWING_FOOTPRINT_SAMPLES) -> np.ndarray:
        """Convex floor footprint (V, 2) [m] of this swing (:func:`swing_footprint`)."""
        return swing_footprint(self.start, self.end, size, samples)


SWING_PARAMS = 11
"""Length of a swing's row for :func:`swing_into` (:meth:`SwingTrajectory.params`)."""


@njit(cache=True, nogil=True)
def swing_into(p: np.ndarray, t: float, pose: np.ndarray, twist: np.ndarray) -> None:
    """:meth:`SwingTrajectory.evaluate` compiled, for the swing of row ``p`` (:meth:`SwingTrajectory.params`):
    the same operations in the same order (tests/test_dcm.py compares the two)."""
    u = min(max((t - p[6]) / p[7], 0.0), 1.0)
    u2 = u * u
    s, ds = u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - u) ** 2
    w = u * (1.0 - u)
    h, dh = 64.0 * w**3, 192.0 * w * w * (1.0 - 2.0 * u)
    v = max(u - SINK_START, 0.0) / (1.0 - SINK_START)
    v2 = v * v
    k, dk = v2 * v * (10.0 - 15.0 * v + 6.0 * v2), 30.0 * v2 * (1.0 - v) ** 2
    dk /= 1.0 - SINK_START
    x, y, yaw = p[0] + s * p[3], p[1] + s * p[4], p[2] + s * p[5]
    c, sn = math.cos(yaw), math.sin(yaw)
    pose[:] = 0.0
    pose[0, 0], pose[0, 1], pose[1, 0], pose[1, 1], pose[2, 2], pose[3, 3] = c, -sn, sn, c, 1.0, 1.0
    pose[0, 3], pose[1, 3], pose[2, 3] = x, y, p[9] + p[8] * h - p[10] * k
    rate = 1.0 / p[7]
    twist[:] = 0.0
    twist[0] = p[3] * ds * rate
    twist[1] = p[4] * ds * rate
    twist[2] = (p[8] * dh - p[10] * dk) * rate
    twist[5] = p[5] * ds * rate


@njit(cache=True, nogil=True)
def load_share_of(vx: float, vy: float, ax: float, ay: float, bx: float, by: float) -> float:
    """:func:`load_share` compiled: foot b's share in [0, 1] from the VRP (vx, vy) and the sole centres of
    feet a (ax, ay) and b (bx, by) [m], floats (the caller checks that the centres are apart)."""
    abx, aby = bx - ax, by - ay
    share = ((vx - ax) * abx + (vy - ay) * aby) / (abx * abx + aby * aby)
    return min(max(share, 0.0), 1.0)


def load_share(vrp_xy: np.ndarray, centre_a: np.ndarray, centre_b: np.ndarray) -> float:
    """Share in [0, 1] of foot ``b`` when both feet are down, from the VRP's place between the feet.

    The fraction of the normal load on ``b`` that puts the centre of pressure at the VRP's
    projection on the line between the sole centres (each foot pressing at its centre); clipped to
    [0, 1]. Foot ``a`` carries the rest.

    Args:
        vrp_xy: floor position of the VRP, (2,) [m].
        centre_a, centre_b: sole centres of the two feet, (2,) [m].
    """
    ab = (centre_b[0] - centre_a[0], centre_b[1] - centre_a[1])
    norm2 = ab[0] * ab[0] + ab[1] * ab[1]
    if norm2 <= 0.0:
        raise ValueError("the two sole centres coincide; the feet must be apart to share a load")
    share = ((vrp_xy[0] - centre_a[0]) * ab[0] + (vrp_xy[1] - centre_a[1]) * ab[1]) / norm2
    return min(max(share, 0.0), 1.0)
