"""The IPOL ward (worlds/ipol): its map, its people's dynamics, and Table II's four scenarios."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from shapely.geometry import LineString, Point

from desmrta.api import prepare, run_scenario
from desmrta.cli.main import cli
from desmrta.sim.context import RunContext, build_context
from desmrta.spec.world import World

IPOL = Path(__file__).resolve().parents[1] / "worlds" / "ipol"
SCENARIOS = ["w-2-2-1", "s-2-1-1", "w-2-12-1", "a-3-1-5"]
CODES = [(s, p) for s in ("non-adaptive", "arbr") for p in ("global", "conic")]
ROBOT_CLEARANCE = 0.325 + 0.05
#: the social area of a person: isotropic cost 254·exp(-d²/(2·0.5²)) ≥ 1
SOCIAL_RADIUS_M = float(np.sqrt(2 * 0.25 * np.log(254)))


def context(name: str, seed: int = 1) -> RunContext:
    scenario, regs = prepare(IPOL / f"{name}.toml", seed=seed)
    return build_context(scenario, regs)


@pytest.fixture(scope="module")
def ward() -> World:
    return context("s-2-1-1").scenario.world


def samples(ctx: RunContext, step_s: float = 0.05) -> np.ndarray:
    """(T, H, 2) true positions of the people over the whole run."""
    t = np.arange(0.0, ctx.scenario.spec.time_limit_s, step_s)
    return ctx.crowd.positions_at(t)


# -- the map ------------------------------------------------------------------------------


def test_the_map_is_what_its_generator_writes(tmp_path: Path) -> None:
    out = tmp_path / "map.geojson"
    subprocess.run([sys.executable, str(IPOL / "make_map.py"), str(out)], check=True)
    assert out.read_bytes() == (IPOL / "map.geojson").read_bytes()


def test_the_ward_is_a_long_corridor_with_rooms_on_both_sides(ward: World) -> None:
    min_x, min_y, max_x, max_y = ward.bounds
    assert (max_x - min_x, max_y - min_y) == pytest.approx((40.0, 15.0))
    corridor = ward.rooms["corridor"]
    x0, y0, x1, y1 = corridor.bounds
    assert (x1 - x0, y1 - y0) == pytest.approx((40.0, 2.4))
    patient_rooms = [n for n in ward.rooms if n.startswith("room")]
    north = [n for n in patient_rooms if ward.rooms[n].centroid.y > y1]
    south = [n for n in patient_rooms if ward.rooms[n].centroid.y < y0]
    assert len(north) >= 6 and len(south) >= 6
    assert {"playroom", "nurses_station", "treatment", "lift_hall", "stair_hall"} <= set(ward.rooms)
    # the nurses' station widens the corridor
    assert ward.rooms["nurses_station"].touches(corridor)


def test_every_door_leaves_room_for_a_robot(ward: World) -> None:
    for name, door in ward.doors.items():
        assert door.length - 2 * ROBOT_CLEARANCE > 0, name
        assert door.length == pytest.approx(1.0, abs=0.45), name
        # the door is a gap: the straight line across it runs through free space
        middle = door.interpolate(0.5, normalized=True)
        assert ward.clearance((middle.x, middle.y)) >= door.length / 2 - 1e-6, name


def test_docks_and_tasks_keep_a_robots_clearance_from_the_walls(ward: World) -> None:
    for spot in ward.spots.values():
        if spot.role in ("dock", "task"):
            assert ward.clearance(spot.xy) >= ROBOT_CLEARANCE - 1e-9, spot.name
    assert sum(s.role == "dock" for s in ward.spots.values()) >= 3


def test_walls_are_about_fifteen_centimetres_thick() -> None:
    import json

    features = json.loads((IPOL / "map.geojson").read_text())["features"]
    walls = [f for f in features if f["properties"]["kind"] == "wall"]
    assert walls
    assert {f["properties"]["thickness_m"] for f in walls} == {0.15}


# -- the people's dynamics ----------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_an_alternating_person_crosses_the_corridor_and_stays_inside_it(seed: int) -> None:
    ctx = context("a-3-1-5", seed)
    world = ctx.scenario.world
    corridor = world.rooms["corridor"]
    xy = samples(ctx)[:, 0]
    points = shapely.points(xy)
    assert shapely.covers(corridor, points).all()
    assert shapely.covers(world.free, points).all()
    # at least 0.2 m off the walls, and from wall to wall
    assert (shapely.distance(corridor.boundary, points) >= 0.2 - 1e-9).all()
    y0, y1 = corridor.bounds[1], corridor.bounds[3]
    assert xy[:, 1].min() <= y0 + 0.3 and xy[:, 1].max() >= y1 - 0.3
    # back and forth, many times, until the time limit
    vy = ctx.crowd.velocities_at(np.arange(0.0, 300.0, 0.05))[:, 0, 1]
    turns = np.count_nonzero(np.diff(np.sign(vy[vy != 0])) != 0)
    assert turns >= 50


@pytest.mark.parametrize("name", ["w-2-2-1", "w-2-12-1"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_walking_people_keep_to_free_space_at_walking_speed(name: str, seed: int) -> None:
    ctx = context(name, seed)
    world = ctx.scenario.world
    t = np.arange(0.0, 120.0, 0.05)
    xy = ctx.crowd.positions_at(t)
    points = shapely.points(xy.reshape(-1, 2))
    # graph routes keep 0.25 m from the walls (route_clearance_m)
    assert (shapely.distance(world.free.boundary, points) >= 0.25 - 1e-6).all()
    assert shapely.covers(world.free, points).all()
    speed = np.hypot(*ctx.crowd.velocities_at(t).transpose(2, 0, 1))
    moving = speed[speed > 0]
    assert moving.min() >= 0.6 - 1e-9 and moving.max() <= 1.3 + 1e-9
    # each person stands at the start for a delay within 0-10 s, then walks, then stands
    for h in range(ctx.crowd.n):
        started = t[speed[:, h] > 0]
        assert 0.0 <= started[0] <= 10.0 + 0.05
        assert speed[-1, h] == 0.0


def test_start_delays_differ_between_runs() -> None:
    def first_move(seed: int) -> float:
        ctx = context("w-2-2-1", seed)
        t = np.arange(0.0, 20.0, 0.01)
        v = np.hypot(*ctx.crowd.velocities_at(t)[:, 0].T)
        return float(t[v > 0][0])

    assert len({first_move(s) for s in range(1, 6)}) == 5


def test_the_standing_person_ends_in_the_doorway_and_stays(ward: World) -> None:
    ctx = context("s-2-1-1")
    xy = samples(ctx)[:, 0]
    doorway = ward.spots["doorway13"].xy
    assert np.allclose(xy[-1], doorway)
    arrived = np.flatnonzero(np.all(np.isclose(xy, doorway), axis=1))[0]
    assert np.allclose(xy[arrived:], doorway)
    assert arrived * 0.05 < 30.0  # she walks there within the first half minute


# -- the situations the scenarios pose ----------------------------------------------------


def robot_paths(ctx: RunContext) -> list[LineString]:
    """The empty-map path of every robot to every task."""
    nav = ctx.navigator
    return [
        LineString(nav.path(t.id, start))
        for start in ctx.scenario.robot_starts
        for t in ctx.scenario.spec.tasks
    ]


@pytest.mark.parametrize("name", ["w-2-2-1", "w-2-12-1", "a-3-1-5"])
def test_people_walk_on_or_across_the_robots_routes(name: str) -> None:
    ctx = context(name)
    paths = shapely.union_all(robot_paths(ctx))
    gaps = [paths.distance(LineString(h.route_xy)) for h in ctx.humans]
    # everybody's way comes within the personal space of a robot's way; most cross one
    assert max(gaps) < SOCIAL_RADIUS_M
    assert sum(g < 1e-9 for g in gaps) >= len(gaps) / 2


def test_the_standing_person_is_beside_the_near_robots_route_not_on_it(ward: World) -> None:
    ctx = context("s-2-1-1")
    nav = ctx.navigator
    starts = ctx.scenario.robot_starts
    near = int(np.argmin([nav.distance("task1", s) for s in starts]))
    path = LineString(nav.path("task1", starts[near]))
    far = LineString(nav.path("task1", starts[1 - near]))
    doorway = Point(ward.spots["doorway13"].xy)
    # outside the safety halt, inside the personal space; the other way keeps well clear
    assert 0.55 < path.distance(doorway) < SOCIAL_RADIUS_M
    assert far.distance(doorway) > 2 * SOCIAL_RADIUS_M


def test_the_alternating_person_separates_the_west_robots_from_the_east_tasks() -> None:
    ctx = context("a-3-1-5")
    line = LineString([(24.6, 6.3), (24.6, 8.7)])
    nav = ctx.navigator
    spec = ctx.scenario.spec
    west = [s for s in ctx.scenario.robot_starts if s[0] < 24.6]
    east_tasks = [t.id for t in spec.tasks if ctx.scenario.task_xy[t.id][0] > 24.6]
    assert len(west) == 2 and len(east_tasks) >= 3
    for start in west:
        for task in east_tasks:
            assert LineString(nav.path(task, start)).intersects(line)


@pytest.mark.parametrize("name", SCENARIOS)
def test_plans_run_to_tens_of_metres(name: str) -> None:
    ctx = context(name)
    nav = ctx.navigator
    nearest = [
        min(nav.distance(t.id, s) for s in ctx.scenario.robot_starts)
        for t in ctx.scenario.spec.tasks
    ]
    assert 8.0 <= max(nearest) <= 50.0


# -- the scenario files -------------------------------------------------------------------


@pytest.mark.parametrize("name", SCENARIOS)
def test_each_scenario_validates(name: str) -> None:
    result = CliRunner().invoke(cli, ["validate", str(IPOL / f"{name}.toml")])
    assert result.exit_code == 0, result.output
    assert result.output.startswith("ok: ")


@pytest.mark.parametrize("name", SCENARIOS)
def test_each_scenario_is_table_ii_shaped(name: str) -> None:
    ctx = context(name)
    spec = ctx.scenario.spec
    dyn, r, h, t = name.split("-")
    assert (len(spec.robots), len(spec.humans), len(spec.tasks)) == (int(r), int(h), int(t))
    assert {p.dynamics for p in spec.humans} == {dyn.upper()}
    assert (spec.strategy, spec.perception) == ("non-adaptive", "global")


def _code_params() -> list[object]:
    out: list[object] = []
    for name in SCENARIOS:
        for strategy, perception in CODES:
            # three robots and five tasks under global perception take about 1.3 s a run
            slow = name == "a-3-1-5" and perception == "global"
            marks = [pytest.mark.slow] if slow else []
            out.append(
                pytest.param(
                    name, strategy, perception, marks=marks, id=f"{name}-{strategy}-{perception}"
                )
            )
    return out


@pytest.mark.parametrize(("name", "strategy", "perception"), _code_params())
def test_every_task_is_done_within_the_time_limit(
    name: str, strategy: str, perception: str
) -> None:
    outcome = run_scenario(IPOL / f"{name}.toml", strategy=strategy, perception=perception, seed=1)
    record = outcome.record
    assert record["finished"], record
    assert record["sim_time_s"] < 300.0
    assert record["strategy"] == strategy and record["perception"] == perception
