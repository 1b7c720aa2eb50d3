"""Floor-plane geometry of walking: sole rectangles, convex obstacle footprints and their clearance.

Everything here lives in the floor's xy plane. A planar pose is SE(2) as ``(x, y, yaw)`` [m, m, rad]
of a sole centre (the ``r_sole`` / ``l_sole`` sites sit at the centre of the 0.20 x 0.10 m contact
patch). Polygons are counter-clockwise vertex arrays (V, 2) [m]; obstacles are convex, e.g. a
table's top projected to the floor and its legs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import ConvexHull

SOLE_SIZE = (0.20, 0.10)
"""Length (along the foot) and width of TORO's sole contact patch [m] (TORO_SPEC.md, Foot)."""

_UNIT_RECTANGLE = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """The angle mapped into [-pi, pi) [rad]."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def rectangle_corners(pose: np.ndarray, size: Sequence[float] = SOLE_SIZE) -> np.ndarray:
    """Counter-clockwise corners (4, 2) [m] of a rectangle of ``size`` (length, width) centred at ``pose``.

    Args:
        pose: planar pose ``(x, y, yaw)`` of the rectangle's centre, (3,) [m, m, rad]; its x axis
            runs along the length.
        size: full length and width [m].
    """
    x, y, yaw = (float(v) for v in pose)
    c, s = np.cos(yaw), np.sin(yaw)
    local = _UNIT_RECTANGLE * (0.5 * np.asarray(size, dtype=float))
    return local @ np.array([[c, s], [-s, c]]) + (x, y)


def convex_polygon(points: np.ndarray, name: str = "polygon") -> np.ndarray:
    """Counter-clockwise vertices (V, 2) of the convex hull of ``points`` (N, 2) [m].

    Raises:
        ValueError: fewer than 3 points, non-finite values, or all points on one line.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.all(np.isfinite(pts)):
        raise ValueError(f"{name} must be a finite (N >= 3, 2) array of xy vertices [m], got shape {pts.shape}")
    if np.linalg.matrix_rank(pts - pts.mean(axis=0), tol=1e-9) < 2:
        raise ValueError(f"{name} has no area (its vertices lie on one line); give at least 3 non-collinear points")
    return pts[ConvexHull(pts).vertices]


def _edges(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge vectors (V, 2), outward unit normals (V, 2) and squared lengths (V,) of a CCW polygon."""
    edge = np.concatenate([polygon[1:], polygon[:1]]) - polygon
    length2 = np.einsum("vk,vk->v", edge, edge)
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.sqrt(length2)[:, None]
    return edge, normal, length2


def _segment_distances(points: np.ndarray, start: np.ndarray, edge: np.ndarray, length2: np.ndarray) -> np.ndarray:
    """Distances (N, V) of points (N, 2) to the segments ``start + u edge``, u in [0, 1]."""
    ap = points[:, None, :] - start[None]
    u = np.clip(np.einsum("nvk,vk->nv", ap, edge) / length2, 0.0, 1.0)
    diff = ap - u[..., None] * edge[None]
    return np.sqrt(np.einsum("nvk,nvk->nv", diff, diff))


def _separated(poly: np.ndarray, normal: np.ndarray, other: np.ndarray) -> bool:
    """Whether one of ``poly``'s edge normals has all of ``other`` beyond its edge."""
    return bool(np.any((normal @ other.T).min(axis=1) > np.einsum("vk,vk->v", normal, poly)))


def polygons_overlap(p: np.ndarray, q: np.ndarray) -> bool:
    """Whether two convex counter-clockwise polygons intersect (separating axis test)."""
    return not (_separated(p, _edges(p)[1], q) or _separated(q, _edges(q)[1], p))


def polygon_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Euclidean distance [m] between two convex counter-clockwise polygons; 0 where they intersect."""
    return ConvexSet([q]).polygon_distance(p)


def point_polygon_distance(point: np.ndarray, polygon: np.ndarray) -> float:
    """Distance [m] of a point (2,) to a convex counter-clockwise polygon; 0 inside."""
    return ConvexSet([polygon]).point_distance(point)


class ConvexSet:
    """Convex counter-clockwise polygons (obstacle footprints) with their edges computed once.

    Args:
        polygons: the polygons, each (V_i, 2) [m], counter-clockwise (see :func:`convex_polygon`).
    """

    def __init__(self, polygons: Sequence[np.ndarray]) -> None:
        self.polygons = [np.asarray(p, dtype=float) for p in polygons]
        self._edges = [_edges(p) for p in self.polygons]
        self._offsets = [np.einsum("vk,vk->v", n, p) for p, (_, n, _) in zip(self.polygons, self._edges, strict=True)]
        self._edge_lists = [
            [tuple(float(v) for v in row) for row in np.column_stack([p, e, n, l2])]
            for p, (e, n, l2) in zip(self.polygons, self._edges, strict=True)
        ]

    def __len__(self) -> int:
        return len(self.polygons)

    def point_distance(self, point: np.ndarray) -> float:
        """Smallest distance [m] of a point (2,) to the polygons; 0 inside one, ``inf`` for none.

        Plain floats, not numpy: it is the OMPL validity check, called thousands of times per path.
        """
        px, py = float(point[0]), float(point[1])
        best = math.inf
        for edges in self._edge_lists:
            inside = True
            for ax, ay, ex, ey, nx, ny, length2 in edges:
                dx, dy = px - ax, py - ay
                if nx * dx + ny * dy > 0.0:
                    inside = False
                u = min(max((dx * ex + dy * ey) / length2, 0.0), 1.0)
                best = min(best, math.hypot(dx - u * ex, dy - u * ey))
            if inside:
                return 0.0
        return best

    def polygon_distance(self, polygon: np.ndarray) -> float:
        """Smallest distance [m] of a convex CCW polygon (V, 2) to the polygons; 0 on overlap."""
        normal_p = _edges(polygon)
        best = float("inf")
        for poly, (edge, normal, length2), offset in zip(self.polygons, self._edges, self._offsets, strict=True):
            apart = bool(np.any((normal @ polygon.T).min(axis=1) > offset)) or _separated(polygon, normal_p[1], poly)
            if not apart:
                return 0.0
            best = min(best, float(_segment_distances(polygon, poly, edge, length2).min()),
                       float(_segment_distances(poly, polygon, normal_p[0], normal_p[2]).min()))
        return best


def clearance(polygon: np.ndarray, obstacles: ConvexSet | Sequence[np.ndarray]) -> float:
    """Smallest distance [m] of a convex polygon to any obstacle polygon; ``inf`` without obstacles."""
    obstacles = obstacles if isinstance(obstacles, ConvexSet) else ConvexSet(obstacles)
    return obstacles.polygon_distance(polygon)
