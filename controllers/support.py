"""Support polygon and the CoM validity check of the planner-controller interface (paper Sec. V-C)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull


def support_polygon(corners_xy: np.ndarray) -> np.ndarray:
    """Counter-clockwise vertices (V, 2) of the convex hull of the sole corners in contact, (N, 2) [m]."""
    pts = np.asarray(corners_xy, dtype=float).reshape(-1, 2)
    if len(pts) < 3 or not np.all(np.isfinite(pts)):
        raise ValueError("support_polygon needs at least 3 finite corner points (N, 2)")
    hull = ConvexHull(pts)
    return pts[hull.vertices]


def support_margin(point_xy: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Signed distance of points (N, 2) or (2,) to the polygon's edges: > 0 inside [m]."""
    p = np.atleast_2d(np.asarray(point_xy, dtype=float))
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    edge = b - a
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for a counter-clockwise polygon
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    dist = np.einsum("nvk,vk->nv", p[:, None, :] - a[None], normal)
    out = -dist.max(axis=1)
    return out if np.ndim(point_xy) > 1 else out[0]


def com_is_valid(com_xy: np.ndarray, corners_xy: np.ndarray, margin: float = 0.02) -> np.ndarray:
    """Whether CoM positions (N, 2) or (2,) lie inside the support polygon by at least ``margin`` [m].

    The planner checks every CoM of a planned trajectory before execution and stops if any fails
    (paper Sec. V-C).
    """
    return support_margin(com_xy, support_polygon(corners_xy)) >= margin
