"""Paired comparison of policies rolled out on the same seeds (``train.evaluate`` summaries).

    python -m train.compare zero=runs/baselines/zero.json random=... ppo=RUN/eval.json \\
        [--reference zero] [--out comparison.json]

Each ``LABEL=FILE`` is an ``eval.json`` or a ``--baseline`` summary of :mod:`train.evaluate` with its
``per_episode`` outcomes. Per policy: falls with their 95 % Wilson interval, mean return; against
``--reference`` (default: the first) the paired difference in falls over the common seeds with its
bootstrap 95 % interval and the discordant seeds (:func:`benchmarks.paired_baselines.paired`, the
suite's one paired comparison). Prints a markdown table and writes ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def _falls(summary: dict) -> dict[int, bool]:
    if "per_episode" not in summary:
        raise ValueError("a summary without per_episode outcomes: rerun train.evaluate (it writes them)")
    return {int(e["seed"]): str(e["ending"]).startswith("fall") for e in summary["per_episode"]}


def compare(summaries: dict[str, dict], reference: str) -> list[dict]:
    """One row per policy: falls, their Wilson interval, return, and the paired difference to ``reference``."""
    from benchmarks.paired_baselines import paired_outcomes
    from expert.evaluate import wilson

    if reference not in summaries:
        raise ValueError(f"--reference {reference!r} is not among the labels {', '.join(summaries)}")
    ref = _falls(summaries[reference])
    rows = []
    for label, s in summaries.items():
        falls = _falls(s)
        n, k = len(falls), sum(falls.values())
        diff = paired_outcomes(falls, ref, np.random.default_rng(0))
        rows.append({"policy": label, "episodes": n, "falls": k, "fall_ci95": list(wilson(k, n)),
                     "mean_return": s["mean_return"], "seed": s["seed"],
                     "vs_reference": {"reference": reference, "fall_difference": diff["difference"],
                                      "ci95": diff["ci95"], "falls_only_here": diff["only_first"],
                                      "falls_only_in_reference": diff["only_second"], "seeds": diff["seeds"]}})
    return rows


def table(rows: list[dict]) -> str:
    ref = rows[0]["vs_reference"]["reference"]
    lines = [f"| policy | episodes | falls | fall rate (95 % CI) | mean return | falls - {ref}'s, paired (95 % CI) "
             "| seeds: falls only here / only there |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        v, (lo, hi) = r["vs_reference"], r["fall_ci95"]
        lines.append(f"| {r['policy']} | {r['episodes']} | {r['falls']} | {100 * r['falls'] / r['episodes']:.0f} % "
                     f"({100 * lo:.0f}-{100 * hi:.0f} %) | {r['mean_return']:.1f} | {100 * v['fall_difference']:+.0f} "
                     f"points ({100 * v['ci95'][0]:+.0f} to {100 * v['ci95'][1]:+.0f}) | "
                     f"{v['falls_only_here']} / {v['falls_only_in_reference']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Paired comparison of policies on the same seeds (falls).")
    ap.add_argument("runs", nargs="+", help="LABEL=FILE of train.evaluate summaries")
    ap.add_argument("--reference", default=None, help="label to compare against (default: the first)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    summaries = {}
    for item in args.runs:
        label, sep, path = item.partition("=")
        if not sep:
            raise SystemExit(f"{item!r}: give LABEL=FILE")
        summaries[label] = json.loads(Path(path).read_text())
    rows = compare(summaries, args.reference or next(iter(summaries)))
    print(table(rows))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=2))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
