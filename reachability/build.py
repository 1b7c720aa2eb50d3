r"""Offline builder of reachability / capability maps: ``python -m reachability.build``.

Forward sampling (Zacharias et al. 2007): draw configurations uniformly inside the joint limits,
compute the TCP pose of each in numpy batches (:class:`~reachability.kinematics.BatchChainFK`),
drop those where an arm link enters the body (:class:`~reachability.collision.BodyModel`), and
set the bit of the pose's voxel and orientation bin.

Waist copies
------------
Uniform sampling leaves rare bins empty: with 40 M samples about 15 % of the probability mass
of TORO's TCP poses still falls into bins no sample hit (Good-Turing estimate), so poses of fresh
random configurations would be "unreachable" that often. More samples are the only cure, and
the first joint (TORO's waist, a rotation of the whole arm about the pelvis z axis) makes them
cheap: each configuration of the later joints is combined with ``copies`` independent uniform
angles of the first joint. Every sample is still uniform in the joint box; the expensive part,
the FK of the later joints and their collisions with the torso, head and the other arm (which
turn with the waist), is computed once per configuration, and only the few configurations that
can reach the pelvis or legs at some waist angle (a cylindrical bounding test) are checked per
copy.

Determinism
-----------
Chunk ``c`` draws from ``SeedSequence(seed, spawn_key=(c,))`` and the map is the OR over all
chunks, so the result depends on the seed and the settings, not on the number of worker processes.

IK completion (optional, ``--ik-fill N``)
-----------------------------------------
After sampling, up to N empty bins that are surrounded by reachable ones (holes left by the
finite sampling, see :func:`ik_complete`) are tried with pinocchio IK; it costs milliseconds per
bin, so the shipped map (whose 1000 M samples already cover 99 % of the pose mass) does without.

Staggered grid
--------------
Every sample is binned twice: into the primary grid and into the staggered one (voxels shifted by
half a voxel, :func:`~reachability.orientations.staggered_directions`, roll sectors shifted by
half a sector; see ``reachability.maps``). The staggered grid's sectors are counted as 12 and
stored as pairs of 24 (its bits ``2j - 1`` and ``2j`` (mod 24) are both those of shifted sector
``j``), so that it is queried as an ordinary 24-sector set.

The map's coverage is checked at the end: the fraction of TCP poses of fresh collision-free
random configurations (a seed stream the build never uses) that the map reports reachable; it is
printed and stored in ``build_info["coverage"]``.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from reachability.collision import BodyModel, body_model_from_mjcf
from reachability.ik import ChainIK
from reachability.kinematics import BatchChainFK, Chain
from reachability.maps import MANIPULATION_CHAIN, CapabilityMap, file_sha256, shipped_map_path, toro_model_path
from reachability.orientations import N_DIRECTIONS, N_ROLLS, OrientationSet, staggered_directions

#: TORO defaults for the body model: the right arm's links, and the rest of the body (legs in the
#: ``stand`` posture, the left arm hanging as in ``stand``).
TORO_LINKS = ("r_upperarm_rot_link", "r_forearm_rot_link", "r_hand")
TORO_OBSTACLES = (
    "pelvis", "torso", "head",
    "r_thigh_rot_link", "r_knee_link", "r_foot", "l_thigh_rot_link", "l_knee_link", "l_foot",
    "l_upperarm_rot_link", "l_forearm_rot_link", "l_hand",
)
#: Samples of the shipped map (see the module docstring and the README for the build time).
DEFAULT_SAMPLES = 1_000_000_000
DEFAULT_COPIES = 32
_COVERAGE_SAMPLES = 200_000
_COVERAGE_KEY = 2**31 - 1  # spawn key of the coverage check's seed stream, never a chunk index


@dataclass
class BuildSettings:
    """Settings of a map build (stored in the map file's ``build_info``).

    Attributes:
        resolution: voxel edge, [m].
        samples: number of sampled configurations (rounded up to whole chunks).
        copies: angles of the first joint per configuration of the later joints (>= 1).
        seed: seed of the sampling.
        margin: clearance required between arm and body, [m].
        chunk: configurations of the later joints per chunk (times ``copies`` poses).
        n_directions: approach directions of the orientation set.
        n_rolls: roll bins per direction.
        min_hits: samples a bin needs to count as reachable (1: any; more drops the thinly hit
            bins at the workspace's boundary, where only a sliver of the bin is reachable).
        ik_fill: at most this many empty bins are tried with IK after sampling (0: none); see
            :func:`ik_complete`.
        ik_fill_neighbours: an empty bin is a candidate when at least this many of the 6 voxels
            next to it have the same orientation bin set.
        stagger: also build the staggered grid (see the module docstring); ``min_hits`` applies
            to both grids, IK completion to the primary one.
    """

    resolution: float = 0.05
    samples: int = DEFAULT_SAMPLES
    copies: int = DEFAULT_COPIES
    seed: int = 0
    margin: float = 0.0
    chunk: int = 4096
    n_directions: int = N_DIRECTIONS
    n_rolls: int = N_ROLLS
    min_hits: int = 1
    ik_fill: int = 0
    ik_fill_neighbours: int = 4
    stagger: bool = True

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise ValueError(f"resolution must be positive, got {self.resolution}")
        if self.samples < 1 or self.copies < 1 or self.chunk < 1:
            raise ValueError("samples, copies and chunk must be positive")
        if self.ik_fill < 0 or not 1 <= self.ik_fill_neighbours <= 6:
            raise ValueError("ik_fill must be >= 0 and ik_fill_neighbours in [1, 6]")
        if not 1 <= self.min_hits <= 255:
            raise ValueError(f"min_hits must be in [1, 255], got {self.min_hits}")
        if self.margin < 0:
            raise ValueError(f"margin must be >= 0, got {self.margin}")

    @property
    def n_chunks(self) -> int:
        """Number of chunks."""
        return max(1, math.ceil(self.samples / (self.chunk * self.copies)))


@dataclass
class _Grid:
    origin: np.ndarray
    shape: tuple[int, int, int]
    resolution: float

    @classmethod
    def around(cls, kin: BatchChainFK, resolution: float) -> _Grid:
        # The reach ball bounds every TCP position; one extra voxel on each side keeps rounding
        # inside. Corners on multiples of the resolution make grids of equal resolution align.
        c, r = kin.reach_bound()
        lo = np.floor((c - r) / resolution) * resolution - resolution
        hi = np.ceil((c + r) / resolution) * resolution + resolution
        shape = tuple(int(round(v)) for v in (hi - lo) / resolution)
        return cls(lo, shape, resolution)

    def staggered(self) -> _Grid:
        """The grid shifted by half a voxel along x, y and z (one voxel more per axis, covering this one)."""
        return _Grid(self.origin - 0.5 * self.resolution, tuple(v + 1 for v in self.shape), self.resolution)

    @property
    def strides(self) -> tuple[int, int, int]:
        """Flat-index strides of the axes."""
        return (self.shape[1] * self.shape[2], self.shape[2], 1)


@dataclass
class _Binning:
    """One grid of the map: the flat (voxel, orientation) bin of TCP samples.

    Attributes:
        grid: the voxels.
        orientations: the orientation set the map's queries use.
        paired_rolls: the staggered grid's rolls: ``orientations`` has 2 m sectors, a sample counts
            in shifted sector ``j = ((k + 1) // 2) mod m`` of its sector k, and the map sets bits
            ``2j - 1`` and ``2j`` (see the module docstring).
    """

    grid: _Grid
    orientations: OrientationSet
    paired_rolls: bool = False

    @property
    def n_rolls(self) -> int:
        """Roll sectors counted per direction."""
        return self.orientations.n_rolls // 2 if self.paired_rolls else self.orientations.n_rolls

    @property
    def bins_per_voxel(self) -> int:
        """Orientation bins counted per voxel."""
        return self.orientations.n_directions * self.n_rolls

    @property
    def size(self) -> int:
        """Number of (voxel, orientation) bins counted."""
        return int(np.prod(self.grid.shape)) * self.bins_per_voxel

    def flat_bins(self, entries: dict) -> np.ndarray:
        """Flat (voxel, orientation) index (N,) int64 of TCP samples given by their entries."""
        g = self.grid
        vox = None
        for a in range(3):
            i = ((entries[("p", a)] - g.origin[a]) * (1.0 / g.resolution)).astype(np.int64)
            np.clip(i, 0, g.shape[a] - 1, out=i)
            vox = i * g.strides[a] if vox is None else vox + i * g.strides[a]
        d, k = self.orientations.direction_roll(
            (entries[(0, 2)], entries[(1, 2)], entries[(2, 2)]),
            entries[(0, 0)], entries[(0, 1)], entries[(1, 0)], entries[(1, 1)],
        )
        if self.paired_rolls:
            k = (k + 1) // 2
            k[k == self.n_rolls] = 0
        return (vox * self.orientations.n_directions + d) * self.n_rolls + k

    def map_bits(self, hits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The map's bits of this grid from the counted ones, cropped to the occupied voxels (with an
        empty border voxel where the grid allows).

        Args:
            hits: which bins were hit, (size,) bool.

        Returns:
            ``(origin, bits)``: lower corner (3,) [m] and bits (nx, ny, nz, orientations.size) bool.
        """
        g = self.grid
        bits = hits.reshape(*g.shape, self.bins_per_voxel)
        occ = np.argwhere(bits.any(axis=3))
        if occ.size == 0:
            raise RuntimeError("no collision-free sample: check the chain, the limits and the body model")
        lo = np.maximum(occ.min(axis=0) - 1, 0)
        hi = np.minimum(occ.max(axis=0) + 2, g.shape)
        bits = bits[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
        if self.paired_rolls:
            m = self.n_rolls
            b = bits.reshape(*bits.shape[:3], self.orientations.n_directions, m)
            out = np.empty((*b.shape[:4], 2 * m), dtype=bool)
            out[..., 0::2] = b  # bit 2j
            out[..., 1::2] = np.roll(b, -1, axis=4)  # bit 2j + 1 belongs to shifted sector j + 1
            bits = out.reshape(*bits.shape[:3], self.orientations.size)
        return g.origin + lo * g.resolution, np.ascontiguousarray(bits)


@dataclass
class _Sampler:
    """Everything a worker needs (plain numpy objects, so it pickles and forks cheaply)."""

    kin: BatchChainFK
    body: BodyModel
    binnings: tuple[_Binning, ...]
    settings: BuildSettings
    dtype: type = np.float32

    def poses(self, rng: np.random.Generator, n: int, copies: int) -> tuple[dict, np.ndarray]:
        """Collision-free TCP samples: rotation entries and positions (see :meth:`flat_bins`).

        Returns:
            ``(entries, valid)``: ``entries`` maps (i, j) of R and ("p", i) of p to arrays
            (copies * n,), ``valid`` (copies * n,) bool.
        """
        kin, body, dt = self.kin, self.body, self.dtype
        q_rest = rng.uniform(kin.lower[1:], kin.upper[1:], size=(n, kin.nq - 1))
        q0 = rng.uniform(kin.lower[0], kin.upper[0], size=(copies, n))
        rel = kin.joint_frames(q_rest, dt, first=1)  # joints 1.. in the first joint's frame
        eye = (np.broadcast_to(np.eye(3, dtype=dt)[:, :, None], (3, 3, n)), np.zeros((3, n), dtype=dt))
        frames = [eye, *rel]
        bad = np.broadcast_to(body.collides(frames, "moving"), (copies, n)).copy()
        rot_t, pos_t = kin.tip_from_frame(*rel[-1])
        j0 = [[e if isinstance(e, float) else e.reshape(copies, n) for e in row] for row in kin.first_joint(q0, dt)]
        origin0 = kin.first_origin.astype(dt)

        def mul(i: int, col: np.ndarray) -> np.ndarray:
            """Row i of the first joint's rotation times (3, n) vectors col: (copies, n)."""
            acc = np.zeros((copies, n), dtype=dt)
            for k in range(3):
                e = j0[i][k]
                if isinstance(e, float) and e == 0.0:
                    continue
                acc = acc + e * col[k][None]
            return acc

        entries = {(i, j): mul(i, rot_t[:, j]) for (i, j) in ((0, 2), (1, 2), (2, 2), (0, 0), (0, 1), (1, 0), (1, 1))}
        for i in range(3):
            entries[("p", i)] = mul(i, pos_t) + origin0[i]

        # Links near the pelvis or legs: test those configurations at every one of their angles.
        cand = np.flatnonzero(body.may_touch_base(frames, kin.first_origin, kin.first_rotation, kin.axes[0]) & ~bad[0])
        if cand.size:
            sub = [[e if isinstance(e, float) else e[:, cand] for e in row] for row in j0]
            base_frames: list = [None] * kin.nq
            for a in {lk.anchor for lk in body.links}:
                r, p = frames[a]  # in the first joint's frame
                r, p = r[:, :, cand], p[:, cand]
                rb = np.empty((3, 3, copies, cand.size), dtype=dt)
                pb = np.empty((3, copies, cand.size), dtype=dt)
                for i in range(3):
                    for j in range(3):
                        rb[i, j] = sum(sub[i][k] * r[k, j][None] for k in range(3))
                    pb[i] = sum(sub[i][k] * p[k][None] for k in range(3)) + origin0[i]
                base_frames[a] = (rb.reshape(3, 3, -1), pb.reshape(3, -1))
            bad[:, cand] |= body.collides(base_frames, "base").reshape(copies, cand.size)
        return {k: v.ravel() for k, v in entries.items()}, ~bad.ravel()

    def run_chunks(self, chunks: list[int], on_chunk: Callable[[], None] | None = None) -> list[np.ndarray]:
        """The bins hit by the samples of ``chunks``, one (binning.size,) array per binning.

        Returns:
            bool hits when ``settings.min_hits == 1``, else uint8 hit counts saturating at 255
            (several hits of one bin within one chunk count once: they matter only for bins hit
            often anyway).
        """
        s = self.settings
        counting = s.min_hits > 1
        hits = [np.zeros(b.size, dtype=np.uint8 if counting else bool) for b in self.binnings]
        for c in chunks:
            rng = np.random.default_rng(np.random.SeedSequence(s.seed, spawn_key=(c,)))
            entries, valid = self.poses(rng, s.chunk, s.copies)
            entries = {k: v[valid] for k, v in entries.items()}
            for b, hit in zip(self.binnings, hits, strict=True):
                idx = b.flat_bins(entries)
                if counting:
                    cnt = hit[idx]
                    hit[idx] = cnt + (cnt < 255)
                else:
                    hit[idx] = True
            if on_chunk is not None:
                on_chunk()
        return hits


def _merge_all(total: list[np.ndarray] | None, part: list[np.ndarray], counting: bool) -> list[np.ndarray]:
    """Combines two workers' results, binning by binning (see :func:`_merge`)."""
    if total is None:
        return part
    return [_merge(t, p, counting) for t, p in zip(total, part, strict=True)]


def _merge(total: np.ndarray, part: np.ndarray, counting: bool) -> np.ndarray:
    """Combines the results of two workers: saturating sum of counts, or OR of packed bits."""
    if not counting:
        return np.bitwise_or(total, part, out=total)
    step = 1 << 24  # in slices: a uint16 copy of 300 M counts would double the memory
    for a in range(0, total.size, step):
        total[a : a + step] = np.minimum(total[a : a + step].astype(np.uint16) + part[a : a + step], 255)
    return total


def _worker(sampler: _Sampler, chunks: list[int], counter, results) -> None:
    def tick() -> None:
        with counter.get_lock():
            counter.value += 1

    out = sampler.run_chunks(chunks, tick)
    results.put([h if h.dtype == np.uint8 else np.packbits(h) for h in out])


def build_map(
    model: pin.Model,
    chain: Chain,
    model_path: str | Path,
    link_bodies: tuple[str, ...] = TORO_LINKS,
    obstacle_bodies: tuple[str, ...] = TORO_OBSTACLES,
    settings: BuildSettings | None = None,
    workers: int = 1,
    q_ref: np.ndarray | None = None,
    progress: bool = True,
) -> CapabilityMap:
    """Builds the reachability / capability map of ``chain`` by forward sampling.

    Args:
        model: pinocchio model built from ``model_path`` (``pinocchio.buildModelFromMJCF``;
            joints outside the chain, fingers included, are ignored by the kinematics and posed
            at ``q_ref`` in the body model).
        chain: the joints, base frame and tip frame.
        model_path: the MJCF file (collision geoms, and the hash stored in the map).
        link_bodies: chain bodies covered by spheres, base to tip.
        obstacle_bodies: bodies the links must not enter.
        settings: resolution, number of samples, seed, ...; None: :class:`BuildSettings` defaults.
        workers: processes that sample in parallel (the result does not depend on it).
        q_ref: posture of the joints outside the chain (model.nq,); None: ``stand`` or neutral.
        progress: show a tqdm progress bar.

    Returns:
        the map, with settings, timing and coverage in ``build_info``.
    """
    s = settings if settings is not None else BuildSettings()
    t0, cpu0 = time.perf_counter(), _cpu_seconds()
    kin = BatchChainFK(model, chain)
    body = body_model_from_mjcf(str(model_path), model, kin, link_bodies, obstacle_bodies, q_ref, s.margin)
    orient = OrientationSet.default(s.n_directions, s.n_rolls)
    grid = _Grid.around(kin, s.resolution)
    binnings = [_Binning(grid, orient)]
    if s.stagger:
        binnings.append(_Binning(grid.staggered(), OrientationSet.from_directions(
            staggered_directions(s.n_directions), 2 * s.n_rolls), paired_rolls=True))
    sampler = _Sampler(kin, body, tuple(binnings), s)
    chunks = list(range(s.n_chunks))
    workers = max(1, min(int(workers), len(chunks)))
    bar = tqdm(total=len(chunks), desc="sampling", unit="chunk", disable=not progress, file=sys.stderr)
    counting = s.min_hits > 1
    if workers == 1:
        merged = sampler.run_chunks(chunks, lambda: bar.update(1))
    else:
        ctx = mp.get_context("fork")
        counter = ctx.Value("q", 0)
        results = ctx.Queue()
        procs = [ctx.Process(target=_worker, args=(sampler, chunks[w::workers], counter, results), daemon=True)
                 for w in range(workers)]
        for p in procs:
            p.start()
        merged, got = None, 0
        while got < workers:
            try:
                part = results.get(timeout=0.2)
            except Exception:  # queue.Empty: nothing finished yet, refresh the bar
                part = None
                if not any(p.is_alive() for p in procs) and results.empty():
                    raise RuntimeError("a map build worker died") from None
            if part is not None:
                merged = _merge_all(merged, part, counting)
                got += 1
            bar.update(counter.value - bar.n)
        for p in procs:
            p.join()
        bar.update(counter.value - bar.n)
    bar.close()

    grids = []
    for b, hits in zip(binnings, merged, strict=True):
        if counting:
            hits = hits >= s.min_hits
        elif hits.dtype != bool:  # packed by the workers (flat, big-endian)
            hits = np.unpackbits(hits, count=b.size).view(bool)
        grids.append(b.map_bits(hits))
    del merged, hits
    origin, bits = grids[0]
    fill = None
    if s.ik_fill > 0:
        ik = ChainIK(model, kin, body)
        fill = ik_complete(bits, origin, s.resolution, orient, ik, s.ik_fill, s.ik_fill_neighbours, s.seed,
                           progress)
    info = {
        "settings": asdict(s),
        "samples": s.n_chunks * s.chunk * s.copies,
        "links": list(link_bodies),
        "obstacles": list(obstacle_bodies),
        "workers": workers,
        "ik_fill": fill,
        "build_seconds": None,
    }
    sha, name = file_sha256(model_path), Path(model_path).name
    stagger = None
    if s.stagger:
        stagger = CapabilityMap.from_bits(grids[1][0], s.resolution, grids[1][1], binnings[1].orientations, chain,
                                          sha, name)
    cmap = CapabilityMap.from_bits(origin, s.resolution, bits, orient, chain, sha, name, info, stagger)
    cmap.build_info["build_seconds"] = round(time.perf_counter() - t0, 2)
    parent, children = _cpu_seconds() - cpu0
    cmap.build_info["build_cpu_seconds"] = {"main": round(float(parent), 2), "workers": round(float(children), 2)}
    # On free cores the workers run side by side and the main process's own work (setup, merging,
    # the coverage check) runs alone: the wall-clock time the build would take on `workers` idle
    # cores, from CPU times that do not depend on the machine's load.
    cmap.build_info["build_seconds_idle_cores"] = round(float(parent + children / max(workers, 1)), 2)
    both, primary = coverage(cmap, sampler)
    cmap.build_info["coverage"] = round(float(both), 5)
    cmap.build_info["coverage_primary_grid"] = round(float(primary), 5)
    return cmap


def _cpu_seconds() -> np.ndarray:
    """CPU time (2,) of this process and of its finished (joined) children, [s]: what a build costs on a
    shared machine, where its wall-clock time depends on the other processes."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return np.array([me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime])


def ik_complete(
    bits: np.ndarray,
    origin: np.ndarray,
    resolution: float,
    orientations: OrientationSet,
    ik: ChainIK,
    max_bins: int,
    min_neighbours: int = 4,
    seed: int = 0,
    progress: bool = False,
) -> dict:
    """Completes a sampled map by IK: sets empty bins that IK reaches (in place).

    Forward sampling misses bins of low probability; inside the workspace these show as holes:
    an empty bin whose orientation is reachable in most of the 6 neighbouring voxels. Those
    candidates (the most surrounded first, ties in grid order) are tried with IK at the voxel
    centre and the bin's representative orientation; a collision-free solution sets the bin.

    Args:
        bits: the map's bits, (nx, ny, nz, n_orientations) bool, modified in place.
        origin: lower corner of voxel (0, 0, 0), (3,), [m].
        resolution: voxel edge, [m].
        orientations: the orientation set.
        ik: the chain's IK (with its body model).
        max_bins: most candidates to try.
        min_neighbours: set neighbours a candidate needs (1-6).
        seed: seed of the IK restarts.
        progress: show a progress bar.

    Returns:
        ``{"candidates": ..., "tried": ..., "solved": ...}``.
    """
    count = np.zeros(bits.shape, dtype=np.uint8)
    for axis in range(3):
        for shift in (1, -1):
            src = [slice(None)] * 4
            dst = [slice(None)] * 4
            src[axis] = slice(0, -1) if shift == 1 else slice(1, None)
            dst[axis] = slice(1, None) if shift == 1 else slice(0, -1)
            count[tuple(dst)] += bits[tuple(src)]
    count[bits] = 0
    cand = np.flatnonzero(count.ravel() >= min_neighbours)
    n_cand = int(cand.size)
    if n_cand > max_bins:
        # Most surrounded first; a stable sort keeps grid order among equals (deterministic).
        order = np.argsort(-count.ravel()[cand].astype(np.int16), kind="stable")
        cand = cand[order[:max_bins]]
    del count
    rotations = orientations.rotations()
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_COVERAGE_KEY - 1,)))
    idx = np.unravel_index(cand, bits.shape)
    solved = 0
    for i, j, k, o in tqdm(zip(*idx, strict=True), total=len(cand), desc="IK completion", disable=not progress,
                           file=sys.stderr):
        target = np.eye(4)
        target[:3, :3] = rotations[o]
        target[:3, 3] = origin + (np.array([i, j, k]) + 0.5) * resolution
        if ik.solve(target, rng) is not None:
            bits[i, j, k, o] = True
            solved += 1
    return {"candidates": n_cand, "tried": int(len(cand)), "solved": solved}


def coverage(cmap: CapabilityMap, sampler: _Sampler, n: int = _COVERAGE_SAMPLES) -> np.ndarray:
    """Fraction of fresh collision-free random TCP poses that ``cmap`` reports reachable: (2,), by
    the map (both grids) and by its primary grid alone."""
    rng = np.random.default_rng(np.random.SeedSequence(sampler.settings.seed, spawn_key=(_COVERAGE_KEY,)))
    entries, valid = sampler.poses(rng, n, 1)
    # The sampler keeps only the pose entries the map reads; the others stay 0 (not a rotation,
    # but the query never looks at them).
    poses = np.zeros((int(valid.sum()), 4, 4))
    for key, v in entries.items():
        i, j = (key[1], 3) if key[0] == "p" else key
        poses[:, i, j] = v[valid]
    poses[:, 3, 3] = 1.0
    if not len(poses):
        return np.zeros(2)
    by_grid = cmap.grid_verdicts(poses)
    return np.array([by_grid.all(axis=1).mean(), by_grid[:, 0].mean()])


def _parser() -> argparse.ArgumentParser:
    d = BuildSettings()
    p = argparse.ArgumentParser(
        prog="python -m reachability.build",
        description="Build the reachability/capability map of a chain by forward sampling (default: TORO's "
        "waist + right arm, TCP r_hand_tcp in the pelvis frame) and write it as one .npz.",
    )
    p.add_argument("--model", type=Path, default=None, help="MJCF file (default: the TORO model in toro_assets)")
    p.add_argument("--out", type=Path, default=None, help="output .npz (default: the shipped map in assets/maps/)")
    p.add_argument("--joints", nargs="+", default=list(MANIPULATION_CHAIN.joints), help="chain joints, base to tip")
    p.add_argument("--base", default=MANIPULATION_CHAIN.base, help="base frame (body) of the map")
    p.add_argument("--tip", default=MANIPULATION_CHAIN.tip, help="tip frame (site) of the map")
    p.add_argument("--links", nargs="+", default=list(TORO_LINKS), help="chain bodies covered by spheres")
    p.add_argument("--obstacles", nargs="+", default=list(TORO_OBSTACLES), help="bodies the links must not enter")
    p.add_argument("--resolution", type=float, default=d.resolution, help="voxel edge [m]")
    p.add_argument("--samples", type=float, default=d.samples, help="sampled configurations")
    p.add_argument("--copies", type=int, default=d.copies, help="first-joint angles per configuration")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--margin", type=float, default=d.margin, help="arm-body clearance [m]")
    p.add_argument("--min-hits", type=int, default=d.min_hits, help="samples a bin needs to count as reachable")
    p.add_argument("--ik-fill", type=int, default=d.ik_fill,
                   help="empty bins surrounded by reachable ones to try with IK after sampling (0: none)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="sampling processes")
    p.add_argument("--plots", type=Path, default=None, help="also write the PNG pictures into this folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    """The CLI; returns the exit status."""
    args = _parser().parse_args(argv)
    model_path = args.model if args.model is not None else toro_model_path()
    chain = Chain(tuple(args.joints), args.base, args.tip)
    out = args.out if args.out is not None else shipped_map_path()
    settings = BuildSettings(
        resolution=args.resolution, samples=int(args.samples), copies=args.copies, seed=args.seed, margin=args.margin,
        min_hits=args.min_hits, ik_fill=args.ik_fill,
    )
    model = pin.buildModelFromMJCF(str(model_path))
    cmap = build_map(model, chain, model_path, tuple(args.links), tuple(args.obstacles), settings,
                     workers=args.workers, progress=not args.quiet)
    path = cmap.save(out)
    info = cmap.build_info
    print(json.dumps({
        "out": str(path),
        "bytes": path.stat().st_size,
        "grid": list(cmap.shape),
        "samples": info["samples"],
        "build_seconds": info["build_seconds"],
        "build_seconds_idle_cores": info["build_seconds_idle_cores"],
        "coverage": info["coverage"],
        "coverage_primary_grid": info["coverage_primary_grid"],
    }))
    if args.plots is not None:
        from reachability.plots import write_figures

        for f in write_figures(cmap, args.plots):
            print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
