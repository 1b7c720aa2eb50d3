"""Fitting of one primitive kind to the points of a cluster, in the frame of the supporting plane.

All functions here work in the plane frame: z is the plane normal and z = 0 the plane. Each kind
follows the same two steps (paper Sec. III-A, after Buettner et al. 2016):

1. hypotheses: RANSAC on minimal samples (points with normals), or, for boxes and cylinder caps,
   the horizontal patches of the cluster (a top face is seen whole from a head camera); the
   hypotheses are scored by their inlier count on a fixed subsample, all at once with numpy;
2. refinement: robust least squares (``scipy.optimize.least_squares``, soft-L1 loss) of the
   signed distance of the points near the best hypothesis.

Boxes are plane-aligned (rectangle footprint + height) and rest on a support height; cylinders are
upright (axis along the normal, resting on a support) or lying (axis parallel to the plane).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import open3d as o3d
from scipy.optimize import least_squares
from scipy.spatial import ConvexHull, QhullError

from toro_envs.spatial import rot_z

from .primitives import sdf_box

_EZ = np.array([0.0, 0.0, 1.0])


class Fit(NamedTuple):
    """A fitted shape in the plane frame."""

    pose: np.ndarray  # (4, 4)
    size: np.ndarray  # as Primitive.size, [m]
    params: np.ndarray  # the RANSAC hypothesis it was refined from (pass as ``init`` to redo)


@dataclass(frozen=True)
class FitContext:
    """Parameters shared by the fits of one cluster (lengths in m).

    Attributes:
        inlier: inlier distance t.
        radius_range: allowed radius of spheres and cylinders (from the constraints).
        max_extent: largest allowed full extent (from the constraints).
        clearance: height of the crop above the plane; nothing below it was seen.
        snap: a bottom this close to a support height rests on it.
        hypotheses: RANSAC hypotheses per kind.
        viewpoint: camera position in the plane frame (3,), or None when unknown.
        rng: random generator of the samples.
        refine: False returns the best hypothesis without the least-squares refinement (to
            screen the kinds cheaply).
    """

    inlier: float
    radius_range: tuple[float, float]
    max_extent: float
    clearance: float
    snap: float
    hypotheses: int
    viewpoint: np.ndarray | None
    rng: np.random.Generator
    refine: bool = True


def _pose(rot: np.ndarray, center: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = center
    return pose


def _subsample(n: int, m: int, rng: np.random.Generator) -> np.ndarray:
    return np.arange(n) if n <= m else np.sort(rng.choice(n, m, replace=False))


def _pairs(
    points: np.ndarray, count: int, max_dist: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Random index pairs of distinct points closer than ``max_dist`` and farther than 5 mm."""
    n = len(points)
    i = rng.integers(0, n, 4 * count)
    j = rng.integers(0, n, 4 * count)
    d = np.linalg.norm(points[i] - points[j], axis=1)
    keep = (d > 0.005) & (d < max_dist)
    return i[keep][:count], j[keep][:count]


def _line_meet(
    p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints of the closest points of lines p + s n (batched, any dimension), and conditioning.

    The normals' signs do not matter, so unoriented normals work.

    Returns:
        midpoints (K, D) and ``1 - (n1.n2)^2`` (K,), small for near-parallel lines.
    """
    b = np.sum(n1 * n2, axis=1)
    w = p1 - p2
    d, e = np.sum(n1 * w, axis=1), np.sum(n2 * w, axis=1)
    den = 1.0 - b * b
    safe = np.where(den > 1e-9, den, 1.0)
    s, u = (b * e - d) / safe, (e - b * d) / safe
    return 0.5 * (p1 + s[:, None] * n1 + p2 + u[:, None] * n2), den


def _circle_hypotheses(
    p2: np.ndarray, n2: np.ndarray, i: np.ndarray, j: np.ndarray, ctx: FitContext, view2: np.ndarray | None
) -> np.ndarray:
    """Circles (cx, cy, r) from pairs of 2-D points with normals, (K, 3); invalid ones dropped."""
    nn = n2 / np.maximum(np.linalg.norm(n2, axis=1, keepdims=True), 1e-12)
    c, den = _line_meet(p2[i], nn[i], p2[j], nn[j])
    r1 = np.linalg.norm(p2[i] - c, axis=1)
    r2 = np.linalg.norm(p2[j] - c, axis=1)
    r = 0.5 * (r1 + r2)
    ok = (den > 0.04) & (np.abs(r1 - r2) < 0.25 * r) & (r >= ctx.radius_range[0]) & (r <= ctx.radius_range[1])
    if view2 is not None:
        # single view: the surface seen bulges toward the camera, so the centre lies behind it
        ok &= np.sum((c - p2[i]) * (view2 - p2[i]), axis=1) < 0.0
    return np.column_stack([c, r])[ok]


def _robust(fun, x0: np.ndarray, scale: float, jac="2-point", bounds=(-np.inf, np.inf)) -> np.ndarray:
    """Soft-L1 least squares; returns x0 when the solver cannot improve on it."""
    try:
        res = least_squares(
            fun,
            x0,
            jac=jac,
            loss="soft_l1",
            f_scale=scale,
            max_nfev=30,
            x_scale="jac",
            ftol=1e-8,
            xtol=1e-6,
            bounds=bounds,
        )
    except (ValueError, np.linalg.LinAlgError):
        return x0
    return res.x if np.all(np.isfinite(res.x)) else x0


def _robust_batched(
    batch, x0: np.ndarray, scale: float, step: float = 1e-6, bounds=(-np.inf, np.inf)
) -> np.ndarray:
    """``_robust`` for a residual ``batch(X (K, P)) -> (K, S)`` that evaluates many parameter sets.

    The forward-difference Jacobian then costs one vectorized call instead of P + 1 calls.
    """
    eye = step * np.eye(len(x0))

    def fun(x):
        return batch(x[None])[0]

    def jac(x):
        f = batch(np.vstack([x[None], x[None] + eye]))
        return ((f[1:] - f[0]) / step).T

    return _robust(fun, x0, scale, jac=jac, bounds=bounds)


# A single view constrains a shape's far side only through the free space around the points: a fit
# may not grow into where the camera saw past it. The refinement keeps the sides within GROW of
# the points' extremes (which lateral noise already inflates) and lets them shrink up to SHRINK.
GROW, SHRINK = 0.008, 0.03


def _near(q: np.ndarray, mask: np.ndarray, rng: np.random.Generator, cap: int = 300) -> np.ndarray:
    """Points selected by ``mask``, at most ``cap`` of them: the refinement needs no more."""
    idx = np.flatnonzero(mask)
    if len(idx) > cap:
        idx = np.sort(rng.choice(idx, cap, replace=False))
    return q[idx]


def support_height(z_min: float, ctx: FitContext) -> float:
    """Height a shape whose lowest seen point is ``z_min`` rests on: the plane or that point."""
    return 0.0 if z_min < ctx.clearance + ctx.snap else float(z_min)


# --------------------------------------------------------------------------------------- sphere
def fit_sphere(q: np.ndarray, nrm: np.ndarray, ctx: FitContext, init: np.ndarray | None = None) -> Fit | None:
    """Sphere hypotheses from point pairs with normals, then least squares of |p - c| - r.

    Args:
        q: points in the plane frame, (M, 3) [m].
        nrm: their unit normals (any sign), (M, 3).
        ctx: fit parameters.
        init: a hypothesis from an earlier call (``Fit.params``): skips the RANSAC stage.

    Returns:
        ``Fit`` with pose (4, 4) in the plane frame and size [radius], or None.
    """
    best = _hyp_sphere(q, nrm, ctx) if init is None else np.asarray(init, dtype=float)
    if best is None:
        return None
    out = _refine_sphere(q, nrm, best, ctx)
    return None if out is None else Fit(out[0], out[1], best)


def _hyp_sphere(q: np.ndarray, nrm: np.ndarray, ctx: FitContext) -> np.ndarray | None:
    """The best RANSAC hypothesis of ``fit_sphere``, or None."""
    i, j = _pairs(q, ctx.hypotheses, 2.0 * ctx.radius_range[1], ctx.rng)
    if len(i) == 0:
        return None
    c, den = _line_meet(q[i], nrm[i], q[j], nrm[j])
    r1, r2 = np.linalg.norm(q[i] - c, axis=1), np.linalg.norm(q[j] - c, axis=1)
    r = 0.5 * (r1 + r2)
    ok = (den > 0.04) & (np.abs(r1 - r2) < 0.25 * r) & (r >= ctx.radius_range[0]) & (r <= ctx.radius_range[1])
    if ctx.viewpoint is not None:
        ok &= np.sum((c - q[i]) * (ctx.viewpoint - q[i]), axis=1) < 0.0
    hyp = np.column_stack([c, r])[ok]
    if len(hyp) == 0:
        return None
    k = _subsample(len(q), 400, ctx.rng)
    sub, sn = q[k], nrm[k]
    rel = sub[None] - hyp[:, None, :3]
    dist = np.linalg.norm(rel, axis=2)
    # an inlier must also face the right way: its normal along the radius (cos > 0.8)
    agree = np.abs(np.sum(rel * sn[None], axis=2)) > 0.8 * dist
    return hyp[np.argmax(np.sum((np.abs(dist - hyp[:, 3:4]) < ctx.inlier) & agree, axis=1))]


def _refine_sphere(
    q: np.ndarray, nrm: np.ndarray, best: np.ndarray, ctx: FitContext
) -> tuple[np.ndarray, np.ndarray] | None:
    """Least-squares refinement of a ``fit_sphere`` hypothesis: (pose, size) or None."""
    near = _near(q, np.abs(np.linalg.norm(q - best[:3], axis=1) - best[3]) < 2.5 * ctx.inlier, ctx.rng)
    if len(near) < 4:
        return None

    def fun(x):
        return np.linalg.norm(near - x[:3], axis=1) - x[3]

    def jac(x):
        d = near - x[:3]
        dist = np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return np.hstack([-d / dist, -np.ones((len(near), 1))])

    x = _robust(fun, best, 0.5 * ctx.inlier, jac=jac) if ctx.refine else best
    if not ctx.radius_range[0] * 0.5 <= x[3] <= ctx.radius_range[1] * 2.0:
        return None
    return _pose(np.eye(3), x[:3]), np.array([x[3]])


# ------------------------------------------------------------------------------ horizontal patches
def horizontal_patches(q: np.ndarray, nrm: np.ndarray, min_points: int = 15) -> list[np.ndarray]:
    """Index sets of horizontal surface patches: candidate box tops and cylinder caps.

    Points with near-vertical normals are grouped by height (a gap of 8 mm splits) and then by
    2-D proximity (DBSCAN, 1.5 cm), so that two tops at one height stay apart.

    Returns:
        list of index arrays into ``q``, largest first.
    """
    idx = np.flatnonzero(np.abs(nrm[:, 2]) > 0.9)
    if len(idx) < min_points:
        return []
    idx = idx[np.argsort(q[idx, 2])]
    breaks = np.flatnonzero(np.diff(q[idx, 2]) > 0.008) + 1
    out = []
    for grp in np.split(idx, breaks):
        if len(grp) < min_points:
            continue
        flat = np.column_stack([q[grp, :2], np.zeros(len(grp))])
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(flat))
        labels = np.asarray(pcd.cluster_dbscan(eps=0.015, min_points=4))
        for lab in range(labels.max() + 1 if len(labels) else 0):
            part = grp[labels == lab]
            if len(part) >= min_points:
                out.append(part)
    return sorted(out, key=len, reverse=True)


def _min_area_rect(xy: np.ndarray) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Smallest-area rectangle around 2-D points (rotating calipers over the hull edges).

    Returns:
        (yaw [rad], centre (2,), full extents (2,)) or None for degenerate input.
    """
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return None
    edges = np.roll(hull, -1, axis=0) - hull
    ang = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), 0.5 * np.pi))
    c, s = np.cos(ang), np.sin(ang)
    u = hull[:, 0][None] * c[:, None] + hull[:, 1][None] * s[:, None]
    v = -hull[:, 0][None] * s[:, None] + hull[:, 1][None] * c[:, None]
    area = (u.max(1) - u.min(1)) * (v.max(1) - v.min(1))
    k = int(np.argmin(area))
    mu, mv = 0.5 * (u[k].max() + u[k].min()), 0.5 * (v[k].max() + v[k].min())
    center = np.array([mu * c[k] - mv * s[k], mu * s[k] + mv * c[k]])
    return float(ang[k]), center, np.array([u[k].max() - u[k].min(), v[k].max() - v[k].min()])


# ------------------------------------------------------------------------------------------ box
def _box_sdf_batch(sub: np.ndarray, hyp: np.ndarray) -> np.ndarray:
    """Box SDF of points (S, 3) for hypotheses (K, 7) = (cx, cy, yaw, ex, ey, top, bottom): (K, S)."""
    c, s = np.cos(hyp[:, 2:3]), np.sin(hyp[:, 2:3])
    dx, dy = sub[None, :, 0] - hyp[:, 0:1], sub[None, :, 1] - hyp[:, 1:2]
    local = np.stack(
        [c * dx + s * dy, -s * dx + c * dy, sub[None, :, 2] - 0.5 * (hyp[:, 5:6] + hyp[:, 6:7])], axis=-1
    )
    ext = np.stack([hyp[:, 3], hyp[:, 4], hyp[:, 5] - hyp[:, 6]], axis=-1)[:, None, :]
    return sdf_box(local, ext)


def fit_box(
    q: np.ndarray, nrm: np.ndarray, patches: list[np.ndarray], ctx: FitContext, init: np.ndarray | None = None
) -> Fit | None:
    """Plane-aligned box: footprint rectangle of a top patch (or of the cluster) + height.

    Args:
        q: points in the plane frame, (M, 3) [m].
        nrm: their unit normals, (M, 3).
        patches: horizontal patches of ``q`` (see ``horizontal_patches``).
        ctx: fit parameters.
        init: a hypothesis from an earlier call (``Fit.params``): skips the RANSAC stage.

    Returns:
        ``Fit`` with pose (4, 4) in the plane frame and full extents [x, y, z], x >= y, or None.
    """
    best = _hyp_box(q, nrm, patches, ctx) if init is None else np.asarray(init, dtype=float)
    if best is None:
        return None
    out = _refine_box(q, nrm, best, ctx)
    return None if out is None else Fit(out[0], out[1], best)


def _hyp_box(q: np.ndarray, nrm: np.ndarray, patches: list[np.ndarray], ctx: FitContext) -> np.ndarray | None:
    """The best RANSAC hypothesis of ``fit_box``, or None."""
    hyps = []
    sources = [(p, float(np.median(q[p, 2]))) for p in patches[:6]]
    sources.append((np.arange(len(q)), float(np.quantile(q[:, 2], 0.98))))
    for idx, top in sources:
        rect = _min_area_rect(q[idx, :2])
        if rect is None:
            continue
        yaw, center, ext = rect
        if np.any(ext < 0.005) or np.any(ext > 1.5 * ctx.max_extent):
            continue
        c, s = np.cos(yaw), np.sin(yaw)
        d = q[:, :2] - center
        inside = (np.abs(c * d[:, 0] + s * d[:, 1]) < 0.5 * ext[0] + ctx.inlier) & (
            np.abs(-s * d[:, 0] + c * d[:, 1]) < 0.5 * ext[1] + ctx.inlier
        )
        if not inside.any():
            continue
        bottom = support_height(float(q[inside, 2].min()), ctx)
        if top - bottom > 0.005:
            hyps.append([center[0], center[1], yaw, ext[0], ext[1], top, bottom])
    if not hyps:
        return None
    hyp = np.array(hyps)
    sub = q[_subsample(len(q), 400, ctx.rng)]
    res = np.abs(_box_sdf_batch(sub, hyp))
    cost = np.minimum(res, ctx.inlier) ** 2
    return hyp[np.argmin(cost.sum(axis=1))]


def _refine_box(
    q: np.ndarray, nrm: np.ndarray, best: np.ndarray, ctx: FitContext
) -> tuple[np.ndarray, np.ndarray] | None:
    """Least-squares refinement of a ``fit_box`` hypothesis: (pose, size) or None."""
    bottom = best[6]
    near = _near(q, np.abs(_box_sdf_batch(q, best[None]))[0] < 2.5 * ctx.inlier, ctx.rng)
    if len(near) < 6:
        return None
    # sides (u_lo, u_hi, v_lo, v_hi) in the hypothesis frame, yaw offset and top: bounds on the
    # sides keep the unseen back of the box from sliding away (see GROW)
    c0, yaw0, e0 = best[:2], best[2], best[3:5]
    x0 = np.array([-0.5 * e0[0], 0.5 * e0[0], -0.5 * e0[1], 0.5 * e0[1], 0.0, best[5]])
    lo = np.array([x0[0] - GROW, x0[1] - SHRINK, x0[2] - GROW, x0[3] - SHRINK, -0.3, x0[5] - SHRINK])
    hi = np.array([x0[0] + SHRINK, x0[1] + GROW, x0[2] + SHRINK, x0[3] + GROW, 0.3, x0[5] + GROW])
    lo[1], hi[0] = max(lo[1], 0.001), min(hi[0], -0.001)
    lo[3], hi[2] = max(lo[3], 0.001), min(hi[2], -0.001)
    rot0 = rot_z(yaw0)[:2, :2]

    def to_box(x):
        mid = np.column_stack([0.5 * (x[:, 0] + x[:, 1]), 0.5 * (x[:, 2] + x[:, 3])]) @ rot0.T + c0
        return np.column_stack(
            [mid, yaw0 + x[:, 4], x[:, 1] - x[:, 0], x[:, 3] - x[:, 2], x[:, 5], np.full(len(x), bottom)]
        )

    if ctx.refine:
        x0 = _robust_batched(lambda x: _box_sdf_batch(near, to_box(x)), x0, 0.5 * ctx.inlier, bounds=(lo, hi))
    x = x0
    cx, cy, yaw, ex, ey, top, _ = to_box(x[None])[0]
    if ctx.refine:
        cx, cy, ex, ey = _unseen_sides(q, np.array([cx, cy]), yaw, np.array([ex, ey]), top, bottom, ctx)
    if ey > ex:  # convention: x is the longer footprint side
        ex, ey, yaw = ey, ex, yaw + 0.5 * np.pi
    yaw = float(np.mod(yaw + 0.5 * np.pi, np.pi) - 0.5 * np.pi)
    if top - bottom <= 0.0:
        return None
    return _pose(rot_z(yaw), np.array([cx, cy, 0.5 * (top + bottom)])), np.array([ex, ey, top - bottom])


def _unseen_sides(
    q: np.ndarray, center: np.ndarray, yaw: float, ext: np.ndarray, top: float, bottom: float, ctx: FitContext
) -> tuple[float, float, float, float]:
    """Place the footprint sides that the camera did not see by the top face's point mass.

    A side without face points is bounded only by where the top face's points stop, and the
    least squares pull it out to the outermost, noisiest of them (nothing pulls it in). Blur
    keeps mass, though: with the point density rho of the band just inside, the edge lies at
    ``a + N(u > a) / rho`` for a line ``a`` inside it, whatever the noise.

    Returns:
        centre x, y and extents x, y of the corrected footprint, [m].
    """
    rot = rot_z(yaw)[:2, :2]
    local = (q[:, :2] - center) @ rot
    on_top = np.abs(q[:, 2] - top) < ctx.inlier
    on_side = (q[:, 2] < top - 2.0 * ctx.inlier) & (q[:, 2] > bottom)
    lo, hi = -0.5 * ext.copy(), 0.5 * ext.copy()
    for axis in (0, 1):
        other = 1 - axis
        # away from the corners, where the perpendicular sides' blur would count too
        mid = np.abs(local[:, other]) < 0.5 * ext[other] - 0.01
        for sign in (-1.0, 1.0):
            edge = 0.5 * ext[axis]
            u = sign * local[:, axis]
            if np.sum(on_side & mid & (np.abs(u - edge) < ctx.inlier)) >= 15 or ext[axis] < 0.03:
                continue  # a seen side face pins this side already; narrow tops have no band
            # a: inside the true edge even after the largest growth GROW, past the blur. The band
            # spans several of the iso-depth stripes that disparity quantisation makes on a
            # slanted top (about 4 mm apart at 1 m), which would bias a narrower one.
            a = edge - GROW - 0.004
            pts = on_top & mid
            band_width = min(0.025, ext[axis] - GROW - 0.004)
            band = np.sum(pts & (u > a - band_width) & (u <= a))
            if band < 8:
                continue
            new = a + np.sum(pts & (u > a)) / (band / band_width)
            new = float(np.clip(new, edge - SHRINK, edge + GROW))
            if sign > 0:
                hi[axis] = new
            else:
                lo[axis] = -new
    mid_local = 0.5 * (lo + hi)
    c = center + rot @ mid_local
    return float(c[0]), float(c[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1])


# ------------------------------------------------------------------------------------- cylinders
def _cyl_upright_batch(sub: np.ndarray, hyp: np.ndarray) -> np.ndarray:
    """Upright cylinder SDF for hypotheses (K, 5) = (cx, cy, r, top, bottom): (K, S)."""
    mid = 0.5 * (hyp[:, 3:4] + hyp[:, 4:5])
    local = np.stack(
        [sub[None, :, 0] - hyp[:, 0:1], sub[None, :, 1] - hyp[:, 1:2], sub[None, :, 2] - mid], axis=-1
    )
    rho = np.hypot(local[..., 0], local[..., 1])
    d = np.stack([rho - hyp[:, 2:3], np.abs(local[..., 2]) - 0.5 * (hyp[:, 3:4] - hyp[:, 4:5])], axis=-1)
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)


def fit_cylinder_upright(
    q: np.ndarray, nrm: np.ndarray, patches: list[np.ndarray], ctx: FitContext, init: np.ndarray | None = None
) -> Fit | None:
    """Upright cylinder: circle from side points with normals or from a cap patch, then height.

    Args:
        q, nrm, patches, ctx: as for ``fit_box``.
        init: a hypothesis from an earlier call (``Fit.params``): skips the RANSAC stage.

    Returns:
        ``Fit`` with pose (4, 4) in the plane frame and size [radius, height], or None.
    """
    best = _hyp_cylinder_upright(q, nrm, patches, ctx) if init is None else np.asarray(init, dtype=float)
    if best is None:
        return None
    out = _refine_cylinder_upright(q, nrm, best, ctx)
    return None if out is None else Fit(out[0], out[1], best)


def _hyp_cylinder_upright(
    q: np.ndarray, nrm: np.ndarray, patches: list[np.ndarray], ctx: FitContext
) -> np.ndarray | None:
    """The best RANSAC hypothesis of ``fit_cylinder_upright``, or None."""
    side = np.flatnonzero(np.abs(nrm[:, 2]) < 0.5)
    circles = []
    if len(side) >= 10:
        i, j = _pairs(q[side], ctx.hypotheses, 2.0 * ctx.radius_range[1], ctx.rng)
        view2 = None if ctx.viewpoint is None else ctx.viewpoint[:2]
        circles.append(_circle_hypotheses(q[side, :2], nrm[side, :2], i, j, ctx, view2))
    for p in patches[:4]:
        # a cap is seen whole from above: centroid, and E[rho^2] = r^2 / 2 for a uniform disk
        c = q[p, :2].mean(axis=0)
        r = np.sqrt(2.0 * np.mean(np.sum((q[p, :2] - c) ** 2, axis=1)))
        circles.append(np.array([[c[0], c[1], r]]))
    if not circles:
        return None
    circ = np.concatenate(circles)
    circ = circ[(circ[:, 2] >= ctx.radius_range[0]) & (circ[:, 2] <= ctx.radius_range[1])]
    if len(circ) == 0:
        return None
    sub = q[_subsample(len(q), 400, ctx.rng)]
    rho = np.linalg.norm(sub[None, :, :2] - circ[:, None, :2], axis=2)
    within = rho < circ[:, 2:3] + ctx.inlier
    z = np.broadcast_to(sub[None, :, 2], within.shape)
    top = np.where(within, z, -np.inf).max(axis=1)
    zmin = np.where(within, z, np.inf).min(axis=1)
    good = np.isfinite(top)
    if not good.any():
        return None
    bottom = np.array([support_height(v, ctx) for v in zmin[good]])
    hyp = np.column_stack([circ[good], top[good], bottom])
    hyp = hyp[hyp[:, 3] - hyp[:, 4] > 0.005]
    if len(hyp) == 0:
        return None
    cost = np.minimum(np.abs(_cyl_upright_batch(sub, hyp)), ctx.inlier) ** 2
    return hyp[np.argmin(cost.sum(axis=1))]


def _refine_cylinder_upright(
    q: np.ndarray, nrm: np.ndarray, best: np.ndarray, ctx: FitContext
) -> tuple[np.ndarray, np.ndarray] | None:
    """Least-squares refinement of a ``fit_cylinder_upright`` hypothesis: (pose, size) or None."""
    bottom = best[4]
    near = _near(q, np.abs(_cyl_upright_batch(q, best[None]))[0] < 2.5 * ctx.inlier, ctx.rng)
    if len(near) < 5:
        return None

    def batch(x):
        return _cyl_upright_batch(near, np.column_stack([x, np.full(len(x), bottom)]))

    cx, cy, r, top = _robust_batched(batch, best[:4], 0.5 * ctx.inlier) if ctx.refine else best[:4]
    r = abs(r)
    if top - bottom <= 0.0 or not ctx.radius_range[0] * 0.5 <= r <= ctx.radius_range[1] * 2.0:
        return None
    return _pose(np.eye(3), np.array([cx, cy, 0.5 * (top + bottom)])), np.array([r, top - bottom])


def _lying_frame(phi: float) -> tuple[np.ndarray, np.ndarray]:
    """Axis a (in the plane) and the horizontal normal b = z x a of a lying cylinder."""
    a = np.array([np.cos(phi), np.sin(phi), 0.0])
    return a, np.array([-a[1], a[0], 0.0])


def _lying_batch(pts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Lying cylinder SDF for parameter sets (K, 6) = (phi, s0, z0, r, a_lo, a_hi): (K, S).

    s0 and z0 place the axis in the section (along b = z x a, and in height); a_lo and a_hi are
    the ends along the axis a = (cos phi, sin phi, 0).
    """
    c, s = np.cos(x[:, 0:1]), np.sin(x[:, 0:1])
    along = c * pts[None, :, 0] + s * pts[None, :, 1] - 0.5 * (x[:, 4:5] + x[:, 5:6])
    across = c * pts[None, :, 1] - s * pts[None, :, 0] - x[:, 1:2]
    rho = np.hypot(across, pts[None, :, 2] - x[:, 2:3])
    d = np.stack([rho - np.abs(x[:, 3:4]), np.abs(along) - 0.5 * np.abs(x[:, 5:6] - x[:, 4:5])], axis=-1)
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)


def _lying_infinite(pts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Distance to the infinite lying cylinder for parameter sets (K, 4) = (phi, s0, z0, r): (K, S)."""
    c, s = np.cos(x[:, 0:1]), np.sin(x[:, 0:1])
    across = c * pts[None, :, 1] - s * pts[None, :, 0] - x[:, 1:2]
    return np.hypot(across, pts[None, :, 2] - x[:, 2:3]) - x[:, 3:4]


def fit_cylinder_lying(
    q: np.ndarray, nrm: np.ndarray, ctx: FitContext, init: np.ndarray | None = None
) -> Fit | None:
    """Lying cylinder: the axis from the cross product of two normals, the circle in the section.

    Args:
        q, nrm, patches, ctx: as for ``fit_box``.
        init: a hypothesis from an earlier call (``Fit.params``): skips the RANSAC stage.

    Returns:
        ``Fit`` with pose (4, 4) in the plane frame (x the plane normal, z the axis) and size
        [radius, length], or None.
    """
    best = _hyp_cylinder_lying(q, nrm, ctx) if init is None else np.asarray(init, dtype=float)
    if best is None:
        return None
    out = _refine_cylinder_lying(q, nrm, best, ctx)
    return None if out is None else Fit(out[0], out[1], best)


def _hyp_cylinder_lying(q: np.ndarray, nrm: np.ndarray, ctx: FitContext) -> np.ndarray | None:
    """The best RANSAC hypothesis of ``fit_cylinder_lying``, or None."""
    i, j = _pairs(q, 2 * ctx.hypotheses, max(2.0 * ctx.radius_range[1], ctx.max_extent), ctx.rng)
    if len(i) == 0:
        return None
    ax = np.cross(nrm[i], nrm[j])
    norm = np.linalg.norm(ax, axis=1)
    ok = norm > 0.2
    ax = ax[ok] / norm[ok, None]
    i, j = i[ok], j[ok]
    ok = np.abs(ax[:, 2]) < 0.3  # axis nearly parallel to the plane
    ax, i, j = ax[ok], i[ok], j[ok]
    if len(ax) == 0:
        return None
    phi = np.arctan2(ax[:, 1], ax[:, 0])
    b = np.column_stack([-np.sin(phi), np.cos(phi), np.zeros(len(phi))])
    # per pair: 2-D section coordinates (along b, along z) of the two points and their normals
    p1 = np.column_stack([np.sum(q[i] * b, 1), q[i, 2]])
    p2 = np.column_stack([np.sum(q[j] * b, 1), q[j, 2]])
    n1 = np.column_stack([np.sum(nrm[i] * b, 1), nrm[i, 2]])
    n2 = np.column_stack([np.sum(nrm[j] * b, 1), nrm[j, 2]])
    n1 /= np.maximum(np.linalg.norm(n1, axis=1, keepdims=True), 1e-12)
    n2 /= np.maximum(np.linalg.norm(n2, axis=1, keepdims=True), 1e-12)
    c, den = _line_meet(p1, n1, p2, n2)
    r1, r2 = np.linalg.norm(p1 - c, axis=1), np.linalg.norm(p2 - c, axis=1)
    r = 0.5 * (r1 + r2)
    ok = (den > 0.04) & (np.abs(r1 - r2) < 0.25 * r) & (r >= ctx.radius_range[0]) & (r <= ctx.radius_range[1])
    ok &= c[:, 1] - r > -ctx.snap  # does not sink into the plane
    if ctx.viewpoint is not None:
        v2 = np.column_stack([b @ ctx.viewpoint, np.full(len(b), ctx.viewpoint[2])])
        ok &= np.sum((c - p1) * (v2 - p1), axis=1) < 0.0
    if not ok.any():
        return None
    hyp = np.column_stack([phi, c, r])[ok]  # (phi, s0, z0, r)
    k = _subsample(len(q), 400, ctx.rng)
    sub, sn = q[k], nrm[k]
    c, s = np.cos(hyp[:, 0:1]), np.sin(hyp[:, 0:1])
    across = c * sub[None, :, 1] - s * sub[None, :, 0] - hyp[:, 1:2]
    up = sub[None, :, 2] - hyp[:, 2:3]
    rho = np.maximum(np.hypot(across, up), 1e-9)
    # the normal must point along the section radius (b * across + z * up) / rho, cos > 0.8
    n_b = c * sn[None, :, 1] - s * sn[None, :, 0]
    agree = np.abs(n_b * across + sn[None, :, 2] * up) > 0.8 * rho
    return hyp[np.argmax(np.sum((np.abs(rho - hyp[:, 3:4]) < ctx.inlier) & agree, axis=1))]


def _refine_cylinder_lying(
    q: np.ndarray, nrm: np.ndarray, best: np.ndarray, ctx: FitContext
) -> tuple[np.ndarray, np.ndarray] | None:
    """Least-squares refinement of a ``fit_cylinder_lying`` hypothesis: (pose, size) or None."""
    near = _near(q, np.abs(_lying_infinite(q, best[None])[0]) < 2.5 * ctx.inlier, ctx.rng)
    if len(near) < 5:
        return None
    x4 = _robust_batched(lambda x: _lying_infinite(near, x), best, 0.5 * ctx.inlier) if ctx.refine else best
    side = np.abs(_lying_infinite(q, x4[None])[0]) < ctx.inlier
    if side.sum() < 5:
        return None
    a, _ = _lying_frame(x4[0])
    along = q @ a
    # the longest run of side inliers along the axis without a gap: keeps a second object on the
    # same line out of the length
    order = np.sort(along[side])
    runs = np.split(order, np.flatnonzero(np.diff(order) > 0.02) + 1)
    run = max(runs, key=len)
    # Ends: a visible end cap (normals along the axis, inside the radius) gives its plane by the
    # median; an unseen end is where the side stops, a high quantile of the side inliers because
    # the noise spreads the points past it.
    across = np.hypot(q @ np.array([-a[1], a[0], 0.0]) - x4[1], q[:, 2] - x4[2])
    cap = (np.abs(nrm @ a) > 0.8) & (across < x4[3])
    ends = []
    for edge, qv in ((run[0], 0.01), (run[-1], 0.99)):
        at = cap & (np.abs(along - edge) < 0.015)
        ends.append(float(np.median(along[at])) if at.sum() >= 10 else float(np.quantile(run, qv)))
    x6 = np.array([*x4, min(ends), max(ends)])
    near = _near(q, np.abs(_lying_batch(q, x6[None])[0]) < 2.5 * ctx.inlier, ctx.rng, cap=400)
    if len(near) >= 6 and ctx.refine:
        inf = np.inf
        lo = np.array([x6[0] - 0.3, -inf, -inf, -inf, x6[4] - GROW, x6[5] - SHRINK])
        hi = np.array([x6[0] + 0.3, inf, inf, inf, x6[4] + SHRINK, x6[5] + GROW])
        x6 = _robust_batched(lambda x: _lying_batch(near, x), x6, 0.5 * ctx.inlier, bounds=(lo, hi))
    phi, s0, z0, r, lo, hi = x6
    r, length = abs(r), abs(hi - lo)
    r_ok = ctx.radius_range[0] * 0.5 <= r <= ctx.radius_range[1] * 2.0
    if length <= 0.0 or length > 2.0 * ctx.max_extent or not r_ok:
        return None
    a, b = _lying_frame(phi)
    center = s0 * b + z0 * _EZ + 0.5 * (lo + hi) * a
    rot = np.column_stack([_EZ, np.cross(a, _EZ), a])  # x = plane normal, z = axis
    return _pose(rot, center), np.array([r, length])
