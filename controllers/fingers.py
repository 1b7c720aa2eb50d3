"""Finger controller of the i-limb-like hand: one synchronized closure plus the thumb rotation.

The paper closes all fingers in one synchronized motion, the same for every object (Sec. III-B).
This small filter turns a grip command in [0, 1] into position targets of the hand's flexion
motors, rate-limited so that a full close takes ``close_time`` (about 0.8 s on the i-limb).
"""

from __future__ import annotations

import math

import numpy as np


class FingerController:
    """Grip command -> finger motor targets.

    Args:
        open_targets: motor targets of the open hand, (6,) [rad] (thumb rotation, thumb flexion,
            index, middle, ring, little).
        closed_targets: motor targets of the fully closed hand, (6,) [rad]; the thumb rotation entry
            is ignored (it is commanded separately).
        close_time: time of a full close [s].
    """

    def __init__(self, open_targets: np.ndarray, closed_targets: np.ndarray, close_time: float = 0.8) -> None:
        self.open = np.asarray(open_targets, dtype=float)
        self.closed = np.asarray(closed_targets, dtype=float)
        if self.open.shape != (6,) or self.closed.shape != (6,):
            raise ValueError("open_targets and closed_targets must have shape (6,)")
        if not close_time > 0:
            raise ValueError(f"close_time must be positive, got {close_time!r}")
        self.rate = 1.0 / close_time
        self.level = 0.0
        self._span = self.closed - self.open
        self._thumb = 0.0
        self._out: np.ndarray | None = None  # targets of the last call

    def reset(self, level: float = 0.0) -> None:
        """Sets the closure level in [0, 1] (0 open)."""
        self.level = float(np.clip(level, 0.0, 1.0))
        self._out = None

    def compute(self, grip: float, thumb_rot: float, dt: float) -> np.ndarray:
        """Motor targets (6,) after ``dt`` seconds toward ``grip`` in [0, 1] (clipped).

        Args:
            grip: 0 open, 1 closed.
            thumb_rot: thumb rotation target [rad] (0: opposition).
            dt: time since the last call [s].
        """
        grip, thumb_rot = float(grip), float(thumb_rot)  # plain floats: math instead of numpy per tick
        if not (math.isfinite(grip) and math.isfinite(thumb_rot)):
            raise ValueError("grip and thumb_rot must be finite")
        step = self.rate * dt
        level = self.level + min(max(min(max(grip, 0.0), 1.0) - self.level, -step), step)
        if level == self.level and thumb_rot == self._thumb and self._out is not None:
            return self._out.copy()  # holding: the same targets as last call (most ticks)
        self.level, self._thumb = level, thumb_rot
        out = self.open + level * self._span
        out[0] = thumb_rot
        self._out = out
        return out.copy()
