"""Repeatable OMPL plans: each plan's random numbers come from its own inputs, its budget is iterations.

Two things make an OMPL plan depend on more than its inputs:

* **Seeds.** OMPL draws every random number from ``ompl::RNG`` objects, each seeded when it is
  constructed from one process-wide seed generator. A planner's state sampler, its nearest-neighbour
  structure and a ``PathSimplifier`` are constructed per plan, so their seeds depend on how many
  RNGs the process made before: the same plan comes out differently after other episodes.
  OMPL 2.0's Python bindings bind neither ``StateSpace::setStateSamplerAllocator`` (a sampler of
  one's own for RRT-Connect, which draws from ``SpaceInformation::allocStateSampler``, not from
  the valid-state sampler) nor a seed of ``PathSimplifier``'s generator. ``ou.RNG.setSeed``,
  however, reseeds the seed generator whenever it is called (OMPL's ``RandomNumbers.cpp``, the
  generator's ``setSeed``: after the first seed it logs "Random number generation already
  started. Changing seed now will not lead to deterministic sampling." -- true of the RNGs that
  already exist, which keep their streams -- and reseeds all the same), so every RNG constructed
  after it, in the same order, gets the same seed. :func:`seed_plan` does this right before a
  plan's OMPL objects are made, with a seed computed from the plan's inputs
  (:func:`input_seed`); the plan is then a function of its inputs alone, whatever ran before
  it in the process.
* **The wall clock.** A time budget ends the search at an iteration that depends on the load of
  the machine. :class:`IterationBudget` ends it after a number of termination checks instead
  (RRT-Connect checks once per iteration: one sample, one extension, one connection attempt).

Used by the expert's RRT-Connect (``expert.planning.ChainPlanner``); anything that plans with OMPL
can do the same: ``seed_plan(input_seed(...))``, then construct and ``solve(IterationBudget(n).condition)``.
"""

from __future__ import annotations

import hashlib

import numpy as np
from ompl import base as ob
from ompl import util as ou

#: Largest seed handed to OMPL (seeds are 1 ... this; 0 is not a seed for OMPL).
MAX_SEED = 2**31 - 1


def input_seed(*arrays: np.ndarray | float) -> int:
    """A seed in 1 ... :data:`MAX_SEED` from the exact bytes of a plan's inputs (float64 arrays):
    the same inputs give the same seed in any process, different inputs almost surely differ."""
    digest = hashlib.blake2b(digest_size=8)
    for a in arrays:
        digest.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        digest.update(b"|")  # ([1, 2], [3]) and ([1], [2, 3]) differ
    return int.from_bytes(digest.digest(), "little") % MAX_SEED + 1


def seed_plan(seed: int) -> None:
    """Reseeds OMPL's seed generator, so that the OMPL objects constructed next (planner, sampler,
    simplifier) draw the same numbers whenever this seed is given (see the module docs).

    OMPL's error line about a late seed is kept out of the log for this call only: it is about the
    RNGs that already exist, which the plans made after this call do not use.

    Raises:
        ValueError: ``seed`` outside 1 ... :data:`MAX_SEED`.
    """
    if not (isinstance(seed, int) and 1 <= seed <= MAX_SEED):
        raise ValueError(f"seed must be an integer in 1 ... {MAX_SEED}, got {seed!r}")
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(seed)
    ou.setLogLevel(level)


class IterationBudget:
    """A termination condition (:attr:`condition`) that ends a solve at its ``iterations``-th
    check: a budget of work, not of time, the same on any machine and under any load.

    Attributes:
        iterations: the budget [checks].
        condition: the ``ob.PlannerTerminationCondition`` to give to ``planner.solve``.

    Raises:
        ValueError: ``iterations`` < 1.
    """

    def __init__(self, iterations: int) -> None:
        if not (isinstance(iterations, int) and iterations >= 1):
            raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
        self.iterations = iterations
        count = self._count = [0]

        # The closure holds the counter, not self: a callback that reaches self would make a cycle
        # through OMPL's C++ objects that Python's collector cannot see.
        def spent() -> bool:
            if count[0] >= iterations:
                return True
            count[0] += 1
            return False

        self.condition = ob.PlannerTerminationCondition(spent)

    @property
    def used(self) -> int:
        """Checks that let the solve go on so far (RRT-Connect: iterations run)."""
        return self._count[0]
