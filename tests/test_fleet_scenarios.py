"""The hospital fleet scenarios: written by their script, and what its docstring says."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

HOSPITAL = Path(__file__).resolve().parent.parent / "worlds" / "aws-hospital"


def test_the_script_writes_the_files_in_the_repository(tmp_path: Path) -> None:
    script = [sys.executable, str(HOSPITAL / "make_fleet.py"), str(tmp_path), "--no-check"]
    subprocess.run(script, check=True)
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*.toml"))
    assert len(written) == 15  # 5 fleet sizes × 3 crowd levels
    for rel in written:
        assert (tmp_path / rel).read_bytes() == (HOSPITAL / rel).read_bytes(), rel
    kept = sorted(p.relative_to(HOSPITAL) for p in HOSPITAL.glob("**/fleet*/*.toml"))
    assert kept == [r for r in written if r.parent.name == "fleet-sizing"], "no stale cells"


def test_a_fleet_scenario_passes_desmrta_s_checks() -> None:
    """The largest cell (the script checks every one when it writes them)."""
    from desmrta.api import prepare

    scenario, _ = prepare(HOSPITAL / "fleet-32.toml")
    assert len(scenario.spec.robots) == 32


def test_smaller_cells_are_the_first_robots_and_people_of_the_largest() -> None:
    big = tomllib.loads((HOSPITAL / "fleet-32.toml").read_text(encoding="utf-8"))
    small = tomllib.loads((HOSPITAL / "fleet-sizing" / "r4-p20.toml").read_text(encoding="utf-8"))
    assert small["robots"] == big["robots"][:4]
    assert small["humans"] == big["humans"][:20]
    assert small["tasks"] == big["tasks"]


@pytest.mark.parametrize("robots", [8, 32])
def test_a_fleet_scenario_is_the_scaled_delivery_round(robots: int) -> None:
    spec = tomllib.loads((HOSPITAL / f"fleet-{robots}.toml").read_text(encoding="utf-8"))
    assert len(spec["robots"]) == robots
    assert len(spec["humans"]) == 200
    assert len(spec["tasks"]) == 64
    assert spec["time_limit_s"] == 600.0
    released = [t["release_s"] for t in spec["tasks"] if "release_s" in t]
    assert len(released) == 48 and all(30.0 <= r <= 480.0 for r in released)
    kinds = [h["dynamics"] for h in spec["humans"]]
    assert kinds.count("A") == 150 and kinds.count("W") == 50
    starts = [r["start"] for r in spec["robots"] if isinstance(r["start"], list)]
    for i, a in enumerate(starts):
        for b in starts[i + 1 :]:
            assert math.dist(a, b) >= 2.0
    # two deliveries are two places, half a metre apart at least
    places = [t["location"] for t in spec["tasks"]]
    for i, a in enumerate(places):
        for b in places[i + 1 :]:
            assert math.dist(a, b) >= 0.5
