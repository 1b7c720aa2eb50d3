"""Grasp-selection weights scored on recorded outcomes (:mod:`expert.outcomes`), tuned with Optuna.

**The score of a weight vector on a recorded scene** is the outcome (1 success, 0 failure) of the
candidate it ranks first among the executed ones: the scene's valid grasps are ranked by
``weights.quality`` (ties: the lower grasp index first, as :func:`expert.selection.select_grasps`
breaks them), grasps planned and found not executable are passed over (the expert passes over them
too), and so are grasps never tried (not recorded); the first executed grasp's outcome is the
score. A scene without a grasp decision, or without an executed grasp, scores 0 for every weight
vector (the expert fails there whatever it weighs). ``covered`` says whether the ranking's first
grasp not known to be inexecutable was executed, i.e. whether the record knows the outcome the
expert would really get (only the end-to-end run knows it otherwise).

    python -m expert.tune_weights --train TRAIN.npz --heldout HELDOUT.npz --episodes 2000 \\
        --sampler tpe --seed 0 --out expert/weights/optuna_tpe.json

One Optuna trial scores a weight vector on every training scene, so a budget of ``--episodes``
scene evaluations is ``episodes // len(train)`` trials (the SB3 tuner of
``train/train_grasp_weights.py`` gets the same number of episodes of ``TORO/GraspWeights-v0``).
The first trial is the paper's weights (``enqueue_trial``); the weights written are those of
:func:`best_weights` (of the best-scoring trials, the nearest the paper's).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from expert.outcomes import SceneRecord, load_records, ranked
from expert.selection import FEATURES, SelectionWeights
from toro_envs.provenance import provenance

#: Optuna's samplers by name.
SAMPLERS = ("tpe", "cmaes")


def ranking(record: SceneRecord, weights: SelectionWeights) -> np.ndarray:
    """Positions (into the record's arrays) of its valid grasps, best first by ``weights``; ties:
    the lower position, which is the lower grasp index (``SceneRecord.grasp_index`` is ascending)."""
    feats = {f: record.features[:, k] for k, f in enumerate(FEATURES)}
    return ranked(np.ones(len(record.grasp_index), bool), feats, weights)


def scene_score(record: SceneRecord, weights: SelectionWeights) -> tuple[float, bool]:
    """(score, covered) of ``weights`` on one scene (module docstring)."""
    if record.status != "decided":
        return 0.0, True
    covered = None
    for i in ranking(record, weights):
        if record.executable[i] == 0:
            continue
        if covered is None:
            covered = bool(record.success[i] >= 0)
        if record.success[i] >= 0:
            return float(record.success[i]), covered
    return 0.0, True if covered is None else covered


def score(records: list[SceneRecord], weights: SelectionWeights) -> dict:
    """Mean score (success rate) of ``weights`` over the scenes, the covered fraction, the count."""
    pairs = [scene_score(r, weights) for r in records]
    s = np.array([p[0] for p in pairs])
    return {"score": float(s.mean()) if len(s) else 0.0, "covered": float(np.mean([p[1] for p in pairs])) if pairs
            else 0.0, "scenes": len(records), "successes": int(s.sum())}


def outcome_spread(records: list[SceneRecord]) -> dict:
    """How often the grasp choice can change the outcome: scenes with at least two executed
    candidates, and those among them whose executed candidates differ in outcome; the best any
    weights could do on the record (a success executed) against the paper's weights."""
    decided = [r for r in records if r.status == "decided"]
    multi = [r for r in decided if int((r.success >= 0).sum()) >= 2]
    differ = [r for r in multi if len(set(r.success[r.success >= 0].tolist())) > 1]
    oracle = sum(int((r.success == 1).any()) for r in records)
    return {"scenes": len(records), "decided": len(decided), "two_or_more_executed": len(multi),
            "outcomes_differ": len(differ), "oracle_successes": oracle,
            "paper_successes": score(records, SelectionWeights())["successes"]}


def tune_optuna(records: list[SceneRecord], trials: int, sampler: str = "tpe", seed: int = 0):
    """Optuna over the six weights in [0, 1] (each trial: the mean score on ``records``); the
    study, its first trial the paper's weights."""
    import optuna

    if sampler not in SAMPLERS:
        raise ValueError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    made = optuna.samplers.TPESampler(seed=seed) if sampler == "tpe" else optuna.samplers.CmaEsSampler(seed=seed)
    study = optuna.create_study(direction="maximize", sampler=made)
    study.enqueue_trial(dict(zip(FEATURES, SelectionWeights().vector().tolist(), strict=True)))

    def objective(trial) -> float:
        w = np.array([trial.suggest_float(f, 0.0, 1.0) for f in FEATURES])
        if w.sum() <= 0:
            return 0.0  # all zero is not a weight vector (SelectionWeights refuses it)
        return score(records, SelectionWeights.from_vector(w))["score"]

    study.optimize(objective, n_trials=trials)
    return study


def best_weights(study) -> tuple[SelectionWeights, int]:
    """Of the trials with the best score, the one nearest the paper's weights (both scaled to sum
    1, the ranking does not change with the scale): many weight vectors tie on a few dozen scenes,
    and the nearest moves least from what the paper measured. (weights, trial number)."""
    done = [t for t in study.trials if t.value is not None]
    top = max(t.value for t in done)
    paper = SelectionWeights().vector() / SelectionWeights().vector().sum()

    def gap(t) -> float:
        w = np.array([t.params[f] for f in FEATURES])
        return float(np.linalg.norm(w / w.sum() - paper)) if w.sum() > 0 else np.inf

    best = min((t for t in done if t.value == top), key=lambda t: (gap(t), t.number))
    return SelectionWeights.from_vector([best.params[f] for f in FEATURES]), best.number


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Tune grasp-selection weights with Optuna on recorded outcomes.")
    ap.add_argument("--train", type=Path, required=True, help="training outcomes (.npz, expert.record_outcomes)")
    ap.add_argument("--heldout", type=Path, default=None, help="held-out outcomes, scored (not tuned on)")
    ap.add_argument("--episodes", type=int, default=2000, help="scene evaluations in all (trials x scenes)")
    ap.add_argument("--sampler", choices=SAMPLERS, default="tpe")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True, help="the weights file written (JSON)")
    args = ap.parse_args(argv)
    train, train_made_by = load_records(args.train)
    if not train:
        ap.error(f"--train {args.train} holds no scenes: record some with python -m expert.record_outcomes")
    trials = max(1, args.episodes // len(train))
    study = tune_optuna(train, trials, args.sampler, args.seed)
    weights, best = best_weights(study)
    heldout = load_records(args.heldout)[0] if args.heldout else []
    result = {"train": score(train, weights), "train_paper": score(train, SelectionWeights()),
              "trials": trials, "episodes": trials * len(train), "best_trial": best}
    if heldout:
        result.update(heldout=score(heldout, weights), heldout_paper=score(heldout, SelectionWeights()))
    weights.save(args.out, {"command": " ".join(["python -m expert.tune_weights", *sys.argv[1:]]),
                            "tuner": f"optuna {args.sampler}", "train": str(args.train),
                            "train_seeds": [r.seed for r in train], "result": result, "provenance": provenance(),
                            "outcomes_made_by": train_made_by.get("runs", [])[-1:]})
    print(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
