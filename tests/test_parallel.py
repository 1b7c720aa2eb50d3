"""Episodes on Ray actors (expert.parallel, ``expert.evaluate --workers``): real Ray started with
``ray.init(num_cpus=2)``, real episodes of the expert, against a run in this process."""

from __future__ import annotations

import csv

import pytest

from expert.evaluate import TIMING_COLUMNS, run
from expert.parallel import run_jobs

ENV = "TORO/Grasp-v0"
#: Two episodes (a sphere each, about 8 s simulated). In this process the second one plans after
#: the first; on two actors each runs in a fresh process.
SEED, EPISODES = 2, 2


def _rows(path) -> dict[int, dict]:
    return {int(r["seed"]): r for r in csv.DictReader(open(path))}


def _untimed(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING_COLUMNS}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("parallel")
    run(ENV, EPISODES, SEED, root / "one", ["full"], video=False, workers=1)
    run(ENV, EPISODES, SEED, root / "ray", ["full"], video=False, workers=2)
    return root


def test_ray_rows_equal_one_process_rows(runs) -> None:
    one, ray_rows = _rows(runs / "one" / "results.csv"), _rows(runs / "ray" / "results.csv")
    assert sorted(one) == sorted(ray_rows) == [SEED, SEED + 1]
    for seed in one:
        assert _untimed(one[seed]) == _untimed(ray_rows[seed]), seed
    assert any(float(one[s]["planning_s"]) > 0 for s in one)  # the episodes planned


def test_a_rerun_skips_finished_seeds(runs) -> None:
    """Nothing left to do: no Ray is started, the file stays as it is, the rows come back. (A
    rerun that has episodes left runs only those: ``test_expert.test_evaluate_cli_writes_tables_and_resumes``;
    the finished seeds are left out before the jobs go to either path.)"""
    import ray

    path = runs / "ray" / "results.csv"
    before = path.read_text()
    rows = run(ENV, EPISODES, SEED, runs / "ray", ["full"], video=False, workers=2)
    assert path.read_text() == before and not ray.is_initialized()
    assert sorted(int(r["seed"]) for r in rows) == [SEED, SEED + 1]


def test_bad_worker_counts() -> None:
    with pytest.raises(ValueError, match="workers"):
        list(run_jobs(lambda key: None, [(None, 0)], workers=0))
    with pytest.raises(ValueError, match="--video"):
        run(ENV, 1, 0, None, ["full"], video=True, workers=2)
