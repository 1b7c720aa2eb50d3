"""Reachability and capability maps (Porges et al. 2014): offline builder and fast queries.

The map of a kinematic chain says, for TCP poses in the chain's base frame, whether they are
reachable (by voxel and orientation bin, in two staggered grids) and how dexterous the chain is
at a point (the capability index, the fraction of a voxel's orientations that are reachable).
The paper uses it to filter and rank grasps (Sec. III-C) and to choose where the robot stands
(Sec. IV).

Modules:
    kinematics: vectorized forward kinematics of a chain read from a pinocchio model.
    orientations: the orientation set of a voxel (200 approach directions x 12 roll bins), and the
        staggered grid's directions.
    collision: sphere-vs-primitive self-collision model from the MJCF collision geoms.
    maps: :class:`CapabilityMap` (file format, loading with checks, vectorized queries).
    build: the builder CLI, ``python -m reachability.build`` (forward sampling).
    ik: pinocchio IK with restarts, the independent check used by tests and benchmarks.
    plots: PNG pictures of a map (``python -m reachability.plots``).

Example:
    >>> from reachability import CapabilityMap
    >>> cmap = CapabilityMap.load()                 # the shipped map of TORO's waist + right arm
    >>> ok = cmap.is_reachable(grasp_poses_in_pelvis)           # (N,) bool
    >>> c = cmap.capability(grasp_poses_in_pelvis[:, :3, 3])    # (N,) in [0, 1]
    >>> q = cmap.cube_query(grasp_poses_in_pelvis, cube=0.20)  # q.reachable, q.capability

This package never imports ``toro_envs`` or ``expert``: it takes a pinocchio model, joint names,
a base frame and a tip frame as arguments (the TORO defaults live in :mod:`reachability.maps`
and :mod:`reachability.build`, found through ``importlib.resources``).
"""

from reachability.collision import BodyModel, body_model_from_mjcf
from reachability.ik import ChainIK, IKSettings
from reachability.kinematics import BatchChainFK, Chain
from reachability.maps import (
    MANIPULATION_CHAIN,
    CapabilityMap,
    ChainMismatchError,
    CubeQuery,
    MapError,
    MapFileError,
    MapNotFoundError,
    StaleMapError,
)
from reachability.orientations import OrientationSet


def __getattr__(name: str):
    # The builder is imported lazily so that `python -m reachability.build` does not find its own
    # module already imported by the package (runpy warns about that).
    if name in ("BuildSettings", "build_map"):
        from reachability import build

        return getattr(build, name)
    raise AttributeError(f"module 'reachability' has no attribute {name!r}")


__all__ = [
    "MANIPULATION_CHAIN",
    "BodyModel",
    "BuildSettings",
    "CapabilityMap",
    "Chain",
    "ChainIK",
    "BatchChainFK",
    "ChainMismatchError",
    "CubeQuery",
    "IKSettings",
    "MapError",
    "MapFileError",
    "MapNotFoundError",
    "OrientationSet",
    "StaleMapError",
    "body_model_from_mjcf",
    "build_map",
]
