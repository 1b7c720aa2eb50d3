r"""Parametric grasp synthesis on shape primitives for the i-limb Revolution hand (paper Sec. III-B).

From one fitted primitive (sphere, box or cylinder) the planner generates a pool of candidate
grasps, perpendicular to a discrete set of surface normals covering the graspable directions,
with a linear and angular distribution around the primitive's symmetry axes. Selection and base
placement later choose from this pool; here nothing is known about the robot or the scene
besides the support plane the object rests on.

The hand frame (the TCP site ``r_hand_tcp`` of ``assets/toro/toro.xml``)
------------------------------------------------------------------------
The TCP is the grasp centre: where the centre of a held object sits, ``tcp_depth`` (0.04 m) in
front of the palm surface. Its axes::

                               z_tcp  (approach = palm normal, out of the palm,
                                 ^      z_tcp = -n, n = outward surface normal)
       thumb                     |                      fingers
       (proximal)            .---|---.                  (distal, curl toward +z)
         __                /     |     \                   __
        |  |              |      o------|-------> x_tcp   |  |
        |  |               \    TCP    /     (closing:    |  |
        |  |                 '---+---'        thumb ->    |  |
        |  |        grasp point  |  n         fingertips) |  |
        |  |                     v                        |  |
      ==+==+=====================+========================+==+==   palm surface
                          tcp_depth = 0.04 m below the TCP
                          y_tcp = z_tcp x x_tcp points into the page

The object is squeezed between thumb and fingers along x_tcp and pressed against the palm along
z_tcp. A picture of the frame on a primitive is ``docs/hand_frame.png``, drawn by
``python benchmarks/bench_grasps.py`` (which also draws the Fig. 5-like overview).

Closure signature
-----------------
The fixed transform the hand keeps relative to the surface at the grasp point. With the contact
frame C at the grasp point (z_C = n the outward surface normal, x_C = the closing direction in
the tangent plane, y_C = z_C x x_C) the TCP orientation is ``R_tcp = R_C @ CLOSURE_SIGNATURE``
with ``CLOSURE_SIGNATURE = diag(1, -1, -1)``: x is kept, z flips to point into the object. The
TCP lies on the inward normal at depth ``min(tcp_depth, e / 2)`` below the grasp point, where
``e`` is the object's extent along the approach: the palm touches large objects, and small ones
are centred in the hand (the TCP is where the centre of a held object sits).

The grasp width is the object's extent along x_tcp, the opening the fingers must clear; it never
exceeds ``max_opening``.

Grasp families
--------------
- sphere: approach directions spread over the sphere (Fibonacci-like), rolls about the approach.
- cylinder (axis = pose z): side grasps around the axis at several heights, closing across the
  diameter with the thumb on either side; end-cap grasps along the axis when the diameter fits,
  rolled about the axis.
- box: grasps on each face whose span between the opposing fingers (the extent along x_tcp)
  fits the maximum opening, with the thumb along either edge direction (both signs), placed
  along the remaining face direction.

Finger contacts keep ``safe_edge_distance`` from every edge: the contact patch (``finger_width``
wide along y_tcp) and the contact depth below the approached face.

Support plane: a grasp is kept only when the palm's centre line across its width (palm centre
+/- palm_width / 2 along y_tcp), the same line at the pre-grasp, and both fingertips (TCP +/-
width / 2 along x_tcp) are at least ``support_clearance`` above the plane. So no grasp approaches
from inside the table, lays the palm into it, or puts a finger between object and table. This is
a cheap prefilter, not a collision check: the full hand, wrist and arm against the scene are the
business of grasp selection (paper Sec. III-C).

Distribution: ``spacing=(linear_m, angular_rad)`` gives a structured set: positions along an
open interval (cylinder heights, box face positions) exactly ``linear_m`` apart and centred;
angles around a full circle (rolls, angle around the cylinder axis) ``2 pi / ceil(2 pi /
angular_rad)`` apart (at most the request, dividing the circle evenly); sphere approach
directions on a Fibonacci spiral whose neighbours are about ``angular_rad`` apart.
``count=N`` gives exactly N grasps (fewer only when under 1 in 200 candidates is valid), drawn as the first
valid points of a Kronecker low-discrepancy sequence over the families' parameter domain, so
they are uniformly spread over what remains after the support filter; the families share the
count in proportion to their sizes in spacing mode at ``HandSpec.default_spacing``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

if TYPE_CHECKING:
    from expert.hand import HandModel

__all__ = [
    "CLOSURE_SIGNATURE",
    "GraspSet",
    "HandSpec",
    "PrimitiveLike",
    "concat_grasps",
    "plan_grasps",
    "shift_grasps",
    "thumb_shifts",
    "with_narrow_fallback",
]

# Rotation from the contact frame (z = outward normal, x = closing direction) to the TCP frame:
# a half turn about x, so that z_tcp = -n and x_tcp = x_C.
CLOSURE_SIGNATURE = np.diag([1.0, -1.0, -1.0])

# Names of the MuJoCo custom numerics the hand model carries, by HandSpec field.
_MODEL_NUMERICS = {
    "max_opening": "hand_max_opening",
    "finger_width": "hand_finger_width",
    "palm_width": "hand_palm_width",
    "tcp_depth": "hand_tcp_depth",
    "hand_length": "hand_length",
}

_KINDS = ("sphere", "box", "cylinder")
_SIZE_LEN = {"sphere": 1, "box": 3, "cylinder": 2}
# Tolerances for floating-point boundaries (a box exactly as wide as the opening still fits).
_EPS = 1e-9


class PrimitiveLike(Protocol):
    """What the planner reads from a primitive (``expert.perception.Primitive`` or any object)."""

    kind: str
    pose: Any
    size: Any


@dataclass(frozen=True)
class HandSpec:
    """The hand as the grasp planner sees it.

    Attributes:
        max_opening: largest thumb-to-finger distance with the fingers stretched, [m].
        finger_width: width of one finger's contact patch along y_tcp, [m].
        palm_width: palm width along y_tcp, [m].
        tcp_depth: distance from the palm surface to the TCP along z_tcp, [m].
        hand_length: length of the hand along x_tcp, [m].
        pregrasp_distance: retreat of the pre-grasp pose from the grasp along -z_tcp, [m].
        safe_edge_distance: least distance of a finger contact patch from an object edge, [m].
        support_clearance: least height of palm centre, pre-grasp palm centre and fingertips
            above the support plane, [m].
        default_spacing: (linear [m], angular [rad]) used when neither count nor spacing is
            given, and to share a count among the grasp families.
    """

    max_opening: float
    finger_width: float
    palm_width: float
    tcp_depth: float
    hand_length: float
    pregrasp_distance: float = 0.10
    safe_edge_distance: float = 0.015
    support_clearance: float = 0.01
    default_spacing: tuple[float, float] = (0.02, math.pi / 4)

    def __post_init__(self) -> None:
        for name in (
            "max_opening",
            "finger_width",
            "palm_width",
            "tcp_depth",
            "hand_length",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"HandSpec.{name} must be finite and > 0, got {value!r}")
        for name in ("pregrasp_distance", "safe_edge_distance", "support_clearance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"HandSpec.{name} must be finite and >= 0, got {value!r}")
        _check_spacing(self.default_spacing, "HandSpec.default_spacing")

    @property
    def closure_signature(self) -> np.ndarray:
        """Rotation from the contact frame (z = outward normal, x = closing) to the TCP, (3, 3)."""
        return CLOSURE_SIGNATURE.copy()

    @classmethod
    def from_hand(cls, hand: HandModel, **planner_params: Any) -> HandSpec:
        """The hand of a robot model (:class:`expert.hand.HandModel`) as the planner sees it.

        The dimensions are the model's custom numerics ``hand_max_opening``, ``hand_finger_width``,
        ``hand_palm_width``, ``hand_tcp_depth`` and ``hand_length``, so the planner and the
        simulated hand cannot disagree.

        Args:
            hand: the hand read from the model.
            **planner_params: planner-only fields (``pregrasp_distance``, ``safe_edge_distance``,
                ``support_clearance``, ``default_spacing``) overriding their defaults.

        Raises:
            ValueError: planner_params names a field read from the model or no field at all.
        """
        bad = set(planner_params) & set(_MODEL_NUMERICS)
        if bad:
            raise ValueError(f"{sorted(bad)} come from the model; construct HandSpec(...) to override them")
        unknown = set(planner_params) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown HandSpec field(s) {sorted(unknown)}; planner fields are "
                             "pregrasp_distance, safe_edge_distance, support_clearance, default_spacing")
        values = {field_name: hand.dimensions[numeric] for field_name, numeric in _MODEL_NUMERICS.items()}
        return cls(**values, **planner_params)

    @classmethod
    def ilimb(cls, model_path: str | Path | None = None, **planner_params: Any) -> HandSpec:
        """The i-limb Revolution of TORO, read from the robot model (:meth:`from_hand`).

        Args:
            model_path: MJCF file to read; None reads the shipped ``toro_assets/toro/toro.xml``.
            **planner_params: as :meth:`from_hand`.

        Raises:
            FileNotFoundError: the model file does not exist.
            ValueError: the model lacks one of the hand numerics, or planner_params names a
                field read from the model or no field at all.
        """
        # Imported here: the planner itself is pure numpy and should not need MuJoCo.
        from expert.hand import HandModel

        return cls.from_hand(HandModel.from_mjcf(model_path), **planner_params)


@dataclass(frozen=True)
class GraspSet:
    """Candidate grasps on one primitive, all arrays in the world frame.

    Attributes:
        poses: TCP poses, (N, 4, 4); columns of the rotation are x_tcp (closing), y_tcp, z_tcp
            (approach).
        widths: opening the fingers must clear, the object's extent along x_tcp, (N,), [m].
        approach: approach directions z_tcp, unit, (N, 3).
        contact_points: grasp points on the surface where the approach axis enters the object,
            (N, 3), [m].
        pregrasp_poses: TCP poses retreated by ``pregrasp_distance`` along -z_tcp, (N, 4, 4).
        regions: the face or region each grasp came from, (N,) str: ``"sphere"``; ``"side"``,
            ``"cap_top"`` (+z end), ``"cap_bottom"``; ``"face_+x"`` ... ``"face_-z"`` (outward
            normal in the box frame).
        kind: the primitive's kind.
        reason: why the set is empty ("" when it is not).
    """

    poses: np.ndarray
    widths: np.ndarray
    approach: np.ndarray
    contact_points: np.ndarray
    pregrasp_poses: np.ndarray
    regions: np.ndarray
    kind: str
    reason: str = ""
    _ARRAYS: ClassVar[tuple[str, ...]] = (
        "poses",
        "widths",
        "approach",
        "contact_points",
        "pregrasp_poses",
        "regions",
    )

    def __len__(self) -> int:
        return int(self.widths.shape[0])

    def subset(self, index: np.ndarray | slice) -> GraspSet:
        """The grasps selected by a boolean mask (N,) or integer index array or slice."""
        picked = {name: getattr(self, name)[index] for name in self._ARRAYS}
        reason = self.reason if len(picked["widths"]) == 0 and self.reason else ""
        if len(picked["widths"]) == 0 and not reason:
            reason = "no grasp selected"
        return GraspSet(**picked, kind=self.kind, reason=reason)

    @staticmethod
    def empty(kind: str, reason: str) -> GraspSet:
        """An empty set that says why it is empty."""
        return GraspSet(
            poses=np.zeros((0, 4, 4)),
            widths=np.zeros(0),
            approach=np.zeros((0, 3)),
            contact_points=np.zeros((0, 3)),
            pregrasp_poses=np.zeros((0, 4, 4)),
            regions=np.zeros(0, dtype="<U10"),
            kind=kind,
            reason=reason,
        )


# ---------------------------------------------------------------------------------------------
# Families: one construction per kind, two ways to choose its samples.
#
# A family's grasps lie on tracks, its discrete choices (a box face with the closing axis and the
# thumb's side; a cylinder's side with the thumb one way or the other, or a cap). Along a track
# they vary in the family's coordinates, each of one kind:
#   _INTERVAL   a position in [-half, half], half per track [m];
#   _CIRCLE     an angle in [0, 2 pi) [rad];
#   _DIRECTION  a unit direction as (z in [-1, 1], azimuth [rad]): two values.
# ``_Family.build`` turns (track, coordinate values) into candidates: the one construction.
# Spacing mode chooses the samples on a grid (:func:`_grid`), count mode as the points of a
# low-discrepancy sequence (:func:`_sequence`).
# ---------------------------------------------------------------------------------------------

_INTERVAL, _CIRCLE, _DIRECTION = "interval", "circle", "direction"


@dataclass
class _Candidates:
    """Grasps in the primitive frame before the support filter; arrays of length M."""

    tcp: np.ndarray  # (M, 3) TCP position [m]
    normal: np.ndarray  # (M, 3) outward surface normal at the grasp point, unit
    closing: np.ndarray  # (M, 3) x_tcp, unit, perpendicular to normal
    depth: np.ndarray  # (M,) depth of the TCP below the grasp point along -normal [m]
    width: np.ndarray  # (M,) extent along closing [m]
    region: np.ndarray  # (M,) int index into the family's region names

    def take(self, index: np.ndarray) -> _Candidates:
        return _Candidates(
            self.tcp[index],
            self.normal[index],
            self.closing[index],
            self.depth[index],
            self.width[index],
            self.region[index],
        )


def _concat(parts: list[_Candidates]) -> _Candidates:
    return _Candidates(
        *(np.concatenate([getattr(p, f) for p in parts]) for f in ("tcp", "normal", "closing", "depth")),
        np.concatenate([p.width for p in parts]),
        np.concatenate([p.region for p in parts]),
    )


@dataclass(frozen=True)
class _Family:
    """The grasps of one primitive as tracks of a parameter domain, and their construction.

    Attributes:
        regions: names of the regions that the candidates' ``region`` indexes.
        coords: kinds of the coordinates along a track, in sampling order (on a grid the first
            varies slowest; in count mode it is drawn together with the track).
        half: half-length of each track's interval coordinate, (T,) [m] (a usable track's may be
            within rounding of 0, negative).
        has: which coordinates each track has, (T, len(coords)) bool (a cylinder's caps have no
            height); a track without one samples it at 0.
        usable: tracks that have grasps, (T,) bool.
        weights: share of each track in count mode, (T,) (0 for an unusable track).
        build: the candidates at (track (M,), coordinate values, one (M,) array per value).
        reason: why the primitive has no grasps for the hand ("" when it has).
    """

    regions: tuple[str, ...]
    coords: tuple[str, ...]
    half: np.ndarray
    has: np.ndarray
    usable: np.ndarray
    weights: np.ndarray
    build: Callable[[np.ndarray, tuple[np.ndarray, ...]], _Candidates]
    reason: str = ""

    @property
    def dims(self) -> int:
        """Coordinate values per sample: the dimension of the low-discrepancy sequence."""
        return sum(2 if kind == _DIRECTION else 1 for kind in self.coords)


def _check_spacing(spacing: Any, what: str) -> tuple[float, float]:
    try:
        linear, angular = (float(v) for v in spacing)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what} must be (linear_m, angular_rad), got {spacing!r}") from err
    if not (np.isfinite(linear) and linear > 0 and np.isfinite(angular) and angular > 0):
        raise ValueError(f"{what} must be two finite values > 0, got {spacing!r}")
    return linear, angular


def _circle_steps(angular: float) -> int:
    """Number of evenly spaced angles on a full circle at most ``angular`` apart."""
    return max(1, math.ceil(2 * math.pi / angular - 1e-9))


def _direction_steps(angular: float) -> int:
    """Number of Fibonacci-sphere directions about ``angular`` [rad] apart: each covers a
    hexagonal cell of (sqrt(3)/2) angular^2 sr."""
    return max(1, round(4 * math.pi / (math.sqrt(3) / 2 * angular**2)))


def _grid(fam: _Family, linear: float, angular: float) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """Spacing mode: each usable track's coordinates on a grid, tracks in order, the last
    coordinate fastest.

    Intervals: points exactly ``linear`` [m] apart, centred, within [-half, half]; circles:
    :func:`_circle_steps` angles from 0; directions: a Fibonacci spiral of
    :func:`_direction_steps` points.

    Returns:
        (track of each sample (M,), the coordinate values as in ``_Family.build``).
    """
    tracks = np.flatnonzero(fam.usable)
    counts = np.ones((tracks.size, len(fam.coords)), dtype=int)
    for c, kind in enumerate(fam.coords):
        if kind == _INTERVAL:
            n = np.floor(2 * np.maximum(fam.half[tracks], 0) / linear + 1e-9).astype(int) + 1
        elif kind == _CIRCLE:
            n = _circle_steps(angular)
        else:
            n = _direction_steps(angular)
        counts[:, c] = np.where(fam.has[tracks, c], n, 1)
    per_track = counts.prod(axis=1)
    row = np.repeat(np.arange(tracks.size), per_track)
    rest = np.arange(row.size) - (np.cumsum(per_track) - per_track)[row]
    index: list[np.ndarray] = [rest] * len(fam.coords)
    for c in reversed(range(len(fam.coords))):  # mixed-radix digits of the sample's place in its track
        index[c], rest = rest % counts[row, c], rest // counts[row, c]
    values: list[np.ndarray] = []
    for c, kind in enumerate(fam.coords):
        i, n = index[c], counts[row, c]
        if kind == _INTERVAL:
            values.append((i - (n - 1) / 2) * linear)
        elif kind == _CIRCLE:
            values.append(2 * math.pi * i / n)
        else:
            values += [1.0 - (2 * i + 1) / n, i * math.pi * (3.0 - math.sqrt(5.0))]
    return tracks[row], tuple(values)


def _sequence(fam: _Family, u: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """Count mode: samples from points ``u`` (M, fam.dims) in [0, 1) of a low-discrepancy sequence.

    ``u[:, 0]`` picks the track (tracks concatenated by weight, :func:`_split_tracks`), and its
    fraction within the track is the first coordinate; the other columns the remaining ones, in
    order. Intervals map [0, 1) onto [-half, half], circles onto [0, 2 pi), directions (two
    columns) area-uniformly onto the sphere.

    Returns:
        (track of each sample (M,), the coordinate values as in ``_Family.build``).
    """
    if fam.weights.size == 1:
        track, first = np.zeros(u.shape[0], dtype=int), u[:, 0]
    else:
        track, first = _split_tracks(u[:, 0], fam.weights)
    columns = [first, *(u[:, d] for d in range(1, u.shape[1]))]
    values: list[np.ndarray] = []
    for kind in fam.coords:
        x = columns[len(values)]
        if kind == _INTERVAL:
            half = fam.half[track]
            values.append(-half + 2 * half * x)
        elif kind == _CIRCLE:
            values.append(2 * math.pi * x)
        else:
            values += [1.0 - 2.0 * x, 2 * math.pi * columns[len(values) + 1]]
    return track, tuple(values)


def _split_tracks(u: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map u in [0, 1) onto tracks concatenated by weight: (track index, fraction within it)."""
    edges = np.concatenate([[0.0], np.cumsum(weights)]) / weights.sum()
    track = np.clip(np.searchsorted(edges, u, side="right") - 1, 0, weights.size - 1)
    # Never land on a zero-weight track (can happen only at a shared edge value).
    nonzero = np.flatnonzero(weights > 0)
    track = nonzero[np.clip(np.searchsorted(nonzero, track), 0, nonzero.size - 1)]
    f = (u - edges[track]) / np.maximum(edges[track + 1] - edges[track], 1e-300)
    return track, np.clip(f, 0.0, 1.0 - 1e-12)


def _kronecker(start: int, n: int, dims: int) -> np.ndarray:
    """Points start..start+n-1 of the R_d low-discrepancy sequence (Roberts 2018), (n, dims).

    Every prefix of the sequence is evenly spread, so the first valid points after a filter are
    evenly spread over the valid part of the domain.
    """
    # phi_d: the positive root of x^(d+1) = x + 1 (the golden ratio for d = 1).
    g = 2.0
    for _ in range(30):
        g = (1.0 + g) ** (1.0 / (dims + 1))
    alpha = (1.0 / g) ** np.arange(1, dims + 1)
    i = np.arange(start, start + n, dtype=float)[:, None]
    return np.mod(0.5 + i * alpha, 1.0)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (M, 3) arrays (np.cross costs more than the arithmetic here)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )


def _tangent_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (t1, t2) with t1 x t2 = normal, each (M, 3); roll 0 is along t1."""
    ref = np.zeros_like(normal)
    # Reference for t1: the frame's z unless the normal is nearly along it (then x).
    polar = np.abs(normal[:, 2]) > 0.9
    ref[~polar, 2] = 1.0
    ref[polar, 0] = 1.0
    t1 = _cross(ref, normal)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = _cross(normal, t1)
    return t1, t2


# ------------------------------------ sphere ------------------------------------------------

_SPHERE_REGIONS = ("sphere",)


def _sphere_candidates(
    r: float, hand: HandSpec, s: np.ndarray, phi: np.ndarray, roll: np.ndarray
) -> _Candidates:
    """Grasps on a sphere of radius r from direction parameters.

    Args:
        r: radius [m].
        hand: the hand.
        s: z component of the outward normal in [-1, 1], (M,).
        phi: azimuth of the outward normal [rad], (M,).
        roll: angle of x_tcp about the normal from the tangent frame's t1 [rad], (M,).
    """
    rho = np.sqrt(np.clip(1.0 - s * s, 0.0, None))
    normal = np.stack([rho * np.cos(phi), rho * np.sin(phi), s], axis=1)
    t1, t2 = _tangent_frame(normal)
    closing = np.cos(roll)[:, None] * t1 + np.sin(roll)[:, None] * t2
    depth = np.full(s.shape, min(hand.tcp_depth, r))
    tcp = normal * (r - depth)[:, None]
    return _Candidates(tcp, normal, closing, depth, np.full(s.shape, 2 * r), np.zeros(s.shape, dtype=int))


def _sphere_family(r: float, hand: HandSpec) -> _Family:
    """One track: the approach direction (outward normal) over the sphere, and the roll about it."""
    reason = ""
    if 2 * r > hand.max_opening + _EPS:
        reason = f"sphere diameter {2 * r:.3f} m exceeds the maximum opening {hand.max_opening:.3f} m"

    def build(track: np.ndarray, v: tuple[np.ndarray, ...]) -> _Candidates:
        return _sphere_candidates(r, hand, *v)

    one = np.ones(1)
    return _Family(_SPHERE_REGIONS, (_DIRECTION, _CIRCLE), np.zeros(1), np.ones((1, 2), dtype=bool),
                   one.astype(bool), one, build, reason)


# ----------------------------------- cylinder -----------------------------------------------

_CYLINDER_REGIONS = ("side", "cap_top", "cap_bottom")


def _cylinder_limits(r: float, h: float, hand: HandSpec) -> tuple[float, float, bool, bool, str]:
    """Usable side half-height, cap depth, and which families exist, with the reason if none.

    Returns:
        (half_height usable for side TCPs [m] (< 0: none), cap TCP depth [m], side_ok, cap_ok,
        reason when neither).
    """
    fits = 2 * r <= hand.max_opening + _EPS
    half_height = h / 2 - hand.finger_width / 2 - hand.safe_edge_distance
    cap_depth = min(hand.tcp_depth, h / 2)
    side_ok = fits and half_height >= -_EPS
    cap_ok = fits and cap_depth >= hand.safe_edge_distance - _EPS
    reason = ""
    if not fits:
        # Closing along the axis is not a family (the issue asks for grasps across the
        # diameter), so a too-wide cylinder is too large in every direction the hand uses.
        reason = (
            f"cylinder diameter {2 * r:.3f} m exceeds the maximum opening {hand.max_opening:.3f} m "
            "(side and end-cap grasps both close across the diameter)"
        )
    elif not (side_ok or cap_ok):
        reason = (
            f"cylinder height {h:.3f} m is too short to keep the safe edge distance "
            f"{hand.safe_edge_distance:.3f} m with {hand.finger_width:.3f} m wide fingers"
        )
    return half_height, cap_depth, side_ok, cap_ok, reason


def _cylinder_side(
    r: float, hand: HandSpec, psi: np.ndarray, height: np.ndarray, sign: np.ndarray
) -> _Candidates:
    normal = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=1)
    # Tangent e_z x n: closing across the diameter; y_tcp then lies along the axis.
    closing = np.stack([-np.sin(psi), np.cos(psi), np.zeros_like(psi)], axis=1) * sign[:, None]
    depth = np.full(psi.shape, min(hand.tcp_depth, r))
    tcp = normal * (r - depth)[:, None]
    tcp[:, 2] = height
    return _Candidates(tcp, normal, closing, depth, np.full(psi.shape, 2 * r), np.zeros(psi.shape, dtype=int))


def _cylinder_cap(r: float, h: float, hand: HandSpec, roll: np.ndarray, top: np.ndarray) -> _Candidates:
    up = np.where(top, 1.0, -1.0)
    zeros = np.zeros_like(roll)
    normal = np.stack([zeros, zeros, up], axis=1)
    closing = np.stack([np.cos(roll), np.sin(roll), zeros], axis=1)
    depth = np.full(roll.shape, min(hand.tcp_depth, h / 2))
    tcp = normal * (h / 2 - depth)[:, None]
    region = np.where(top, 1, 2)
    return _Candidates(tcp, normal, closing, depth, np.full(roll.shape, 2 * r), region)


def _cylinder_family(r: float, h: float, hand: HandSpec) -> _Family:
    """Four tracks: the side with the thumb one way and the other (angle around the axis, height),
    the top and the bottom cap (roll about the axis)."""
    half_height, _, side_ok, cap_ok, reason = _cylinder_limits(r, h, hand)

    def build(track: np.ndarray, v: tuple[np.ndarray, ...]) -> _Candidates:
        angle, height = v
        side = track < 2
        parts, order = [], []
        if side.any():
            parts.append(_cylinder_side(r, hand, angle[side], height[side], np.where(track[side] == 0, 1.0, -1.0)))
            order.append(np.flatnonzero(side))
        if (~side).any():
            parts.append(_cylinder_cap(r, h, hand, angle[~side], track[~side] == 2))
            order.append(np.flatnonzero(~side))
        cand = _concat(parts)
        return cand if len(parts) == 1 else cand.take(np.argsort(np.concatenate(order), kind="stable"))

    # Count mode: each side track weighs as many height rings as it has in spacing mode at the
    # default spacing, a cap as one.
    rings = math.floor(2 * max(half_height, 0.0) / hand.default_spacing[0] + 1e-9) + 1
    usable = np.array([side_ok, side_ok, cap_ok, cap_ok])
    return _Family(_CYLINDER_REGIONS, (_CIRCLE, _INTERVAL), np.array([half_height, half_height, 0.0, 0.0]),
                   np.array([[True, True], [True, True], [True, False], [True, False]]), usable,
                   np.array([rings * side_ok, rings * side_ok, cap_ok, cap_ok], dtype=float), build, reason)


# -------------------------------------- box -------------------------------------------------

_BOX_REGIONS = ("face_+x", "face_-x", "face_+y", "face_-y", "face_+z", "face_-z")


def _box_tracks(ext: np.ndarray, hand: HandSpec) -> dict[str, np.ndarray]:
    """The 24 (face, closing axis, thumb sign) tracks of a box and their usable half-lengths.

    Each track places TCPs along the face's remaining axis k; a track is usable when the span
    between the fingers (extent along the closing axis j) fits the opening and the contact
    patches keep the safe edge distance.
    """
    face = np.repeat(np.arange(3), 8)  # axis i of the outward normal
    face_sign = np.tile(np.repeat([1.0, -1.0], 4), 3)
    second = np.tile(np.repeat([1, 2], 2), 6)  # j = (i + second) % 3
    thumb_sign = np.tile([1.0, -1.0], 12)
    j = (face + second) % 3
    k = 3 - face - j
    depth = np.minimum(hand.tcp_depth, ext[face] / 2)
    half = ext[k] / 2 - hand.finger_width / 2 - hand.safe_edge_distance
    fits = ext[j] <= hand.max_opening + _EPS
    deep_enough = depth >= hand.safe_edge_distance - _EPS
    half = np.where(fits & deep_enough, half, -1.0)
    return {
        "face": face,
        "face_sign": face_sign,
        "j": j,
        "k": k,
        "thumb_sign": thumb_sign,
        "depth": depth,
        "half": half,
        "region": 2 * face + (face_sign < 0),
    }


def _box_candidates(
    ext: np.ndarray, tracks: dict[str, np.ndarray], track: np.ndarray, c: np.ndarray
) -> _Candidates:
    m = track.size
    rows = np.arange(m)
    face, j, k = tracks["face"][track], tracks["j"][track], tracks["k"][track]
    s = tracks["face_sign"][track]
    depth = tracks["depth"][track]
    normal = np.zeros((m, 3))
    normal[rows, face] = s
    closing = np.zeros((m, 3))
    closing[rows, j] = tracks["thumb_sign"][track]
    tcp = np.zeros((m, 3))
    tcp[rows, face] = s * (ext[face] / 2 - depth)
    tcp[rows, k] = c
    return _Candidates(tcp, normal, closing, depth, ext[j], tracks["region"][track])


def _box_family(ext: np.ndarray, hand: HandSpec) -> _Family:
    """The 24 tracks of :func:`_box_tracks`, a position along each (a box's orientations are
    discrete: the thumb along either edge of each face)."""
    tracks = _box_tracks(ext, hand)
    usable = tracks["half"] >= -_EPS
    reason = ""
    if np.all(ext > hand.max_opening + _EPS):
        reason = (
            f"box extents {np.round(ext, 3).tolist()} m all exceed the maximum opening "
            f"{hand.max_opening:.3f} m"
        )
    elif np.all(tracks["half"] < -_EPS):
        reason = (
            f"box extents {np.round(ext, 3).tolist()} m leave no face where the fingers keep the "
            f"safe edge distance {hand.safe_edge_distance:.3f} m and the span fits the opening"
        )
    # Count mode: tracks by length; zero-length usable tracks (a face exactly as wide as the
    # finger patch plus both safe distances) share equally when no track has length.
    half = np.maximum(tracks["half"], 0.0)
    weights = np.where(usable, 2 * half, 0.0)
    if weights.sum() <= 0:
        weights = usable.astype(float)

    def build(track: np.ndarray, v: tuple[np.ndarray, ...]) -> _Candidates:
        return _box_candidates(ext, tracks, track, v[0])

    return _Family(_BOX_REGIONS, (_INTERVAL,), half, np.ones((24, 1), dtype=bool), usable, weights,
                   build, reason)


def _family(kind: str, size: np.ndarray, hand: HandSpec) -> _Family:
    if kind == "sphere":
        return _sphere_family(float(size[0]), hand)
    if kind == "cylinder":
        return _cylinder_family(float(size[0]), float(size[1]), hand)
    return _box_family(size, hand)


# --------------------------------- support and output ---------------------------------------


def _support_heights(cand: _Candidates, up: np.ndarray, offset: float, hand: HandSpec) -> np.ndarray:
    """Least height above the support plane of palm, pre-grasp palm and fingertips, (M,) [m]."""
    h_tcp = cand.tcp @ up + offset
    n_up = cand.normal @ up
    # y_tcp = z_tcp x x_tcp = closing x normal: the direction of the palm's width.
    y_up = _cross(cand.closing, cand.normal) @ up
    # The palm sits tcp_depth behind the TCP along +n, the pre-grasp palm a retreat further;
    # the lower of its two side edges is what meets a table first.
    palm = h_tcp + hand.tcp_depth * n_up - 0.5 * hand.palm_width * np.abs(y_up)
    pre = palm + hand.pregrasp_distance * n_up
    tips = h_tcp - 0.5 * cand.width * np.abs(cand.closing @ up)
    return np.minimum(np.minimum(palm, pre), tips)


def _to_world(
    cand: _Candidates, pose: np.ndarray, hand: HandSpec, regions: tuple[str, ...], kind: str
) -> GraspSet:
    m = cand.width.size
    z = -cand.normal
    x = cand.closing
    y = _cross(z, x)
    rot_local = np.stack([x, y, z], axis=2)  # columns x, y, z
    rot = np.matmul(pose[:3, :3], rot_local)
    pos = cand.tcp @ pose[:3, :3].T + pose[:3, 3]
    poses = np.zeros((m, 4, 4))
    poses[:, :3, :3] = rot
    poses[:, :3, 3] = pos
    poses[:, 3, 3] = 1.0
    approach = rot[:, :, 2]
    pre = poses.copy()
    pre[:, :3, 3] -= hand.pregrasp_distance * approach
    contact = pos - cand.depth[:, None] * approach
    return GraspSet(
        poses=poses,
        widths=cand.width.copy(),
        approach=approach,
        contact_points=contact,
        pregrasp_poses=pre,
        regions=np.asarray(regions)[cand.region],
        kind=kind,
    )


def _validate_primitive(primitive: PrimitiveLike) -> tuple[str, np.ndarray, np.ndarray]:
    try:
        kind, pose, size = primitive.kind, primitive.pose, primitive.size
    except AttributeError as err:
        raise ValueError(f"a primitive needs attributes kind, pose and size: {err}") from err
    if kind not in _KINDS:
        raise ValueError(f"primitive kind must be one of {_KINDS}, got {kind!r}")
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f"primitive pose must be a finite 4x4 matrix, got shape {pose.shape}")
    rot = pose[:3, :3]
    if not (
        np.abs(rot.T @ rot - np.eye(3)).max() < 1e-6
        and np.linalg.det(rot) > 0
        and np.abs(pose[3] - [0.0, 0.0, 0.0, 1.0]).max() < 1e-9
    ):
        raise ValueError("primitive pose must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    size = np.asarray(size, dtype=float).ravel()
    if size.size != _SIZE_LEN[kind]:
        raise ValueError(f"{kind} size must have {_SIZE_LEN[kind]} values, got {size.size}")
    if not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise ValueError(f"{kind} size must be finite and > 0, got {size.tolist()}")
    return kind, pose, size


def _support_local(
    kind: str, pose: np.ndarray, size: np.ndarray, support_plane: Any
) -> tuple[np.ndarray, float]:
    """The support plane in the primitive frame as (unit up normal (3,), offset [m]).

    Height of a point p (primitive frame) above the plane is ``up @ p + offset``.
    """
    rot, t = pose[:3, :3], pose[:3, 3]
    if support_plane is None:
        up_world = np.array([0.0, 0.0, 1.0])
        up = rot.T @ up_world
        # Support function of the primitive along -up: the centre's height above its lowest point.
        if kind == "sphere":
            lowest = size[0]
        elif kind == "box":
            lowest = 0.5 * float(np.abs(up) @ size)
        else:
            lowest = size[0] * math.sqrt(max(0.0, 1.0 - up[2] ** 2)) + 0.5 * size[1] * abs(up[2])
        return up, float(lowest)
    if hasattr(support_plane, "normal") and hasattr(support_plane, "offset"):
        # A plane object such as expert.perception.Plane (normal . x + offset = 0).
        support_plane = [*np.asarray(support_plane.normal, dtype=float).ravel(), float(support_plane.offset)]
    plane = np.asarray(support_plane, dtype=float).ravel()
    if plane.size != 4 or not np.all(np.isfinite(plane)) or np.linalg.norm(plane[:3]) < 1e-12:
        raise ValueError(
            f"support_plane must be finite (a, b, c, d) with a nonzero normal, got {support_plane!r}"
        )
    scale = np.linalg.norm(plane[:3])
    normal, d = plane[:3] / scale, plane[3] / scale
    return rot.T @ normal, float(normal @ t + d)


def plan_grasps(
    primitive: PrimitiveLike,
    hand: HandSpec,
    count: int | None = None,
    spacing: tuple[float, float] | None = None,
    support_plane: Any = None,
) -> GraspSet:
    """Candidate grasps on a primitive for a hand (paper Sec. III-B).

    Args:
        primitive: any object with ``kind`` in {"sphere", "box", "cylinder"}, ``pose`` (4, 4)
            world, and ``size`` (sphere [radius]; box full extents [x, y, z] in its pose frame;
            cylinder [radius, height], axis = pose z), [m].
        hand: the hand, e.g. ``HandSpec.ilimb()``.
        count: exactly this many grasps, evenly spread (fewer only if under 1 in 200 candidates
            survives the support filter).
        spacing: (linear [m], angular [rad]) between neighbouring grasps (see the module
            docstring). With neither count nor spacing, ``hand.default_spacing``.
        support_plane: the plane the object rests on, (a, b, c, d) with a x + b y + c z + d = 0
            in world and (a, b, c) pointing away from the table, or an object with ``normal``
            (3,) and ``offset`` of the same meaning (``expert.perception.Plane``); None: the
            horizontal plane (world z up) through the primitive's lowest point.

    Returns:
        The grasps, in sequence order (spacing mode: family, angle, position; count mode: the
        low-discrepancy order). Empty with ``reason`` when the primitive does not fit the hand
        or every grasp is blocked by the support plane.

    Raises:
        ValueError: invalid kind, pose, size (negative, zero, NaN), count, spacing or plane.
    """
    kind, pose, size = _validate_primitive(primitive)
    if count is not None and spacing is not None:
        raise ValueError("give count or spacing, not both")
    if count is not None:
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
            raise ValueError(f"count must be an integer >= 0, got {count!r}")
        count = int(count)
    linear, angular = _check_spacing(spacing if spacing is not None else hand.default_spacing, "spacing")
    up, offset = _support_local(kind, pose, size, support_plane)

    fam = _family(kind, size, hand)
    if fam.reason:
        return GraspSet.empty(kind, fam.reason)
    if count == 0:
        return GraspSet.empty(kind, "count=0 asked for no grasps")

    blocked = (
        f"every {kind} grasp puts the palm, the pre-grasp ({hand.pregrasp_distance:.3f} m back) or a "
        f"fingertip within {hand.support_clearance:.3f} m of the support plane or below it"
    )
    if count is None:
        cand = fam.build(*_grid(fam, linear, angular))
        keep = _support_heights(cand, up, offset, hand) >= hand.support_clearance - _EPS
        if not keep.any():
            return GraspSet.empty(kind, blocked)
        return _to_world(cand.take(np.flatnonzero(keep)), pose, hand, fam.regions, kind)

    # Count mode: walk the low-discrepancy sequence in batches (not per grasp), sizing each
    # batch from the valid fraction seen so far, until count valid grasps are found.
    found: list[_Candidates] = []
    n_found, start, fraction = 0, 0, 0.7
    max_samples = max(200 * count, 20000)
    while n_found < count and start < max_samples:
        batch = int(min(max_samples - start, math.ceil((count - n_found) / fraction * 1.2) + 16))
        cand = fam.build(*_sequence(fam, _kronecker(start, batch, fam.dims)))
        keep = np.flatnonzero(_support_heights(cand, up, offset, hand) >= hand.support_clearance - _EPS)
        start += batch
        if keep.size:
            keep = keep[: count - n_found]
            found.append(cand.take(keep))
            n_found += keep.size
        fraction = max(n_found / start, 1.0 / max_samples)
    if n_found == 0:
        return GraspSet.empty(kind, blocked)
    return _to_world(_concat(found), pose, hand, fam.regions, kind)


# ====================================================================== post-processing
# What the expert does with a primitive's grasps before selection: the narrow-face fallback and
# the shift that puts the thumb on the object.


def shift_grasps(grasps: GraspSet, offset: float | np.ndarray) -> GraspSet:
    """The grasps (and their pre-grasps) moved by ``offset`` (scalar or (N,)) along their own y_tcp
    axis [m]."""
    offset = np.broadcast_to(np.asarray(offset, dtype=float), (len(grasps),))
    if len(grasps) == 0 or not np.any(offset):
        return grasps
    poses, pre = grasps.poses.copy(), grasps.pregrasp_poses.copy()
    poses[:, :3, 3] += offset[:, None] * poses[:, :3, 1]
    pre[:, :3, 3] += offset[:, None] * pre[:, :3, 1]
    return replace(grasps, poses=poses, pregrasp_poses=pre)


def concat_grasps(a: GraspSet, b: GraspSet) -> GraspSet:
    """The grasps of ``a`` followed by those of ``b`` (same primitive)."""
    return replace(a, **{k: np.concatenate([getattr(a, k), getattr(b, k)]) for k in GraspSet._ARRAYS})


def thumb_shifts(grasps: GraspSet, primitive: PrimitiveLike, max_shift: float, thumb_y: float,
                 margin: float = 0.01) -> np.ndarray:
    """Shift (N,) along +y_tcp [m] that puts the thumb's closing plane (``thumb_y`` < 0 in the TCP
    frame) ``margin`` inside the object, at most ``max_shift``: an object that reaches far enough
    toward the thumb's side of the TCP (a tall box grasped from the side) needs none, and a
    shifted side grasp could put the hand into the table. A sphere always gets ``max_shift``: it
    is held only when thumb and fingers squeeze it across its middle. ``primitive`` needs a
    ``signed_distance`` (as :class:`expert.perception.Primitive`).
    """
    n = len(grasps)
    if n == 0 or max_shift <= 0:
        return np.zeros(n)
    if primitive.kind == "sphere":
        return np.full(n, max_shift)
    tcp, y = grasps.poses[:, :3, 3], grasps.poses[:, :3, 1]
    lo, hi = np.zeros(n), np.full(n, 0.5)  # distance from the TCP to the surface along -y_tcp
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        inside = primitive.signed_distance(tcp - mid[:, None] * y) < 0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return np.clip(-thumb_y + margin - lo, 0.0, max_shift)


def with_narrow_fallback(grasps: GraspSet, primitive: PrimitiveLike, narrow_hand: HandSpec | None,
                         spacing: tuple[float, float] | None, support_plane: Any) -> GraspSet:
    """``grasps`` of a box plus those that ``narrow_hand`` (the same hand with a smaller safe edge
    distance) finds on the faces where ``grasps`` has none: a face narrower than the finger patch
    plus both safe distances gets no grasp (the top of a tall 4.5 cm box, every face of a small
    one), and is grasped nearer its edges instead. Other kinds, or no ``narrow_hand``: ``grasps``."""
    if primitive.kind != "box" or narrow_hand is None:
        return grasps
    narrow = plan_grasps(primitive, narrow_hand, spacing=spacing, support_plane=support_plane)
    extra = ~np.isin(narrow.regions, grasps.regions)
    if not extra.any():
        return grasps
    return concat_grasps(grasps, narrow.subset(extra)) if len(grasps) else narrow.subset(extra)
