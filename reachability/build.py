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
bin, so the shipped map (whose 400 M samples already cover 99 % of the pose mass) does without.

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
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from reachability.collision import BodyModel, body_model_from_mjcf
from reachability.ik import ChainIK
from reachability.kinematics import BatchChainFK, Chain
from reachability.maps import MANIPULATION_CHAIN, CapabilityMap, file_sha256, shipped_map_path, toro_model_path
from reachability.orientations import N_DIRECTIONS, N_ROLLS, OrientationSet

#: TORO defaults for the body model: the right arm's links, and the rest of the body (legs in the
#: ``stand`` posture, the left arm hanging as in ``stand``).
TORO_LINKS = ("r_upperarm_rot_link", "r_forearm_rot_link", "r_hand")
TORO_OBSTACLES = (
    "pelvis", "torso", "head",
    "r_thigh_rot_link", "r_knee_link", "r_foot", "l_thigh_rot_link", "l_knee_link", "l_foot",
    "l_upperarm_rot_link", "l_forearm_rot_link", "l_hand",
)
#: Samples of the shipped map (see the module docstring; about 2 minutes on 2 cores).
DEFAULT_SAMPLES = 400_000_000
DEFAULT_COPIES = 16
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


@dataclass
class _Sampler:
    """Everything a worker needs (plain numpy objects, so it pickles and forks cheaply)."""

    kin: BatchChainFK
    body: BodyModel
    orientations: OrientationSet
    grid: _Grid
    settings: BuildSettings
    dtype: type = np.float32
    _strides: tuple[int, int, int] = field(init=False)

    def __post_init__(self) -> None:
        s = self.grid.shape
        self._strides = (s[1] * s[2], s[2], 1)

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

    def flat_bins(self, entries: dict) -> np.ndarray:
        """Flat (voxel, orientation) index (N,) int64 of TCP samples given by their entries."""
        g = self.grid
        vox = None
        for a in range(3):
            i = ((entries[("p", a)] - g.origin[a]) * (1.0 / g.resolution)).astype(np.int64)
            np.clip(i, 0, g.shape[a] - 1, out=i)
            vox = i * self._strides[a] if vox is None else vox + i * self._strides[a]
        o = self.orientations.bins_from_entries(
            (entries[(0, 2)], entries[(1, 2)], entries[(2, 2)]),
            entries[(0, 0)], entries[(0, 1)], entries[(1, 0)], entries[(1, 1)],
        )
        return vox * self.orientations.size + o

    def run_chunks(self, chunks: list[int], on_chunk: Callable[[], None] | None = None) -> np.ndarray:
        """The bins hit by the samples of ``chunks``, (n_voxels * n_orientations,).

        Returns:
            bool hits when ``settings.min_hits == 1``, else uint8 hit counts saturating at 255
            (several hits of one bin within one chunk count once: they matter only for bins hit
            often anyway).
        """
        s = self.settings
        size = int(np.prod(self.grid.shape)) * self.orientations.size
        counting = s.min_hits > 1
        hit = np.zeros(size, dtype=np.uint8 if counting else bool)
        for c in chunks:
            rng = np.random.default_rng(np.random.SeedSequence(s.seed, spawn_key=(c,)))
            entries, valid = self.poses(rng, s.chunk, s.copies)
            idx = self.flat_bins(entries)[valid]
            if counting:
                cnt = hit[idx]
                hit[idx] = cnt + (cnt < 255)
            else:
                hit[idx] = True
            if on_chunk is not None:
                on_chunk()
        return hit


def _merge(total: np.ndarray | None, part: np.ndarray, counting: bool) -> np.ndarray:
    """Combines the results of two workers: saturating sum of counts, or OR of packed bits."""
    if total is None:
        return part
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
    results.put(out if out.dtype == np.uint8 else np.packbits(out))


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
    t0 = time.perf_counter()
    kin = BatchChainFK(model, chain)
    body = body_model_from_mjcf(str(model_path), model, kin, link_bodies, obstacle_bodies, q_ref, s.margin)
    orient = OrientationSet.default(s.n_directions, s.n_rolls)
    sampler = _Sampler(kin, body, orient, _Grid.around(kin, s.resolution), s)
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
                merged = _merge(merged, part, counting)
                got += 1
            bar.update(counter.value - bar.n)
        for p in procs:
            p.join()
        bar.update(counter.value - bar.n)
    bar.close()

    g = sampler.grid
    n_bins = int(np.prod(g.shape)) * orient.size
    if counting:
        bits_flat = merged >= s.min_hits
    elif merged.dtype == bool:
        bits_flat = merged
    else:  # packed by the workers (flat, big-endian)
        bits_flat = np.unpackbits(merged, count=n_bins).view(bool)
    del merged
    bits_flat = bits_flat.reshape(*g.shape, orient.size)
    occ = np.argwhere(bits_flat.any(axis=3))
    if occ.size == 0:
        raise RuntimeError("no collision-free sample: check the chain, the limits and the body model")
    lo = np.maximum(occ.min(axis=0) - 1, 0)
    hi = np.minimum(occ.max(axis=0) + 2, g.shape)
    bits = bits_flat[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    origin = g.origin + lo * g.resolution
    fill = None
    if s.ik_fill > 0:
        ik = ChainIK(model, kin, body)
        bits = np.ascontiguousarray(bits)
        fill = ik_complete(bits, origin, g.resolution, orient, ik, s.ik_fill, s.ik_fill_neighbours, s.seed,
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
    cmap = CapabilityMap.from_bits(
        origin, g.resolution, bits, orient, chain, file_sha256(model_path), Path(model_path).name, info,
    )
    cmap.build_info["build_seconds"] = round(time.perf_counter() - t0, 2)
    cmap.build_info["coverage"] = round(float(coverage(cmap, sampler)), 5)
    return cmap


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


def coverage(cmap: CapabilityMap, sampler: _Sampler, n: int = _COVERAGE_SAMPLES) -> float:
    """Fraction of fresh collision-free random TCP poses that ``cmap`` reports reachable."""
    rng = np.random.default_rng(np.random.SeedSequence(sampler.settings.seed, spawn_key=(_COVERAGE_KEY,)))
    entries, valid = sampler.poses(rng, n, 1)
    # The sampler keeps only the pose entries the map reads; the others stay 0 (not a rotation,
    # but the query never looks at them).
    poses = np.zeros((int(valid.sum()), 4, 4))
    for key, v in entries.items():
        i, j = (key[1], 3) if key[0] == "p" else key
        poses[:, i, j] = v[valid]
    poses[:, 3, 3] = 1.0
    return float(cmap.is_reachable(poses).mean()) if len(poses) else 0.0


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
        "coverage": info["coverage"],
    }))
    if args.plots is not None:
        from reachability.plots import write_figures

        for f in write_figures(cmap, args.plots):
            print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
