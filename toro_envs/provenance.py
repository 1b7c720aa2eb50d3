"""Where a number came from: software versions, machine, code and date (benchmarks and `expert.evaluate`).

Every ``bench_*.py`` that writes JSON stores ``"provenance": provenance()`` in it, so that a number
can be traced to the code (git commit, and whether the tree had uncommitted changes), the
package versions and the machine that produced it.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import re
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The installed distributions whose versions are recorded: the project's numerical stack
#: (pyproject.toml dependencies that change speed or results). ``pin`` is pinocchio's wheel.
PACKAGES = ("mujoco", "pin", "piqp", "numba", "numpy", "scipy", "gymnasium", "open3d", "ompl")


def _normalized(name: str) -> str:
    """A distribution name in PEP 503 form (``Foo_Bar`` -> ``foo-bar``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def package_versions(packages: tuple[str, ...] = PACKAGES) -> dict[str, str | None]:
    """Installed version of each distribution (from ``importlib.metadata``), None if not installed."""
    installed = {_normalized(d.metadata["Name"]): d.version for d in importlib.metadata.distributions()}
    return {name: installed.get(_normalized(name)) for name in packages}


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (Linux), else what ``platform`` knows."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                return value.strip()
    return platform.processor() or platform.machine()


def _git(*args: str) -> str | None:
    """Output of a git command in the repository root, or None outside a git checkout."""
    if shutil.which("git") is None:
        return None
    out = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
    return out.stdout.strip() if out.returncode == 0 else None


def provenance(packages: tuple[str, ...] = PACKAGES) -> dict:
    """The record stored with a benchmark's results.

    Returns:
        ``packages`` (name -> version or None), ``python`` (version), ``cpu_model``, ``cpu_count``
        (logical CPUs of the machine), ``cpus_available`` (those this process may run on),
        ``loadavg`` (1, 5, 15 min, at the call), ``platform``, ``git_commit`` (None outside a
        checkout), ``git_dirty`` (tracked files changed since that commit; None outside a
        checkout), and ``date`` (UTC, ISO 8601).
    """
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "packages": package_versions(packages),
        "python": platform.python_version(),
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpus_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "loadavg": list(os.getloadavg()),
        "platform": platform.platform(),
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
