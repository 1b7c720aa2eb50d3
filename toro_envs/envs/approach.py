"""The paper's Experiment I from afar: TORO/ApproachGrasp-v0."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import EzPickle

from toro_envs.envs.tabletop import GraspRepositionEnv
from toro_envs.scene import SceneConfig
from toro_envs.spatial import se2_to_matrix

#: Distance of the start (pelvis) from the table's centre, where its tag lies, in the floor plane [m]
#: (inclusive range).
START_DISTANCE = (2.0, 4.0)
#: Largest heading offset of the start from facing the table's centre [rad] (45 deg).
HEADING_OFFSET = np.pi / 4
#: Largest distance of a walk's goal [m]: the walk from the start to the table (``walk_range``).
APPROACH_WALK_RANGE = 5.0


class ApproachGraspEnv(GraspRepositionEnv):
    """## Description
    The paper's Experiment I (Fig. 7 (i)-(v)) from afar: TORO starts 2-4 m from a table
    (``START_DISTANCE``, pelvis to the table's centre in the floor plane, where the table's AprilTag
    lies), facing roughly toward it (its heading off the bearing of the table's centre by up to
    +-45 deg, ``HEADING_OFFSET``), at a random bearing around the table. It has to find the table
    (its tag, with the head camera), walk to it, find the object, reposition if no grasp is
    reachable and grasp it: the object lies where the right hand reaches from one of the table's
    candidate bases, as in :class:`GraspRepositionEnv`. Walks as ``GraspReposition-v1``
    (``locomotion="walk"``), with a walk range that covers the walk from the start
    (``APPROACH_WALK_RANGE``).

    ## Action space, observation space, rewards
    As :class:`GraspRepositionEnv`.

    ## Episode end
    As :class:`GraspRepositionEnv` (a fall while walking included); truncated after 5000 steps
    (100 s: the search, the walk to the table, perhaps one to a better base, the grasp).

    ## Reset options
    ``table``, ``table_height``, ``object`` (as :class:`GraspEnv`); there is no ``start_base``.

    ## Arguments
    ``start_distance`` = (2.0, 4.0) m (min, max), ``heading_offset`` = pi / 4 rad (the largest
    offset), ``locomotion`` = ``"walk"``, ``walk_range`` = 5.0 m; and those of
    :class:`GraspRepositionEnv`.

    ## Version history
    * v0: first version.
    """

    reset_options = ("table", "table_height", "object")

    def __init__(self, start_distance: tuple[float, float] = START_DISTANCE, heading_offset: float = HEADING_OFFSET,
                 locomotion: str = "walk", walk_range: float = APPROACH_WALK_RANGE, **kwargs: Any) -> None:
        lo, hi = (float(v) for v in start_distance)
        if not 1.5 <= lo <= hi <= walk_range:
            raise ValueError(f"start_distance must be (min, max) with 1.5 <= min <= max <= walk_range "
                             f"({walk_range} m; nearer starts the table), got {start_distance!r}")
        if not 0.0 <= float(heading_offset) <= np.pi:
            raise ValueError(f"heading_offset must be an angle in [0, pi] rad, got {heading_offset!r}")
        self.start_distance, self.heading_offset = (lo, hi), float(heading_offset)
        super().__init__(locomotion=locomotion, walk_range=walk_range, **kwargs)
        EzPickle.__init__(self, start_distance=start_distance, heading_offset=heading_offset, locomotion=locomotion,
                          walk_range=walk_range, **kwargs)

    def _scene_config(self, rng: np.random.Generator) -> tuple[SceneConfig, np.ndarray]:
        """The scene of :class:`GraspRepositionEnv`, the start drawn around the table (see the class)."""
        config, _ = super()._scene_config(rng)
        centre = se2_to_matrix(*config.table_pose)[:2, 3]
        distance = rng.uniform(*self.start_distance)
        bearing = rng.uniform(-np.pi, np.pi)  # of the start, seen from the table's centre
        offset = rng.uniform(-self.heading_offset, self.heading_offset)
        xy = centre + distance * np.array([np.cos(bearing), np.sin(bearing)])
        return config, np.array([*xy, np.angle(np.exp(1j * (bearing + np.pi + offset)))])


__all__ = ["ApproachGraspEnv"]
