"""``TORO/GraspWeights-v0``: the grasp-selection weights of one grasp decision of the expert as an action.

One episode is one grasp decision of the expert on a scene of ``TORO/GraspClutter-v0``, one step
long. The action sets the six weights of :data:`expert.selection.FEATURES` around the paper's:
``w = max(paper + a, 0)`` for ``a`` in [-1, 1]^6 (an action of zeros is the paper's 0.7 / 0.3; an
action that zeroes every weight leaves the paper's, which is no weight vector otherwise). The
observation is a constant (1,) zero: the policy learns one weight vector for every scene, which is
what a weights file holds. The reward is the outcome of the grasp the weights choose, 1 success,
0 failure:

* ``mode="record"`` (default): from a dataset of recorded outcomes (``outcomes``, an ``.npz`` of
  :mod:`expert.outcomes`), scored as :func:`expert.tune_weights.scene_score`; ``reset`` draws a
  recorded scene (from the env's seeded generator). ``info["covered"]``: the record knows the
  outcome of the expert's real choice.
* ``mode="simulate"``: in the full simulation. ``reset`` runs the expert on the scene of a seed
  drawn from ``seeds`` up to its grasp decision (:class:`expert.outcomes.DecisionExpert`), and
  ``step`` ranks the valid grasps by the action's weights, plans the first executable ones as the
  expert does (at most ``ExpertConfig.candidates``) and executes the first found (transit, approach,
  close, lift, hold). A scene with no decision ends at ``reset``'s first ``step`` with reward 0.

Where it lives: in :mod:`expert`, because its episodes are the expert's decisions and its
``simulate`` mode runs the expert; ``toro_envs`` must never import ``expert`` (DESIGN.md), so
``toro_envs.registration`` registers it by the string entry point ``expert.weights_env:GraspWeightsEnv``
that Gymnasium resolves only at ``gymnasium.make``: ``import toro_envs`` registers the id and
imports nothing of ``expert``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from expert.outcomes import DecisionExpert, executed_success, load_records, ranked
from expert.selection import FEATURES, SelectionWeights
from expert.stages import act, plan
from expert.tune_weights import scene_score

#: The dataset ``mode="record"`` reads unless told another.
DEFAULT_OUTCOMES = Path(__file__).resolve().parents[1] / "benchmarks/results/grasp_outcomes/train.npz"
MODES = ("record", "simulate")


def weights_from_action(action) -> SelectionWeights:
    """``max(paper + a, 0)`` (the paper's where that zeroes every weight), ``a`` clipped to [-1, 1].

    Raises:
        ValueError: ``a`` is not of shape (6,) or not finite.
    """
    a = np.asarray(action, dtype=float).reshape(-1)
    if a.shape != (len(FEATURES),):
        raise ValueError(f"the action has one entry per feature ({', '.join(FEATURES)}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):  # NaN passes the clip and the sum test: it read as the paper's weights
        raise ValueError(f"the action contains NaN or inf: {a}")
    a = np.clip(a, -1.0, 1.0)
    w = np.maximum(SelectionWeights().vector() + a, 0.0)
    return SelectionWeights.from_vector(w) if w.sum() > 0 else SelectionWeights()


class GraspWeightsEnv(gym.Env):
    """The expert's grasp decision with the action's weights (module docstring).

    Args:
        mode: "record" or "simulate".
        outcomes: the dataset of ``mode="record"`` (None: :data:`DEFAULT_OUTCOMES`).
        seeds: the scene seeds of ``mode="simulate"`` (None: 0-999).
    """

    metadata = {"render_modes": []}

    def __init__(self, mode: str = "record", outcomes: str | Path | None = None,
                 seeds: list[int] | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"mode={mode!r} is not valid; valid modes: {', '.join(MODES)}")
        self.mode = mode
        self.action_space = spaces.Box(-1.0, 1.0, (len(FEATURES),), dtype=np.float32)
        self.observation_space = spaces.Box(0.0, 1.0, (1,), dtype=np.float32)  # always 0
        self._records, self._expert, self._scene = [], None, None
        if mode == "record":
            path = Path(outcomes) if outcomes is not None else DEFAULT_OUTCOMES
            self._records = load_records(path)[0]
            if not self._records:
                raise ValueError(f"outcomes file {str(path)!r} holds no scenes: record some with "
                                 "python -m expert.record_outcomes")
        else:
            self.seeds = list(range(1000)) if seeds is None else [int(s) for s in seeds]
            if not self.seeds:
                raise ValueError("mode='simulate' needs at least one scene seed")
            self._clutter = gym.make("TORO/GraspClutter-v0", obs_mode="pointcloud", action_mode="wbc_setpoint",
                                     camera_fps=None)
            self._expert = DecisionExpert(self._clutter)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.mode == "record":
            self._scene = self._records[int(self.np_random.integers(len(self._records)))]
            return np.zeros(1, np.float32), {"scene_seed": self._scene.seed}
        scene_seed = self.seeds[int(self.np_random.integers(len(self.seeds)))]
        self._scene = self._expert.decide(scene_seed)
        return np.zeros(1, np.float32), {"scene_seed": scene_seed, "decided": self._scene[0] is not None}

    @property
    def decision(self):
        """``mode="simulate"``: (the :class:`~expert.outcomes.Decision` or None, the episode context)
        that ``reset`` reached; ``mode="record"``: the recorded scene. None after ``step``."""
        return self._scene

    def step(self, action):
        if self._scene is None:
            raise RuntimeError("call reset() before step()")
        weights = weights_from_action(action)
        info = {"weights": weights.vector()}
        if self.mode == "record":
            reward, info["covered"] = scene_score(self._scene, weights)
            info["scene_seed"] = self._scene.seed
        else:
            reward, info["outcome"] = self._simulate(weights)
        self._scene = None
        return np.zeros(1, np.float32), float(reward), True, False, info

    def _simulate(self, weights: SelectionWeights) -> tuple[float, str]:
        """The decision's grasp by ``weights``, planned and executed in the simulation."""
        decision, ctx = self._scene
        if decision is None:
            return 0.0, f"no decision: {ctx.log.failure}"
        order = ranked(decision.valid, decision.features, weights)
        found = plan.plan_grasp(ctx, decision.grasps, dataclasses.replace(decision.selection, order=order),
                                ctx.target)
        if found is None:
            return 0.0, "no executable grasp"
        outcome = act.execute(ctx, found)
        return float(executed_success(ctx, outcome)), outcome

    def close(self) -> None:
        if self._expert is not None:
            self._clutter.close()
