"""A sphere-vs-primitive model of the arm and the body, for excluding self-colliding samples.

The map must not count configurations in which the arm passes through the robot's own body.
MuJoCo's contacts are no help here (TORO's collision geoms do not collide with each other, and a
simulator step per sample would be far too slow), so this module keeps a small geometric model
that is evaluated for a whole batch of configurations in numpy:

* the chain's **links** (by default upper arm, forearm and palm) are covered by spheres: a
  capsule by spheres of its radius spaced at most one radius apart along its axis, a box by a
  grid of at most 4 x 4 x 4 spheres that each enclose one grid cell;
* the **obstacles** (pelvis, torso, head, legs, the other arm) keep their exact shapes: boxes,
  capsules or spheres, posed as in a reference configuration (the ``stand`` keyframe when the
  model has it), and moving with the chain joint they hang from (the torso and head turn with the
  waist);
* each link is tested against every obstacle and against the shapes of links that are not
  its neighbours in the link list (the palm against the upper arm), with a bounding-sphere test
  first so that only nearby pairs cost more.

Everything comes from the MJCF file's collision geoms (``contype`` or ``conaffinity`` non-zero),
read with MuJoCo and placed with pinocchio's frames of the same file. Geoms of a link thinner than
5 mm (the palm pad) are left out, and so are bodies not named (the fingers of the open hand).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from reachability.kinematics import BatchChainFK

BOX, CAPSULE, SPHERE = "box", "capsule", "sphere"


@dataclass
class CollisionShape:
    """One obstacle shape in its anchor's frame.

    Attributes:
        kind: ``"box"``, ``"capsule"`` or ``"sphere"``.
        anchor: index of the chain joint it moves with, or -1 for the base frame.
        rotation: orientation of the shape frame in the anchor frame, (3, 3).
        center: centre of the shape in the anchor frame, (3,), [m].
        half: box half extents (3,); capsule (radius, half length, 0); sphere (radius, 0, 0); [m].
        name: geom name (for messages).
    """

    kind: str
    anchor: int
    rotation: np.ndarray
    center: np.ndarray
    half: np.ndarray
    name: str = ""

    @property
    def bound(self) -> float:
        """Radius of a ball about ``center`` that contains the shape, [m]."""
        if self.kind == BOX:
            return float(np.linalg.norm(self.half))
        return float(self.half[0] + self.half[1])


@dataclass
class Link:
    """One chain link covered by spheres in the frame of the chain joint ``anchor``.

    Attributes:
        anchor: index of the chain joint that carries the link.
        centers: sphere centres in the anchor frame, (S, 3), [m].
        radii: sphere radii, (S,), [m].
        shapes: the link's own shapes (for link-vs-link tests), anchored at ``anchor``.
        name: body name.
    """

    anchor: int
    centers: np.ndarray
    radii: np.ndarray
    shapes: list[CollisionShape]
    name: str = ""

    @property
    def bound_center(self) -> np.ndarray:
        """Centre of the link's bounding ball in the anchor frame, (3,)."""
        return 0.5 * (self.centers.min(axis=0) + self.centers.max(axis=0))

    @property
    def bound(self) -> float:
        """Radius of the link's bounding ball, [m]."""
        return float(np.max(np.linalg.norm(self.centers - self.bound_center, axis=1) + self.radii))


def _spheres(prim: CollisionShape) -> tuple[np.ndarray, np.ndarray]:
    """Sphere cover of a primitive in its anchor frame: centres (S, 3), radii (S,)."""
    if prim.kind == SPHERE:
        return prim.center[None].copy(), np.array([prim.half[0]])
    if prim.kind == CAPSULE:
        r, hl = prim.half[0], prim.half[1]
        n = int(math.ceil(2 * hl / r)) + 1
        local = np.zeros((n, 3))
        local[:, 2] = np.linspace(-hl, hl, n)
        return local @ prim.rotation.T + prim.center, np.full(n, r)
    h = prim.half
    n = np.clip(np.ceil(h / h.min()), 1, 4).astype(int)
    cell = h / n
    axes = [(-h[a] + cell[a] * (2 * np.arange(n[a]) + 1)) for a in range(3)]
    local = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return local @ prim.rotation.T + prim.center, np.full(local.shape[0], float(np.linalg.norm(cell)))


class BodyModel:
    """Self-collision test of a chain against the robot's body, vectorized over configurations.

    Args:
        links: the chain's links, ordered from base to tip.
        obstacles: the body's shapes.
        margin: extra clearance required between a link sphere and a shape, [m].
    """

    def __init__(self, links: list[Link], obstacles: list[CollisionShape], margin: float = 0.0) -> None:
        self.links = links
        self.obstacles = obstacles
        self.margin = float(margin)
        # (link index, shape) pairs: every obstacle, and the shapes of non-neighbouring links.
        self.pairs: list[tuple[int, CollisionShape]] = []
        for i in range(len(links)):
            self.pairs += [(i, o) for o in obstacles]
            for j in range(i - 1):
                self.pairs += [(i, p) for p in links[j].shapes]

    @staticmethod
    def _to_base(frames, anchor: int, local: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        """Points ``local`` (3, ...) of an anchor frame in the base frame for samples ``idx``: (3, ..., n)."""
        if anchor < 0:
            return local[..., None]
        rot, pos = frames[anchor]
        if idx is not None:
            rot, pos = rot[:, :, idx], pos[:, idx]
        ext = (slice(None),) + (None,) * (local.ndim - 1)
        out = pos[ext] + 0.0 * local[..., None]
        for k in range(3):
            out = out + rot[:, k][ext] * local[k][..., None]
        return out

    def collides(self, frames: list, which: str = "all") -> np.ndarray:
        """Which configurations put a link into the body.

        Args:
            frames: the chain's joint frames from :meth:`BatchChainFK.joint_frames`, rotations
                (3, 3, N) and origins (3, N), all in one frame: the base frame, or (with
                ``which="moving"``) any frame, e.g. that of the first joint. Entries of joints
                that no link or shape hangs from may be None.
            which: ``"all"`` pairs, only pairs whose shape moves with the chain (``"moving"``:
                independent of where the chain as a whole is), or only shapes fixed to the base
                (``"base"``).

        Returns:
            (N,) bool, True where some link sphere comes closer than ``margin`` to some shape.
        """
        n = next(f for f in frames if f is not None)[1].shape[1]
        dtype = next(f for f in frames if f is not None)[1].dtype
        hit = np.zeros(n, dtype=bool)
        link_bounds = [self._to_base(frames, lk.anchor, lk.bound_center.astype(dtype), None) for lk in self.links]
        for li, shape in self.pairs:
            if (which == "moving" and shape.anchor < 0) or (which == "base" and shape.anchor >= 0):
                continue
            lk = self.links[li]
            sc = self._to_base(frames, shape.anchor, shape.center.astype(dtype), None)
            gap = lk.bound + shape.bound + self.margin
            near = np.sum((link_bounds[li] - sc) ** 2, axis=0) < gap * gap
            near &= ~hit
            idx = np.flatnonzero(near)
            if idx.size == 0:
                continue
            # Sphere centres (3, S, n) in the base frame, then in the shape's own frame.
            c = self._to_base(frames, lk.anchor, lk.centers.T.astype(dtype), idx)
            if shape.anchor >= 0:
                rot, pos = frames[shape.anchor]
                rot, pos = rot[:, :, idx], pos[:, idx]
                d = c - pos[:, None, :]
                c = np.stack([d[0] * rot[0, k][None] + d[1] * rot[1, k][None] + d[2] * rot[2, k][None]
                              for k in range(3)])
            d = c - shape.center.astype(dtype)[:, None, None]
            rs = shape.rotation.astype(dtype)
            loc = np.stack([d[0] * rs[0, k] + d[1] * rs[1, k] + d[2] * rs[2, k] for k in range(3)])
            r = lk.radii.astype(dtype)[:, None] + self.margin
            if shape.kind == BOX:
                h = shape.half.astype(dtype)[:, None, None]
                out = loc - np.clip(loc, -h, h)
                dist2 = np.sum(out * out, axis=0)
            elif shape.kind == CAPSULE:
                zc = np.clip(loc[2], -shape.half[1], shape.half[1])
                dist2 = loc[0] ** 2 + loc[1] ** 2 + (loc[2] - zc) ** 2
                r = r + shape.half[0]
            else:
                dist2 = np.sum(loc * loc, axis=0)
                r = r + shape.half[0]
            hit[idx] |= np.any(dist2 < r * r, axis=0)
        return hit


    def may_touch_base(
        self, frames: list, origin: np.ndarray, rotation: np.ndarray, axis: np.ndarray
    ) -> np.ndarray:
        """Which configurations of the joints after the first could touch a base shape at some
        angle of the first joint.

        Turning the first joint moves every link on a circle about its axis; the closest a point
        at height ``h`` and distance ``rho`` from the axis comes to a point at ``(h_o, rho_o)`` is
        ``hypot(h - h_o, rho - rho_o)``. Configurations for which no link's bounding ball gets
        that close to a base shape's bounding ball need no per-angle test.

        Args:
            frames: joint frames expressed in the first joint's frame (``joint_frames(first=1)``,
                with the first joint's own entry None or identity).
            origin: first joint's origin in the base frame, (3,), [m].
            rotation: orientation of the first joint's frame at angle 0 in the base frame, (3, 3).
            axis: first joint's axis in its own frame, unit, (3,).

        Returns:
            (N,) bool.
        """
        n = next(f for f in frames if f is not None)[1].shape[1]
        out = np.zeros(n, dtype=bool)
        base = [o for o in self.obstacles if o.anchor < 0]
        if not base:
            return out
        oc = (np.array([o.center for o in base]) - origin) @ rotation  # in the joint frame at 0
        oh = oc @ axis
        orho = np.linalg.norm(oc - oh[:, None] * axis, axis=1)
        orad = np.array([o.bound for o in base])
        for lk in self.links:
            c = self._to_base(frames, lk.anchor, lk.bound_center.astype(frames[lk.anchor][1].dtype), None)
            h = axis[0] * c[0] + axis[1] * c[1] + axis[2] * c[2]
            rho = np.sqrt(np.maximum(np.sum(c * c, axis=0) - h * h, 0.0))
            for j in range(len(base)):
                gap = lk.bound + orad[j] + self.margin
                out |= (h - oh[j]) ** 2 + (rho - orho[j]) ** 2 < gap * gap
        return out


def _collision_geoms(mj: mujoco.MjModel, body: str) -> list[int]:
    bid = mj.body(body).id
    return [g for g in range(mj.ngeom)
            if mj.geom_bodyid[g] == bid and (mj.geom_contype[g] != 0 or mj.geom_conaffinity[g] != 0)]


def _collision_shape(mj: mujoco.MjModel, g: int, anchor: int, anchor_from_body: pin.SE3) -> CollisionShape:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, mj.geom_quat[g])
    body_from_geom = pin.SE3(rot.reshape(3, 3), mj.geom_pos[g].copy())
    m = anchor_from_body * body_from_geom
    size = mj.geom_size[g]
    t = mj.geom_type[g]
    name = mj.geom(g).name
    rotation, center = m.rotation.copy(), m.translation.copy()
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return CollisionShape(BOX, anchor, rotation, center, size.copy(), name)
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return CollisionShape(CAPSULE, anchor, rotation, center, np.array([size[0], size[1], 0.0]), name)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return CollisionShape(SPHERE, anchor, rotation, center, np.array([size[0], 0.0, 0.0]), name)
    raise ValueError(f"geom {name!r}: only boxes, capsules and spheres are modelled (type {t})")


def body_model_from_mjcf(
    mjcf_path: str,
    model: pin.Model,
    kin: BatchChainFK,
    link_bodies: tuple[str, ...],
    obstacle_bodies: tuple[str, ...],
    q_ref: np.ndarray | None = None,
    margin: float = 0.0,
) -> BodyModel:
    """Builds the :class:`BodyModel` of a chain from the collision geoms of an MJCF file.

    Args:
        mjcf_path: the MJCF file ``model`` was built from (``pinocchio.buildModelFromMJCF``).
        model: the pinocchio model.
        kin: the chain's kinematics (its joints anchor the moving shapes).
        link_bodies: bodies of the chain covered by spheres, base to tip; each must hang from a
            chain joint.
        obstacle_bodies: bodies whose geoms are obstacles.
        q_ref: configuration (model.nq,) that poses the joints outside the chain (legs, neck,
            other arm); None takes the reference configuration ``stand`` if the model has one,
            else the neutral configuration.
        margin: clearance, [m].

    Returns:
        the body model.

    Raises:
        ValueError: unknown bodies, a link that is not moved by the chain, or an unsupported geom.
    """
    mj = mujoco.MjModel.from_xml_path(str(mjcf_path))
    if q_ref is None:
        refs = model.referenceConfigurations
        q_ref = np.array(refs["stand"]) if "stand" in refs else pin.neutral(model)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_ref)
    base_id = model.getFrameId(kin.chain.base)
    chain_ids = kin.joint_ids

    def anchor_of(body: str) -> tuple[int, pin.SE3]:
        if not model.existFrame(body, pin.BODY):
            raise ValueError(f"body {body!r} is not in the pinocchio model")
        fid = model.getFrameId(body, pin.BODY)
        support = list(model.supports[model.frames[fid].parentJoint])
        on_chain = [k for k, j in enumerate(chain_ids) if j in support]
        if on_chain:
            k = on_chain[-1]
            return k, data.oMi[chain_ids[k]].actInv(data.oMf[fid])
        return -1, data.oMf[base_id].actInv(data.oMf[fid])

    links = []
    for body in link_bodies:
        k, m = anchor_of(body)
        if k < 0:
            raise ValueError(f"link body {body!r} is not moved by the chain {kin.chain.joints}")
        shapes = [_collision_shape(mj, g, k, m) for g in _collision_geoms(mj, body)]
        shapes = [p for p in shapes if not (p.kind == BOX and p.half.min() < 0.005)]
        if not shapes:
            raise ValueError(f"link body {body!r} has no collision geoms")
        cover = [_spheres(p) for p in shapes]
        centers, radii = np.concatenate([c for c, _ in cover]), np.concatenate([r for _, r in cover])
        links.append(Link(k, centers, radii, shapes, body))
    obstacles = []
    for body in obstacle_bodies:
        k, m = anchor_of(body)
        shapes = [_collision_shape(mj, g, k, m) for g in _collision_geoms(mj, body)]
        # Thin pads lie on a larger geom of the same body; they add nothing but work.
        obstacles += [p for p in shapes if not (p.kind == BOX and p.half.min() < 0.005)]
    return BodyModel(links, obstacles, margin)
