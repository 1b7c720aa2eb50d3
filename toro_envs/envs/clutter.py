"""The cluttered table-top task: TORO/GraspClutter-v0."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from toro_envs import constants as C
from toro_envs.envs.tabletop import DROP_DEPTH, SIZE_RANGES, GraspRepositionEnv
from toro_envs.scene import (
    CLUTTER_TABLES,
    OBJECT_COLOURS,
    OBJECT_KINDS,
    ObjectSpec,
    TableInfo,
    place_on_table,
)
from toro_envs.sensors import HeadCamera, fixed_size
from toro_envs.spatial import rot_z

#: Where the target may lie, in the pelvis frame of one candidate base [m] (x ahead, y left): the
#: right hand's reach zone at table height grown toward the far side (``REACH_ZONE`` of the other
#: tasks is x 0.30-0.45, y -0.30 to -0.08).
TARGET_ZONE = ((0.28, 0.50), (-0.36, 0.0))
#: How many neighbours share the table with the target (inclusive range).
NEIGHBOURS = (1, 4)
#: Share of the neighbours placed right beside the target (blocking approach directions), at most
#: ``NEAR_MAX`` of them; the rest lie anywhere on the top, ``FAR_GAP`` from the target.
NEAR_SHARE = 0.6
#: Most neighbours beside the target. Their bearings from it lie within ``NEAR_ARC``, so that the
#: other side stays open: the target can be grasped, but only from some sides (and so from some
#: bases). With two or three around it every side was blocked for the i-limb hand.
NEAR_MAX = 2
#: The arc the bearings of the neighbours beside the target lie in [rad] (120 deg).
NEAR_ARC = 2.0 * np.pi / 3.0
#: Clear gap between the footprints of the target and a neighbour beside it [m]: less than the
#: hand's width, so that side of the target is blocked for a side grasp.
NEAR_GAP = (0.03, 0.10)
#: Least clear gap between the target's footprint and a neighbour that is not beside it [m].
FAR_GAP = 0.12
#: Least clear gap between any two objects' footprints [m].
MIN_GAP = 0.02
#: Least distance of an object's footprint from the edge of the top [m] (objects near edges).
EDGE_MARGIN = 0.03
#: Size ranges of the neighbours [m] (Primitive convention): those of the target, plus taller boxes
#: and cylinders (bottles, packs) that hide and block more.
NEIGHBOUR_SIZE_RANGES = {"sphere": ((0.030, 0.050),), "box": ((0.04, 0.10), (0.04, 0.10), (0.05, 0.16)),
                         "cylinder": ((0.025, 0.045), (0.08, 0.20))}
COLOURS = tuple(OBJECT_COLOURS)
_PLACEMENT_TRIES = 200


def describe_target(kind: str, colour: str) -> dict[str, Any]:
    """The task's naming of its target: ``kind``, ``colour``, ``text`` ("the red box") and
    ``description``, the ``target`` section of a scene description (``expert.perception``) that
    names it."""
    return {"kind": kind, "colour": colour, "text": f"the {colour} {kind}",
            "description": {"target": {"kind": kind, "colour": colour}}}


class GraspClutterEnv(GraspRepositionEnv):
    """## Description
    A cluttered table top: the target (named by the task, by its kind and colour, e.g. "the red
    box") among 1-4 other objects on the same table. Up to two neighbours stand right beside the
    target (3-10 cm clear gap, less than a hand's width, on one side of it: their bearings within
    120 deg) and block approach directions, the others lie anywhere on the top (at least 12 cm
    from the target), near the edges too, none on the table's tag (its plate and
    ``toro_envs.scene.TAG_CLEARANCE`` around it, so the tag stays visible). The tables are of three
    sizes (``cafe_table`` 0.60 x 0.80 m, ``long_table`` 0.80 x 1.60 m, ``round_cafe_table`` 0.50 m radius) with sparser
    candidate bases than ``rect_table``'s (6, 8 and 6; 0.40-0.55 m or 60 deg apart), so that the
    choice of base decides more. The target lies where the right hand can reach from at least one
    candidate base, possibly at its far reach (pelvis frame x 0.28-0.50 m, y -0.36-0 m). TORO
    starts at a candidate base far from the target and relocates as in
    :class:`GraspRepositionEnv` (v0: ``relocate``; v1: it walks). Pick up the target: lifted 10 cm and held
    for 1 s. Knocking a neighbour off the table ends the episode with its own reason.

    Every object has a distinct (kind, colour) pair; neighbours may share the target's kind or its
    colour, not both. Colours: red, yellow, green, blue, purple (``toro_envs.scene.OBJECT_COLOURS``).

    ## Action space
    As :class:`GraspRepositionEnv`.

    ## Observation space
    As :class:`GraspRepositionEnv`, with the task's goal, the target's naming, in the state:
    kind one-hot (sphere, box, cylinder) (3) and colour one-hot (5) after the proprioception.
    ``pointcloud``: also ``colors`` (N, 3) uint8, the RGB of each point (the head camera renders
    colour). The privileged state (``state`` mode) is the target's. ``info["task"]`` at reset
    names the target (:func:`describe_target`: ``kind``, ``colour``, ``text``, ``description``, the
    scene-description section the expert's perception takes). :meth:`head_pointcloud_colours` is
    the full-resolution coloured cloud.

    ## Rewards
    As :class:`GraspRepositionEnv` (for the target).

    ## Episode end
    As :class:`GraspRepositionEnv` (``object_dropped`` for the target), and
    ``"neighbour_dropped"`` when a neighbour is this far below the top (``DROP_DEPTH``, 5 cm):
    knocked off the table. ``info["neighbours_dropped"]`` counts them. Truncated after 1000 steps (v1: 3000).

    ## Reset options
    Those of :class:`GraspRepositionEnv` (``object`` takes a ``colour`` too) and ``neighbours``: a
    list of object dicts (``kind``, ``size``, ``xy`` in the table frame, optional ``yaw``,
    ``lying``, ``mass``, ``friction``, ``colour``). Fixed objects are not checked for overlap.

    ## Arguments
    ``neighbours`` = (1, 4) (inclusive range of their number); and those of
    :class:`GraspRepositionEnv`; ``table`` None draws from the three tables above (any known table
    can be named).

    ## Version history
    * v0: first version (relocation by ``relocate``). Objects keep off the tag's plate since
      session 6 (before, 27 of seeds 0-99 put one on it): other scenes than the 24-seed table of
      the README, which was the only one published and is marked as from before.
    * v1: v0 with every relocation a walk (``locomotion="walk"``, as ``TORO/GraspReposition-v1``),
      3000 steps; the same scenes for the same seeds.
    """

    goal_dim = 3 + len(COLOURS)
    table_pool = CLUTTER_TABLES
    reset_options = (*GraspRepositionEnv.reset_options, "neighbours")

    def __init__(self, neighbours: tuple[int, int] = NEIGHBOURS, **kwargs: Any) -> None:
        lo, hi = (int(v) for v in neighbours)
        if not 0 <= lo <= hi <= 8:
            raise ValueError(f"neighbours must be a range (min, max) with 0 <= min <= max <= 8, got {neighbours!r}")
        self.neighbour_range = (lo, hi)
        self.neighbour_specs: tuple[ObjectSpec, ...] = ()
        super().__init__(**kwargs)
        EzPickle.__init__(self, neighbours=neighbours, **kwargs)

    # --- spaces ---------------------------------------------------------------------------------
    def _make_observation_space(self) -> spaces.Space:
        space = super()._make_observation_space()
        if self.obs_mode == "pointcloud":
            space = spaces.Dict({**space.spaces,
                                 "colors": spaces.Box(0, 255, (self.pointcloud_size, 3), dtype=np.uint8)})
        return space

    # --- scene ----------------------------------------------------------------------------------
    def _scene_objects(self, rng: np.random.Generator, info: TableInfo, frame: np.ndarray,
                       base: np.ndarray) -> tuple[ObjectSpec, ...]:
        """The named target (placed for ``base``), then its neighbours."""
        self.object_spec = self._target(rng, info, frame, base)
        self.neighbour_specs = self._neighbours(rng, info, frame, self.object_spec)
        return (self.object_spec, *self.neighbour_specs)

    @staticmethod
    def _fixed(spec: dict, frame: np.ndarray, where: str) -> ObjectSpec:
        missing = {"kind", "size", "xy"} - set(spec)
        if missing:
            raise ValueError(f"{where} misses keys {sorted(missing)}")
        return place_on_table(spec["kind"], tuple(spec["size"]), frame, np.asarray(spec["xy"], float),
                              yaw=float(spec.get("yaw", 0.0)), lying=bool(spec.get("lying", False)),
                              mass=float(spec.get("mass", 0.2)), friction=float(spec.get("friction", 1.0)),
                              colour=spec.get("colour", COLOURS[0]))

    def _random_object(self, rng: np.random.Generator, kind: str, colour: str, ranges: dict, frame: np.ndarray,
                       xy: np.ndarray, lying_share: float) -> ObjectSpec:
        size = tuple(float(rng.uniform(*r)) for r in ranges[kind])
        lying = kind == "cylinder" and rng.uniform() < lying_share
        return place_on_table(kind, size, frame, xy, yaw=float(rng.uniform(-np.pi, np.pi)), lying=lying,
                              mass=float(rng.uniform(0.1, 0.4)), friction=float(rng.uniform(0.6, 1.2)), colour=colour)

    def _target(self, rng: np.random.Generator, info: TableInfo, frame: np.ndarray,
                base_local: np.ndarray) -> ObjectSpec:
        """The target: ``options["object"]``, or a random object of a random colour resting in the
        ``TARGET_ZONE`` of the candidate base ``base_local`` (table frame), its footprint on the top."""
        if "object" in self._options:
            return self._fixed(self._options["object"], frame, "options['object']")
        kind = OBJECT_KINDS[int(rng.integers(len(OBJECT_KINDS)))]
        colour = COLOURS[int(rng.integers(len(COLOURS)))]
        for _ in range(_PLACEMENT_TRIES):
            xy_p = np.array([rng.uniform(*TARGET_ZONE[0]), rng.uniform(*TARGET_ZONE[1])])
            xy = base_local[:2] + rot_z(base_local[2])[:2, :2] @ xy_p
            spec = self._random_object(rng, kind, colour, SIZE_RANGES, frame, xy, lying_share=0.3)
            if (info.contains_xy(xy[None], margin=spec.footprint_radius + EDGE_MARGIN)[0]
                    and info.clear_of_tag(xy, spec.footprint_radius)[0]):
                return spec
        raise RuntimeError(f"no target position on {info.name} in the target zone of its base (check the table data)")

    def _neighbours(self, rng: np.random.Generator, info: TableInfo, frame: np.ndarray,
                    target: ObjectSpec) -> tuple[ObjectSpec, ...]:
        """``options["neighbours"]``, or 1-4 random objects: beside the target (``NEAR_SHARE``, at
        most ``NEAR_MAX``, bearings within ``NEAR_ARC``) or anywhere on the top ``FAR_GAP`` from
        it, ``MIN_GAP`` apart, each with a (kind, colour) pair of its own. A neighbour that finds
        no free place in ``_PLACEMENT_TRIES`` draws is left out."""
        if "neighbours" in self._options:
            return tuple(self._fixed(s, frame, f"options['neighbours'][{i}]")
                         for i, s in enumerate(self._options["neighbours"]))
        inv = np.linalg.inv(frame)
        placed = [target]
        pairs = {(target.kind, target.colour)}
        target_xy = (inv @ target.pose)[:2, 3]
        arc_centre = rng.uniform(-np.pi, np.pi)
        n_near = 0
        for _ in range(int(rng.integers(self.neighbour_range[0], self.neighbour_range[1] + 1))):
            kind, colour = target.kind, target.colour
            while (kind, colour) in pairs:
                kind = OBJECT_KINDS[int(rng.integers(len(OBJECT_KINDS)))]
                colour = COLOURS[int(rng.integers(len(COLOURS)))]
            near = n_near < NEAR_MAX and rng.uniform() < NEAR_SHARE
            for _ in range(_PLACEMENT_TRIES):
                spec = self._random_object(rng, kind, colour, NEIGHBOUR_SIZE_RANGES, frame, np.zeros(2), 0.2)
                if near:
                    gap = target.footprint_radius + spec.footprint_radius + rng.uniform(*NEAR_GAP)
                    angle = arc_centre + rng.uniform(-0.5, 0.5) * NEAR_ARC
                    xy = target_xy + gap * np.array([np.cos(angle), np.sin(angle)])
                else:
                    xy = self._anywhere(rng, info)
                spec = self._moved(spec, frame, xy)
                if self._free(spec, placed, info, inv, near):
                    placed.append(spec)
                    pairs.add((kind, colour))
                    n_near += near
                    break
        return tuple(placed[1:])

    @staticmethod
    def _anywhere(rng: np.random.Generator, info: TableInfo) -> np.ndarray:
        if info.top_shape == "box":
            return rng.uniform(-0.5, 0.5, 2) * np.asarray(info.top_size)
        r, a = info.top_size[0] * np.sqrt(rng.uniform()), rng.uniform(-np.pi, np.pi)
        return r * np.array([np.cos(a), np.sin(a)])

    @staticmethod
    def _moved(spec: ObjectSpec, frame: np.ndarray, xy: np.ndarray) -> ObjectSpec:
        """``spec`` with its centre moved to ``xy`` in the table frame (same height and orientation)."""
        local = np.linalg.inv(frame) @ spec.pose
        local[:2, 3] = xy
        return dataclasses.replace(spec, pose=frame @ local)

    @staticmethod
    def _free(spec: ObjectSpec, placed: list[ObjectSpec], info: TableInfo, inv: np.ndarray, near: bool) -> bool:
        """On the top (``EDGE_MARGIN`` inside), off the tag (:data:`toro_envs.scene.TAG_CLEARANCE`),
        ``MIN_GAP`` from every placed object and, unless ``near``, ``FAR_GAP`` from the target
        (``placed[0]``)."""
        xy = (inv @ spec.pose)[:2, 3]
        if not info.contains_xy(xy[None], margin=spec.footprint_radius + EDGE_MARGIN)[0]:
            return False
        if not info.clear_of_tag(xy, spec.footprint_radius)[0]:
            return False
        for i, other in enumerate(placed):
            gap = np.linalg.norm(xy - (inv @ other.pose)[:2, 3]) - spec.footprint_radius - other.footprint_radius
            if gap < (FAR_GAP if i == 0 and not near else MIN_GAP):
                return False
        return True

    def _reset_task(self, rng: np.random.Generator) -> None:
        super()._reset_task(rng)
        m = self.model
        self.neighbour_bodies = np.array([m.body(b).id for b in self.episode.scene.object_bodies[1:]], dtype=int)

    def _get_reset_info(self) -> dict[str, Any]:
        return {**super()._get_reset_info(), "task": self.task()}

    def task(self) -> dict[str, Any]:
        """The task's naming of its target (:func:`describe_target`)."""
        return describe_target(self.object_spec.kind, self.object_spec.colour)

    def _goal_obs(self) -> np.ndarray:
        out = np.zeros(self.goal_dim)
        out[OBJECT_KINDS.index(self.object_spec.kind)] = 1.0
        out[3 + COLOURS.index(self.object_spec.colour)] = 1.0
        return out

    # --- camera ---------------------------------------------------------------------------------
    def _head_camera(self) -> HeadCamera:
        """The head camera renders colour in every observation mode (the ``colors`` of the cloud)."""
        if self._camera is None:
            self._camera = HeadCamera(self.model, C.HEAD_CAMERA, color=True)
        return self._camera

    def head_pointcloud_colours(self, n: int | None = None,
                                min_height: float = 0.02) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The head camera's cloud as :meth:`head_pointcloud`, with the RGB of each point from the same
        frame: points (n or M, 3) float32 [m], colours (n or M, 3) uint8, validity mask (n or M,)."""
        camera = self._head_camera()
        rgb, depth = camera.rgbd(self.data, self.noise, self._sensor_rng)
        pts = camera.points(self.data, depth, self.noise, self._sensor_rng)
        cols = rgb.reshape(-1, 3)[depth.ravel() > 0]
        keep = pts[:, 2] > min_height
        pts, cols = pts[keep], cols[keep]
        if n is None:
            return pts.astype(np.float32), cols, np.ones(len(pts), dtype=bool)
        both, mask = fixed_size(np.column_stack([pts, cols]), n, self._sensor_rng)
        return both[:, :3].copy(), both[:, 3:].astype(np.uint8), mask

    def _render_camera_obs(self) -> dict[str, np.ndarray]:
        if self.obs_mode != "pointcloud":
            return super()._render_camera_obs()
        points, colours, mask = self.head_pointcloud_colours(self.pointcloud_size)
        return {"points": points, "colors": colours, "mask": mask.astype(np.int8)}

    # --- evaluation -----------------------------------------------------------------------------
    def _neighbours_dropped(self) -> int:
        z = self.data.xpos[self.neighbour_bodies, 2]
        return int(np.sum(z < self.episode.scene.table_height - DROP_DEPTH))

    def _evaluate(self) -> dict[str, Any]:
        ev = super()._evaluate()
        ev["neighbours_dropped"] = self._neighbours_dropped()
        return ev

    def _termination(self) -> str | None:
        reason = super()._termination()
        if reason is None and self._evaluation["neighbours_dropped"] > 0:
            reason = "neighbour_dropped"
        return reason


__all__ = ["GraspClutterEnv", "describe_target"]
