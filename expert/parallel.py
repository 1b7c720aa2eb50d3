"""Episodes in this process or on Ray actors, results as they arrive (``--workers`` of
:mod:`expert.evaluate` and :mod:`expert.record`).

A job is ``(key, seed)``: ``make(key)`` builds a runner once per key and worker (an env and an
expert, e.g. one per baseline), and ``runner(seed)`` runs one episode and returns its result.
:func:`run_jobs` runs the jobs in this process, in order, with one worker, and on ``workers`` Ray
actors otherwise (``ActorPool.map_unordered``: each result comes back as soon as its episode
ends). Episodes are repeatable (the expert's IK and RRT run on iteration budgets, the RRT is
seeded per plan, :mod:`controllers.ompl_seeding`), so an episode gives the same result in either
path and in any worker, whatever ran before it there.

Ray: ``ray.init(num_cpus=workers)`` starts Ray on this machine for the run (and stops it after).
With ``RAY_ADDRESS`` set (e.g. ``RAY_ADDRESS=ray://head:10001`` or ``auto`` for a cluster started
with ``ray start``) the actors run on that cluster instead, one CPU each (its workers' niceness is
the cluster's: Ray's default puts them 15 levels below normal). The workers import the
packages from the checkout the driver imported them from (``PYTHONPATH`` in Ray's runtime env):
on a cluster every node needs that checkout at the same path (a shared file system), or
toro-envs installed. Results travel back to the driver, which alone writes files.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Hashable, Iterator, Sequence
from pathlib import Path
from typing import Any

#: Ray's object store when Ray is started here [bytes]: results are rows and single episodes.
OBJECT_STORE_BYTES = 256 * 1024**2

#: Niceness of Ray's workers relative to the driver when Ray is started here (Ray's default: 15).
WORKER_NICENESS = 0

Job = tuple[Hashable, int]
Make = Callable[[Hashable], Callable[[int], Any]]


class EpisodeWorker:
    """Runs jobs with the runner of their key, built by ``make(key)`` when the key changes (the
    previous runner is closed then: one env at a time; jobs come grouped by key)."""

    def __init__(self, make: Make) -> None:
        self._make = make
        self._key: Hashable = None
        self._runner: Callable[[int], Any] | None = None

    def run(self, key: Hashable, seed: int) -> Any:
        if self._runner is None or key != self._key:
            self.close()
            self._key, self._runner = key, self._make(key)
        return self._runner(seed)

    def close(self) -> None:
        """Closes the runner if it has a ``close`` (its env)."""
        if self._runner is not None:
            getattr(self._runner, "close", lambda: None)()
        self._runner = None


def _checkout_root() -> str:
    """The folder the ``expert`` package was imported from (a checkout's root)."""
    return str(Path(__file__).resolve().parents[1])


def _runtime_env() -> dict:
    env_vars = {"PYTHONPATH": os.pathsep.join(p for p in (_checkout_root(), os.environ.get("PYTHONPATH")) if p),
                "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return {"env_vars": env_vars}


def connect(workers: int) -> bool:
    """Connects to Ray: the cluster of ``RAY_ADDRESS``, or a Ray started here with ``workers``
    CPUs. Returns whether this call started it (and so should stop it). A Ray already
    initialized by the caller is used as it is."""
    import ray

    if ray.is_initialized():
        return False
    common = {"runtime_env": _runtime_env(), "include_dashboard": False, "logging_level": logging.WARNING}
    if os.environ.get("RAY_ADDRESS"):
        ray.init(**common)  # ray.init reads RAY_ADDRESS
    else:
        # Ray runs its workers 15 niceness levels below the driver by default (RayConfig
        # worker_niceness); on a machine shared with other work that starves the episodes
        # (2 workers did 0.54x the episodes per hour of one process at a load of 21).
        ray.init(num_cpus=workers, object_store_memory=OBJECT_STORE_BYTES,
                 _system_config={"worker_niceness": WORKER_NICENESS}, **common)
    return True


def run_jobs(make: Make, jobs: Sequence[Job], workers: int = 1) -> Iterator[Any]:
    """The jobs' results: in job order in this process (``workers`` = 1), or as they arrive from
    ``workers`` Ray actors (one CPU each). ``make`` must pickle for Ray (a module-level class or a
    ``functools.partial`` of one).

    Raises:
        ValueError: ``workers`` < 1.
    """
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if not jobs:
        return
    if workers == 1:
        worker = EpisodeWorker(make)
        try:
            for key, seed in jobs:
                yield worker.run(key, seed)
        finally:
            worker.close()
        return
    yield from _ray_jobs(make, jobs, workers)


def _ray_jobs(make: Make, jobs: Sequence[Job], workers: int) -> Iterator[Any]:
    import ray
    from ray.util import ActorPool

    started = connect(workers)
    actor = ray.remote(num_cpus=1)(EpisodeWorker)
    actors = [actor.remote(make) for _ in range(min(workers, len(jobs)))]
    try:
        yield from ActorPool(actors).map_unordered(lambda a, job: a.run.remote(*job), list(jobs))
    finally:
        for a in actors:
            ray.kill(a)
        if started:
            ray.shutdown()
