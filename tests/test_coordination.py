"""Coordination end to end: the paper's R-I and R-II stories through ``run_scenario``.

Every run is seeded and cached per (scenario, strategy, perception, seed, overrides), so the
stories and the bookkeeping checks share the same runs (each takes 0.1–0.5 s).
"""

from __future__ import annotations

import functools
import math
import statistics
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from desmrta_builtins.perception import ConicParams, ConicPerception, GlobalPerceiver

from desmrta.api import run_scenario
from desmrta.sim.results import RunOutcome
from desmrta.spec.world import World

WORLDS = Path(__file__).resolve().parents[1] / "worlds"
R1 = "arena-r1/r-i.toml"
R2 = "arena-r2/r-ii.toml"
SEEDS = (1, 2, 3, 4)
CODES = [(s, p) for s in ("non-adaptive", "arbr") for p in ("global", "conic")]
STRATEGIES = ("greedy", "non-adaptive", "arbr", "periodic", "event-only")
# Our risk scale (SPEC §6) puts a person standing on a robot's path at a filtered risk of
# about 3.5 (3.2–3.7 measured in R-I, seeds 1–8): one pass through the personal space sums
# to ≈ 5 only when the path runs through the person's centre with both sides of the
# Gaussian ahead of the robot, and the tracker's covariance spreads it further. At
# Table I's Γ_min = 5 the variation |γ_f − γ_b| never reaches the threshold in R-I, so ARBR
# behaves exactly like non-adaptive there; Γ_min = 3 is the sensitivity setting at which
# the paper's R-I story appears (documented in docs/reproduction.md).
LOSSY = ("comms.loss_probability=0.2",)


@functools.cache
def _run(
    scenario: str, strategy: str, perception: str, seed: int, overrides: tuple[str, ...] = ()
) -> RunOutcome:
    return run_scenario(
        WORLDS / scenario,
        strategy=strategy,
        perception=perception,
        seed=seed,
        overrides=overrides,
    )


def _events(outcome: RunOutcome, kind: str, **match: Any) -> list[dict[str, Any]]:
    return [
        e
        for e in outcome.trace
        if e["kind"] == kind and all(e.get(k) == v for k, v in match.items())
    ]


def _completed_by(outcome: RunOutcome, task: str = "task1") -> str | None:
    (t,) = [t for t in outcome.record["tasks"] if t["id"] == task]
    return t["completed_by"]


def _all_done(outcome: RunOutcome) -> bool:
    record = outcome.record
    return (
        record["finished"]
        and all(t["done"] for t in record["tasks"])
        and record["counters"]["duplicate_executions"] == 0
    )


# -- R-I -------------------------------------------------------------------------------------


@pytest.mark.parametrize("perception", ["global", "conic"])
def test_r1_non_adaptive_hands_the_task_over_at_most_once(perception: str) -> None:
    """§V-A: the person walks towards Robot1's route; the task goes to Robot2, once (the
    contract rule keeps it there). Measured over seeds 1–4: one sale and robot2 completing
    in 4/4 (global), 2/4 (conic: in two runs Robot1's camera sees the person too late for
    the sale; in the paper study NL robot2 completes 7/10)."""
    runs = [_run(R1, "non-adaptive", perception, s) for s in SEEDS]
    for o in runs:
        assert o.record["finished"]
        sold = _events(o, "sold", task="task1")
        assert [(e["robot"], e["buyer"]) for e in sold] in ([], [("robot1", "robot2")])
        assert o.record["counters"]["active_coordinations"] == len(sold) <= 1
        assert o.record["counters"]["rebids"] == 0
        # robot1 held it first
        first_plan = _events(o, "plan")[0]
        assert (first_plan["robot"], first_plan["tasks"]) == ("robot1", ["task1"])
    by = Counter(_completed_by(o) for o in runs)
    assert by["robot2"] >= (4 if perception == "global" else 2), by


@pytest.mark.parametrize("perception", ["global", "conic"])
def test_r1_arbr_at_table_one_fires_and_robot1_completes(perception: str) -> None:
    """At Table I's thresholds (Γ_min = 5) with the planner's own waypoints, ARBR fires in
    every R-I run and the task ends with Robot1, with less social cost than non-adaptive.

    Measured (seeds 1–4): global: 2 ACs and robot2 waiting (the paper's story) in seeds 1
    and 4, Robot1 stopping and waiting itself (the person stands on its route, no
    delegation) in 2 and 3; conic: Robot1 waits in all four."""
    runs = [_run(R1, "arbr", perception, s) for s in SEEDS]
    base = [_run(R1, "non-adaptive", perception, s) for s in SEEDS]
    for o in runs:
        assert o.record["finished"]
        assert o.record["counters"]["rebids"] >= 1
        assert _completed_by(o) == "robot1"
        for fired in _events(o, "rbrt"):
            assert fired["gamma_f"] - fired["gamma_b"] >= 5.0  # a rise, by Γ_min at least

    def mean(outcomes: list[RunOutcome], m: str) -> float:
        return statistics.fmean(o.record["metrics"][m] for o in outcomes)

    assert mean(runs, "M3") < mean(base, "M3")
    assert mean(runs, "M4") < mean(base, "M4")


def test_r1_arbr_story() -> None:
    """§V-A with ARBR: after the person turns, Robot2's risk rises, it stops and rebids, and
    the task goes back to Robot1 by a second active coordination the contract rule would
    have forbidden."""
    runs = [_run(R1, "arbr", "global", s) for s in SEEDS]
    stories = 0
    for o in runs:
        acs = o.record["counters"]["active_coordinations"]
        assert acs == len(_events(o, "sold", task="task1"))
        if acs >= 2:
            stories += 1
            sold = _events(o, "sold", task="task1")
            assert [e["robot"] for e in sold[:2]] == ["robot1", "robot2"]
            assert _completed_by(o) == "robot1"
            (fired, *_) = _events(o, "rbrt", robot="robot2", task="task1")
            assert fired["active"] is True
            assert _events(o, "stop", robot="robot2", reason="rbrt")
            assert _events(o, "rebid", robot="robot2", task="task1")
            assert _events(o, "request", robot="robot1", task="task1", lift=True)
    assert stories >= 2  # measured: seeds 1 and 4


# -- R-II ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("strategy", "perception"), CODES, ids=[f"{s}-{p}" for s, p in CODES])
def test_r2_finishes_every_task(strategy: str, perception: str) -> None:
    for s in SEEDS[:3]:
        o = _run(R2, strategy, perception, s)
        assert _all_done(o), o.record["tasks"]


@pytest.mark.parametrize("strategy", ["non-adaptive", "arbr"])
def test_r2_finishes_without_shared_detections(strategy: str) -> None:
    for s in SEEDS[:3]:
        o = _run(R2, strategy, "conic", s, ("comms.share_detections=false",))
        assert _all_done(o), o.record["tasks"]
        assert "detections" not in {e["kind"] for e in o.trace}


# -- lossy comms -------------------------------------------------------------------------------


@pytest.mark.parametrize("perception", ["global", "conic"])
@pytest.mark.parametrize("scenario", [R1, R2], ids=["R-I", "R-II"])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_lossy_comms_still_finish_every_task_once(
    scenario: str, strategy: str, perception: str
) -> None:
    for s in SEEDS[:3]:
        o = _run(scenario, strategy, perception, s, LOSSY)
        assert _all_done(o), (s, o.record["tasks"], o.record["counters"])
        assert o.record["counters"]["messages_lost"] > 0


# -- the counters come from the mechanism -------------------------------------------------------

BOOKKEEPING = [
    *[(R1, "arbr", p, s, ()) for p in ("global", "conic") for s in SEEDS],
    *[(R1, "non-adaptive", "global", s, ()) for s in SEEDS],
    *[(R2, "arbr", "global", s, ()) for s in SEEDS[:3]],
    *[(R1, "arbr", "global", s, LOSSY) for s in SEEDS],
    *[(sc, st, "global", 1, LOSSY) for sc in (R1, R2) for st in STRATEGIES],
]


@pytest.mark.parametrize(
    ("scenario", "strategy", "perception", "seed", "overrides"),
    BOOKKEEPING,
    ids=[
        f"{Path(c[0]).stem}-{c[1]}-{c[2]}-{c[3]}{'-lossy' if LOSSY[0] in c[4] else ''}"
        for c in BOOKKEEPING
    ],
)
def test_counters_agree_with_the_trace(
    scenario: str, strategy: str, perception: str, seed: int, overrides: tuple[str, ...]
) -> None:
    o = _run(scenario, strategy, perception, seed, overrides)
    counters = o.record["counters"]
    assert counters["active_coordinations"] == len(_events(o, "sold"))
    assert counters["rebids"] == len(_events(o, "rbrt"))
    for robot in o.record["robots"]:
        rid = robot["id"]
        stops = _events(o, "stop", robot=rid)
        assert robot["rebids"] == len(_events(o, "rbrt", robot=rid))
        assert robot["stops"] == len(stops)
        if robot["waiting_time_s"] > 0:
            assert stops, f"{rid} waited {robot['waiting_time_s']} s without a stop"
        if not stops:
            assert robot["waiting_time_s"] == 0.0
    done = {e["task"]: e["robot"] for e in _events(o, "task_done")}
    assert done == {t["id"]: t["completed_by"] for t in o.record["tasks"] if t["done"]}


def test_some_bookkeeping_run_waits() -> None:
    """The waiting check above is not vacuous: ARBR's stop shows as waiting time."""
    o = _run(R1, "arbr", "global", 1)
    waits = {r["id"]: r["waiting_time_s"] for r in o.record["robots"]}
    assert waits["robot2"] > 0.0  # measured 0.2 s: stopped, then sold the task
    assert waits["robot1"] > 0.0  # measured 0.65 s


# -- conic perception ----------------------------------------------------------------------------


def _sees(perceiver: Any, xy: tuple[float, float], heading_deg: float, *people: Any) -> list[bool]:
    humans = np.array(people, dtype=float).reshape(-1, 2)
    seen = perceiver.visible(np.array(xy), math.radians(heading_deg), humans)
    return [bool(v) for v in seen]


def test_conic_sees_only_inside_its_cone_and_range(tiny_world: World) -> None:
    cone = ConicPerception().build(ConicParams(), tiny_world)  # 65°, 4 m
    robot = (2.0, 2.0)
    people = [
        (4.0, 2.0),  # 2 m ahead
        (5.9, 2.0),  # 3.9 m ahead
        (6.1, 2.0),  # 4.1 m ahead: beyond range
        (3.0, 2.5),  # 26.6° off the heading: inside the 32.5° half-angle
        (3.0, 3.0),  # 45° off: outside
        (1.0, 2.0),  # behind
        (math.nan, math.nan),  # absent
    ]
    assert _sees(cone, robot, 0.0, *people) == [True, True, False, True, False, False, False]
    # the cone turns with the robot
    assert _sees(cone, robot, 90.0, (4.0, 2.0), (2.0, 4.0)) == [False, True]
    assert _sees(cone, robot, 180.0, (1.0, 2.0)) == [True]
    wide = ConicPerception().build(ConicParams(fov_deg=100.0, range_m=6.0), tiny_world)
    assert _sees(wide, robot, 0.0, (3.0, 3.0), (6.1, 2.0)) == [True, True]


def test_conic_does_not_see_through_walls(walled_world: World) -> None:
    cone = ConicPerception().build(ConicParams(), walled_world)
    # 3 m east of the robot, the wall between; then the same over the wall, through the gap
    assert _sees(cone, (3.5, 2.0), 0.0, (6.5, 2.0), (4.5, 2.0)) == [False, True]
    assert _sees(cone, (3.5, 5.0), 0.0, (6.5, 5.0)) == [True]
    # rays just above and just below the wall's top edge
    assert _sees(cone, (3.5, 4.01), 0.0, (6.5, 4.01)) == [True]
    assert _sees(cone, (3.5, 3.99), 0.0, (6.5, 3.99)) == [False]


@pytest.mark.parametrize("world_dir", ["aws-hospital", "ipol"])
def test_line_of_sight_on_clipped_walls_is_line_of_sight_on_the_map(world_dir: str) -> None:
    """Rays from random free places (a third of them on tile borders) to every point in
    range: blocked by the walls clipped near the robot exactly when by the whole map."""
    import shapely
    from desmrta_builtins.perception import TILE_M, SightTiles

    from desmrta.plugins import default_registries
    from desmrta.scenario.load import load_world

    root = Path(__file__).resolve().parents[1] / "worlds" / world_dir
    world = load_world(root, default_registries(), file=None, field="--world")
    tiles = SightTiles(world.obstacles, 4.0)
    rng = np.random.default_rng(11)
    x0, y0, x1, y1 = world.bounds
    starts = rng.uniform((x0, y0), (x1, y1), (600, 2))
    starts[::3] = np.round(starts[::3] / TILE_M) * TILE_M  # on a tile's corner
    starts[1::3, 0] = np.round(starts[1::3, 0] / TILE_M) * TILE_M  # on a tile's edge
    starts = starts[shapely.contains_xy(world.free, starts[:, 0], starts[:, 1])]
    blocked = 0
    for xy in starts[:150]:
        ang = rng.uniform(0.0, 2.0 * math.pi, 12)
        length = rng.uniform(0.0, 4.0, 12)
        ends = xy + length[:, None] * np.column_stack((np.cos(ang), np.sin(ang)))
        rays = shapely.linestrings(np.stack([np.broadcast_to(xy, ends.shape), ends], axis=1))
        whole = shapely.intersects(rays, world.obstacles)
        near = shapely.intersects(rays, tiles.near(float(xy[0]), float(xy[1])))
        assert np.array_equal(near, whole), xy
        blocked += int(whole.sum())
    assert 100 < blocked < 150 * 12 - 100  # both answers drawn often


def test_conic_without_occlusion_sees_through_walls(walled_world: World) -> None:
    cone = ConicPerception().build(ConicParams(occlusion=False), walled_world)
    assert _sees(cone, (3.5, 2.0), 0.0, (6.5, 2.0), (4.5, 2.0)) == [True, True]
    # range and cone still apply
    assert _sees(cone, (0.5, 2.0), 0.0, (6.5, 2.0), (0.5, 5.0)) == [False, False]


def test_global_sees_everyone_present(walled_world: World) -> None:
    seen = GlobalPerceiver().visible(
        np.array([3.5, 2.0]), 0.0, np.array([[6.5, 2.0], [0.1, 0.1], [math.nan, math.nan]])
    )
    assert seen.tolist() == [True, True, False]
