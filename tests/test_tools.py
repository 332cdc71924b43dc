"""The analysis tools of docs/reproduction.md (tools/): what they compute, on cases whose
answer is known without them."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))

import crossing_bound
import reproduction


def test_a_walker_far_slower_than_the_robot_can_be_kept_at_the_far_end() -> None:
    # 1 cm/s on 1.9 m: over the ±6 s the bound searches she moves 12 cm at most, so the
    # best phase keeps her at the far end, 1.4 m from where the robot crosses
    bound = crossing_bound.straight_crossing_bound(0.01, 1.9, 0.5, 1.5708, 0.5)
    assert bound == pytest.approx(1.4, abs=0.07)


def test_the_crossing_bound_falls_with_the_walker_speed_and_rises_towards_the_end() -> None:
    mid = [
        crossing_bound.straight_crossing_bound(v, 1.9, 1.2, 1.5708, 0.5) for v in (0.6, 1.0, 1.3)
    ]
    assert mid[0] > mid[1] > mid[2]
    assert crossing_bound.straight_crossing_bound(1.3, 1.9, 0.1, 1.5708, 0.5) > mid[2]


def _row(scenario: str, strategy: str, perception: str, m5: float, *, deadlock: bool = False):
    return {
        "scenario": scenario,
        "strategy": strategy,
        "perception": perception,
        "params": {},
        "finished": not deadlock,
        "metrics": {"M5": m5},
        "invariants": {"deadlock": deadlock, "livelock": False},
    }


def test_navigation_table_counts_runs_below_the_radii_and_unhealthy_runs() -> None:
    rows = [_row("IPOL A-3-1-5", "non-adaptive", "global", m5) for m5 in (0.30, 0.50, 0.70)] + [
        _row("IPOL A-3-1-5", "arbr", "conic", 0.9, deadlock=True)
    ]
    table = reproduction.navigation(reproduction.cells(rows), None)
    line = next(x for x in table.splitlines() if x.startswith("| IPOL A-3-1-5"))
    # NG median 0.50 with two runs below 0.575 m; the AL run deadlocked
    assert "0.50 / – / – / 0.90" in line
    assert "| 2, 0, 0, 0 |" in line
    assert "| 3 / 3 of 4 |" in line
