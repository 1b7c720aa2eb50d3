"""Paired comparison of the expert's baselines from ``expert.evaluate`` result folders.

Every baseline runs the same seeds, so each seed is one scene seen by every rule. Only the seeds
that every rule given ran are used (an interrupted run leaves rules with different counts). The
difference in success between ``full`` and a baseline is taken per seed (paired), with a bootstrap
95 % interval over the seeds (resampled seeds, seeded). Also each rule's rate with its Wilson
interval, the discordant pairs (seeds where exactly one of the two succeeded), and the seeds whose
two episodes differ at all (``changed``: any column of the row but the timing columns and the
rule's name, so a rule that changed the episode without changing its outcome still shows).

Usage::

    python benchmarks/paired_baselines.py DIR [DIR ...] [--out benchmarks/results/clutter_paired.json]

where each DIR holds a ``results.csv`` of ``expert.evaluate`` (one folder with ``--baseline all``,
or one folder per baseline). ``--labels A B ...`` names the folders' rows (one label per DIR, in
place of the ``baseline`` column): two runs of the same baseline, e.g. the paper's and learned
grasp-selection weights (``--labels paper learned --reference learned``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.evaluate import TIMING_COLUMNS, wilson  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402

BOOTSTRAP = 10_000
#: Columns that differ between two runs of the same episodes without the episode differing.
NOT_COMPARED = (*TIMING_COLUMNS, "baseline")


def load(dirs: list[Path], labels: list[str] | None = None) -> dict[str, dict[int, dict]]:
    """The row per baseline (or per folder's label) and seed from the folders' ``results.csv``."""
    if labels is not None and len(labels) != len(dirs):
        raise ValueError(f"--labels names {len(labels)} folders, but {len(dirs)} are given: one label per DIR")
    if labels is not None and len(set(labels)) != len(labels):
        raise ValueError(f"--labels {labels}: a label twice would merge two folders' rows; give each DIR its own")
    out: dict[str, dict[int, dict]] = {}
    for i, d in enumerate(dirs):
        path = d / "results.csv"
        if not path.is_file():
            raise ValueError(f"{d}: no results.csv (run python -m expert.evaluate --out {d} first)")
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                rule = row["baseline"] if labels is None else labels[i]
                out.setdefault(rule, {})[int(row["seed"])] = row
    return out


def succeeded(row: dict) -> bool:
    return row["success"] == "True"


def changed(a: dict, b: dict) -> bool:
    """The two rows of one seed differ in a column other than :data:`NOT_COMPARED`."""
    return any(a.get(k) != b.get(k) for k in set(a) | set(b) if k not in NOT_COMPARED)


def paired_outcomes(a: dict[int, bool], b: dict[int, bool], rng: np.random.Generator) -> dict:
    """Paired difference a - b of two per-seed outcomes (True counts 1) over the common seeds, with
    its bootstrap 95 % interval and the discordant seeds (also ``train.compare``'s falls)."""
    seeds = sorted(set(a) & set(b))
    d = np.array([float(a[s]) - float(b[s]) for s in seeds])
    idx = rng.integers(0, len(d), size=(BOOTSTRAP, len(d)))
    boot = d[idx].mean(axis=1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return {"seeds": len(seeds), "difference": float(d.mean()), "ci95": [float(lo), float(hi)],
            "only_first": int((d > 0).sum()), "only_second": int((d < 0).sum())}


def paired(a: dict[int, dict], b: dict[int, dict], rng: np.random.Generator) -> dict:
    """:func:`paired_outcomes` of two folders' success by seed, and the seeds whose episodes differ
    at all (:func:`changed`)."""
    out = paired_outcomes({s: succeeded(r) for s, r in a.items()}, {s: succeeded(r) for s, r in b.items()}, rng)
    seeds = sorted(set(a) & set(b))
    return out | {"changed": sum(changed(a[s], b[s]) for s in seeds)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", type=Path, nargs="+")
    ap.add_argument("--reference", default="full")
    ap.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--labels", nargs="+", default=None, help="a name per DIR in place of its baseline column")
    args = ap.parse_args(argv)
    res = load(args.dirs, args.labels)
    if args.reference not in res:
        raise ValueError(f"no episodes of the reference {args.reference!r}; found: {sorted(res)}")
    common = set.intersection(*(set(r) for r in res.values()))
    if not common:
        raise ValueError(f"no seed was run by every rule ({sorted(res)}): run the same --seed and --episodes for each")
    res = {rule: {s: row for s, row in runs.items() if s in common} for rule, runs in res.items()}
    print(f"{len(common)} seeds every rule ran ({min(common)}-{max(common)})")
    rng = np.random.default_rng(args.seed)
    table = {}
    print(f"| rule | episodes | success | 95 % CI | {args.reference} - rule (paired) | 95 % CI | only {args.reference} "
          "| only rule | episodes changed |")
    print("|---|---|---|---|---|---|---|---|---|")
    for rule, runs in res.items():
        k, n = sum(succeeded(r) for r in runs.values()), len(runs)
        lo, hi = wilson(k, n)
        entry = {"episodes": n, "successes": k, "rate": k / n, "ci95": [lo, hi]}
        if rule != args.reference:
            entry["paired"] = paired(res[args.reference], runs, rng)
        table[rule] = entry
        p = entry.get("paired")
        diff = (f"{100 * p['difference']:+.1f} | {100 * p['ci95'][0]:+.1f} to {100 * p['ci95'][1]:+.1f} | "
                f"{p['only_first']} | {p['only_second']} | {p['changed']}") if p else "- | - | - | - | -"
        print(f"| {rule} | {n} | {100 * k / n:.1f} % | {100 * lo:.1f}-{100 * hi:.1f} % | {diff} |")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"dirs": [str(d) for d in args.dirs], "labels": args.labels,
                                        "reference": args.reference, "seeds": sorted(common),
                                        "bootstrap": BOOTSTRAP, "rules": table, "provenance": provenance()},
                                       indent=1))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
