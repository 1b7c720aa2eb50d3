"""Imports only go down (DESIGN.md): controllers and reachability import neither toro_envs nor
expert; toro_envs never imports expert; nothing imports train.

Checked twice: on the source (every import statement, also those inside functions) and at run
time (the modules a package's import pulls in).
"""

from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The top-level packages each package may not import.
FORBIDDEN = {
    "controllers": {"toro_envs", "expert", "train"},
    "reachability": {"toro_envs", "expert", "train"},
    "toro_envs": {"expert", "train"},
    "expert": {"train"},
}


def imported_modules(package: str) -> dict[str, set[str]]:
    """Absolute names of the modules each source file of ``package`` imports, by file."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        here = parts[:-1]  # the file's package (also for an __init__.py)
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = here[: len(here) - node.level + 1] if node.level else []
                names.add(".".join(base + ([node.module] if node.module else [])))
        found[str(path.relative_to(ROOT))] = names
    return found


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_source_imports_go_down(package: str) -> None:
    found = imported_modules(package)
    bad = {f: sorted(n for n in names if n.split(".")[0] in FORBIDDEN[package]) for f, names in found.items()}
    assert not {f: b for f, b in bad.items() if b}, f"{package} imports what it may not"


def test_the_source_scan_sees_the_imports_that_exist() -> None:
    """The scan is not blind: it finds imports the packages really have, relative ones included."""
    everything = {p: set().union(*imported_modules(p).values()) for p in FORBIDDEN}
    assert {"numpy", "pinocchio", "piqp", "controllers.config"} <= everything["controllers"]
    assert {"reachability.kinematics", "mujoco"} <= everything["reachability"]
    assert {"controllers", "reachability.maps"} <= everything["toro_envs"]
    assert {"toro_envs.spatial", "expert.perception.primitives"} <= everything["expert"]  # the latter relative


@pytest.mark.parametrize("package", ["controllers", "reachability"])
def test_importing_the_package_loads_neither_toro_envs_nor_expert(package: str) -> None:
    modules = [m.name for m in pkgutil.walk_packages([str(ROOT / package)], prefix=f"{package}.")]
    assert len(modules) >= 3
    code = (f"import importlib, sys; [importlib.import_module(m) for m in {modules!r}]; "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({sorted(FORBIDDEN[package])!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]", out.stdout
