"""The navigation graph of human routes: named places joined by clear straight lines.

Nodes are a world's spots, door centres and room centres, keyed by name. Two nodes are
joined when the straight segment between them keeps ``clearance_m`` from every wall and
obstacle; the edge weighs its length. A route between two places is the shortest path, so a
scenario can say ``route = ["room3", "nurses_station"]`` and people walk through the doors.

Node attributes: ``xy`` (metres) and ``kind``: ``"room"``, ``"door"``, or a spot's role
(``"dock"``, ``"task"``, ``"waypoint"``, ``"spot"``). A room or door with the name of a spot
is that spot (the spot is the place the map's author chose for it). A room's centre is the
centroid of its free part, or, where that is near a wall or outside it (an L-shaped room, a
room with a desk), the point farthest from the walls (shapely's ``polylabel``).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import polylabel

from desmrta.spec.world import World

XY = tuple[float, float]

#: the node kinds a random route stops at by default
ROUTE_KINDS = ("room", "waypoint")


def build_graph(world: World, clearance_m: float = 0.25) -> nx.Graph:
    """The navigation graph of ``world``.

    Args:
        world: the map.
        clearance_m: the least distance of every edge from walls and obstacles.

    Returns:
        An undirected graph; ``graph.graph`` holds ``clearance_m`` and ``clear`` (the free
        space eroded by the clearance, which :func:`attach` uses).
    """
    graph = nx.Graph(clearance_m=float(clearance_m))
    for spot in world.spots.values():
        graph.add_node(spot.name, xy=spot.xy, kind=spot.role)
    for name, door in world.doors.items():
        if name not in graph:
            c = _door_centre(door)
            graph.add_node(name, xy=_xy(c), kind="door")
    for name, room in world.rooms.items():
        if name not in graph:
            c = _room_centre(room, world.free)
            if c is not None:
                graph.add_node(name, xy=_xy(c), kind="room")
    clear = world.free.buffer(-clearance_m) if clearance_m > 0 else world.free
    shapely.prepare(clear)
    graph.graph["clear"] = clear
    names = list(graph.nodes)
    xy = np.array([graph.nodes[n]["xy"] for n in names], dtype=float).reshape(-1, 2)
    inside = shapely.covers(clear, shapely.points(xy)) if len(names) else np.zeros(0, bool)
    ii, jj = np.triu_indices(len(names), k=1)
    keep = inside[ii] & inside[jj]
    ii, jj = ii[keep], jj[keep]
    if len(ii):
        segments = shapely.linestrings(np.stack([xy[ii], xy[jj]], axis=1))
        ok = shapely.covers(clear, segments)
        lengths = np.hypot(*(xy[jj] - xy[ii]).T)
        for i, j, length in zip(ii[ok], jj[ok], lengths[ok], strict=True):
            graph.add_edge(names[i], names[j], weight=float(length))
    return graph


def attach(graph: nx.Graph, name: str, xy: XY) -> nx.Graph:
    """A copy of ``graph`` with a point ``name`` at ``xy``, joined to every node it sees."""
    out = graph.copy()
    out.add_node(name, xy=(float(xy[0]), float(xy[1])), kind="point")
    clear = graph.graph["clear"]
    if not clear.covers(Point(xy)):
        return out
    others = list(graph.nodes(data="xy"))
    if not others:
        return out
    # one vectorised test of every sight line (a hospital's 70 nodes, for each of its
    # people's legs, were 0.7 s of loading one at a time)
    ends = np.array([p for _, p in others], dtype=float).reshape(-1, 2)
    start = np.broadcast_to(np.asarray(xy, dtype=float), ends.shape)
    seen = shapely.covers(clear, shapely.linestrings(np.stack([start, ends], axis=1)))
    lengths = np.hypot(*(ends - start).T)
    for (other, _), ok, length in zip(others, seen.tolist(), lengths.tolist(), strict=True):
        if ok:
            out.add_edge(name, other, weight=length)
    return out


def route_between(graph: nx.Graph, a: str, b: str) -> list[str]:
    """The shortest route from place ``a`` to place ``b``, as node names from ``a`` to ``b``.

    Raises:
        networkx.NodeNotFound: ``a`` or ``b`` is not a node.
        networkx.NetworkXNoPath: no chain of clear straight legs joins them.
    """
    return list(nx.shortest_path(graph, a, b, weight="weight"))


def expand(graph: nx.Graph, stops: Sequence[str]) -> tuple[list[str], list[int]]:
    """Join consecutive ``stops`` by their shortest routes.

    Returns:
        The node names walked, and the index of each stop in that list.

    Raises:
        as :func:`route_between`.
    """
    if not stops:
        return [], []
    walked = [stops[0]]
    at = [0]
    for a, b in itertools.pairwise(stops):
        walked += route_between(graph, a, b)[1:]
        at.append(len(walked) - 1)
    return walked, at


def random_route(
    graph: nx.Graph,
    rng: np.random.Generator,
    n_stops: int,
    kinds: Iterable[str] = ROUTE_KINDS,
) -> list[str]:
    """The stops of a random route: ``n_stops`` places of the given kinds, drawn from ``rng``.

    Stops are drawn uniformly among the candidate nodes of the connected part of the graph
    holding the most candidates (ties: the part whose first name sorts first), each different
    from the one before, so every leg can be walked. Join them with :func:`expand`.

    Raises:
        ValueError: fewer than two candidates are connected, or ``n_stops`` < 1.
    """
    if n_stops < 1:
        raise ValueError(f"n_stops must be ≥ 1, got {n_stops}")
    best = route_places(graph, kinds)
    stops = [best[int(rng.integers(len(best)))]]
    while len(stops) < n_stops:
        # draw among the others: the previous stop's index is skipped
        k = int(rng.integers(len(best) - 1))
        prev = best.index(stops[-1])
        stops.append(best[k + 1 if k >= prev else k])
    return stops


def route_places(graph: nx.Graph, kinds: Iterable[str] = ROUTE_KINDS) -> list[str]:
    """The places :func:`random_route` draws among: the candidate nodes (of ``kinds``) of
    the connected part holding the most, sorted by name (ties: the part whose first name
    sorts first). It depends on the graph only, so a scenario can be checked without a seed.

    Raises:
        ValueError: fewer than two candidates are connected.
    """
    wanted = set(kinds)
    best: list[str] = []
    for part in nx.connected_components(graph):
        found = sorted(n for n in part if graph.nodes[n]["kind"] in wanted)
        if len(found) > len(best) or (len(found) == len(best) and found and found < best):
            best = found
    if len(best) < 2:
        raise ValueError(f"fewer than two connected places of kinds {sorted(wanted)}")
    return best


def positions(graph: nx.Graph, names: Iterable[str]) -> list[XY]:
    """Coordinates of the named nodes."""
    return [graph.nodes[n]["xy"] for n in names]


def _xy(point: Point) -> XY:
    """Coordinates rounded to the micrometre, so a centre prints as the map's author meant."""
    return (round(float(point.x), 6), round(float(point.y), 6))


def _door_centre(door: BaseGeometry) -> Point:
    if door.geom_type in ("LineString", "MultiLineString"):
        return door.interpolate(0.5, normalized=True)
    return door.centroid


def _room_centre(room: BaseGeometry, free: BaseGeometry) -> Point | None:
    part = room.intersection(free)
    polys = [
        g
        for g in (part.geoms if isinstance(part, MultiPolygon) else [part])
        if isinstance(g, Polygon) and not g.is_empty
    ]
    if not polys:
        return None
    biggest = max(polys, key=lambda p: p.area)
    # the centroid where it is well inside (a rectangle's centre, not any point of its
    # medial axis, which is all polylabel promises); the pole of inaccessibility otherwise
    pole = polylabel(biggest, tolerance=0.01)
    centroid = biggest.centroid
    depth = biggest.exterior.distance(pole) if biggest.covers(pole) else 0.0
    if biggest.covers(centroid) and biggest.boundary.distance(centroid) >= 0.5 * depth:
        return centroid
    return pole
