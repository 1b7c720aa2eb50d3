"""The one command an env step sends to the robot (DESIGN.md "Action layer").

Every action mode (``hand_delta``, ``wbc_setpoint``, Balance's ``com_offset``) turns its action into
one :class:`Command`; :meth:`toro_envs.envs.base.ToroEnv.before_step` applies it in one place,
once per env step, before the physics substeps (the seam dm_control calls ``Task.before_step``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controllers import Targets


@dataclass
class Command:
    """What one env step asks of the robot. ``None`` (or a missing hand in ``grip``) holds what the
    robot was last told.

    Attributes:
        targets: the balancing controller's body targets (CoM and CoM-frame orientation, hand poses
            and twists, null-space posture), see :class:`controllers.Targets`.
        grip: grip level per hand side (``"r"``, ``"l"``) in [0, 1] (0 open, 1 closed).
        gaze: world point (3,) [m] the head camera looks at; None keeps the neck where it is.
        base_goal: pelvis pose (x, y, yaw) [m, m, rad] in world requested from the locomotion layer
            (:mod:`toro_envs.locomotion`); None requests nothing.
    """

    targets: Targets
    grip: dict[str, float] = field(default_factory=dict)
    gaze: np.ndarray | None = None
    base_goal: np.ndarray | None = None
