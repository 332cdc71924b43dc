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
        "invariants": {
            "unique_owner": True,
            "no_duplicate_execution": True,
            "no_lost_task": not deadlock,
            "deadlock": deadlock,
            "livelock": False,
        },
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


def test_crossings_are_found_between_samples_and_on_the_line() -> None:
    """A robot driving across a north-south line at x = 1 (from y = 0 to y = 2), once
    between two samples and once with a sample exactly on the line; a robot that touches
    the line and turns back does not cross it."""
    import numpy as np

    def poses(xs: list[float], y: float) -> list[dict[str, object]]:
        return [{"robots": {"r": [x, y]}} for x in xs]

    a, b = np.array([1.0, 0.0]), np.array([1.0, 2.0])
    between = crossing_bound._crossings(poses([0.6, 0.8, 1.2, 1.4], 0.5), a, b)
    assert [(r, round(at, 6)) for r, at, _ in between] == [("r", 0.5)]
    on_line = crossing_bound._crossings(poses([0.8, 1.0, 1.2], 1.5), a, b)
    assert [(r, round(at, 6)) for r, at, _ in on_line] == [("r", 1.5)]
    assert crossing_bound._crossings(poses([0.8, 1.0, 0.8], 1.0), a, b) == []
    assert crossing_bound._crossings(poses([0.6, 1.4], 2.5), a, b) == []  # beyond her line


def test_closest_approach_reads_only_moving_robots_and_classifies_by_fixed_rules() -> None:
    """A robot at rest whom a person walks through is not counted; the same robot driving
    at 0.5 m/s towards a person standing ahead is, 0.425 m from her at the closest."""
    import closest_approach

    def trace(robot_v: float) -> list[dict[str, object]]:
        out = []
        for k in range(21):
            t = 0.05 * k
            robot = [robot_v * t, 0.0]
            human = [2.0 - 1.0 * t, 0.0] if robot_v == 0.0 else [0.9, 0.0]
            out.append({"kind": "poses", "t": t, "robots": {"r": robot}, "humans": {"h": human}})
        return out

    assert closest_approach.closest(trace(0.0)) is None
    c = closest_approach.closest(trace(0.5))
    assert c is not None and c["robot"] == "r" and c["human"] == "h"
    # the last sample read is the one before the end (its velocity needs the next): t = 0.95
    assert abs(c["d"] - 0.425) < 1e-9 and abs(c["robot_mps"] - 0.5) < 1e-9
    assert c["bearing"] < 1.0  # straight ahead
    assert closest_approach.reason(0.05, 0.5, 1.0, 10.0) == "robot nearly at rest (braked)"
    assert closest_approach.reason(0.5, 0.5, 1.2, 150.0) == "overtaken: a faster person from behind"
    assert closest_approach.reason(0.5, 0.5, 0.3, 150.0) == "person behind or beside, robot faster"
    assert closest_approach.reason(0.5, 0.5, 1.0, 20.0) == "person ahead, robot driving"
