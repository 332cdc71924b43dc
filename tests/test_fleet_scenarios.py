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
    subprocess.run([sys.executable, str(HOSPITAL / "make_fleet.py"), str(tmp_path)], check=True)
    for robots in (8, 32):
        name = f"fleet-{robots}.toml"
        assert (tmp_path / name).read_bytes() == (HOSPITAL / name).read_bytes(), name
    assert not list(HOSPITAL.glob(".check-*")), "the check copies are removed"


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
