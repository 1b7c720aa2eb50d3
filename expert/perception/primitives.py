"""Result types of the shape fitting: the dominant plane and the primitive shapes.

Every primitive is described in its own frame ``pose`` (4x4, world), centred on the shape:

- ``sphere``: ``size = [radius]``.
- ``box``: ``size = [x, y, z]`` full extents along the pose axes. Boxes found on a plane have pose
  z along the plane normal and ``x >= y``.
- ``cylinder``: ``size = [radius, height]``, axis along pose z, centre at mid-height.

The signed distance functions below are exact for points outside and a lower bound inside; they are
the residuals of the fit and the basis of the plausibility checks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KINDS = ("sphere", "box", "cylinder")


def _to_local(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Express world points in the frame ``pose``.

    Args:
        pose: frame in world, (4, 4).
        points: points in world, (N, 3), [m].

    Returns:
        points in the frame, (N, 3), [m].
    """
    return (points - pose[:3, 3]) @ pose[:3, :3]


def sdf_sphere(local: np.ndarray, radius: float) -> np.ndarray:
    """Signed distance to a sphere centred at the origin, (N,) [m], negative inside."""
    return np.linalg.norm(local, axis=-1) - radius


def sdf_box(local: np.ndarray, extents: np.ndarray) -> np.ndarray:
    """Signed distance to an origin-centred, axis-aligned box of full ``extents`` (3,), (N,) [m]."""
    q = np.abs(local) - 0.5 * np.asarray(extents)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return outside + inside


def sdf_cylinder(local: np.ndarray, radius: float, height: float) -> np.ndarray:
    """Signed distance to an origin-centred cylinder with axis z, (N,) [m], negative inside."""
    rho = np.hypot(local[..., 0], local[..., 1])
    d = np.stack([rho - radius, np.abs(local[..., 2]) - 0.5 * height], axis=-1)
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)


def local_extents(kind: str, size: np.ndarray) -> np.ndarray:
    """Full extents of a primitive along its pose axes, (3,) [m]."""
    if kind == "sphere":
        return np.full(3, 2.0 * size[0])
    if kind == "box":
        return np.asarray(size, dtype=float).copy()
    if kind == "cylinder":
        return np.array([2.0 * size[0], 2.0 * size[0], size[1]])
    raise ValueError(f"unknown primitive kind {kind!r}; allowed: {list(KINDS)}")


def surface_samples(kind: str, size: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic, roughly area-uniform samples of a primitive's surface in its own frame.

    Used to ask which part of the surface a camera should have seen (coverage) and which way the
    surface faces; a fixed pattern keeps the score deterministic.

    Args:
        kind: one of ``KINDS``.
        size: the primitive's size vector (see module docstring), [m].
        spacing: approximate distance between samples, [m].

    Returns:
        points (S, 3) [m] and outward unit normals (S, 3), both in the primitive frame.
    """
    size = np.asarray(size, dtype=float)
    if not np.all(np.isfinite(size)):
        raise ValueError(f"surface_samples: size must be finite, got {size}")
    # never more than a few hundred samples along any dimension, whatever the shape's size
    spacing = max(float(spacing), 1e-4, float(np.max(np.abs(size))) / 200.0)
    if kind == "sphere":
        r = float(size[0])
        n = int(np.clip(4.0 * np.pi * r * r / spacing**2, 50, 4000))
        i = np.arange(n) + 0.5
        # Fibonacci lattice: near-uniform on the sphere without randomness.
        z = 1.0 - 2.0 * i / n
        phi = np.pi * (1.0 + 5.0**0.5) * i
        s = np.sqrt(1.0 - z * z)
        normals = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
        return r * normals, normals
    if kind == "box":
        half = 0.5 * np.asarray(size, dtype=float)
        pts, nrm = [], []
        for axis in range(3):
            u, v = [a for a in range(3) if a != axis]
            nu = max(int(np.ceil(2 * half[u] / spacing)), 2)
            nv = max(int(np.ceil(2 * half[v] / spacing)), 2)
            gu, gv = np.meshgrid(
                (np.arange(nu) + 0.5) / nu * 2 * half[u] - half[u],
                (np.arange(nv) + 0.5) / nv * 2 * half[v] - half[v],
                indexing="ij",
            )
            for sign in (-1.0, 1.0):
                p = np.zeros((gu.size, 3))
                p[:, u], p[:, v], p[:, axis] = gu.ravel(), gv.ravel(), sign * half[axis]
                n = np.zeros_like(p)
                n[:, axis] = sign
                pts.append(p)
                nrm.append(n)
        return np.concatenate(pts), np.concatenate(nrm)
    if kind == "cylinder":
        r, h = float(size[0]), float(size[1])
        na = max(int(np.ceil(2 * np.pi * r / spacing)), 8)
        nh = max(int(np.ceil(h / spacing)), 2)
        ang = (np.arange(na) + 0.5) / na * 2 * np.pi
        zz = (np.arange(nh) + 0.5) / nh * h - 0.5 * h
        a, z = np.meshgrid(ang, zz, indexing="ij")
        side_n = np.stack([np.cos(a).ravel(), np.sin(a).ravel(), np.zeros(a.size)], axis=1)
        side_p = side_n * r
        side_p[:, 2] = z.ravel()
        # Caps: concentric rings keep the sample density close to the side's.
        nr = max(int(np.ceil(r / spacing)), 1)
        rings = []
        for k in range(nr):
            rk = (k + 0.5) / nr * r
            m = max(int(np.ceil(2 * np.pi * rk / spacing)), 3)
            t = (np.arange(m) + 0.5) / m * 2 * np.pi
            rings.append(np.stack([rk * np.cos(t), rk * np.sin(t)], axis=1))
        disk = np.concatenate(rings)
        caps_p, caps_n = [], []
        for sign in (-1.0, 1.0):
            p = np.column_stack([disk, np.full(len(disk), sign * 0.5 * h)])
            caps_p.append(p)
            caps_n.append(np.tile([0.0, 0.0, sign], (len(disk), 1)))
        return np.concatenate([side_p, *caps_p]), np.concatenate([side_n, *caps_n])
    raise ValueError(f"unknown primitive kind {kind!r}; allowed: {list(KINDS)}")


@dataclass(eq=False)
class Plane:
    """The dominant plane (the table) with its contour.

    Attributes:
        normal: unit normal in world, pointing to the side the objects are on, (3,).
        offset: ``d`` of ``normal . x + d = 0``, [m].
        pose: plane frame in world, (4, 4): z = ``normal``, origin = centre of the inliers
            projected on the plane.
        contour: convex hull of the inliers projected on the plane, counter-clockwise about the
            normal, (K, 3) world [m].
        inlier_count: number of input points within the RANSAC distance of the plane.
        rms: RMS distance of the inliers to the plane, [m].
    """

    normal: np.ndarray
    offset: float
    pose: np.ndarray
    contour: np.ndarray
    inlier_count: int
    rms: float

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height of world points above the plane along its normal, (N,) [m]."""
        return np.asarray(points, dtype=float) @ self.normal + self.offset

    def inside_contour(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether world points project inside the contour grown by ``margin`` [m], (N,) bool."""
        q = (np.asarray(points, dtype=float).reshape(-1, 3) - self.pose[:3, 3]) @ self.pose[:3, :3]
        v = (self.contour - self.pose[:3, 3]) @ self.pose[:3, :3]
        edge = np.roll(v[:, :2], -1, axis=0) - v[:, :2]
        edge_len = np.maximum(np.linalg.norm(edge, axis=1), 1e-12)
        # counter-clockwise polygon: inside is to the left of every edge
        rel = q[:, None, :2] - v[None, :, :2]
        left = (edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]) / edge_len
        return np.all(left >= -margin, axis=1)


@dataclass(eq=False)
class Primitive:
    """A fitted primitive shape.

    Attributes:
        kind: "sphere", "box" or "cylinder".
        pose: frame of the shape in world, (4, 4) (see module docstring for the conventions).
        size: sphere [radius]; box full extents [x, y, z]; cylinder [radius, height]; [m].
        residual: RMS distance of the inlier points to the surface, [m].
        inlier_ratio: fraction of the points around the shape (within its bounding sphere plus
            1 cm) that lie within the inlier distance of its surface.
        coverage: fraction of the surface that the camera should see which has points near it.
        score: selection cost (lower is better); comparable only among fits of the same points.
        points: the points assigned to this shape, (N, 3) world [m].
        colour: the colour name of its points (``expert.perception.colour``), None when the cloud had
            no colours or they have no name.
    """

    kind: str
    pose: np.ndarray
    size: np.ndarray
    residual: float = 0.0
    inlier_ratio: float = 0.0
    coverage: float = 0.0
    score: float = 0.0
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    colour: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Primitive.kind: unknown kind {self.kind!r}; allowed: {list(KINDS)}")
        self.pose = np.asarray(self.pose, dtype=float)
        self.size = np.asarray(self.size, dtype=float)
        want = 1 if self.kind == "sphere" else (3 if self.kind == "box" else 2)
        if self.pose.shape != (4, 4) or self.size.shape != (want,):
            raise ValueError(
                f"Primitive {self.kind}: pose must be (4, 4) and size ({want},), "
                f"got {self.pose.shape} and {self.size.shape}"
            )

    @property
    def center(self) -> np.ndarray:
        """Centre of the shape in world, (3,) [m]."""
        return self.pose[:3, 3].copy()

    @property
    def extents(self) -> np.ndarray:
        """Full extents along the pose axes, (3,) [m]."""
        return local_extents(self.kind, self.size)

    @property
    def bounding_sphere_diameter(self) -> float:
        """Diameter of the smallest sphere around the shape (Listing 1's BSdiameter), [m]."""
        if self.kind == "sphere":
            return float(2.0 * self.size[0])
        return float(np.linalg.norm(self.extents))

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of world points to the surface, (N,) [m], negative inside."""
        local = _to_local(self.pose, np.asarray(points, dtype=float).reshape(-1, 3))
        if self.kind == "sphere":
            return sdf_sphere(local, self.size[0])
        if self.kind == "box":
            return sdf_box(local, self.size)
        return sdf_cylinder(local, self.size[0], self.size[1])

    def surface(self, spacing: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
        """Samples of the surface in world: points (S, 3) [m] and outward normals (S, 3)."""
        p, n = surface_samples(self.kind, self.size, spacing)
        rot = self.pose[:3, :3]
        return p @ rot.T + self.pose[:3, 3], n @ rot.T

    def height_range(self, plane_pose: np.ndarray) -> tuple[float, float]:
        """Lowest and highest point of the shape along a plane's normal (pose z), [m].

        Args:
            plane_pose: plane frame in world, (4, 4).

        Returns:
            (bottom, top) heights above the plane, [m].
        """
        up = plane_pose[:3, 2]
        c = float((self.pose[:3, 3] - plane_pose[:3, 3]) @ up)
        u = self.pose[:3, :3].T @ up  # plane normal in the shape's frame
        if self.kind == "sphere":
            reach = float(self.size[0])
        elif self.kind == "box":
            reach = float(0.5 * np.abs(u) @ self.size)
        else:
            r, h = self.size
            reach = float(0.5 * h * abs(u[2]) + r * np.sqrt(max(0.0, 1.0 - u[2] ** 2)))
        return c - reach, c + reach
