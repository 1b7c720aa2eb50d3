r"""The reachability / capability map of one chain: storage, loading and vectorized queries.

Layout (Zacharias et al. 2007, Porges et al. 2014)
--------------------------------------------------
The workspace around the chain is cut into cubic voxels (5 cm by default) of an axis-aligned grid
in the chain's base frame (``pelvis`` for TORO). Every voxel carries the same
:class:`~reachability.orientations.OrientationSet` (200 approach directions x 12 roll bins of
30 deg = 2400 orientations). One bit per (voxel, orientation) says whether a TCP pose in that voxel
with an orientation in that bin was reached by a collision-free configuration of the chain:

* **reachability** of a pose = the bit of its voxel and orientation bin (in both grids, see the
  staggered grid below);
* **capability** of a voxel = the fraction of its 2400 orientation bins that are reachable, in
  [0, 1] (the paper's dexterity index).

Which point the map describes
-----------------------------
The map is built for the TCP (``r_hand_tcp``, the grasp centre of ``expert.grasps``) directly,
not for the flange as in the paper (whose Fig. 6 shows arm-end voxels "without considering the
hand"). Grasp poses are TCP poses, so they are queried as they are, with no hand offset to
subtract and no error from binning a point 12 cm away from the one that matters.

The staggered grid (issue 16 item 5)
------------------------------------
A bin is reachable when any part of it is, so a pose in the unreachable part of a bin that is
partly reachable gets a false "yes"; those poses lie in a layer about half a bin wide outside the
workspace's boundary, in position, direction and roll alike. Finer bins thin that layer but need
more samples for the same coverage (a bin no sample hit is a false "no"). The map therefore
carries a second, **staggered** grid of the same bin size (:attr:`CapabilityMap.stagger`): its
voxels shifted by half a voxel along x, y and z, its directions another Fibonacci set
(:func:`~reachability.orientations.staggered_directions`), its 30 deg roll sectors shifted by
half a sector (stored as 24 sectors of 15 deg whose bits come in pairs ``(2j - 1, 2j)``, so that
its queries are those of an ordinary 24-sector set). A pose is reachable when its bins in **both**
grids are: the overlap of the two bins is about half as wide as either along each axis, so the
false-"yes" layer thins as with finer bins, while each grid's bins, as large as before, are hit
as often as before. On 4000 random box poses judged by IK (a one-off design check of issue 16,
not the benchmark's poses), the shipped map's false "yes" fall from 7.8 % of the poses (primary
grid alone, same samples) to 4.9 %, its false "no" rise from 0.3 % to 0.6 %: agreement 94.5 %
(the issue-7 map: 92.8 %). Less than halved, because the reachable part of a partly reachable
bin is not a half-space. ``capability``,
``cube_query`` and the bits read the primary grid alone (their meaning does not change).

Queries are vectorized over poses (or points) and run in chunks that stay in cache. Poses and
points are in the base frame, poses as 4x4 homogeneous matrices (DESIGN.md). ``is_reachable``
reads its own copy of the bits: one word per (occupied voxel, direction) whose bit ``k`` is roll
sector ``k`` (uint16 for 12 rolls, 12 MB for the shipped map's primary grid; uint32, 24 MB, for
its staggered grid's 24), all empty voxels sharing one zero row, so a verdict is a voxel gather, a
direction-table gather and one shift per grid.

Accuracy (what a bin verdict means)
-----------------------------------
A bin is reachable when some collision-free sample fell into it, so the verdict for one exact
pose can be wrong in two ways: a rare bin no sample hit (a false "no"; the builder reports the
fraction of fresh random FK poses the map accepts, 0.99 for the shipped map), and a pose in a bin
of which only a part is reachable (a false "yes", at the workspace's boundary in position or,
in position, direction or roll; the staggered grid above is what thins that layer). With one
grid (the issue-7 map, 400 M samples) pinocchio IK on random poses in the workspace's box (about
11 % of which are reachable) agreed on 92-94 %, almost all disagreements false "yes"; in those
bins the reachable part was spread over the three kinds of bin edge alike (IK on the poses moved
within their bin only in position, only in direction or only in roll reached 22 %, 19 % and 26 %
of the time), so finer roll sectors alone gained little: at equal coverage 24 or 32 sectors, 300
directions or 4 cm voxels each cut the false "yes" by only 15-20 %. The measured numbers of the
shipped map are in the README (``benchmarks/bench_reachability.py``).

File format
-----------
One ``.npz`` (read with ``allow_pickle=False``; no code in data files) with the keys of
:data:`FILE_KEYS`: the format version, the grid (origin of voxel (0, 0, 0)'s lower corner, shape,
resolution), the bits of the voxels that have any (row ``r`` of ``bits`` belongs to voxel
``voxels[r]``, packed little-endian along the orientation index), the orientation set (its
directions and roll count), the chain (base, tip, joint names), the SHA-256 of the model file it
was built from, and the build settings as JSON text; and, under the keys of :data:`STAGGER_KEYS`,
the staggered grid's origin, shape, voxels, bits, directions and roll count (all or none of them;
format 2: format 1 had no staggered grid).
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

import numpy as np

from reachability import _kernels
from reachability.kinematics import Chain
from reachability.orientations import OrientationSet

FORMAT_VERSION = 2
FILE_KEYS = (
    "format_version",
    "origin",
    "shape",
    "resolution",
    "voxels",
    "bits",
    "directions",
    "n_rolls",
    "chain",
    "model_sha256",
    "model_name",
    "build_info",
)
#: The staggered grid's arrays (see the module docstring); a file has all of them or none.
STAGGER_KEYS = ("stagger_origin", "stagger_shape", "stagger_voxels", "stagger_bits", "stagger_directions",
                "stagger_n_rolls")

#: TORO's manipulation chain (DESIGN.md): waist + right arm, base ``pelvis``, tip ``r_hand_tcp``; the
#: one place that names it (``toro_envs.constants`` reads ``CHAIN_JOINTS``, ``CHAIN_BASE`` and
#: ``CHAIN_TIP`` from it). The shipped map stores it, so a change here needs a rebuilt map.
MANIPULATION_CHAIN = Chain(
    joints=("waist", "r_shoulder_pitch", "r_shoulder_abd", "r_upperarm_rot", "r_elbow", "r_forearm_rot", "r_wrist"),
    base="pelvis",
    tip="r_hand_tcp",
)
SHIPPED_MAP_NAME = "toro_waist_right_arm_tcp.npz"
BUILD_COMMAND = "python -m reachability.build"

# Poses per chunk in the queries: small enough that a chunk's temporaries stay in the L2 cache.
_CHUNK = 8192
# Flat indices (into a row-major 4x4 pose) of what a reachability verdict reads: the position,
# the z column (approach), and R[0, 0], R[0, 1], R[1, 0], R[1, 1] (the roll).
_POSE_ENTRIES = (3, 7, 11, 2, 6, 10, 0, 1, 4, 5)


class MapError(Exception):
    """A map file that cannot be used; the message says why and how to rebuild it."""


class MapNotFoundError(MapError, FileNotFoundError):
    """The map file does not exist."""


class MapFileError(MapError, ValueError):
    """The file is not a map of this format (corrupt, truncated, wrong keys or shapes)."""


class StaleMapError(MapError, ValueError):
    """The map was built from a different model file (hash mismatch)."""


class ChainMismatchError(MapError, ValueError):
    """The map was built for a different chain."""


def toro_model_path() -> Path:
    """The TORO model file shipped in the ``toro_assets`` package (``assets/toro/toro.xml``)."""
    return Path(str(files("toro_assets"))) / "toro" / "toro.xml"


def shipped_map_path() -> Path:
    """The prebuilt map for :data:`MANIPULATION_CHAIN` in ``assets/maps/``."""
    return Path(str(files("toro_assets"))) / "maps" / SHIPPED_MAP_NAME


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _rebuild_hint(path: Path | None) -> str:
    out = "" if path is None or path == shipped_map_path() else f" --out {path}"
    return f"rebuild it with `{BUILD_COMMAND}{out}`"


@dataclass(frozen=True)
class CubeQuery:
    """What the voxels of a cube around each target offer (paper Sec. IV, Algorithm 1).

    Attributes:
        reachable: number of voxels in the cube reachable with the target's orientation, (M,).
        capability: average capability of the cube's voxels (voxels outside the map count as 0),
            (M,), in [0, 1].
        voxels: number of voxel centres inside the cube, (M,).
    """

    reachable: np.ndarray
    capability: np.ndarray
    voxels: np.ndarray

    @property
    def dexterity(self) -> np.ndarray:
        """Base dexterity per target ``d_i = r_i * c_i`` (paper eq. 1), (M,)."""
        return self.reachable * self.capability


class CapabilityMap:
    """Reachability and capability map of a chain (see the module docstring).

    Args:
        origin: lower corner of voxel (0, 0, 0) in the base frame, (3,), [m].
        shape: number of voxels along x, y, z.
        resolution: voxel edge, [m].
        packed: reachability bits packed little-endian along the orientation index,
            (nx, ny, nz, ceil(n_orientations / 8)) uint8 (see :meth:`from_bits` for unpacked bits).
        orientations: the orientation set of every voxel.
        chain: the chain the map was built for.
        model_sha256: hash of the model file it was built from.
        model_name: file name of that model (for messages).
        build_info: build settings and statistics (JSON-serializable).
        stagger: the staggered grid (a map of the same chain, model and resolution without a
            staggered grid of its own; see the module docstring), or None: one grid.
    """

    def __init__(
        self,
        origin: np.ndarray,
        shape: tuple[int, int, int],
        resolution: float,
        packed: np.ndarray,
        orientations: OrientationSet,
        chain: Chain,
        model_sha256: str,
        model_name: str = "",
        build_info: dict | None = None,
        stagger: CapabilityMap | None = None,
    ) -> None:
        if stagger is not None and (stagger.stagger is not None or stagger.chain != chain
                                    or stagger.model_sha256 != model_sha256 or stagger.resolution != float(resolution)):
            raise ValueError("the staggered grid must be a map of the same chain, model and resolution "
                             "without a staggered grid of its own")
        #: The staggered grid, or None (see the module docstring).
        self.stagger = stagger
        shape = tuple(int(v) for v in shape)
        bpv = (orientations.size + 7) // 8
        packed = np.asarray(packed, dtype=np.uint8).reshape(*shape, bpv)
        # Queries clamp voxel indices into the grid, so every border voxel must be empty: then a
        # point outside the grid lands on an empty voxel with no masking. Pad where needed.
        occ = packed.any(axis=3)
        if occ[[0, -1]].any() or occ[:, [0, -1]].any() or occ[:, :, [0, -1]].any():
            packed = np.pad(packed, ((1, 1), (1, 1), (1, 1), (0, 0)))
            origin = np.asarray(origin, dtype=float) - resolution
        self.origin = np.asarray(origin, dtype=float).reshape(3).copy()
        self.shape = tuple(int(v) for v in packed.shape[:3])
        self.resolution = float(resolution)
        self.orientations = orientations
        self.chain = chain
        self.model_sha256 = model_sha256
        self.model_name = model_name
        self.build_info = dict(build_info or {})
        self.source: Path | None = None
        self._bytes_per_voxel = bpv
        self._bits = np.ascontiguousarray(packed).ravel()
        counts = _popcount_rows(packed.reshape(-1, bpv))
        self._capability = (counts / orientations.size).astype(np.float32)
        self._strides = (self.shape[1] * self.shape[2], self.shape[2], 1)
        self._inv_res = 1.0 / self.resolution
        self._init_query_tables(packed.reshape(-1, bpv))

    def _init_query_tables(self, packed: np.ndarray) -> None:
        """The layout :meth:`is_reachable` reads (besides the packed bits kept for the other queries).

        One word per (occupied voxel, direction) whose bit ``k`` is roll sector ``k``, so a verdict is
        one gather and one shift with no bin arithmetic; empty voxels share row 0 (all zero), which
        keeps the table small (the occupied half of the grid) and the gathers of poses outside the
        workspace in cache. ``_vox_word`` maps a flat voxel index to the offset of its row.

        Args:
            packed: the packed bits, (n_voxels, bytes_per_voxel) uint8.
        """
        o = self.orientations
        if o.n_rolls > 64:
            raise ValueError(f"at most 64 roll sectors are supported, got {o.n_rolls}")
        width = next(w for w in (1, 2, 4, 8) if 8 * w >= o.n_rolls)
        occ = np.flatnonzero(self._capability > 0)
        bits = np.unpackbits(packed[occ], axis=1, count=o.size, bitorder="little")
        per_dir = np.packbits(bits.reshape(len(occ), o.n_directions, o.n_rolls), axis=2, bitorder="little")
        per_dir = np.pad(per_dir, ((0, 0), (0, 0), (0, width - per_dir.shape[2])))
        self._word_dtype = np.dtype(f"uint{8 * width}").type
        words = np.ascontiguousarray(per_dir).view(np.dtype(f"<u{width}")).reshape(len(occ), o.n_directions)
        #: (1 + n_occupied) * n_directions words; row 0 is the empty voxel.
        words = words.astype(self._word_dtype).ravel()
        self._words = np.concatenate([np.zeros(o.n_directions, self._word_dtype), words])
        self._vox_word = np.zeros(self.n_voxels, dtype=np.int32)
        self._vox_word[occ] = (np.arange(1, len(occ) + 1) * o.n_directions).astype(np.int32)
        self._origin32 = self.origin.astype(np.float32)[:, None]
        self._inv_res32 = np.float32(self._inv_res)
        self._hi32 = (np.array(self.shape, dtype=np.float32) - 1)[:, None]
        self._strides32 = np.array(self._strides, dtype=np.int32)[:, None]
        # The compiled kernels' views of the same constants.
        self._k_origin32 = self.origin.astype(np.float32)
        self._k_hi32 = np.array(self.shape, dtype=np.float32) - 1
        self._k_strides = np.array(self._strides, dtype=np.int64)
        self._k_shape = np.array(self.shape, dtype=np.int64)
        self._k_roll = np.array([math.pi, o._roll_scale], dtype=np.float32)
        # The compiled is_reachable needs a multiple of 4 roll sectors (12 in the layout).
        self._k_bands = _kernels.roll_bands(o.n_rolls, o._roll_scale) if o.n_rolls % 4 == 0 else None
        self._k_lut2 = (2 * o.lut + o._lut_helper).astype(np.int16 if 2 * o.n_directions < 2**15 else np.int32)
        self._k_vox_row = (self._vox_word // o.n_directions).astype(np.uint16 if len(occ) < 2**16 else np.int32)

    @classmethod
    def from_bits(
        cls,
        origin: np.ndarray,
        resolution: float,
        bits: np.ndarray,
        orientations: OrientationSet,
        chain: Chain,
        model_sha256: str,
        model_name: str = "",
        build_info: dict | None = None,
        stagger: CapabilityMap | None = None,
    ) -> CapabilityMap:
        """A map from unpacked bits (nx, ny, nz, n_orientations) bool (see the class arguments)."""
        bits = np.asarray(bits, dtype=bool)
        if bits.ndim != 4 or bits.shape[3] != orientations.size:
            raise ValueError(f"bits must have shape (nx, ny, nz, {orientations.size}), got {bits.shape}")
        packed = np.packbits(bits, axis=3, bitorder="little")
        return cls(origin, bits.shape[:3], resolution, packed, orientations, chain, model_sha256, model_name,
                   build_info, stagger)

    # ------------------------------------------------------------------ properties

    @property
    def n_voxels(self) -> int:
        """Number of voxels of the grid (including empty ones)."""
        return int(np.prod(self.shape))

    def bits(self) -> np.ndarray:
        """Reachability bits, (nx, ny, nz, n_orientations) bool (a new array)."""
        packed = self._bits.reshape(self.n_voxels, self._bytes_per_voxel)
        out = np.unpackbits(packed, axis=1, count=self.orientations.size, bitorder="little")
        return out.reshape(*self.shape, self.orientations.size).astype(bool)

    def capability_grid(self) -> np.ndarray:
        """Capability of every voxel, (nx, ny, nz), in [0, 1]."""
        return self._capability.reshape(self.shape).astype(float)

    def voxel_centers(self) -> np.ndarray:
        """Centres of all voxels in the base frame, (nx, ny, nz, 3), [m]."""
        axes = [self.origin[a] + (np.arange(self.shape[a]) + 0.5) * self.resolution for a in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def workspace_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners (3,) of the box around all voxels with some reachable pose, [m]."""
        occ = np.argwhere(self._capability.reshape(self.shape) > 0)
        if occ.size == 0:
            raise ValueError("the map is empty")
        return self.origin + occ.min(axis=0) * self.resolution, self.origin + (occ.max(axis=0) + 1) * self.resolution

    # ------------------------------------------------------------------ queries

    def _voxel_index(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Flat voxel index (N,) int32 of points, clamped into the grid (borders are empty)."""
        out = None
        for a, c in enumerate((x, y, z)):
            i = ((c - self.origin[a]) * self._inv_res).astype(np.int32)
            np.clip(i, 0, self.shape[a] - 1, out=i)
            if self._strides[a] != 1:
                i *= self._strides[a]
            out = i if out is None else out + i
        return out

    def voxel_index(self, points: np.ndarray) -> np.ndarray:
        """Grid index (N, 3) of the voxel of each point (N, 3), clamped into the grid."""
        p = _points(points)
        i = np.floor((p - self.origin) * self._inv_res).astype(np.int64)
        return np.clip(i, 0, np.array(self.shape) - 1)

    def orientation_bins(self, rotations_or_poses: np.ndarray) -> np.ndarray:
        """Orientation bin (N,) of rotations (N, 3, 3) or poses (N, 4, 4)."""
        r = np.asarray(rotations_or_poses, dtype=float)
        if r.ndim == 2:
            r = r[None]
        _check_finite(r)
        return self.orientations.bins(r[:, :3, :3])

    def is_reachable(self, poses_in_base: np.ndarray) -> np.ndarray:
        """Whether TCP poses are reachable, by their voxel and orientation bin in each grid.

        A pose is reachable when its bin is in the primary grid and, where the map has one, in
        the staggered grid (module docstring); the staggered grid is asked only about the poses the
        primary grid accepts. One compiled pass over the poses per grid
        (:func:`reachability._kernels.is_reachable`); it gives the verdicts of
        :meth:`is_reachable_numpy`, the reference, exactly, and leaves the rare poses it cannot
        decide bit-exactly (a roll within 4e-6 rad of a sector border whose two sectors differ, a
        non-rotation) to it.

        Args:
            poses_in_base: TCP poses in the base frame, (N, 4, 4) (or one (4, 4)), [m].

        Returns:
            (N,) bool ((1,) for a single pose). Poses outside the map are unreachable.

        Raises:
            ValueError: wrong shape, or NaN / inf in the entries a verdict reads (position, z
                column, and ``R[0:2, 0:2]``; the others do not change the answer).
        """
        flat = _poses(poses_in_base, check=False)
        out = self._grid_is_reachable(flat)
        return out if self.stagger is None else self._and_stagger(out, flat, self.stagger._grid_is_reachable)

    def grid_verdicts(self, poses_in_base: np.ndarray) -> np.ndarray:
        """Each grid's own verdict on TCP poses, (N, 1) or, with a staggered grid, (N, 2) bool (primary,
        staggered); :meth:`is_reachable` is their AND (same arguments and errors)."""
        flat = _poses(poses_in_base, check=False)
        grids = (self,) if self.stagger is None else (self, self.stagger)
        return np.stack([g._grid_is_reachable(flat) for g in grids], axis=1)

    def _and_stagger(self, out: np.ndarray, flat: np.ndarray, grid_query) -> np.ndarray:
        """``out`` (N,) bool AND the staggered grid's verdicts (``grid_query`` of (M, 16) poses), asked
        only for the poses ``out`` accepts; returns ``out``."""
        idx = np.flatnonzero(out)
        if idx.size:
            # np.take copies whole rows (one memcpy each), 2-3x faster than flat[idx] for (M, 16).
            out[idx] = grid_query(np.take(flat, idx, axis=0))
        return out

    def _grid_is_reachable(self, flat: np.ndarray) -> np.ndarray:
        """Verdicts (N,) bool of this grid alone (no staggered grid) for poses (N, 16), compiled."""
        if self._k_bands is None:
            return self._grid_is_reachable_numpy(flat)
        n = flat.shape[0]
        out = np.empty(n, dtype=bool)
        undecided = np.empty(n, dtype=np.int64)
        o = self.orientations
        bad, n_und = _kernels.is_reachable(flat, self._k_origin32, self._inv_res32, self._k_hi32, self._k_strides,
                                           self._k_vox_row, self._words, o.n_directions, self._k_lut2, o.lut_size,
                                           self._k_roll, self._k_bands, out, undecided)
        if bad >= 0:
            self._grid_is_reachable_numpy(flat)  # raises the reference's ValueError
            raise AssertionError("the compiled and the numpy paths disagree on non-finite entries")
        if n_und:
            idx = undecided[:n_und]
            out[idx] = self._grid_is_reachable_numpy(flat[idx])
        return out

    def is_reachable_numpy(self, poses_in_base: np.ndarray) -> np.ndarray:
        """The numpy reference of :meth:`is_reachable` (same arguments, results and errors).

        The reference that ``tests/test_reachability.py`` compares the compiled query with, bit for
        bit, and what :meth:`is_reachable` asks for the poses its kernel leaves undecided, for the
        error message of non-finite entries, and for orientation sets without a compiled table.
        Chunks of float32 array operations: voxel index, octahedral table cell, roll sector; the
        staggered grid is asked as in :meth:`is_reachable`.
        """
        flat = _poses(poses_in_base, check=False)
        out = self._grid_is_reachable_numpy(flat)
        return out if self.stagger is None else self._and_stagger(out, flat, self.stagger._grid_is_reachable_numpy)

    def _grid_is_reachable_numpy(self, flat: np.ndarray) -> np.ndarray:
        """Verdicts (N,) bool of this grid alone for poses (N, 16), the numpy reference."""
        n = flat.shape[0]
        out = np.empty(n, dtype=bool)
        m0 = min(_CHUNK, n)
        # One contiguous float32 copy per chunk (streams the poses once; float32 is exact enough
        # for 5 cm voxels and degree-sized bins, and the builder bins float32 poses too); the
        # entries are then read as strided views of it, in cache.
        buf = np.empty((m0, 16), dtype=np.float32)
        pos = np.empty((3, m0), dtype=np.float32)
        ipos = np.empty((3, m0), dtype=np.int32)
        ones = np.ones(m0, dtype=np.float32)
        orient = self.orientations
        for s in range(0, n, _CHUNK):
            f = flat[s : s + _CHUNK]
            m = f.shape[0]
            t = buf[:m]
            np.copyto(t, f, casting="same_kind")
            # NaN / inf (a float64 beyond float32's range becomes inf too): column sums by one BLAS
            # product in cache (NaN and inf propagate; a pairwise np.sum is 3x slower); only when
            # one fails are the entries the verdict reads checked one by one.
            if not np.isfinite(np.dot(ones[:m], t)).all():
                _check_finite(t[:, _POSE_ENTRIES], offset=s)
            # Voxel: the three axes at once on a (3, m) block, clamped into the grid (whose
            # border voxels are empty), then the offset of the voxel's row of words.
            p, ip = pos[:, :m], ipos[:, :m]
            np.subtract(t[:, 3:12:4].T, self._origin32, out=p)
            p *= self._inv_res32
            np.clip(p, 0.0, self._hi32, out=p)
            np.copyto(ip, p, casting="unsafe")  # truncation = floor for entries >= 0
            ip *= self._strides32
            vox = np.add(ip[0], ip[1], out=ip[0])
            vox += ip[2]
            row = np.take(self._vox_word, vox)
            d, k = orient.direction_roll((t[:, 2], t[:, 6], t[:, 10]), t[:, 0], t[:, 1], t[:, 4], t[:, 5],
                                         roll_dtype=self._word_dtype)
            row += d
            w = np.take(self._words, row)
            np.right_shift(w, k, out=w)
            np.bitwise_and(w, 1, out=out[s : s + m], casting="unsafe")
        return out

    def capability(self, points_in_base: np.ndarray) -> np.ndarray:
        """Capability of the voxels of points, in [0, 1].

        Args:
            points_in_base: positions (N, 3) (or one (3,)), or poses (N, 4, 4) whose positions are
                used, in the base frame, [m].

        Returns:
            (N,) float; 0 outside the map.

        Raises:
            ValueError: wrong shape, or NaN / inf entries.
        """
        p = _points(points_in_base, check=False)
        out = np.empty(p.shape[0])
        if _kernels.capability(p, self.origin, self._inv_res, self._k_shape, self._k_strides, self._capability,
                               out) >= 0:
            self.capability_numpy(points_in_base)  # raises the reference's ValueError
            raise AssertionError("the compiled and the numpy paths disagree on non-finite entries")
        return out

    def capability_numpy(self, points_in_base: np.ndarray) -> np.ndarray:
        """The numpy reference of :meth:`capability` (same arguments, results and errors).

        The reference that ``tests/test_reachability.py`` compares the compiled query with, bit for
        bit; :meth:`capability` calls it only for the error message of non-finite entries.
        """
        p = _points(points_in_base).astype(np.float32)  # the same rounding as is_reachable
        vox = self._voxel_index(p[:, 0], p[:, 1], p[:, 2])
        return np.take(self._capability, vox).astype(float)

    def cube_query(self, poses_in_base: np.ndarray, cube: float = 0.20) -> CubeQuery:
        """Reachable voxels and average capability in a cube around each target (paper Sec. IV).

        The grasping region of a target is the axis-aligned cube of side ``cube`` centred at its
        position; its voxels are those whose centres lie inside. ``reachable`` counts the voxels
        in which the target's orientation bin is reachable (a base placement error translates the
        grasp but keeps its orientation); ``capability`` averages the capability over all voxels
        of the cube, so that a region that sticks out of the workspace scores lower.

        Args:
            poses_in_base: target TCP poses in the base frame, (M, 4, 4) (or one (4, 4)), [m].
            cube: side of the cube, [m] (0.20 in the paper's Experiment I).

        Returns:
            :class:`CubeQuery` with arrays of shape (M,).

        Raises:
            ValueError: wrong shape, NaN / inf entries, or a cube side that is not positive.
        """
        if not (np.isfinite(cube) and cube > 0):
            raise ValueError(f"cube side must be positive, got {cube}")
        flat = _poses(poses_in_base)
        m = flat.shape[0]
        p = flat[:, [3, 7, 11]]
        o = self.orientations.bins_from_entries((flat[:, 2], flat[:, 6], flat[:, 10]), flat[:, 0], flat[:, 1],
                                                flat[:, 4], flat[:, 5])
        rel = (p - self.origin) * self._inv_res - 0.5  # in voxel-centre units
        half = 0.5 * cube * self._inv_res
        # A tiny tolerance keeps centres exactly on a face inside despite rounding.
        lo = np.ceil(rel - half - 1e-9).astype(np.int64)
        hi = np.floor(rel + half + 1e-9).astype(np.int64)
        k = int(np.floor(cube * self._inv_res + 2e-9)) + 1
        off = np.arange(k)
        idx, ok = [], []
        for a in range(3):
            i = lo[:, a, None] + off  # (M, k)
            ok.append(off <= (hi[:, a] - lo[:, a])[:, None])
            idx.append(np.clip(i, 0, self.shape[a] - 1) * self._strides[a])
        vox = idx[0][:, :, None, None] + idx[1][:, None, :, None] + idx[2][:, None, None, :]
        valid = ok[0][:, :, None, None] & ok[1][:, None, :, None] & ok[2][:, None, None, :]
        vox = vox.reshape(m, -1)
        valid = valid.reshape(m, -1)
        count = valid.sum(axis=1)
        cap = (np.take(self._capability, vox) * valid).sum(axis=1)
        byte_idx = vox * self._bytes_per_voxel + (o >> 3)[:, None]
        bit = (np.take(self._bits, byte_idx) >> (o & 7).astype(np.uint8)[:, None]) & 1
        reach = (bit.astype(bool) & valid).sum(axis=1)
        return CubeQuery(reachable=reach, capability=cap / np.maximum(count, 1), voxels=count)

    def reachable_voxels(self, rotation: np.ndarray) -> np.ndarray:
        """Centres (K, 3) of the voxels in which the bin of ``rotation`` (3, 3) is reachable, [m]."""
        o = int(self.orientation_bins(np.asarray(rotation)[None, :3, :3])[0])
        packed = self._bits.reshape(self.n_voxels, self._bytes_per_voxel)[:, o >> 3]
        hit = ((packed >> (o & 7)) & 1).astype(bool)
        return self.voxel_centers().reshape(-1, 3)[hit]

    # ------------------------------------------------------------------ files

    def save(self, path: str | Path) -> Path:
        """Writes the map to one compressed ``.npz`` (see the module docstring); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {
            "format_version": np.int64(FORMAT_VERSION),
            **self._grid_arrays(""),
            "resolution": np.float64(self.resolution),
            "chain": self.chain.as_strings(),
            "model_sha256": np.str_(self.model_sha256),
            "model_name": np.str_(self.model_name),
            "build_info": np.str_(json.dumps(self.build_info, sort_keys=True)),
        }
        if self.stagger is not None:
            arrays.update(self.stagger._grid_arrays("stagger_"))
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)  # a crash mid-write never leaves a half-written map under the real name
        return path

    def _grid_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """This grid's arrays of the file (origin, shape, occupied voxels and their bits, orientation set),
        their keys prefixed by ``prefix``."""
        packed = self._bits.reshape(self.n_voxels, self._bytes_per_voxel)
        voxels = np.flatnonzero(self._capability > 0).astype(np.int32)
        return {
            f"{prefix}origin": self.origin,
            f"{prefix}shape": np.array(self.shape, dtype=np.int64),
            f"{prefix}voxels": voxels,
            f"{prefix}bits": packed[voxels],
            f"{prefix}directions": self.orientations.directions,
            f"{prefix}n_rolls": np.int64(self.orientations.n_rolls),
        }

    @classmethod
    def load(
        cls,
        path: str | Path | None = None,
        *,
        model_path: str | Path | None = None,
        chain: Chain | None = None,
        check_model: bool = True,
    ) -> CapabilityMap:
        """Loads a map file and checks that it fits the model and the chain.

        Args:
            path: the ``.npz``; None loads the map shipped in ``assets/maps/`` for
                :data:`MANIPULATION_CHAIN`.
            model_path: the model file the map must have been built from; None: TORO's
                ``assets/toro/toro.xml``.
            chain: the chain the map must be for; None: :data:`MANIPULATION_CHAIN`.
            check_model: compare the model file's hash (turn off only to inspect old maps).

        Returns:
            the map.

        Raises:
            MapNotFoundError: no file at ``path``.
            MapFileError: not a readable map of this format.
            StaleMapError: built from a different model file.
            ChainMismatchError: built for a different chain.
        """
        path = shipped_map_path() if path is None else Path(path)
        if not path.is_file():
            raise MapNotFoundError(f"no reachability map at {path}; build it with `{BUILD_COMMAND} --out {path}`")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in FILE_KEYS if k not in z.files]
                stagger_keys = [k for k in STAGGER_KEYS if k in z.files]
                if stagger_keys and len(stagger_keys) < len(STAGGER_KEYS):
                    missing += [k for k in STAGGER_KEYS if k not in z.files]
                if missing:
                    raise MapFileError(f"map file {path} lacks {missing}; {_rebuild_hint(path)}")
                data = {k: z[k] for k in (*FILE_KEYS, *stagger_keys)}
        except MapError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as exc:
            raise MapFileError(f"map file {path} is corrupt or not a map ({exc}); {_rebuild_hint(path)}") from exc
        try:
            version = int(data["format_version"])
            if version != FORMAT_VERSION:
                raise MapFileError(f"map file {path} has format {version}, this code reads {FORMAT_VERSION}; "
                                   f"{_rebuild_hint(path)}")
            resolution = float(data["resolution"])
            if not resolution > 0:
                raise MapFileError(f"map file {path} has inconsistent arrays; {_rebuild_hint(path)}")
            grid = _grid_from_arrays(data, "", path)
            stagger_grid = _grid_from_arrays(data, "stagger_", path) if "stagger_bits" in data else None
            file_chain = Chain.from_strings(data["chain"])
            sha, name = str(data["model_sha256"]), str(data["model_name"])
            info = json.loads(str(data["build_info"]))
        except MapError:
            raise
        except (ValueError, TypeError, IndexError, json.JSONDecodeError) as exc:
            raise MapFileError(f"map file {path} is corrupt ({exc}); {_rebuild_hint(path)}") from exc

        want_chain = MANIPULATION_CHAIN if chain is None else chain
        if file_chain != want_chain:
            raise ChainMismatchError(
                f"map file {path} was built for chain {file_chain} but {want_chain} was asked for; "
                f"build a map for that chain with `{BUILD_COMMAND} --out {path}` (see --help for the chain options)"
            )
        if check_model:
            mpath = toro_model_path() if model_path is None else Path(model_path)
            current = file_sha256(mpath)
            if current != sha:
                raise StaleMapError(
                    f"map file {path} was built from a different model file ({name}, sha256 {sha[:12]}...) "
                    f"than {mpath} (sha256 {current[:12]}...): the map is stale; {_rebuild_hint(path)}"
                )
        stagger = None
        if stagger_grid is not None:
            stagger = cls(stagger_grid[0], stagger_grid[1], resolution, stagger_grid[2], stagger_grid[3], file_chain,
                          sha, name)
        out = cls(grid[0], grid[1], resolution, grid[2], grid[3], file_chain, sha, name, info, stagger)
        out.source = path
        return out


def _grid_from_arrays(data: dict, prefix: str, path: Path) -> tuple:
    """``(origin, shape, packed bits of every voxel, orientation set)`` of one grid of a map file's
    arrays (keys prefixed by ``prefix``).

    Raises:
        MapFileError: inconsistent arrays (shape, voxel indices, bytes per voxel).
        ValueError, TypeError, IndexError: arrays that are not what they should be (the caller
            reports them as a corrupt file).
    """
    shape = tuple(int(s) for s in data[f"{prefix}shape"])
    origin = np.asarray(data[f"{prefix}origin"], dtype=float).reshape(3)
    voxels = np.asarray(data[f"{prefix}voxels"])
    packed = np.asarray(data[f"{prefix}bits"])
    orient = OrientationSet.from_directions(np.asarray(data[f"{prefix}directions"], dtype=float),
                                            int(data[f"{prefix}n_rolls"]))
    n_vox = int(np.prod(shape))
    bpv = (orient.size + 7) // 8
    if (len(shape) != 3 or min(shape) < 1 or voxels.ndim != 1
            or packed.shape != (voxels.size, bpv) or packed.dtype != np.uint8
            or (voxels.size and (voxels.min() < 0 or voxels.max() >= n_vox))):
        raise MapFileError(f"map file {path} has inconsistent arrays ({'staggered' if prefix else 'primary'} grid); "
                           f"{_rebuild_hint(path)}")
    full = np.zeros((n_vox, bpv), dtype=np.uint8)
    full[voxels] = packed
    return origin, shape, full, orient


_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.uint8)


def _popcount_rows(packed: np.ndarray) -> np.ndarray:
    """Number of set bits per row of a (n, b) uint8 array, (n,) int64."""
    if hasattr(np, "bitwise_count"):  # numpy >= 2.0
        return np.bitwise_count(packed).sum(axis=1, dtype=np.int64)
    return _POPCOUNT[packed].sum(axis=1, dtype=np.int64)


def _poses(poses: np.ndarray, check: bool = True) -> np.ndarray:
    """Poses (N, 4, 4) or (4, 4) as a (N, 16) float array; raises on bad shapes (and, with
    ``check``, on non-finite values)."""
    p = np.asarray(poses, dtype=float)
    if p.ndim == 2:
        p = p[None]
    if p.ndim != 3 or p.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape (N, 4, 4), got {np.shape(poses)}")
    flat = p.reshape(-1, 16)
    if check:
        _check_finite(flat)
    return flat


def _points(points: np.ndarray, check: bool = True) -> np.ndarray:
    """Points (N, 3), (3,) or poses (N, 4, 4) as (N, 3) positions; raises on bad shapes (and, with
    ``check``, on NaN)."""
    p = np.asarray(points, dtype=float)
    if p.ndim == 3 and p.shape[1:] == (4, 4):
        p = p[:, :3, 3]
    elif p.ndim == 1:
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3) (or poses (N, 4, 4)), got {np.shape(points)}")
    if check:
        _check_finite(p)
    return p


def _check_finite(a: np.ndarray, offset: int = 0) -> None:
    """Raises ValueError if ``a`` (N, ...) has NaN or inf entries; ``offset`` shifts the reported indices."""
    # One reduction instead of an elementwise test: NaN and inf propagate through the sum.
    if a.size and not np.isfinite(np.add.reduce(a, axis=None)):
        bad = np.flatnonzero(~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1))
        if bad.size:
            raise ValueError(f"non-finite (NaN or inf) entries in {bad.size} of {a.shape[0]} inputs, "
                             f"e.g. at index {bad[:5] + offset}")


def random_poses(rng: np.random.Generator, n: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """n poses (n, 4, 4): uniformly random rotations at positions uniform in the box [lo, hi] [m]
    (the workspace-box samples the accuracy checks and benchmarks query)."""
    from scipy.spatial.transform import Rotation

    out = np.zeros((n, 4, 4))
    out[:, :3, :3] = Rotation.random(n, random_state=int(rng.integers(2**31))).as_matrix()
    out[:, :3, 3] = rng.uniform(lo, hi, size=(n, 3))
    out[:, 3, 3] = 1.0
    return out
