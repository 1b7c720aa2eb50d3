r"""The orientation set of a map voxel: approach directions on the sphere times roll bins.

Following Zacharias et al. and Porges et al., every voxel carries the same discrete set of TCP
orientations. An orientation ``R`` (columns x, y, z of the TCP frame in the base frame) is split
into

* the approach direction ``a = z_tcp`` (out of the palm; see ``expert.grasps``), binned to the
  nearest of ``n_directions`` unit vectors ``d_i`` spread evenly on the sphere (a Fibonacci
  spiral), and
* the roll about the approach: the angle ``theta`` of the TCP's x axis (the closing direction)
  from the reference axis ``e1(a)``, binned into ``n_rolls`` equal sectors from ``-pi``.

The roll reference is a helper axis ``h`` (world x, or world y for the directions within 26 deg of
+/-x, a per-direction flag) projected onto the plane normal to ``a``:
``e1 = (h - (h.a) a) / |...|``, ``e2 = a x e1``. Because ``x`` is normal to ``a``, the roll needs no
projection at all: ``theta = atan2(x.e2, x.e1) = atan2(-R[h, 1], R[h, 0])``, two matrix entries and
one arctangent per pose (no per-bin gathers); this is what makes 20,000 queries per millisecond
possible in numpy.

The bin of orientation ``(i, k)`` is ``i * n_rolls + k``; its representative rotation has
``z = d_i`` and ``x = cos(theta_k) e1(d_i) + sin(theta_k) e2(d_i)`` with ``theta_k`` the sector
centre.

Nearest-direction search is a table lookup: each hemisphere is flattened onto the square by the
octahedral projection ``(u, v) = (a_x, a_y) / (|a_x| + |a_y| + |a_z|)``; a ``lut_size`` x
``lut_size`` table per hemisphere stores the direction nearest to each cell centre. That costs a
dozen elementwise operations per query instead of 200 dot products, and differs from the exact
nearest direction only near a bin border, by at most 1.5 deg at the default size 256 (3 % of
directions get a neighbour of the nearest).
Builder and queries use the same function, so map bins and query bins agree exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

#: The issue's orientation set: 200 approach directions x 12 roll bins of 30 degrees.
N_DIRECTIONS = 200
N_ROLLS = 12
LUT_SIZE = 256


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly on the sphere (golden-angle spiral), (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def staggered_directions(n: int) -> np.ndarray:
    """The staggered grid's ``n`` directions (see ``reachability.maps``), (n, 3): :func:`fibonacci_sphere`
    turned by 90 deg about x, so that the spiral's poles lie on -/+y and its cell borders cross those of
    the unturned set (whose poles are on the z axis, the approach of top grasps)."""
    d = fibonacci_sphere(n)
    return np.stack([d[:, 0], -d[:, 2], d[:, 1]], axis=1)


def helper_axis(directions: np.ndarray) -> np.ndarray:
    """Index (n,) of the roll helper axis per direction: 0 (world x), or 1 (world y) near +/-x."""
    return (np.abs(directions[:, 0]) > 0.9).astype(np.int8)


def reference_axes(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll reference axes ``e1`` (n, 3) and ``e2 = d x e1`` (n, 3) for unit ``directions`` (n, 3)."""
    helper = np.eye(3)[helper_axis(directions)]
    e1 = helper - np.sum(helper * directions, axis=1, keepdims=True) * directions
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(directions, e1)


def _hemisphere_cells(x: np.ndarray, y: np.ndarray, z: np.ndarray, size: int) -> np.ndarray:
    """Cell index (N,) int32 of approach vectors (components (N,) each, any strides) in the two tables.

    The tables have ``size + 1`` cells per side (the last row and column repeat their
    neighbours) so that ``u = +1`` exactly needs no clamping; the lower hemisphere (``z < 0``,
    or ``z = -0.0``) is the second table, i.e. its ``u`` row index is offset by ``size + 1``.
    Every operation is on 1-D arrays (numpy's fast loops; ufuncs over a strided 2-D block are
    several times slower).
    """
    half = 0.5 * size
    c = 0.5 * (size + 1)
    l1 = np.abs(x)
    tmp = np.abs(y)
    l1 += tmp
    np.abs(z, out=tmp)
    l1 += tmp
    np.divide(half, l1, out=l1)  # scale, (N,)
    # Row u = x * scale + half, plus size + 1 in the lower hemisphere: c - copysign(c, z) with
    # c = (size + 1) / 2.
    u = np.multiply(x, l1)
    u += half + c
    u -= np.copysign(c, z, out=tmp)
    np.multiply(y, l1, out=l1)
    l1 += half
    iu = u.astype(np.int32)  # truncation = floor: all entries are >= 0
    iu *= np.int32(size + 1)
    iu += l1.astype(np.int32)
    return iu


@dataclass
class OrientationSet:
    """The discrete TCP orientations of every voxel (see the module docstring).

    Attributes:
        directions: approach directions d_i, unit, (n_directions, 3).
        e1: roll reference axes, unit, normal to d_i, (n_directions, 3).
        e2: ``d_i x e1_i``, (n_directions, 3).
        n_rolls: number of roll sectors about each direction.
        lut_size: side of the octahedral lookup table.
    """

    directions: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    n_rolls: int = N_ROLLS
    lut_size: int = LUT_SIZE
    lut: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        s = self.lut_size
        c = (np.arange(s) + 0.5) / s * 2.0 - 1.0
        u, v = (g.ravel() for g in np.meshgrid(c, c, indexing="ij"))
        # Cell centres outside the diamond |u| + |v| <= 1 are never hit except at its border:
        # project them onto the border (the equator).
        l1 = np.maximum(np.abs(u) + np.abs(v), 1.0)
        u, v = u / l1, v / l1
        w = 1.0 - np.abs(u) - np.abs(v)
        tables = []
        # Nearest by Euclidean distance between unit vectors = largest dot product; a k-d tree
        # answers the 2 x 65536 cell centres in milliseconds where a dense product takes 0.2 s.
        tree = cKDTree(self.directions)
        for sign in (1.0, -1.0):
            pts = np.stack([u, v, sign * w], axis=1)
            pts /= np.linalg.norm(pts, axis=1, keepdims=True)
            t = tree.query(pts)[1].reshape(s, s)
            tables.append(np.pad(t, ((0, 1), (0, 1)), mode="edge"))
        #: nearest direction per cell of the two (lut_size + 1)^2 hemisphere tables.
        self.lut = np.concatenate([t.ravel() for t in tables]).astype(np.int32)
        self.helper = helper_axis(self.directions)
        #: per cell: whether its direction uses the helper axis y (bool).
        self._lut_helper = self.helper[self.lut].astype(bool)
        # Roll sector scale, a hair under n_rolls / 2 pi so that theta = pi exactly (e.g. an
        # axis-aligned pose) stays in the last sector without a clamp.
        self._roll_scale = self.n_rolls / (2.0 * math.pi) * (1.0 - 1e-6)

    @classmethod
    def default(cls, n_directions: int = N_DIRECTIONS, n_rolls: int = N_ROLLS) -> OrientationSet:
        """The evenly spread set: Fibonacci directions and :func:`reference_axes`."""
        d = fibonacci_sphere(n_directions)
        e1, e2 = reference_axes(d)
        return cls(d, e1, e2, n_rolls)

    @classmethod
    def from_directions(cls, directions: np.ndarray, n_rolls: int = N_ROLLS) -> OrientationSet:
        """The set for given unit ``directions`` (n, 3) (e.g. read from a map file).

        Raises:
            ValueError: directions not of shape (n, 3) and unit length, or ``n_rolls < 1``.
        """
        d = np.asarray(directions, dtype=float)
        if d.ndim != 2 or d.shape[1] != 3 or d.shape[0] < 1 or not np.allclose(np.linalg.norm(d, axis=1), 1.0):
            raise ValueError(f"orientation directions must be unit vectors (n, 3), got shape {d.shape}")
        if int(n_rolls) < 1:
            raise ValueError(f"n_rolls must be positive, got {n_rolls}")
        e1, e2 = reference_axes(d)
        return cls(d, e1, e2, int(n_rolls))

    @property
    def n_directions(self) -> int:
        """Number of approach directions."""
        return self.directions.shape[0]

    @property
    def size(self) -> int:
        """Number of orientation bins, ``n_directions * n_rolls``."""
        return self.n_directions * self.n_rolls

    def direction_bins(self, a: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
        """Nearest direction index (N,) int16 of approach vectors given as components (N,) each."""
        return np.take(self.lut, _hemisphere_cells(a[0], a[1], a[2], self.lut_size), mode="clip").astype(np.int16)

    def direction_roll(
        self, z: tuple[np.ndarray, np.ndarray, np.ndarray], r00: np.ndarray, r01: np.ndarray, r10: np.ndarray,
        r11: np.ndarray, roll_dtype: type = np.int32,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Direction index and roll sector of TCP rotations given by the entries they depend on.

        Args:
            z: components of the TCP z axis (approach) in the base frame, 3 arrays (N,) (any strides,
                float32 or float64).
            r00, r01, r10, r11: entries ``R[0, 0], R[0, 1], R[1, 0], R[1, 1]`` of the rotations, (N,).
            roll_dtype: integer dtype of the returned roll sectors.

        Returns:
            ``(d, k)``: direction index (N,) int32 in [0, n_directions) and roll sector (N,)
            ``roll_dtype`` in [0, n_rolls); the bin is ``d * n_rolls + k``.
        """
        cell = _hemisphere_cells(z[0], z[1], z[2], self.lut_size)
        # mode="clip": a non-rotation (e.g. a zero z axis) gets some bin instead of an IndexError.
        d = np.take(self.lut, cell, mode="clip")
        # theta + pi = pi - atan2(R[h, 1], R[h, 0]) with helper axis h = 0 for most directions; the
        # few cells whose direction uses h = 1 (near +/-x) are recomputed, which is cheaper than a
        # blend or np.where over all poses.
        t = np.arctan2(r01, r00)
        h = np.flatnonzero(np.take(self._lut_helper, cell, mode="clip"))
        if h.size:
            t[h] = np.arctan2(r11[h], r10[h])
        np.subtract(math.pi, t, out=t)
        t *= self._roll_scale
        return d, t.astype(roll_dtype)

    def bins_from_entries(
        self, z: tuple[np.ndarray, np.ndarray, np.ndarray], r00: np.ndarray, r01: np.ndarray, r10: np.ndarray,
        r11: np.ndarray,
    ) -> np.ndarray:
        """Orientation bin (N,) int32 from the entries of the TCP rotations that it depends on.

        Args:
            z: components of the TCP z axis (approach) in the base frame, 3 arrays (N,).
            r00, r01, r10, r11: entries ``R[0, 0], R[0, 1], R[1, 0], R[1, 1]`` of the rotations, (N,).
        """
        d, k = self.direction_roll(z, r00, r01, r10, r11)
        d *= np.int32(self.n_rolls)
        d += k
        return d

    def bins(self, rotations: np.ndarray) -> np.ndarray:
        """Orientation bin (N,) of TCP rotations (N, 3, 3) (columns x, y, z in the base frame)."""
        r = np.asarray(rotations)
        return self.bins_from_entries(
            (r[:, 0, 2], r[:, 1, 2], r[:, 2, 2]), r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1]
        )

    def rotations(self) -> np.ndarray:
        """Representative rotation of every bin, (size, 3, 3): z = d_i, x at the roll sector centre."""
        theta = -math.pi + (np.arange(self.n_rolls) + 0.5) * (2.0 * math.pi / self.n_rolls)
        d = np.repeat(self.directions, self.n_rolls, axis=0)
        e1 = np.repeat(self.e1, self.n_rolls, axis=0)
        e2 = np.repeat(self.e2, self.n_rolls, axis=0)
        th = np.tile(theta, self.n_directions)[:, None]
        x = np.cos(th) * e1 + np.sin(th) * e2
        return np.stack([x, np.cross(d, x), d], axis=2)
