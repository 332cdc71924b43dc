"""desmrta.maps.navgraph, and ``routing = "graph"`` routes in scenario files."""

from __future__ import annotations

import itertools
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from desmrta.cli.main import cli
from desmrta.errors import UserError
from desmrta.maps import navgraph
from desmrta.plugins import default_registries
from desmrta.rng import Streams
from desmrta.scenario.load import Scenario, load_scenario
from desmrta.sim.context import build_context
from desmrta.spec.world import Spot, World

ROOT = Path(__file__).resolve().parents[1]
IPOL = ROOT / "worlds" / "ipol"


@pytest.fixture(scope="module")
def ipol() -> World:
    from desmrta_builtins.worlds import GeoJSONLoader

    return GeoJSONLoader().load(IPOL)


@pytest.fixture(scope="module")
def ipol_graph(ipol: World) -> nx.Graph:
    return navgraph.build_graph(ipol)


def two_rooms(door_m: float = 1.0) -> World:
    """Two 4 m × 3 m rooms side by side; the wall between them (x 3.95–4.05) has a door."""
    outline = box(0.0, 0.0, 8.0, 3.0)
    wall = box(3.95, 0.0, 4.05, 3.0).difference(box(3.9, 1.5 - door_m / 2, 4.1, 1.5 + door_m / 2))
    free = outline.difference(wall)
    spots = {
        "a": Spot("a", (1.0, 0.5), "waypoint"),
        "b": Spot("b", (7.0, 0.5), "waypoint"),
        "dock": Spot("dock", (1.0, 2.5), "dock"),
    }
    rooms = {"west": box(0.0, 0.0, 3.95, 3.0), "east": box(4.05, 0.0, 8.0, 3.0)}
    doors = {"door": LineString([(4.0, 1.5 - door_m / 2), (4.0, 1.5 + door_m / 2)])}
    return World("two-rooms", Path("."), free, wall, rooms, doors, spots)


# -- the graph ----------------------------------------------------------------------------


def test_nodes_are_spots_doors_and_room_centres() -> None:
    g = navgraph.build_graph(two_rooms())
    assert set(g.nodes) == {"a", "b", "dock", "door", "west", "east"}
    assert g.nodes["door"] == {"xy": (4.0, 1.5), "kind": "door"}
    assert g.nodes["west"] == {"xy": (1.975, 1.5), "kind": "room"}
    assert g.nodes["dock"]["kind"] == "dock"


def test_edges_are_clear_straight_segments_weighted_by_length() -> None:
    world = two_rooms()
    g = navgraph.build_graph(world, clearance_m=0.25)
    assert not g.has_edge("a", "b")  # through the wall
    assert g.has_edge("a", "door") and g.has_edge("door", "b")
    assert g.edges["a", "door"]["weight"] == pytest.approx(np.hypot(3.0, 1.0))
    clear = world.free.buffer(-0.25)
    for u, v in g.edges:
        assert clear.covers(LineString([g.nodes[u]["xy"], g.nodes[v]["xy"]]))


def test_route_between_is_the_shortest_path_through_the_door() -> None:
    g = navgraph.build_graph(two_rooms())
    assert navgraph.route_between(g, "a", "b") == ["a", "door", "b"]
    walked, at = navgraph.expand(g, ["a", "b", "a", "a"])
    assert walked == ["a", "door", "b", "door", "a"]
    assert at == [0, 2, 4, 4]  # a stop repeated in place adds no waypoint


def test_a_door_narrower_than_twice_the_clearance_disconnects_the_rooms() -> None:
    g = navgraph.build_graph(two_rooms(door_m=1.0), clearance_m=0.6)
    assert not nx.has_path(g, "a", "b")
    with pytest.raises(nx.NetworkXNoPath):
        navgraph.route_between(g, "a", "b")
    with pytest.raises(nx.NodeNotFound):
        navgraph.route_between(g, "a", "nowhere")


def test_a_spot_named_like_a_room_stands_for_the_room(ipol: World) -> None:
    g = navgraph.build_graph(ipol)
    assert "nurses_station" in ipol.rooms
    assert g.nodes["nurses_station"]["xy"] == ipol.spots["nurses_station"].xy


def test_every_room_of_the_ward_reaches_every_other(ipol: World, ipol_graph: nx.Graph) -> None:
    places = [*ipol.rooms, *ipol.doors]
    assert set(places) <= set(ipol_graph.nodes)
    for a, b in itertools.combinations(places, 2):
        assert nx.has_path(ipol_graph, a, b), (a, b)
    # every named spot too: all of the ward is one graph
    assert nx.is_connected(ipol_graph)


def test_routes_go_through_the_doors(ipol_graph: nx.Graph) -> None:
    route = navgraph.route_between(ipol_graph, "room3", "room14")
    assert route[0] == "room3" and route[-1] == "room14"
    # out of room3 into the corridor and into room14: the legs cross the two door lines
    xy = navgraph.positions(ipol_graph, route)
    line = LineString(xy)
    assert line.crosses(LineString([(8.825, 8.775), (9.825, 8.775)]))  # door3
    assert line.crosses(LineString([(22.655, 6.225), (23.655, 6.225)]))  # door14


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_every_leg_of_every_route_keeps_its_clearance(
    ipol: World, ipol_graph: nx.Graph, data: st.DataObject
) -> None:
    names = sorted(ipol_graph.nodes)
    a = data.draw(st.sampled_from(names))
    b = data.draw(st.sampled_from(names))
    xy = navgraph.positions(ipol_graph, navgraph.route_between(ipol_graph, a, b))
    clear = ipol.free.buffer(-0.25 + 1e-9)
    for p, q in itertools.pairwise(xy):
        assert clear.covers(LineString([p, q]))


# -- random routes ------------------------------------------------------------------------


def test_random_routes_repeat_with_the_seed_and_differ_between_seeds(
    ipol_graph: nx.Graph,
) -> None:
    def draw(seed: int) -> list[str]:
        return navgraph.random_route(ipol_graph, np.random.default_rng(seed), 5)

    assert draw(1) == draw(1)
    assert draw(1) != draw(2)
    assert len({tuple(draw(s)) for s in range(10)}) == 10


def test_random_routes_stop_at_rooms_and_waypoints_never_twice_in_a_row(
    ipol_graph: nx.Graph,
) -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        stops = navgraph.random_route(ipol_graph, rng, 6)
        assert len(stops) == 6
        assert all(ipol_graph.nodes[s]["kind"] in ("room", "waypoint") for s in stops)
        assert all(a != b for a, b in itertools.pairwise(stops))
    docks = navgraph.random_route(ipol_graph, rng, 3, kinds=("dock",))
    assert all(ipol_graph.nodes[s]["kind"] == "dock" for s in docks)


def test_random_routes_need_two_connected_candidates() -> None:
    g = navgraph.build_graph(two_rooms(), clearance_m=0.6)  # the rooms are cut apart
    with pytest.raises(ValueError, match="fewer than two"):
        navgraph.random_route(g, np.random.default_rng(0), 3, kinds=("dock",))
    with pytest.raises(ValueError, match="n_stops"):
        navgraph.random_route(g, np.random.default_rng(0), 0)


def test_attach_joins_a_point_to_the_places_it_sees() -> None:
    g = navgraph.build_graph(two_rooms())
    h = navgraph.attach(g, "p", (2.5, 1.5))  # in line with the door, b is past its jamb
    assert "p" not in g
    assert h.has_edge("p", "door") and not h.has_edge("p", "b")
    assert navgraph.route_between(h, "p", "b") == ["p", "door", "b"]


# -- graph routes in scenario files -------------------------------------------------------

HEAD = f"""
world = "{IPOL.as_posix()}"
[[robots]]
id = "robot1"
start = "dock1"
[[tasks]]
id = "task1"
location = "bed3"
"""


def scenario(tmp_path: Path, human: str, seed: int | None = None) -> Scenario:
    file = tmp_path / "s.toml"
    file.write_text(HEAD + "[[humans]]\nid = 'h'\n" + human, encoding="utf-8")
    return load_scenario(file, default_registries(), seed=seed)


def test_a_graph_route_names_places_and_walks_through_the_doors(
    tmp_path: Path, ipol: World, ipol_graph: nx.Graph
) -> None:
    s = scenario(tmp_path, 'routing = "graph"\nroute = ["room3", "nurses_station"]')
    (h,) = s.people
    walked = navgraph.route_between(ipol_graph, "room3", "nurses_station")
    assert h.route_xy == tuple(navgraph.positions(ipol_graph, walked))
    assert h.route_xy[0] == ipol_graph.nodes["room3"]["xy"]
    assert h.route_xy[-1] == ipol.spots["nurses_station"].xy
    for p, q in itertools.pairwise(h.route_xy):
        assert ipol.free.covers(LineString([p, q]))


def test_a_straight_route_through_walls_is_refused_where_a_graph_route_is_not(
    tmp_path: Path,
) -> None:
    with pytest.raises(UserError, match="every straight leg"):
        scenario(tmp_path, 'route = ["bed3", "bed14"]')
    assert (
        len(scenario(tmp_path, 'routing = "graph"\nroute = ["bed3", "bed14"]').people[0].route_xy)
        > 2
    )


def test_pauses_and_cycles_follow_the_stops_of_the_expanded_route(tmp_path: Path) -> None:
    s = scenario(
        tmp_path,
        'routing = "graph"\ndynamics = "A"\ncycles = 3\n'
        'route = ["room3", "room11", "room12"]\npauses_s = [1.0, 2.0, 3.0]',
    )
    (h,) = s.people
    g = navgraph.build_graph(s.world)
    walked, at = navgraph.expand(g, ["room3", "room11", "room12"])
    assert len(h.route_xy) == len(walked)
    expected = [0.0] * len(walked)
    for j, p in zip(at, (1.0, 2.0, 3.0), strict=True):
        expected[j] = p
    assert h.spec.pauses_s == tuple(expected)
    # 3 crossings between stops: out, out, back = legs of room3→room11, room11→room12 twice
    spans = [at[1] - at[0], at[2] - at[1]]
    assert h.spec.cycles == spans[0] + 2 * spans[1]


def test_coordinates_join_a_graph_route(tmp_path: Path) -> None:
    s = scenario(tmp_path, 'routing = "graph"\nroute = [[9.0, 7.5], "room14"]')
    (h,) = s.people
    assert h.route_xy[0] == (9.0, 7.5)
    assert h.route_xy[-1] == navgraph.build_graph(s.world).nodes["room14"]["xy"]


def _walked(s: Scenario) -> tuple[tuple[float, float], ...]:
    """The route the first person walks in the run of ``s``'s seed."""
    return s.humans_for(Streams(s.spec.seed))[0].route_xy


def test_random_stops_draw_from_the_persons_route_stream(tmp_path: Path, ipol: World) -> None:
    text = 'routing = "graph"\nroute = []\nrandom_stops = 4'
    one = _walked(scenario(tmp_path, text, seed=1))
    assert one == _walked(scenario(tmp_path, text, seed=1))
    assert one != _walked(scenario(tmp_path, text, seed=2))
    g = navgraph.build_graph(ipol)
    stops = navgraph.random_route(g, Streams(1).get("route/h"), 4)
    walked, _ = navgraph.expand(g, stops)
    assert one == tuple(navgraph.positions(g, walked))


def test_a_parsed_scenario_draws_each_seeds_route_in_the_run_context(tmp_path: Path) -> None:
    text = 'routing = "graph"\nroute = []\nrandom_stops = 3\npauses_s = [1.0, 2.0]'
    parsed = scenario(tmp_path, text)
    (plan,) = parsed.people
    assert plan.draw is not None and plan.route_xy == ()  # nothing drawn while parsing
    for seed in (1, 2, 7):
        ctx = build_context(parsed, default_registries(), seed=seed)
        loaded = scenario(tmp_path, text, seed=seed)
        assert ctx.scenario.spec.seed == seed
        assert ctx.humans == loaded.humans_for(Streams(seed))
        # the pauses are restated for the drawn route's waypoints
        assert len(ctx.humans[0].spec.pauses_s) == len(ctx.humans[0].route_xy)
        assert sum(ctx.humans[0].spec.pauses_s) == 3.0


def test_a_world_with_no_two_connected_places_is_refused_before_any_seed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def lonely(graph: nx.Graph, kinds: object = ()) -> list[str]:
        raise ValueError("fewer than two connected places of kinds ['room']")

    monkeypatch.setattr(navgraph, "route_places", lonely)
    with pytest.raises(UserError, match="cannot draw a random route") as info:
        scenario(tmp_path, 'routing = "graph"\nroute = []\nrandom_stops = 3')
    assert info.value.field == "humans[0].random_stops"


@pytest.mark.parametrize(
    ("human", "field", "message"),
    [
        (
            'routing = "graph"\nroute = ["room3", "nurse_station"]',
            "humans[0].route[1]",
            "unknown place 'nurse_station'; did you mean 'nurses_station'",
        ),
        (
            'routing = "graph"\nroute_clearance_m = 0.6\nroute = ["room3", "room14"]',
            "humans[0].route[1]",
            "expected a place reachable from route[0] ('room3') through the navigation "
            "graph, found 'room14'",
        ),
        (
            'routing = "graph"\nroute = ["room3", [24.6, 6.4]]',
            "humans[0].route[1]",
            "[24.6, 6.4] sees no other place with 0.25 m clearance",
        ),
        (
            'routing = "graph"\nroute = []\nrandom_stops = 1',
            "humans[0].random_stops",
            "expected 0, or an integer ≥ 2",
        ),
        (
            'routing = "graph"\nroute = ["room3"]\nrandom_stops = 3',
            "humans[0].route",
            "expected [] when random_stops is set",
        ),
        (
            "route = []\nrandom_stops = 3",
            "humans[0].routing",
            'expected "graph" when random_stops is set',
        ),
        (
            'routing = "graph"\nroute = ["room3", [50.0, 7.5]]',
            "humans[0].route[1]",
            "expected a point in the map's free space, found [50.0, 7.5]",
        ),
        (
            'routing = "graph"\nroute = []',
            "humans[0].route",
            "expected at least one waypoint",
        ),
        (
            'routing = "graph"\ndynamics = "A"\nroute = ["room3"]',
            "humans[0].route",
            "expected at least two waypoints for dynamics 'A'",
        ),
        (
            'routing = "graph"\nroute = ["room3", "room4"]\npauses_s = [1, 2, 3]',
            "humans[0].pauses_s",
            "expected at most one pause per waypoint (2)",
        ),
        (
            'routing = "curvy"\nroute = ["room3"]',
            "humans[0].routing",
            "unknown value 'curvy'; known: 'graph', 'straight'",
        ),
    ],
)
def test_mistakes_in_graph_routes_name_the_field(
    tmp_path: Path, human: str, field: str, message: str
) -> None:
    with pytest.raises(UserError) as info:
        scenario(tmp_path, human)
    assert info.value.field == field
    assert message in info.value.detail
    assert info.value.file == str(tmp_path / "s.toml")


def test_an_unknown_place_exits_with_status_2(tmp_path: Path) -> None:
    file = tmp_path / "s.toml"
    file.write_text(HEAD + "[[humans]]\nid = 'h'\nrouting = 'graph'\nroute = ['room33', 'room4']")
    result = CliRunner().invoke(cli, ["validate", str(file)])
    assert result.exit_code == 2
    assert "humans[0].route[0]: unknown place 'room33'; did you mean" in result.output


def test_the_graph_is_built_once_per_clearance(ipol: World) -> None:
    g = navgraph.build_graph(ipol, 0.25)
    assert g.graph["clearance_m"] == 0.25
    assert shapely.equals(g.graph["clear"], ipol.free.buffer(-0.25))
