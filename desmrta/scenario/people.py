"""People as a parsed scenario holds them, and their routes as one run walks them.

A route is either fixed by the file (places or points, resolved once when the scenario is
loaded) or drawn per run (``random_stops``): the draw needs the run's seed, so it happens
when the run's context is built, and one parsed scenario serves every seed.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import networkx as nx

from desmrta.interfaces import ResolvedHuman
from desmrta.maps import navgraph
from desmrta.rng import Streams
from desmrta.spec.model import HumanSpec

XY = tuple[float, float]


@dataclass(frozen=True, eq=False)
class RouteDraw:
    """A route to draw per run: ``n_stops`` places of ``graph`` from the stream ``stream``.

    The graph was checked when the scenario was loaded to hold two connected places at
    least, so a draw cannot fail.
    """

    graph: nx.Graph
    n_stops: int
    stream: str


@dataclass(frozen=True)
class PersonPlan:
    """One ``[[humans]]`` entry as parsed: its route in coordinates, or how to draw it.

    Attributes:
        spec: the person's spec; with a fixed graph route, ``pauses_s`` and ``cycles`` are
            already restated for the expanded route.
        field_path: ``humans[i]``, for messages.
        route_xy: the fixed route (empty when it is drawn).
        draw: how to draw the route per run, or ``None`` for a fixed one.
    """

    spec: HumanSpec
    field_path: str
    route_xy: tuple[XY, ...] = ()
    draw: RouteDraw | None = None

    def resolve(self, streams: Streams) -> ResolvedHuman:
        """The person as the run with ``streams`` walks: a drawn route is drawn here."""
        if self.draw is None:
            return ResolvedHuman(self.spec, self.route_xy, self.field_path)
        graph = self.draw.graph
        # a fresh Generator per name: the draw is the same whatever else the run draws first
        stops = navgraph.random_route(graph, streams.get(self.draw.stream), self.draw.n_stops)
        walked, at = navgraph.expand(graph, stops)
        route = tuple(navgraph.positions(graph, walked))
        return ResolvedHuman(restate_for_expansion(self.spec, at), route, self.field_path)


def route_stream(person_id: str) -> str:
    """The stream a person's random route is drawn from: the person's own, so adding a
    person never changes another's route."""
    return f"route/{person_id}"


def restate_for_expansion(h: HumanSpec, at: list[int]) -> HumanSpec:
    """``pauses_s`` and ``cycles`` of stops, restated for the waypoints of the expanded route.

    ``at[j]`` is stop ``j``'s index among the waypoints. A pause stays at its stop; the legs
    of a back-and-forth walk are counted between stops, so each becomes the waypoint legs it
    spans, in the order ``route_knots`` walks them (out, back, out, …).
    """
    n = at[-1] + 1 if at else 0
    pauses = [0.0] * n
    for j, p in enumerate(h.pauses_s):
        pauses[at[j]] += p
    cycles = h.cycles
    if cycles and len(at) >= 2:
        spans = [at[k + 1] - at[k] for k in range(len(at) - 1)]
        order = spans + spans[::-1]
        cycles = sum(order[k % len(order)] for k in range(cycles))
    return replace(h, pauses_s=tuple(pauses) if h.pauses_s else (), cycles=cycles)
