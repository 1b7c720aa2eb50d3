"""Grasp selection (paper Sec. III-C): drop colliding and unreachable grasps, rank the rest.

    quality = w_c * capability + w_d * closeness          (w_c = 0.7, w_d = 0.3 as in the paper)
              + sum_k w_k * feature_k                     (the other features: weight 0 by default)

``capability`` is the capability-map index of the grasp's voxel; ``closeness`` measures how little
the hand has to move from its current pose: ``0.5 exp(-d / d0) + 0.5 (1 - theta / pi)`` with d
the TCP distance [m] (d0 = 0.25 m) and theta the rotation angle [rad] between the current and
the grasp TCP poses (the paper names the two factors, not the formula; this one is ours, in
[0, 1]).

Every feature of a candidate grasp (:data:`FEATURES`, :func:`grasp_features`) lies in [0, 1],
higher meaning better, so that the weights are >= 0: ``top_down`` (the approach against the table
normal: 1 from above, 0.5 from the side, 0 from below), ``height`` (the TCP's height above the
table, over ``HEIGHT_SCALE``), ``clearance`` (the open hand's least distance from the neighbours
and unmodelled points at the grasp and the pre-grasp, over ``CLEARANCE_SCALE``) and
``opening_margin`` (the hand's maximum opening minus the grasp width, over ``OPENING_SCALE``).
Weights are a JSON file (:meth:`SelectionWeights.load`; ``expert.evaluate --weights FILE``).

Collisions are checked with a sphere model of the open hand (built once from the MuJoCo model's
hand collision geoms, in the TCP frame) at the grasp and at the pre-grasp pose, against the
support plane inside its contour, the object's neighbours (their signed distance) and the points
perception left unmodelled (obstacles).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial import cKDTree

from expert.hand import HandModel

#: The features of a candidate grasp, each in [0, 1], higher is better (module docstring).
FEATURES = ("capability", "closeness", "top_down", "height", "clearance", "opening_margin")
#: A grasp TCP this high above the table has ``height`` 1 [m].
HEIGHT_SCALE = 0.15
#: A hand this far from every neighbour and unmodelled point has ``clearance`` 1 [m].
CLEARANCE_SCALE = 0.05
#: This much opening to spare gives ``opening_margin`` 1 [m].
OPENING_SCALE = 0.05
#: What a weights file's ``format`` entry says.
WEIGHTS_FORMAT = "toro-envs grasp selection weights"


@dataclass(frozen=True)
class SelectionWeights:
    """Weights of the grasp quality, one per feature of :data:`FEATURES` (paper: 0.7 capability,
    0.3 closeness, the others 0), and the closeness term's length scale."""

    capability: float = 0.7
    closeness: float = 0.3
    top_down: float = 0.0
    height: float = 0.0
    clearance: float = 0.0
    opening_margin: float = 0.0
    distance_scale: float = 0.25  # d0 of the closeness term [m]

    def __post_init__(self) -> None:
        w = self.vector()
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            named = dict(zip(FEATURES, w.tolist(), strict=True))
            raise ValueError(f"selection weights must be finite, >= 0 and not all zero, got {named}")
        if not (np.isfinite(self.distance_scale) and self.distance_scale > 0):
            raise ValueError(f"distance_scale must be positive [m], got {self.distance_scale!r}")

    def vector(self) -> np.ndarray:
        """The weights in :data:`FEATURES` order, (F,)."""
        return np.array([float(getattr(self, f)) for f in FEATURES])

    @classmethod
    def from_vector(cls, w, distance_scale: float = 0.25) -> SelectionWeights:
        """Weights from (F,) values in :data:`FEATURES` order."""
        w = np.asarray(w, dtype=float).reshape(-1)
        if w.shape != (len(FEATURES),):
            raise ValueError(f"expected {len(FEATURES)} weights ({', '.join(FEATURES)}), got {w.shape[0]}")
        return cls(**dict(zip(FEATURES, (float(v) for v in w), strict=True)), distance_scale=distance_scale)

    def quality(self, features: dict[str, np.ndarray]) -> np.ndarray:
        """``sum_k w_k feature_k`` (N,): capability and closeness first, then the features with a
        non-zero weight (the paper's weights give exactly the paper's sum)."""
        q = self.capability * features["capability"] + self.closeness * features["closeness"]
        for name in FEATURES[2:]:
            if getattr(self, name) != 0:
                q = q + getattr(self, name) * features[name]
        return q

    def used(self) -> tuple[str, ...]:
        """The features beyond capability and closeness with a non-zero weight."""
        return tuple(f for f in FEATURES[2:] if getattr(self, f) != 0)

    def save(self, path, made_by: dict) -> None:
        """Writes the weights as JSON with ``made_by``, the run that made them (command, episodes,
        seeds, result)."""
        weights = dict(zip(FEATURES, self.vector().tolist(), strict=True))
        data = {"format": WEIGHTS_FORMAT, "version": 1, "weights": weights,
                "distance_scale": self.distance_scale, "made_by": made_by}
        Path(path).write_text(json.dumps(data, indent=1) + "\n")

    @classmethod
    def load(cls, path) -> SelectionWeights:
        """Reads a weights file (:meth:`save`), validated.

        Raises:
            ValueError: the file is missing, not JSON, or does not match the schema; the message
                names the file and what is wrong.
        """
        path = Path(path)
        where = f"weights file {str(path)!r}"
        if not path.is_file():
            raise ValueError(f"{where}: no such file (write one with SelectionWeights.save)")
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ValueError(f"{where}: not valid JSON ({err})") from None
        if not isinstance(data, dict) or data.get("format") != WEIGHTS_FORMAT:
            raise ValueError(f"{where}: not a weights file (expected a JSON object with format {WEIGHTS_FORMAT!r})")
        unknown = set(data) - {"format", "version", "weights", "distance_scale", "made_by"}
        if unknown or data.get("version") != 1 or not isinstance(data.get("weights"), dict):
            raise ValueError(f"{where}: expected version 1 with keys format, version, weights, distance_scale, "
                             f"made_by (unknown: {sorted(unknown)})")
        w = data["weights"]
        bad = sorted(set(w) - set(FEATURES))
        if bad:
            raise ValueError(f"{where}: unknown features {bad}; valid features: {', '.join(FEATURES)}")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in w.values()):
            raise ValueError(f"{where}: every weight must be a number, got {w}")
        if not isinstance(data.get("made_by"), dict):
            raise ValueError(f"{where}: 'made_by' must say which run made the weights (a JSON object)")
        try:
            return cls(**{f: float(w.get(f, 0.0)) for f in FEATURES},
                       distance_scale=float(data.get("distance_scale", 0.25)))
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}: {err}") from None


@dataclass(frozen=True)
class HandSpheres:
    """Sphere model of the open right hand in its TCP frame.

    Attributes:
        centers: (S, 3) [m] in the TCP frame.
        radii: (S,) [m].
        finger: (S,) index of the digit a sphere belongs to (0: palm and wrist, 1: thumb,
            2-5: index ... little), or None.
        level: (S,) closure level of the sphere in a closing sweep, or None (one hand pose).
    """

    centers: np.ndarray
    radii: np.ndarray
    finger: np.ndarray | None = None
    level: np.ndarray | None = None

    @classmethod
    def from_model(cls, hand: HandModel | None = None, margin: float = 0.005,
                   closure: float = 0.0) -> HandSpheres:
        """Covers the right hand's collision geoms with spheres, plus ``margin``.

        Args:
            hand: the hand of the robot model (None: the shipped model's).
            margin: added to every radius [m].
            closure: finger closure level in [0, 1] (:meth:`HandModel.geoms`), as the finger
                controller's one synchronized closure moves them.
        """
        g = (hand if hand is not None else HandModel.from_mjcf()).geoms(closure)
        r_t, p_t = g.tcp_rot, g.tcp_pos
        centers, radii, fingers = [], [], []
        for i in range(len(g.names)):
            rot, pos, size = g.rot[i], g.pos[i], g.sizes[i]
            if g.types[i] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                n = max(2, int(np.ceil(2 * size[1] / size[0])) + 1)
                ts = np.linspace(-size[1], size[1], n)
                pts = pos + ts[:, None] * rot[:, 2]
                rs = np.full(n, size[0])
            elif g.types[i] == mujoco.mjtGeom.mjGEOM_BOX and min(size) >= 0.005:  # the thin pad is in the palm
                r = float(min(size))
                nx, ny = (max(1, int(np.ceil(size[k] / r))) for k in (0, 1))
                gx = np.linspace(-size[0] + r, size[0] - r, nx) if nx > 1 else np.zeros(1)
                gy = np.linspace(-size[1] + r, size[1] - r, ny) if ny > 1 else np.zeros(1)
                local = np.stack(np.meshgrid(gx, gy, [0.0]), axis=-1).reshape(-1, 3)
                pts = pos + local @ rot.T
                rs = np.full(len(pts), r * np.sqrt(2))  # a sphere per square cell covers its corners
            else:
                continue
            centers.append((pts - p_t) @ r_t)
            radii.append(rs + margin)
            fingers.append(np.full(len(rs), g.finger[i]))
        return cls(np.concatenate(centers), np.concatenate(radii), np.concatenate(fingers))

    @classmethod
    def closing_sweep(cls, hand: HandModel | None = None, margin: float = 0.005,
                      levels: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)) -> HandSpheres:
        """The volume the hand sweeps while it closes: the sphere models at several closure levels
        in one. The closing thumb's arc reaches about 2 cm past the TCP along the approach, and a
        tilted hand's fingertips swing down: an open-hand check misses both (they hit the table,
        the object is squeezed out)."""
        hand = hand if hand is not None else HandModel.from_mjcf()
        parts = [cls.from_model(hand, margin, closure=s) for s in levels]
        # The palm does not move: its spheres once, at the first level.
        keep = [np.ones(len(p.radii), bool) if i == 0 else p.finger > 0 for i, p in enumerate(parts)]
        return cls(np.concatenate([p.centers[k] for p, k in zip(parts, keep, strict=True)]),
                   np.concatenate([p.radii[k] for p, k in zip(parts, keep, strict=True)]),
                   np.concatenate([p.finger[k] for p, k in zip(parts, keep, strict=True)]),
                   np.concatenate([np.full(int(k.sum()), s) for s, k in zip(levels, keep, strict=True)]))

    def reached(self, poses: np.ndarray, target) -> np.ndarray:
        """Which spheres of a closing sweep the hand really reaches at TCP poses (N, 4, 4): a digit
        stops where it first touches ``target`` (``signed_distance(points)``), the levels beyond
        are not reached. (N, S) bool. A model without levels: all True."""
        n = len(poses)
        if self.level is None or self.finger is None:
            return np.ones((n, len(self.radii)), dtype=bool)
        pts = self.in_world(poses)
        touch = (target.signed_distance(pts.reshape(-1, 3)).reshape(n, -1) < self.radii - 0.005)
        out = np.ones_like(touch)
        for f in np.unique(self.finger[self.finger > 0]):
            mine = self.finger == f
            lv = self.level[mine]
            first = np.where(touch[:, mine], lv[None, :], np.inf).min(axis=1)  # (N,) level of first touch
            out[:, mine] = lv[None, :] <= first[:, None]
        return out

    def in_world(self, poses: np.ndarray) -> np.ndarray:
        """Sphere centres for TCP poses (N, 4, 4) -> (N, S, 3) [m]."""
        return np.einsum("nij,sj->nsi", poses[:, :3, :3], self.centers) + poses[:, None, :3, 3]


@dataclass
class Selection:
    """Result of :func:`select_grasps`, arrays over the input grasps (N,).

    Attributes:
        collision_free: the hand clears the scene at the grasp and pre-grasp pose.
        reachable: the reachability map accepts the grasp pose (in the base frame).
        capability: capability index of the grasp's voxel, [0, 1].
        closeness: closeness to the current hand pose, [0, 1].
        quality: ``w_c capability + w_d closeness`` (+ the other weighted features; NaN where not
            collision-free and reachable).
        order: indices of the valid grasps, best first.
        reason: why ``order`` is empty ("" otherwise).
        collisions: grasps colliding, per cause.
        features: the features the quality used, by name, each (N,) (:data:`FEATURES`).
    """

    collision_free: np.ndarray
    reachable: np.ndarray
    capability: np.ndarray
    closeness: np.ndarray
    quality: np.ndarray
    order: np.ndarray
    reason: str = ""
    collisions: dict[str, int] = field(default_factory=dict)
    features: dict[str, np.ndarray] = field(default_factory=dict)


def hand_collisions(spheres: HandSpheres, poses: np.ndarray, plane=None, neighbours=(),
                    obstacles: np.ndarray | None = None, plane_margin: float = 0.03) -> dict[str, np.ndarray]:
    """Which TCP poses (N, 4, 4) make the open hand collide, per cause, each (N,) bool.

    Args:
        spheres: the hand model.
        poses: TCP poses in world.
        plane: ``expert.perception.Plane`` (normal, offset, ``inside_contour``), or None.
        neighbours: primitives with ``signed_distance(points)`` (other objects, not the target).
        obstacles: unmodelled points (K, 3) [m].
        plane_margin: the contour is grown by this much (the table edge is not sharp) [m].
    """
    n = len(poses)
    pts = spheres.in_world(poses).reshape(-1, 3)
    r = np.tile(spheres.radii, n)
    out = {}
    if plane is not None:
        below = plane.height(pts) < r
        out["table"] = (below & plane.inside_contour(pts, plane_margin)).reshape(n, -1).any(axis=1)
    else:
        out["table"] = np.zeros(n, dtype=bool)
    hit = np.zeros(n, dtype=bool)
    for prim in neighbours:
        hit |= (prim.signed_distance(pts) < r).reshape(n, -1).any(axis=1)
    out["neighbours"] = hit
    if obstacles is not None and len(obstacles):
        dist, _ = cKDTree(obstacles).query(pts, k=1, distance_upper_bound=float(r.max()))
        out["obstacles"] = (dist < r).reshape(n, -1).any(axis=1)
    else:
        out["obstacles"] = np.zeros(n, dtype=bool)
    return out


def closeness(current_tcp: np.ndarray, poses: np.ndarray, distance_scale: float = 0.25) -> np.ndarray:
    """Closeness (N,) in [0, 1] of TCP poses (N, 4, 4) to the current TCP pose (4, 4)."""
    d = np.linalg.norm(poses[:, :3, 3] - current_tcp[:3, 3], axis=1)
    rel = np.einsum("ji,njk->nik", current_tcp[:3, :3], poses[:, :3, :3])
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return 0.5 * np.exp(-d / distance_scale) + 0.5 * (1.0 - np.arccos(cos) / np.pi)


def hand_clearance(spheres: HandSpheres, poses: np.ndarray, neighbours=(),
                   obstacles: np.ndarray | None = None) -> np.ndarray:
    """The open hand's least distance (N,) [m] from the neighbours and the unmodelled points at TCP
    poses (N, 4, 4) (inf with nothing around; negative: penetrating)."""
    n = len(poses)
    pts = spheres.in_world(poses).reshape(-1, 3)
    r = np.tile(spheres.radii, n)
    out = np.full(n, np.inf)
    for prim in neighbours:
        out = np.minimum(out, (prim.signed_distance(pts) - r).reshape(n, -1).min(axis=1))
    if obstacles is not None and len(obstacles):
        dist, _ = cKDTree(obstacles).query(pts, k=1, distance_upper_bound=CLEARANCE_SCALE + float(r.max()))
        out = np.minimum(out, (dist - r).reshape(n, -1).min(axis=1))
    return out


def grasp_features(grasps, names: tuple[str, ...], spheres: HandSpheres, plane=None, neighbours=(),
                   obstacles: np.ndarray | None = None, max_opening: float | None = None) -> dict[str, np.ndarray]:
    """The features ``names`` (of :data:`FEATURES` but capability and closeness, which
    :func:`select_grasps` computes) of each grasp, each (N,) in [0, 1] (module docstring).

    Raises:
        ValueError: a feature that needs the plane or ``max_opening`` without it.
    """
    out = {}
    for name in names:
        if name in ("top_down", "height") and plane is None:
            raise ValueError(f"feature {name!r} needs the support plane")
        if name == "top_down":
            out[name] = np.clip((1.0 - grasps.approach @ plane.normal) / 2.0, 0.0, 1.0)
        elif name == "height":
            out[name] = np.clip(plane.height(grasps.poses[:, :3, 3]) / HEIGHT_SCALE, 0.0, 1.0)
        elif name == "clearance":
            d = np.minimum(hand_clearance(spheres, grasps.poses, neighbours, obstacles),
                           hand_clearance(spheres, grasps.pregrasp_poses, neighbours, obstacles))
            out[name] = np.clip(d / CLEARANCE_SCALE, 0.0, 1.0)
        elif name == "opening_margin":
            if max_opening is None:
                raise ValueError("feature 'opening_margin' needs the hand's max_opening")
            out[name] = np.clip((max_opening - grasps.widths) / OPENING_SCALE, 0.0, 1.0)
        else:
            raise ValueError(f"unknown feature {name!r}; valid features: {', '.join(FEATURES[2:])}")
    return out


def best_first(valid: np.ndarray, quality: np.ndarray) -> np.ndarray:
    """Indices of the ``valid`` grasps, highest ``quality`` first; ties keep the lower index first
    (the one ranking rule of the expert, its records and its weight tuning)."""
    order = np.flatnonzero(valid)
    return order[np.argsort(-quality[order], kind="stable")]


def select_grasps(grasps, cmap, base_pose: np.ndarray, current_tcp: np.ndarray, spheres: HandSpheres,
                  plane=None, neighbours=(), obstacles: np.ndarray | None = None,
                  weights: SelectionWeights = SelectionWeights(), max_opening: float | None = None) -> Selection:
    """Filters and ranks grasps (paper Sec. III-C).

    Args:
        grasps: ``expert.grasps.GraspSet`` (poses and pregrasp_poses in world).
        cmap: ``reachability.CapabilityMap`` of the chain, in the base (pelvis) frame.
        base_pose: the pelvis pose in world, (4, 4).
        current_tcp: the current TCP pose in world, (4, 4).
        spheres: the hand model; plane, neighbours, obstacles: the scene (see :func:`hand_collisions`).
        weights: quality weights.
        max_opening: the hand's maximum opening [m] (the ``opening_margin`` feature only).
    """
    n = len(grasps)
    if n == 0:
        empty = np.zeros(0)
        return Selection(empty.astype(bool), empty.astype(bool), empty, empty, empty, np.zeros(0, int),
                         reason=grasps.reason or "no grasps")
    at_grasp = hand_collisions(spheres, grasps.poses, plane, neighbours, obstacles)
    at_pre = hand_collisions(spheres, grasps.pregrasp_poses, plane, neighbours, obstacles)
    causes = {k: at_grasp[k] | at_pre[k] for k in at_grasp}
    free = ~np.any(np.stack(list(causes.values())), axis=0)
    inv = np.linalg.inv(base_pose)
    in_base = np.einsum("ij,njk->nik", inv, grasps.poses)
    reachable = cmap.is_reachable(in_base)
    cap = cmap.capability(in_base)
    close = closeness(current_tcp, grasps.poses, weights.distance_scale)
    features = {"capability": cap, "closeness": close,
                **grasp_features(grasps, weights.used(), spheres, plane, neighbours, obstacles, max_opening)}
    quality = weights.quality(features)
    valid = free & reachable
    quality = np.where(valid, quality, np.nan)
    order = best_first(valid, quality)
    reason = ""
    if len(order) == 0:
        reason = "every grasp collides" if not free.any() else "no collision-free grasp is reachable"
    return Selection(free, reachable, cap, close, quality, order, reason,
                     collisions={k: int(v.sum()) for k, v in causes.items()}, features=features)
