"""Scene parsing: the dominant plane and the primitive shapes on it (paper Sec. III-A).

``parse_scene`` runs the pipeline of a scene description (``description.py``):

1. dominant plane by RANSAC (open3d) on a subsample of at most 8000 points, refined by least
   squares on the subsample's inliers; the inliers are then counted on all points;
2. its contour: the convex hull of the (subsample's) inliers projected on the plane;
3. the volume: points above the plane (between ``clearance`` and ``max_height``) inside the contour;
4. pre-clustering with DBSCAN (open3d), eps = ``precluster.distance``; clusters smaller than
   ``precluster.min_points`` are obstacles;
5. per cluster, each candidate shape is fitted (``fitting.py``; kinds whose best hypothesis is
   clearly worse are screened out before the least squares) and the best one by score is kept;
   its points are removed and the rest of the cluster is fitted again, so that touching objects
   (side by side or stacked) are separated; shapes that share a cluster are then refitted to the
   points nearer to each than to the others;
6. constraints (bounding-sphere diameter, extents) and single-view coverage gate each fit; then
   physical plausibility: a shape rests on the plane or on another shape, and shapes do not
   interpenetrate.

The score of a fit (lower is better) is the truncated quadratic (MSAC) cost of its residuals over
the cluster, divided by t^2 per point, plus ``COVERAGE_WEIGHT`` times the fraction of the surface
the camera should see (facing the viewpoint, above the crop) that has no point near it: a sphere
seen from one side covers a cap, so only that cap is asked for.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
from scipy.spatial import ConvexHull, QhullError, cKDTree

from . import fitting
from .colour import find_target, points_colour
from .description import SceneDescription, load_description
from .primitives import Plane, Primitive

COVERAGE_WEIGHT = 0.5
# surface samples facing the camera more obliquely than this are not expected to return points
_GRAZING_COS = np.cos(np.radians(75.0))
_MAX_SHAPES_PER_CLUSTER = 8
# kinds whose unrefined hypothesis costs more than the best one's plus this are not refined
SCREEN_MARGIN = 0.25
_FITTERS = {
    "sphere": lambda q, n, patches, ctx, init=None: fitting.fit_sphere(q, n, ctx, init),
    "box": fitting.fit_box,
    "cylinder_upright": fitting.fit_cylinder_upright,
    "cylinder_lying": lambda q, n, patches, ctx, init=None: fitting.fit_cylinder_lying(q, n, ctx, init),
}
_KIND_OF = {"sphere": "sphere", "box": "box", "cylinder_upright": "cylinder", "cylinder_lying": "cylinder"}


@dataclass(eq=False)
class ParsedScene:
    """What ``parse_scene`` found.

    Attributes:
        plane: the dominant plane, or None.
        objects: the primitives found, the one explaining most points first.
        obstacles: input points that are neither plane inliers nor assigned to a primitive,
            (K, 3) world [m].
        reason: why ``objects`` is empty (None when something was found).
        rejected: (kind, why) of fits that a constraint or a plausibility check refused.
        clusters: the pre-clusters that were fitted, each (Ni, 3) world [m].
        dropped: number of non-finite input points that were ignored.
        timings: seconds per stage ("plane", "cluster", "fit", "total").
        target: the object the description's ``target`` names (:func:`~.colour.find_target`), or
            None (no target named, or not found: ``target_reason`` says why).
        target_reason: why ``target`` is None although the description names one ("" otherwise).
    """

    plane: Plane | None
    objects: list[Primitive]
    obstacles: np.ndarray
    reason: str | None = None
    rejected: list[tuple[str, str]] = field(default_factory=list)
    clusters: list[np.ndarray] = field(default_factory=list)
    dropped: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    target: Primitive | None = None
    target_reason: str = ""


def _empty(
    reason: str, points: np.ndarray, dropped: int, t0: float, plane: Plane | None = None
) -> ParsedScene:
    return ParsedScene(
        plane=plane,
        objects=[],
        obstacles=points,
        reason=reason,
        dropped=dropped,
        timings={"total": time.perf_counter() - t0},
    )


def _plane_frame(normal: np.ndarray, origin: np.ndarray) -> np.ndarray:
    ref = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - (ref @ normal) * normal
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(normal, x), normal])
    pose[:3, 3] = origin
    return pose


def find_plane(
    points: np.ndarray, desc: SceneDescription, viewpoint: np.ndarray | None, rng: np.random.Generator
) -> tuple[Plane | None, np.ndarray, str | None]:
    """Dominant plane with its contour.

    Args:
        points: finite points, (N, 3) world [m].
        desc: scene description.
        viewpoint: camera position (3,) world, or None; the normal is turned toward it, else
            toward world +z (MuJoCo's up) for planes that are not vertical.
        rng: random generator (subsampling).

    Returns:
        (plane or None, inlier mask (N,), reason or None).
    """
    none = np.zeros(len(points), dtype=bool)
    if len(points) < max(3, desc.plane_min_points):
        return (
            None,
            none,
            f"no plane: {len(points)} points, fewer than plane.min_points={desc.plane_min_points}",
        )
    # RANSAC on a subsample is enough to find the plane; the inliers are then counted on all points
    sub = points[rng.choice(len(points), 8000, replace=False)] if len(points) > 8000 else points
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sub))
    # open3d's RANSAC draws from its global generator: seeding it makes the plane repeatable (and
    # is a global side effect, which is why the seed comes from the description)
    o3d.utility.random.seed(int(desc.seed))
    try:
        model, _ = pcd.segment_plane(desc.plane_distance, 3, 500)
    except RuntimeError as err:
        return None, none, f"no plane: RANSAC failed ({err})"
    model = np.asarray(model, dtype=float).ravel()
    nn = np.linalg.norm(model[:3])
    if not np.all(np.isfinite(model)) or nn < 1e-12:
        return None, none, "no plane: RANSAC returned no model"
    normal, offset = model[:3] / nn, model[3] / nn
    # refinement, centre and contour from the subsample: as accurate for a plane of thousands of
    # points, and the full cloud is touched once, for the final inlier mask
    for _ in range(2):  # least squares on the inliers, then the inliers of the refined plane
        sin = np.abs(sub @ normal + offset) < desc.plane_distance
        if sin.sum() < 3:
            break
        c = sub[sin].mean(axis=0)
        d = sub[sin] - c
        normal = np.linalg.eigh(d.T @ d)[1][:, 0]  # 3x3 scatter: much cheaper than an N x 3 SVD
        offset = -normal @ c
    inl = np.abs(points @ normal + offset) < desc.plane_distance
    count = int(inl.sum())
    if count < desc.plane_min_points:
        return (
            None,
            none,
            (
                f"no plane: the best plane has {count} inliers, fewer than "
                f"plane.min_points={desc.plane_min_points}"
            ),
        )
    if viewpoint is not None:
        flip = viewpoint @ normal + offset < 0.0
    elif abs(normal[2]) > 0.3:
        flip = normal[2] < 0.0
    else:
        flip = np.sum(points[~inl] @ normal + offset > 0.0) < 0.5 * np.sum(~inl)
    if flip:
        normal, offset = -normal, -offset
    sin = np.abs(sub @ normal + offset) < desc.plane_distance
    centroid = sub[sin].mean(axis=0)
    pose = _plane_frame(normal, centroid - (centroid @ normal + offset) * normal)
    q = (sub[sin] - pose[:3, 3]) @ pose[:3, :3]
    try:
        hull = ConvexHull(q[:, :2])  # scipy orders 2-D hull vertices counter-clockwise
    except (QhullError, ValueError) as err:
        return None, none, f"no plane: the inliers have no 2-D contour ({type(err).__name__})"
    hull_xy = q[hull.vertices, :2]
    contour = np.column_stack([hull_xy, np.zeros(len(hull_xy))]) @ pose[:3, :3].T + pose[:3, 3]
    rms = float(np.sqrt(np.mean(q[:, 2] ** 2)))
    plane = Plane(
        normal=normal, offset=float(offset), pose=pose, contour=contour, inlier_count=count, rms=rms
    )
    return plane, inl, None


def _dbscan(points: np.ndarray, eps: float) -> np.ndarray:
    """DBSCAN labels (N,), -1 for noise, run on voxel centres of eps / 3.

    At eps = 3 cm a point has hundreds of neighbours; voxels of eps / 3 cut that tenfold and
    change which points connect by at most a voxel diagonal.
    """
    if len(points) == 0:
        return np.zeros(0, dtype=int)
    keys = np.floor(points / (eps / 3.0)).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    centres = np.zeros((len(counts), 3))
    np.add.at(centres, inverse, points)
    centres /= counts[:, None]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centres))
    labels = np.asarray(pcd.cluster_dbscan(eps=eps, min_points=2), dtype=int)
    return labels[inverse]


def _normals(points: np.ndarray) -> np.ndarray:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.02, max_nn=30))
    n = np.asarray(pcd.normals)
    return n if len(n) == len(points) else np.tile([0.0, 0.0, 1.0], (len(points), 1))


def _constraint_violation(prim: Primitive, desc: SceneDescription) -> str | None:
    bs = prim.bounding_sphere_diameter
    if not np.all(np.isfinite(prim.size)) or not np.all(np.isfinite(prim.pose)):
        return "non-finite fit"
    if bs not in desc.bs_diameter:
        return (
            f"bs_diameter {bs:.3f} m outside object.constraints.bs_diameter "
            f"[{desc.bs_diameter.lo:.3f}, {desc.bs_diameter.hi:.3f}] m"
        )
    for axis, value, rng in zip("xyz", prim.extents, desc.extents, strict=True):
        if value not in rng:
            return (
                f"extent {axis} {value:.3f} m outside object.constraints.extents.{axis} "
                f"[{rng.lo:.3f}, {rng.hi:.3f}] m"
            )
    return None


@dataclass
class _Candidate:
    prim: Primitive  # in the plane frame
    cost: float
    inliers: np.ndarray  # bool over the cluster's points
    assigned: np.ndarray  # bool over the cluster's points
    coverage: float
    rms: float
    fitter: str = ""


def _evaluate(
    prim: Primitive, q: np.ndarray, tree: cKDTree, desc: SceneDescription, viewpoint: np.ndarray | None
) -> _Candidate:
    t = desc.inlier_distance
    d = np.abs(prim.signed_distance(q))
    inl = d < t
    msac = float(np.mean(np.minimum(d, t) ** 2) / t**2)
    sp, sn = prim.surface(spacing=0.6 * desc.coverage_distance)
    if viewpoint is None:
        # unknown camera: it looked from where the seen surface faces on average
        if inl.any():
            near_sample = cKDTree(sp).query(q[inl])[1]
            mean_n = sn[near_sample].mean(axis=0)
            ref = q[inl].mean(axis=0)
        else:
            mean_n, ref = np.array([0.0, 0.0, 1.0]), prim.center
        view = ref + mean_n / max(np.linalg.norm(mean_n), 1e-9)
    else:
        view = viewpoint
    ray = view - sp
    facing = np.sum(sn * ray, axis=1) > _GRAZING_COS * np.linalg.norm(ray, axis=1)
    expected = facing & (sp[:, 2] > desc.clearance + 0.5 * t)
    if expected.any():
        dist = tree.query(sp[expected], distance_upper_bound=desc.coverage_distance)[0]
        coverage = float(np.mean(np.isfinite(dist)))
    else:
        coverage = 0.0
    cost = msac + COVERAGE_WEIGHT * (1.0 - coverage)
    rms = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else float("inf")
    return _Candidate(prim, cost, inl, d < 1.5 * t, coverage, rms)


def _fit_cluster(
    q: np.ndarray,
    nrm: np.ndarray,
    desc: SceneDescription,
    ctx: fitting.FitContext,
    rejected: list[tuple[str, str]],
) -> tuple[list[_Candidate], np.ndarray]:
    """Fit shapes to one cluster until no acceptable fit is left.

    Returns:
        accepted candidates (plane frame) and the mask of points left unexplained.
    """
    fitters = {name: f for name, f in _FITTERS.items() if _KIND_OF[name] in desc.shapes}
    left = np.ones(len(q), dtype=bool)
    accepted: list[_Candidate] = []
    queue = [np.flatnonzero(left)]
    while queue and len(accepted) < _MAX_SHAPES_PER_CLUSTER:
        idx = queue.pop(0)
        if len(idx) < desc.precluster_min_points:
            continue
        qi, ni = q[idx], nrm[idx]
        tree = cKDTree(qi)
        patches = fitting.horizontal_patches(qi, ni) if {"box", "cylinder"} & set(desc.shapes) else []
        # Screen: every kind's best RANSAC hypothesis, unrefined, by its MSAC cost; only kinds
        # within SCREEN_MARGIN of the best are refined, which saves most least-squares runs.
        screen = dataclasses.replace(ctx, refine=False)
        costs, hyps = {}, {}
        for name in fitters:
            f = _guarded(fitters[name], rejected, name, qi, ni, patches, screen)
            if f is not None:
                prim = Primitive(_KIND_OF[name], f.pose, f.size)
                d = np.abs(prim.signed_distance(qi))
                costs[name] = (
                    float(np.mean(np.minimum(d, desc.inlier_distance) ** 2)) / desc.inlier_distance**2
                )
                hyps[name] = f.params
        floor = min(costs.values(), default=0.0)
        cands: list[_Candidate] = []
        for name in [n for n in costs if costs[n] <= floor + SCREEN_MARGIN]:
            kind = _KIND_OF[name]
            f = _guarded(fitters[name], rejected, name, qi, ni, patches, ctx, init=hyps[name])
            if f is None:
                continue
            prim = Primitive(kind, f[0], f[1])
            why = _constraint_violation(prim, desc)
            if why is not None:
                rejected.append((kind, f"cluster of {len(idx)} points: {why}"))
                continue
            cand = _evaluate(prim, qi, tree, desc, ctx.viewpoint)
            if cand.coverage < desc.min_coverage:
                why = f"coverage {cand.coverage:.2f} below fitting.min_coverage {desc.min_coverage:.2f}"
            if why is None and cand.inliers.sum() < desc.precluster_min_points:
                why = (
                    f"{int(cand.inliers.sum())} inliers, fewer than "
                    f"object.precluster.min_points={desc.precluster_min_points}"
                )
            if why is None:
                cand.fitter = name
                cands.append(cand)
            else:
                rejected.append((kind, f"cluster of {len(idx)} points: {why}"))
        if not cands:
            continue
        best = min(cands, key=lambda c: c.cost)
        accepted.append(best)
        # keep the local masks in cluster indices
        best.inliers = _lift(best.inliers, idx, len(q))
        best.assigned = _lift(best.assigned, idx, len(q))
        left &= ~best.assigned
        rest = idx[~best.assigned[idx]]
        if len(rest) >= desc.precluster_min_points:
            labels = _dbscan(q[rest], desc.precluster_distance)
            for lab in range(labels.max() + 1 if len(labels) else 0):
                queue.append(rest[labels == lab])
    if len(accepted) > 1:
        left = _refit_touching(q, nrm, accepted, desc, ctx)
    return accepted, left


def _guarded(fit, rejected: list[tuple[str, str]], name: str, *args, **kwargs) -> fitting.Fit | None:
    """Run a fitter; a numerical failure inside numpy, scipy or open3d drops that candidate only.

    The fitters guard the cases we know (too few points, degenerate hulls, solver failures); this
    keeps an unforeseen one in an odd cluster from ending the whole scene.
    """
    try:
        return fit(*args, **kwargs)
    except (ValueError, np.linalg.LinAlgError, QhullError, RuntimeError, FloatingPointError) as err:
        rejected.append((_KIND_OF[name], f"{name} fit failed: {type(err).__name__}: {err}"))
        return None


def _refit_touching(
    q: np.ndarray,
    nrm: np.ndarray,
    accepted: list[_Candidate],
    desc: SceneDescription,
    ctx: fitting.FitContext,
) -> np.ndarray:
    """Refit shapes of one cluster to the points nearer to each than to the others.

    Each shape was fitted while its neighbours' points were still there, and a neighbour within
    the inlier distance of an unseen side pulls that side out. Updates ``accepted`` in place.

    Returns:
        the mask of the cluster's points that no shape explains.
    """
    t = desc.inlier_distance
    dist = np.stack([np.abs(c.prim.signed_distance(q)) for c in accepted])
    owner = np.argmin(dist, axis=0)
    for k, c in enumerate(accepted):
        own = np.flatnonzero((owner == k) & (dist[k] < 2.5 * t))
        if len(own) < desc.precluster_min_points:
            continue
        qi, ni = q[own], nrm[own]
        patches = fitting.horizontal_patches(qi, ni) if c.prim.kind != "sphere" else []
        f = _guarded(_FITTERS[c.fitter], [], c.fitter, qi, ni, patches, ctx)
        if f is None:
            continue
        prim = Primitive(c.prim.kind, f[0], f[1])
        if _constraint_violation(prim, desc) is not None:
            continue
        new = _evaluate(prim, qi, cKDTree(qi), desc, ctx.viewpoint)
        if new.coverage >= desc.min_coverage:
            c.prim, c.coverage, c.rms, c.cost = prim, new.coverage, new.rms, new.cost
    dist = np.stack([np.abs(c.prim.signed_distance(q)) for c in accepted])
    owner = np.argmin(dist, axis=0)
    left = np.ones(len(q), dtype=bool)
    for k, c in enumerate(accepted):
        c.inliers = (owner == k) & (dist[k] < t)
        c.assigned = (owner == k) & (dist[k] < 1.5 * t)
        left &= ~c.assigned
    return left


def _inlier_ratio(c: _Candidate, q: np.ndarray) -> float:
    """Fraction of the volume's points around the shape (within its bounding sphere + 1 cm) that
    are its inliers: what it explains of its neighbourhood, not of a cluster shared with others."""
    local = np.linalg.norm(q - c.prim.center, axis=1) < 0.5 * c.prim.bounding_sphere_diameter + 0.01
    return float((c.inliers & local).sum() / max(local.sum(), 1))


def _lift(mask: np.ndarray, idx: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros(n, dtype=bool)
    out[idx[mask]] = True
    return out


def _footprints_overlap(a: Primitive, b: Primitive) -> bool:
    ra = 0.5 * np.linalg.norm(a.extents[:2]) if a.kind == "box" else 0.5 * max(a.extents[:2])
    rb = 0.5 * np.linalg.norm(b.extents[:2]) if b.kind == "box" else 0.5 * max(b.extents[:2])
    if a.kind == "cylinder" and abs(a.pose[2, 2]) < 0.5:
        ra = 0.5 * max(a.size[1], 2 * a.size[0])
    if b.kind == "cylinder" and abs(b.pose[2, 2]) < 0.5:
        rb = 0.5 * max(b.size[1], 2 * b.size[0])
    return float(np.linalg.norm(a.center[:2] - b.center[:2])) < ra + rb


def interpenetration(a: Primitive, b: Primitive, tol: float) -> float:
    """Fraction of ``a``'s volume deeper than ``tol`` inside ``b`` (same frame for both), [0, 1]."""
    g = (np.arange(7) + 0.5) / 7 - 0.5
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) * a.extents
    pts = grid @ a.pose[:3, :3].T + a.pose[:3, 3]
    pts = pts[a.signed_distance(pts) < 0.0]
    if len(pts) == 0:
        return 0.0
    return float(np.mean(b.signed_distance(pts) < -tol))


def _plausible(
    cands: list[_Candidate], desc: SceneDescription, snap: float, rejected: list[tuple[str, str]]
) -> list[_Candidate]:
    """Drop interpenetrating and unsupported shapes; snap resting bottoms onto their support."""
    t = desc.inlier_distance
    order = sorted(range(len(cands)), key=lambda k: -int(cands[k].inliers.sum()))
    keep: list[int] = []
    for k in order:
        a = cands[k].prim
        clash = [
            j
            for j in keep
            if max(interpenetration(a, cands[j].prim, t), interpenetration(cands[j].prim, a, t)) > 0.15
        ]
        if clash:
            rejected.append(
                (a.kind, f"interpenetrates a {cands[clash[0]].prim.kind} that explains more points")
            )
        else:
            keep.append(k)
    eye = np.eye(4)
    changed = True
    while changed:  # a dropped support can leave another shape floating
        changed = False
        for k in list(keep):
            a = cands[k].prim
            bottom, _ = a.height_range(eye)
            if bottom < -snap:
                rejected.append((a.kind, f"sinks {-bottom:.3f} m into the plane"))
                keep.remove(k)
                changed = True
                continue
            if bottom <= snap:
                continue
            tops = [
                cands[j].prim.height_range(eye)[1]
                for j in keep
                if j != k and _footprints_overlap(a, cands[j].prim)
            ]
            close = [h for h in tops if abs(h - bottom) <= snap]
            if not close:
                rejected.append((a.kind, f"floats {bottom:.3f} m above the plane with no shape under it"))
                keep.remove(k)
                changed = True
            elif a.kind == "box" or (a.kind == "cylinder" and abs(a.pose[2, 2]) > 0.5):
                _rest_on(a, min(close, key=lambda h: abs(h - bottom)))
    return [cands[k] for k in keep]


def _rest_on(prim: Primitive, height: float) -> None:
    """Move the bottom of an upright box or cylinder to ``height``, keeping its top."""
    bottom, top = prim.height_range(np.eye(4))
    if top - height <= 0.0:
        return
    prim.pose[2, 3] = 0.5 * (top + height)
    if prim.kind == "box":
        prim.size[2] = top - height
    else:
        prim.size[1] = top - height


def parse_scene(points: np.ndarray, description=None, *, viewpoint: np.ndarray | None = None,
                colours: np.ndarray | None = None) -> ParsedScene:
    """Find the dominant plane and the primitive shapes on it.

    Args:
        points: the cloud in world, (N, 3) or organized (H, W, 3), [m]; non-finite points are
            ignored (counted in ``dropped``).
        description: scene description: None for the shipped ``tabletop.yaml``, a path, YAML
            text, a mapping or a ``SceneDescription`` (see ``load_description``).
        viewpoint: camera position in world, (3,) [m]. Optional: it orients the plane and lets
            the single-view checks use the true viewing direction; without it the direction is
            estimated per shape from the seen surface.
        colours: RGB of the points, (N, 3) or (H, W, 3) in [0, 255], or None: each primitive's
            ``colour`` is named from its points' (``expert.perception.colour``), and the target the
            description names (``target.kind``, ``target.colour``) is looked up by them.

    Returns:
        the parsed scene; when nothing is found, ``objects`` is empty and ``reason`` says why.

    Raises:
        ValueError: ``points`` is not (N, 3) / (H, W, 3), or the description is malformed
            (the message names the key).
    """
    t0 = time.perf_counter()
    desc = load_description(description)
    pts = np.asarray(points, dtype=float)
    if pts.ndim == 3 and pts.shape[-1] == 3:
        pts = pts.reshape(-1, 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        if pts.size == 0:
            pts = pts.reshape(0, 3)
        else:
            raise ValueError(f"parse_scene: points must be (N, 3) or (H, W, 3), got shape {pts.shape}")
    finite = np.all(np.isfinite(pts), axis=1)
    dropped = int((~finite).sum())
    pts = pts[finite]
    rgb = None
    if colours is not None:
        rgb = np.asarray(colours).reshape(-1, 3)
        if len(rgb) != len(finite):
            raise ValueError(f"parse_scene: colours must have one RGB per point ({len(finite)}), got {len(rgb)}")
        rgb = rgb[finite]
    if len(pts) == 0:
        return _empty(
            "empty cloud: no points" if dropped == 0 else f"empty cloud: all {dropped} points are not finite",
            pts,
            dropped,
            t0,
        )
    vp = None
    if viewpoint is not None:
        vp = np.asarray(viewpoint, dtype=float).reshape(3)
        if not np.all(np.isfinite(vp)):
            raise ValueError(f"parse_scene: viewpoint must be a finite (3,) position, got {viewpoint!r}")
    rng = np.random.default_rng(desc.seed)

    plane, on_plane, why = find_plane(pts, desc, vp, rng)
    t_plane = time.perf_counter()
    if plane is None:
        return _empty(why, pts, dropped, t0)
    pose = plane.pose
    q_all = (pts - pose[:3, 3]) @ pose[:3, :3]
    h = q_all[:, 2]
    cand = np.flatnonzero(~on_plane & (h > desc.clearance) & (h < desc.max_height))
    # the contour comes from a subsample of the inliers; the margin covers the gap to the edge
    vol = cand[plane.inside_contour(pts[cand], margin=desc.plane_distance)]
    rest_mask = ~on_plane
    if len(vol) < desc.precluster_min_points:
        scene = _empty(
            f"nothing on the plane: {len(vol)} points in volume {desc.volume_name!r}, fewer than "
            f"object.precluster.min_points={desc.precluster_min_points}",
            pts[rest_mask],
            dropped,
            t0,
            plane,
        )
        return scene
    q = q_all[vol]
    labels = _dbscan(q, desc.precluster_distance)
    t_cluster = time.perf_counter()
    nrm = _normals(q)
    vp_plane = None if vp is None else (vp - pose[:3, 3]) @ pose[:3, :3]
    e = desc.extents
    max_ext = max(e[0].hi, e[1].hi, e[2].hi)
    rmax = min(0.5 * desc.bs_diameter.hi, 0.5 * max(e[0].hi, e[1].hi))
    rmin = max(0.5 * desc.bs_diameter.lo / np.sqrt(3.0), 0.5 * min(e[0].lo, e[1].lo)) * 0.5
    ctx = fitting.FitContext(
        inlier=desc.inlier_distance,
        radius_range=(rmin, rmax),
        max_extent=max_ext,
        clearance=desc.clearance,
        snap=max(2.0 * desc.inlier_distance, 0.015),
        hypotheses=desc.hypotheses,
        viewpoint=vp_plane,
        rng=rng,
    )
    rejected: list[tuple[str, str]] = []
    clusters, accepted = [], []
    assigned = np.zeros(len(vol), dtype=bool)
    sizes = np.bincount(labels[labels >= 0]) if (labels >= 0).any() else np.zeros(0, dtype=int)
    for lab in np.argsort(-sizes, kind="stable"):
        if sizes[lab] < desc.precluster_min_points:
            continue
        members = np.flatnonzero(labels == lab)
        clusters.append(pts[vol[members]])
        found, _ = _fit_cluster(q[members], nrm[members], desc, ctx, rejected)
        for c in found:
            c.inliers = _lift(c.inliers, members, len(vol))
            c.assigned = _lift(c.assigned, members, len(vol))
        accepted.extend(found)
    accepted = _plausible(accepted, desc, ctx.snap, rejected)
    objects = []
    for c in accepted:
        assigned |= c.assigned
        prim = Primitive(
            c.prim.kind,
            pose @ c.prim.pose,
            c.prim.size,
            residual=c.rms,
            inlier_ratio=_inlier_ratio(c, q),
            coverage=c.coverage,
            score=c.cost,
            points=pts[vol[c.assigned]],
            colour=None if rgb is None else points_colour(rgb[vol[c.assigned]]),
        )
        objects.append(prim)
    rest_mask[vol[assigned]] = False
    t_end = time.perf_counter()
    reason = None
    if not objects:
        if not clusters:
            reason = (
                f"nothing on the plane: no cluster of at least object.precluster.min_points="
                f"{desc.precluster_min_points} points in volume {desc.volume_name!r}"
            )
        else:
            reason = f"no acceptable shape in {len(clusters)} cluster(s)" + (
                f"; e.g. {rejected[0][0]}: {rejected[0][1]}" if rejected else ""
            )
    target, target_reason = None, ""
    if desc.target_kind is not None:
        target, target_reason = find_target(objects, desc.target_kind, desc.target_colour)
    return ParsedScene(
        plane=plane,
        objects=objects,
        obstacles=pts[rest_mask],
        reason=reason,
        target=target,
        target_reason=target_reason,
        rejected=rejected,
        clusters=clusters,
        dropped=dropped,
        timings={
            "plane": t_plane - t0,
            "cluster": t_cluster - t_plane,
            "fit": t_end - t_cluster,
            "total": t_end - t0,
        },
    )
