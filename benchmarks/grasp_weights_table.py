"""The recorded grasp outcomes and the weights tuned on them, as one table (README "Learned grasp-selection weights").

    python benchmarks/grasp_weights_table.py --train benchmarks/results/grasp_outcomes/train.npz \\
        --heldout benchmarks/results/grasp_outcomes/heldout.npz \\
        --weights expert/weights/paper.json expert/weights/optuna_tpe.json expert/weights/ppo.json \\
        --out benchmarks/results/grasp_outcomes/table.json

Prints, per dataset, its size (scenes, decisions, valid grasps, grasps executed), the cost per
scene (wall time of the decision and the executions, as recorded), how often the grasp choice can
change the outcome (:func:`expert.tune_weights.outcome_spread`), and each weights file's score
(:func:`expert.tune_weights.score`) with its coverage; writes it as JSON with the provenance.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.outcomes import load_records  # noqa: E402
from expert.selection import SelectionWeights  # noqa: E402
from expert.tune_weights import outcome_spread, score  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402


def dataset_row(records) -> dict:
    """Size and cost of a dataset."""
    executed = sum(int((r.success >= 0).sum()) for r in records)
    return {"scenes": len(records), "valid_grasps": sum(len(r.grasp_index) for r in records),
            "planned": sum(int((r.executable >= 0).sum()) for r in records),
            "executable": sum(int((r.executable == 1).sum()) for r in records), "executed": executed,
            "wall_s_per_scene": float(np.mean([r.wall_s for r in records])) if records else 0.0,
            **outcome_spread(records)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", type=Path, required=True)
    ap.add_argument("--heldout", type=Path, default=None)
    ap.add_argument("--weights", type=Path, nargs="+", default=[])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    sets = {"train": load_records(args.train)[0]}
    if args.heldout:
        sets["heldout"] = load_records(args.heldout)[0]
    table = {"datasets": {k: dataset_row(v) for k, v in sets.items()}, "weights": {}}
    print("| dataset | scenes | decided | valid grasps | executed | s / scene | >= 2 executed | outcomes differ "
          "| paper | best possible |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for k, row in table["datasets"].items():
        print(f"| {k} | {row['scenes']} | {row['decided']} | {row['valid_grasps']} | {row['executed']} | "
              f"{row['wall_s_per_scene']:.0f} | {row['two_or_more_executed']} | {row['outcomes_differ']} | "
              f"{row['paper_successes']} | {row['oracle_successes']} |")
    print("\n| weights | " + " | ".join(f"{k} score (covered)" for k in sets) + " | weights |")
    print("|---|" + "---|" * (len(sets) + 1))
    for path in args.weights:
        w = SelectionWeights.load(path)
        scores = {k: score(v, w) for k, v in sets.items()}
        table["weights"][str(path)] = {"weights": w.vector().round(4).tolist(), **scores}
        cells = " | ".join(f"{100 * s['score']:.1f} % ({100 * s['covered']:.0f} %)" for s in scores.values())
        print(f"| {path.name} | {cells} | {np.round(w.vector(), 2).tolist()} |")
    if args.out is not None:
        args.out.write_text(json.dumps({**table, "train": str(args.train), "heldout": str(args.heldout),
                                        "provenance": provenance()}, indent=1))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
