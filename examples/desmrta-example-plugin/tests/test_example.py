# file: tests/test_example.py
"""The example's plugins pass desmrta's conformance checks, and do what they say."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from desmrta import default_registries
from desmrta.testing import (
    check_all,
    check_perception,
    check_strategy,
    run_scenario,
    tiny_scenario,
    tiny_world,
)

from desmrta_example.nearest_first import NearestFirst
from desmrta_example.ring import Ring, RingParams


def test_nearest_first_conforms() -> None:
    check_strategy(NearestFirst(), "nearest-first")


def test_ring_conforms() -> None:
    check_perception(Ring(), "ring")
    check_perception(Ring(), "ring", params={"range_m": 1.0, "occlusion": False})


def test_the_installed_plugins_conform() -> None:
    checked = check_all(distribution="desmrta-example-plugin")
    assert checked == ["strategies:nearest-first", "strategies:threshold", "perception:ring"]
    entry = default_registries().strategies.entry("nearest-first")
    assert entry.provider.distribution == "desmrta-example-plugin"


def test_ring_sees_all_around_within_range_but_not_through_walls() -> None:
    ring = Ring().build(RingParams(range_m=3.0), tiny_world())  # a wall at x = 4, y ≤ 3.2
    people = np.array([[4.5, 1.0], [1.0, 1.0], [3.8, 1.0], [6.5, 1.0], [np.nan, np.nan]])
    seen = ring.visible(np.array([3.0, 1.0]), 0.0, people)
    # behind the wall; behind the robot; ahead; out of range; absent
    assert seen.tolist() == [False, True, True, False, False]


def test_nearest_first_shares_the_work(tmp_path: Path) -> None:
    scenario = tiny_scenario(tmp_path, strategy="nearest-first", perception="ring")
    record = run_scenario(scenario).record
    assert record["finished"]
    assert {t["completed_by"] for t in record["tasks"]} == {"robot1", "robot2"}
