"""``benchmarks/paired_baselines.py`` on hand-made ``results.csv`` folders: the difference paired by
seed over the common seeds, the discordant seeds, the seeds whose episodes changed at all (timing
columns aside), ``--labels`` for two runs of one baseline, and the errors for folders that cannot
be paired."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "paired_baselines.py"


def _folder(path: Path, successes: dict[int, bool], baseline: str = "full", relocations: dict | None = None,
            wall_s: float = 1.0) -> Path:
    path.mkdir()
    with open(path / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["baseline", "seed", "success", "relocations", "wall_s"])
        w.writeheader()
        for seed, ok in successes.items():
            w.writerow({"baseline": baseline, "seed": seed, "success": ok,
                        "relocations": (relocations or {}).get(seed, 1), "wall_s": wall_s})
    return path


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, cwd=ROOT)


def test_two_runs_of_one_baseline_paired_by_seed(tmp_path: Path) -> None:
    paper = {s: s % 2 == 0 for s in range(10)}  # 0, 2, 4, 6, 8 succeed
    learned = {**paper, 1: True, 3: True, 4: False, 10: True}  # wins 1 and 3, loses 4; seed 10 unpaired
    a = _folder(tmp_path / "paper", paper)
    b = _folder(tmp_path / "learned", learned, relocations={6: 2}, wall_s=2.0)  # seed 6 changed, not its outcome
    out = tmp_path / "paired.json"
    done = _run(str(a), str(b), "--labels", "paper", "learned", "--reference", "learned", "--out", str(out))
    assert done.returncode == 0, done.stderr
    rules = json.loads(out.read_text())["rules"]
    assert rules["learned"] == {"episodes": 10, "successes": 6, "rate": 0.6, "ci95": rules["learned"]["ci95"]}
    p = rules["paper"]["paired"]  # learned - paper over seeds 0-9
    assert (p["seeds"], p["only_first"], p["only_second"], p["changed"]) == (10, 2, 1, 4)
    assert abs(p["difference"] - 0.1) < 1e-12 and p["ci95"][0] < 0.0 < 0.1 < p["ci95"][1]


def test_folders_that_cannot_be_paired_are_named(tmp_path: Path) -> None:
    a = _folder(tmp_path / "a", {0: True, 1: False})
    b = _folder(tmp_path / "b", {5: True})
    done = _run(str(a), str(b), "--labels", "x", "y", "--reference", "x")
    assert done.returncode != 0 and "no seed was run by every rule" in done.stderr
    done = _run(str(a), str(a), "--labels", "x", "x", "--reference", "x")
    assert done.returncode != 0 and "a label twice" in done.stderr
    done = _run(str(a), str(b), "--labels", "x")
    assert done.returncode != 0 and "one label per DIR" in done.stderr
    done = _run(str(tmp_path / "none"), "--reference", "full")
    assert done.returncode != 0 and "no results.csv" in done.stderr
