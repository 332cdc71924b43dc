"""benchmarks/scaling.py refuses a bad ``--set`` or ``--fleet`` before it runs anything."""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def scaling(monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    return importlib.import_module("scaling")


def test_a_bad_override_exits_2_naming_the_field(
    scaling: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    assert scaling.main(["--only", "tasks", "--set", "tracking.backend=nope"]) == 2
    out, err = capsys.readouterr()
    assert out == ""  # not even the reference workload was timed
    assert err.startswith("error: ") and err.count("\n") == 1
    assert "tracking.backend: unknown value 'nope'" in err and "--set" in err


def test_a_missing_fleet_file_exits_2_naming_it(
    scaling: ModuleType, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    missing = tmp_path / "fleet.toml"
    assert scaling.main(["--no-sweeps", "--fleet", str(missing)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and str(missing) in err and "Traceback" not in err
