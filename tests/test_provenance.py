"""toro_envs/provenance.py: the record every benchmark JSON carries."""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import subprocess
from pathlib import Path

from toro_envs.provenance import PACKAGES, cpu_model, package_versions, provenance

ROOT = Path(__file__).resolve().parents[1]
KEYS = {"packages", "python", "cpu_model", "cpu_count", "cpus_available", "loadavg", "platform", "git_commit",
        "git_dirty", "date"}


def test_provenance_has_every_key_and_is_json() -> None:
    record = provenance()
    assert set(record) == KEYS
    assert json.loads(json.dumps(record)) == record
    assert record["cpu_count"] == os.cpu_count() and 1 <= record["cpus_available"] <= record["cpu_count"]
    when = datetime.datetime.fromisoformat(record["date"])
    assert when.tzinfo is not None
    assert abs((datetime.datetime.now(datetime.timezone.utc) - when).total_seconds()) < 60


def test_versions_are_importlib_metadata_versions() -> None:
    versions = package_versions()
    assert set(versions) == set(PACKAGES) >= {"mujoco", "pin", "piqp", "numba", "numpy", "gymnasium", "open3d"}
    for name, version in versions.items():
        assert version == importlib.metadata.version(name)  # all are dependencies: installed
    assert package_versions(("Stable_Baselines3", "no-such-distribution-here")) == {
        "Stable_Baselines3": importlib.metadata.version("stable-baselines3"), "no-such-distribution-here": None}


def test_cpu_model_and_git_commit() -> None:
    lines = Path("/proc/cpuinfo").read_text().splitlines()
    assert cpu_model() == next(ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name"))
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    assert provenance()["git_commit"] == head.stdout.strip() and len(head.stdout.strip()) == 40


def test_every_benchmark_that_writes_json_records_provenance() -> None:
    scripts = sorted(p for p in (ROOT / "benchmarks").glob("*.py") if not p.name.startswith("_"))
    writers = [p for p in scripts if "json.dumps(" in p.read_text()]
    assert len(writers) >= 10
    missing = [p.name for p in writers if "provenance()" not in p.read_text()]
    assert not missing, f"benchmarks writing JSON without provenance(): {missing}"
