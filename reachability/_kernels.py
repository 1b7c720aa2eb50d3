r"""Compiled (numba) query loops of :class:`~reachability.maps.CapabilityMap`.

Each kernel does in one compiled loop over chunks of poses what the numpy reference method of
the same name in :mod:`reachability.maps` does in a dozen array passes (``is_reachable_numpy``,
``capability_numpy``; tests compare the two exactly), and gives the same answers:

* every step the reference does in float32 (the pose entries, the voxel coordinates, the
  octahedral table cell, the roll sector arithmetic) is done here with the same float32
  operations in the same order (no fast-math, no contraction), so the voxel and the direction
  are the same bit for bit;
* the one step that is not, the arctangent of the roll: numpy's float32 ``arctan2`` is a SIMD
  routine within a few ulp of the true angle, not libm's (which is also 20 ns a call). The
  kernel maps the roll vector to its "diamond angle" (one division, a monotone function of the
  angle, exact to 1e-16) and compares it with the sector borders in that coordinate
  (:func:`roll_bands`), decided only where the angle is further than :data:`ROLL_MARGIN` rad
  (16 float32 ulp at pi) from every step of the reference's sector arithmetic. Nearer a border,
  the pose is decided when the voxel's bits of the sectors on both sides agree; otherwise it is
  "undecided": its index is written out and the caller asks the numpy reference for it (about
  1 pose in 10^5 for random orientations; axis-aligned rolls, which lie 1e-6 of a sector from a
  border, more often);
* anything the fast path does not cover exactly (a non-rotation whose approach vector is zero,
  and the like, which the reference maps to "some bin" through its clipped lookups) is
  undecided too;
* NaN / inf in the entries a verdict reads: the kernel stops and returns the pose's index; the
  caller runs the reference, which raises the ValueError with its usual message.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

#: Half-width of the angle interval, [rad], whose ends decide the roll sector: 16 float32 ulp at
#: pi (numpy's float32 arctan2 is within 3 ulp of the exact angle, the float64 one within 1e-16).
ROLL_MARGIN = 4e-6

_INT32_MIN = -2147483648
#: Poses per chunk of the compiled loops (their buffers stay in the L1 cache).
_CHUNK = 512


@intrinsic
def _prefetch(typingctx, arr, idx):
    """Hint (``llvm.prefetch``, read, into all cache levels) that ``arr[idx]`` will be read soon."""
    sig = types.void(arr, idx)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return sig, codegen


def roll_bands(n_rolls: int, roll_scale: float) -> np.ndarray:
    """Bands around the roll sector borders in the diamond angle's quadrant coordinate (see :func:`_sector_code`).

    The reference's sector of the angle ``t = atan2(s, c)`` is ``trunc(fl32(fl32(pi - t) * scale))``,
    a step function of ``psi = pi - t`` (the angle of ``(-c, s)`` in [0, 2 pi)) with steps at
    ``psi_j = j / scale - (fl32(pi) - pi)``, which lie within [0, 1.06e-6 j pi / 6] above the
    nominal borders ``j 2 pi / n_rolls`` (the scale is a hair under ``n_rolls / 2 pi``). With
    ``n_rolls = 4 m`` every quadrant of ``psi`` holds m borders at the same offsets
    ``i pi / (2 m)``; in the quadrant coordinate ``r = tan(a) / (1 + tan(a))`` of the offset ``a``
    (the diamond angle's fractional part) each band is an interval.

    Returns:
        (2 m,) float64: ``r`` of the upper end of the band of the quadrant's first border, then
        the (lower, upper) ``r`` of the bands of its m - 1 inner borders, then ``r`` of the lower
        end of the band of the next quadrant's first border.
    """
    if n_rolls % 4:
        raise ValueError(f"the compiled roll sectors need a multiple of 4 sectors, got {n_rolls}")
    m = n_rolls // 4
    shift = 1.1e-6 * math.pi * 2  # the largest step offset, j = n_rolls, with some room

    def r_of(a: float) -> float:
        return math.tan(a) / (1.0 + math.tan(a))

    out = [r_of(shift + ROLL_MARGIN)]
    for i in range(1, m):
        a = i * math.pi / (2 * m)
        out += [r_of(a - ROLL_MARGIN), r_of(a + shift + ROLL_MARGIN)]
    out.append(r_of(math.pi / 2 - ROLL_MARGIN))
    return np.array(out, dtype=np.float64)


@njit(**_JIT)
def _diamond_or_cut(p: np.float32, q: np.float32) -> float:
    """Diamond angle of a vector (p, q) in float64: a monotone map of its angle in (0, 2 pi) onto
    (0, 4), ``1 - p / (|p| + |q|)`` for q > 0 and ``3 + p / (|p| + |q|)`` for q < 0; 5.0 (beyond
    every sector) on the branch cut q = +/-0."""
    p64, q64 = np.float64(p), np.float64(q)
    r = p64 / (abs(p64) + abs(q64))
    d = 1.0 - r if q64 > 0.0 else 3.0 + r
    return d if q64 != 0.0 else 5.0


@njit(**_JIT)
def _sector(t: float, pi32: np.float32, scale32: np.float32) -> int:
    """Roll sector of an angle t [rad] by the reference's float32 arithmetic, ``(pi - t) * scale``."""
    u = pi32 - np.float32(t)
    return int(u * scale32)


@njit(**_JIT)
def _sector_code(d: float, bands: np.ndarray) -> int:
    """Roll sector of an angle given by its diamond angle ``d`` (:func:`_diamond_or_cut` of ``(-c, s)``
    for ``atan2(s, c)``, exact to 1e-16) when it is further than ROLL_MARGIN from every step of the
    reference's sector arithmetic, else -1 (also on the branch cut, where the sign of a zero
    decides between the first and the last sector, and next to it). Branch-free (the caller's
    loop is vectorized); ``bands`` from :func:`roll_bands`."""
    m = bands.shape[0] // 2
    quad = min(int(d), 4)
    r = d - quad
    k = m * quad
    near = (d >= 4.0) | (r <= bands[0]) | (r >= bands[2 * m - 1])
    for i in range(1, m):
        lo, hi = bands[2 * i - 1], bands[2 * i]
        k += r > hi
        near |= (r >= lo) & (r <= hi)
    return -1 if near else k


@njit(**_JIT)
def _sector_codes(d: np.ndarray, out: np.ndarray, bands: np.ndarray) -> None:
    """out[i] = :func:`_sector_code` (d[i]) for 1-D arrays; 12 sectors (3 per quadrant, the primary
    grid) and 24 (6 per quadrant, the staggered grid) with the bands in scalars, which LLVM
    vectorizes."""
    if bands.shape[0] == 12:
        _sector_codes_24(d, out, bands)
        return
    if bands.shape[0] != 6:
        for i in range(d.shape[0]):
            out[i] = _sector_code(d[i], bands)
        return
    c0, a_lo, a_hi, b_lo, b_hi, c1 = bands[0], bands[1], bands[2], bands[3], bands[4], bands[5]
    for i in range(d.shape[0]):
        x = d[i]
        quad = min(int(x), 4)
        r = x - quad
        k = 3 * quad + np.int64(r > a_hi) + np.int64(r > b_hi)
        near = (x >= 4.0) | (r <= c0) | (r >= c1) | ((r >= a_lo) & (r <= a_hi)) | ((r >= b_lo) & (r <= b_hi))
        out[i] = -1 if near else k


@njit(**_JIT)
def _sector_codes_24(d: np.ndarray, out: np.ndarray, bands: np.ndarray) -> None:
    """:func:`_sector_codes` for 24 sectors (6 per quadrant), the bands in scalars."""
    c0, c1 = bands[0], bands[11]
    a_lo, a_hi, b_lo, b_hi, e_lo, e_hi = bands[1], bands[2], bands[3], bands[4], bands[5], bands[6]
    f_lo, f_hi, g_lo, g_hi = bands[7], bands[8], bands[9], bands[10]
    for i in range(d.shape[0]):
        x = d[i]
        quad = min(int(x), 4)
        r = x - quad
        k = 6 * quad + np.int64(r > a_hi) + np.int64(r > b_hi) + np.int64(r > e_hi) + np.int64(r > f_hi) \
            + np.int64(r > g_hi)
        near = (x >= 4.0) | (r <= c0) | (r >= c1) | ((r >= a_lo) & (r <= a_hi)) | ((r >= b_lo) & (r <= b_hi)) \
            | ((r >= e_lo) & (r <= e_hi)) | ((r >= f_lo) & (r <= f_hi)) | ((r >= g_lo) & (r <= g_hi))
        out[i] = -1 if near else k


@njit(**_JIT)
def _word_bit(w: int, t: float, pi32: np.float32, scale32: np.float32) -> int:
    """The bit of word ``w`` for the reference's roll sector of the angle t [rad] (an approximation
    within 1e-15 of the reference's arctan2): 0 or 1 when all sectors within ROLL_MARGIN of t
    agree, else -1."""
    k_lo = _sector(t + ROLL_MARGIN, pi32, scale32)
    k_hi = _sector(t - ROLL_MARGIN, pi32, scale32)
    mask = (1 << (k_hi - k_lo + 1)) - 1
    span = (w >> k_lo) & mask
    if span == 0:
        return 0
    return 1 if span == mask else -1


@njit(**_JIT)
def is_reachable(flat: np.ndarray, origin: np.ndarray, inv_res: np.float32, hi: np.ndarray, strides: np.ndarray,
                 vox_row: np.ndarray, words: np.ndarray, n_directions: int, lut2: np.ndarray, lut_size: int,
                 consts: np.ndarray, bands: np.ndarray, out: np.ndarray,
                 undecided: np.ndarray) -> tuple[int, int]:
    """Reachability verdicts of poses (see the module docstring and ``CapabilityMap.is_reachable``).

    Chunks of 512 poses in three passes: a branch-free one over the pose entries (vectorized by
    LLVM: voxel, table cell, diamond angles), one for the table gathers (word index, roll
    sector) that prefetches each pose's word, and, one chunk later, the verdicts from the words
    (the word table has 12 MB; prefetched a chunk ahead, its cache misses overlap).

    Args:
        flat: TCP poses as rows of 16 entries (row-major 4x4), (N, 16) float64.
        origin: grid origin, (3,) float32.
        inv_res: 1 / voxel edge, float32.
        hi: largest voxel index per axis, (3,) float32.
        strides: flat-index strides of the grid axes, (3,) int64.
        vox_row: each voxel's row of words (0: the empty row), (n_voxels,) integers (uint16 where they
            fit: the smaller the tables of this pass, the more of them stays in the L2 cache).
        words: roll-sector bit words, row-major (1 + occupied voxels, directions), unsigned integers.
        n_directions: number of directions (words per row).
        lut2: per cell of the two octahedral tables, (2 (lut_size + 1)^2,) int16 or int32: twice its nearest
            direction, plus 1 where that direction's roll helper axis is y.
        lut_size: side of the octahedral tables.
        consts: ``(pi, roll scale)`` as float32, (2,).
        bands: :func:`roll_bands` of the orientation set (n_rolls a multiple of 4).
        out: verdicts (written), (N,) bool.
        undecided: indices of the poses left to the reference (written), (N,) int64.

    Returns:
        ``(bad, n_undecided)``: index of the first pose with a non-finite entry that a verdict
        reads (-1: none; the outputs are then incomplete), and the number of undecided poses in
        ``undecided[:n_undecided]`` (their ``out`` entries are unspecified).
    """
    n = flat.shape[0]
    half = np.float32(0.5 * lut_size)
    row_off = np.float32(0.5 * lut_size + 0.5 * (lut_size + 1))  # half + c of the reference
    c = 0.5 * (lut_size + 1)
    side = lut_size + 1
    u_max = np.float32(2 * side)
    v_max = np.float32(side)
    zero = np.float32(0.0)
    pi32, scale32 = consts[0], consts[1]
    o0, o1, o2 = origin[0], origin[1], origin[2]
    h0, h1, h2 = hi[0], hi[1], hi[2]
    s0, s1, s2 = strides[0], strides[1], strides[2]
    chunk = _CHUNK
    ibuf = np.empty((4, chunk), dtype=np.int64)  # voxel, table cell, the two roll sector codes
    diam = np.empty((2, chunk), dtype=np.float64)  # the diamond angles of the two roll entry pairs
    widx = np.empty((2, chunk), dtype=np.int64)
    sector = np.empty((2, chunk), dtype=np.int64)
    n_und = 0
    n_chunks = (n + chunk - 1) // chunk
    for ci in range(n_chunks + 1):
        if ci < n_chunks:
            s = ci * chunk
            m = min(chunk, n - s)
            buf = ci % 2
            # Pass 1, branch-free (vectorized): voxel, table cell, roll entries.
            # (Indexing a slice from 0: LLVM does not vectorize a loop over flat[s + j].)
            f = flat[s : s + m]
            n_bad = 0
            for j in range(m):
                px, py, pz = np.float32(f[j, 3]), np.float32(f[j, 7]), np.float32(f[j, 11])
                ax, ay, az = np.float32(f[j, 2]), np.float32(f[j, 6]), np.float32(f[j, 10])
                r00, r01 = np.float32(f[j, 0]), np.float32(f[j, 1])
                r10, r11 = np.float32(f[j, 4]), np.float32(f[j, 5])
                # NaN and inf (also a float64 beyond float32's range) propagate into a NaN.
                chk = ((px - px) + (py - py)) + ((pz - pz) + (ax - ax)) + ((ay - ay) + (az - az)) \
                    + ((r00 - r00) + (r01 - r01)) + ((r10 - r10) + (r11 - r11))
                n_bad += chk != zero
                # Voxel, clamped into the grid (whose border voxels are empty).
                q0 = min(max((px - o0) * inv_res, zero), h0)
                q1 = min(max((py - o1) * inv_res, zero), h1)
                q2 = min(max((pz - o2) * inv_res, zero), h2)
                ibuf[0, j] = int(q0) * s0 + int(q1) * s1 + int(q2) * s2
                # Octahedral table cell of the approach (the reference's _hemisphere_cells, op for op);
                # -1 where the reference's clipped lookups would be needed (not a rotation).
                l1 = abs(ax) + abs(ay)
                l1 = l1 + abs(az)
                sc = half / l1
                u = ax * sc
                u = u + row_off
                u = u - np.float32(math.copysign(c, az))
                v = ay * sc
                v = v + half
                ok = (u >= zero) & (u < u_max) & (v >= zero) & (v < v_max)
                uc = u if ok else zero
                vc = v if ok else zero
                ibuf[1, j] = int(uc) * side + int(vc) if ok else -1
                # Diamond angles of both entry pairs the roll may read (the cell's direction picks one).
                diam[0, j] = _diamond_or_cut(-r00, r01)
                diam[1, j] = _diamond_or_cut(-r10, r11)
            if n_bad:
                for j in range(m):
                    i = s + j
                    chk = zero
                    for e in (0, 1, 2, 3, 4, 5, 6, 7, 10, 11):
                        x = np.float32(flat[i, e])
                        chk += x - x
                    if chk != zero:
                        return i, n_und
            for t in range(2):
                _sector_codes(diam[t, :m], ibuf[2 + t, :m], bands)
            # Pass 2: word index and roll sector (-1 / -2: near a sector border, helper axis x / y;
            # -3: not a rotation).
            for j in range(m):
                cell = ibuf[1, j]
                e = np.int64(lut2[max(cell, 0)])
                helper = e & 1
                wi = np.int64(vox_row[ibuf[0, j]]) * n_directions + (e >> 1)
                widx[buf, j] = wi
                _prefetch(words, wi)
                k = ibuf[2 + helper, j]
                k = k if k >= 0 else -1 - helper
                sector[buf, j] = k if cell >= 0 else -3
        if ci == 0:
            continue
        # Pass 3, one chunk behind (its words were prefetched a chunk ago): the verdicts.
        s = (ci - 1) * chunk
        m = min(chunk, n - s)
        buf = (ci - 1) % 2
        for j in range(m):
            w = np.int64(words[widx[buf, j]])
            k = sector[buf, j]
            if k >= 0:
                out[s + j] = ((w >> k) & 1) != 0
                continue
            i = s + j
            b = -1
            if k == -3:
                pass
            elif w == 0:  # every roll sector of the direction is unreachable
                b = 0
            else:  # near a sector border: decided when the bits on both sides agree
                if k == -1:
                    t = math.atan2(np.float64(np.float32(flat[i, 1])), np.float64(np.float32(flat[i, 0])))
                else:
                    t = math.atan2(np.float64(np.float32(flat[i, 5])), np.float64(np.float32(flat[i, 4])))
                b = _word_bit(w, t, pi32, scale32)
            if b < 0:
                undecided[n_und] = i
                n_und += 1
            else:
                out[i] = b != 0
    return -1, n_und


@njit(**_JIT)
def capability(points: np.ndarray, origin: np.ndarray, inv_res: float, shape: np.ndarray, strides: np.ndarray,
               cap: np.ndarray, out: np.ndarray) -> int:
    """Capability of the voxels of points (see ``CapabilityMap.capability``).

    The reference rounds the points to float32 and computes the voxel coordinates in float64 from
    them, truncating toward zero (a value outside int32's range becomes int32's minimum, as the
    x86 cast does), then clamps into the grid; so does this loop.

    Args:
        points: positions, (N, 3) float64 (any strides).
        origin: grid origin, (3,) float64.
        inv_res: 1 / voxel edge.
        shape: grid shape, (3,) int64.
        strides: flat-index strides of the grid axes, (3,) int64.
        cap: capability per voxel, (n_voxels,) float32.
        out: capabilities (written), (N,) float64.

    Returns:
        index of the first point with a non-finite coordinate (-1: none; ``out`` is then incomplete).
    """
    for i in range(points.shape[0]):
        vox = 0
        for a in range(3):
            x = points[i, a]
            if not math.isfinite(x):
                return i
            q = (np.float64(np.float32(x)) - origin[a]) * inv_res
            j = int(q) if -2147483649.0 < q < 2147483648.0 else _INT32_MIN
            j = 0 if j < 0 else (shape[a] - 1 if j > shape[a] - 1 else j)
            vox += j * strides[a]
        out[i] = cap[vox]
    return -1
