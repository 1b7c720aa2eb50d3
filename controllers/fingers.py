"""Finger controller of the i-limb-like hand: one synchronized closure plus the thumb rotation.

The paper closes all fingers in one synchronized motion, the same for every object (Sec. III-B).
This small filter turns a grip command in [0, 1] into position targets of the hand's flexion
motors, rate-limited so that a full close takes ``close_time`` (about 0.8 s on the i-limb).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


class FingerController:
    """Grip command -> finger motor targets.

    Args:
        open_targets: motor targets of the open hand, (6,) [rad] (thumb rotation, thumb flexion,
            index, middle, ring, little).
        closed_targets: motor targets of the fully closed hand, (6,) [rad]; the thumb rotation entry
            is ignored (it is commanded separately).
        close_time: time of a full close [s].
        state: (2,) float array that holds the closure level and the thumb rotation (updated in
            place, so that a compiled caller can run :func:`finger_targets` on it); None: its own.
    """

    def __init__(self, open_targets: np.ndarray, closed_targets: np.ndarray, close_time: float = 0.8,
                 state: np.ndarray | None = None) -> None:
        self.open = np.asarray(open_targets, dtype=float)
        self.closed = np.asarray(closed_targets, dtype=float)
        if self.open.shape != (6,) or self.closed.shape != (6,):
            raise ValueError("open_targets and closed_targets must have shape (6,)")
        if not close_time > 0:
            raise ValueError(f"close_time must be positive, got {close_time!r}")
        self.rate = 1.0 / close_time
        self.span = self.closed - self.open
        if state is None:
            state = np.zeros(2)
        elif not (isinstance(state, np.ndarray) and state.shape == (2,) and state.dtype == np.float64):
            raise ValueError("state must be a float64 array of shape (2,) (closure level, thumb rotation)")
        self.state = state
        self.state[:] = 0.0

    @property
    def level(self) -> float:
        """The closure level in [0, 1] (0 open)."""
        return float(self.state[0])

    def reset(self, level: float = 0.0) -> None:
        """Sets the closure level in [0, 1] (0 open)."""
        self.state[0] = float(np.clip(level, 0.0, 1.0))

    def compute(self, grip: float, thumb_rot: float, dt: float) -> np.ndarray:
        """Motor targets (6,) after ``dt`` seconds toward ``grip`` in [0, 1] (clipped).

        Args:
            grip: 0 open, 1 closed.
            thumb_rot: thumb rotation target [rad] (0: opposition).
            dt: time since the last call [s].
        """
        grip, thumb_rot = float(grip), float(thumb_rot)
        if not (math.isfinite(grip) and math.isfinite(thumb_rot)):
            raise ValueError("grip and thumb_rot must be finite")
        out = np.empty(6)
        finger_targets(self.state, self.open, self.span, self.rate * dt, grip, thumb_rot, out)
        return out


@njit(cache=True, nogil=True)
def finger_targets(state: np.ndarray, open_targets: np.ndarray, span: np.ndarray, max_step: float, grip: float,
                   thumb_rot: float, out: np.ndarray) -> None:
    """The law of :meth:`FingerController.compute`, compiled (the action layer runs it every tick).

    Args:
        state: (2,) the closure level in [0, 1] and the thumb rotation [rad], updated in place.
        open_targets, span: (6,) the open hand's motor targets and closed minus open [rad].
        max_step: the largest change of the level in this call (rate times the time step).
        grip: the grip command, clipped to [0, 1]; thumb_rot: the thumb rotation target [rad].
        out: (6,) the motor targets [rad].
    """
    level = state[0]
    level += min(max(min(max(grip, 0.0), 1.0) - level, -max_step), max_step)
    state[0], state[1] = level, thumb_rot
    for i in range(6):
        out[i] = open_targets[i] + level * span[i]
    out[0] = thumb_rot
