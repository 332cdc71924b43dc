"""The package's shape: layers as lint-imports checks them, few top-level modules, small modules."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_import_contracts_hold() -> None:
    lint = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if lint is None:
        pytest.skip("import-linter is not installed")
    done = subprocess.run([lint], cwd=ROOT, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stdout[-3000:]


def test_no_module_imports_the_package_root() -> None:
    # the root imports the public API from every layer: a module importing it closes a circle
    graph = grimp.build_graph("desmrta")
    assert sorted(graph.find_modules_that_directly_import("desmrta")) == []


def test_the_top_level_is_a_handful_of_modules() -> None:
    top = sorted(p.stem for p in (ROOT / "desmrta").glob("*.py"))
    modules = [m for m in top if m not in ("__init__", "__main__")]
    assert len(modules) <= 10, modules


#: the line budget of a module, tests included (SimPy's largest is 655); two test modules of
#: tables of bad inputs and conformance cases sit just above 600
MAX_LINES = 650


def test_no_module_is_over_the_line_budget() -> None:
    long = {}
    for folder in ("desmrta", "plugins", "tests"):
        for path in (ROOT / folder).rglob("*.py"):
            n = len(path.read_text(encoding="utf-8").splitlines())
            if n > MAX_LINES:
                long[path.relative_to(ROOT).as_posix()] = n
    assert long == {}
