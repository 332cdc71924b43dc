"""Read a scenario file once: TOML → overrides → frozen spec → checked against its world."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import networkx as nx
import shapely

from desmrta.errors import SpecError, UnknownNameError, UserError, describe
from desmrta.interfaces import ResolvedHuman
from desmrta.maps import navgraph
from desmrta.plugins import Registries
from desmrta.rng import Streams
from desmrta.scenario.caches import Caches
from desmrta.scenario.people import (
    PersonPlan,
    RouteDraw,
    restate_for_expansion,
    route_stream,
)
from desmrta.spec.model import (
    PERSON_RADIUS_M,
    Distribution,
    HumanSpec,
    Location,
    ScenarioSpec,
)
from desmrta.spec.overrides import apply_overrides, override_key
from desmrta.spec.schema import parse
from desmrta.spec.world import World

XY = tuple[float, float]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario, with its world loaded and every name resolved.

    Nothing in it is drawn at random: one scenario serves every seed (:meth:`with_seed`),
    and what a run draws (a ``random_stops`` route) is drawn from the run's streams when
    its context is built (:meth:`humans_for`).

    Attributes:
        spec: the frozen spec, overrides applied; ``spec.seed`` is the run's default seed.
        file: the scenario file.
        world: the loaded world.
        robot_starts: start position of each robot, in spec order.
        task_xy: location of each task by id.
        people: each person's route in coordinates, or how to draw it. A ``graph`` route is
            expanded to every place walked through, and its spec's ``pauses_s`` and
            ``cycles`` are restated for the expanded route (a pause per waypoint, legs
            between waypoints).
        plugin_params: validated parameter objects by plugin name (``None`` if it takes none).
    """

    spec: ScenarioSpec
    file: Path
    world: World
    robot_starts: tuple[XY, ...]
    task_xy: Mapping[str, XY]
    people: tuple[PersonPlan, ...]
    plugin_params: Mapping[str, Any]

    def with_seed(self, seed: int | None) -> Scenario:
        """The same scenario run with ``seed`` (``None``: the file's)."""
        if seed is None or seed == self.spec.seed:
            return self
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SpecError(file=self.file, field="seed", expected="an integer ≥ 0", found=seed)
        return replace(self, spec=replace(self.spec, seed=seed))

    def humans_for(self, streams: Streams) -> tuple[ResolvedHuman, ...]:
        """The people as the run with ``streams`` walks them (random routes drawn)."""
        return tuple(p.resolve(streams) for p in self.people)


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file, turning every failure into a :class:`UserError` naming the file."""
    if not path.exists():
        raise UserError("file not found", file=path)
    if path.is_dir():
        raise UserError("expected a TOML file, found a folder", file=path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"not valid TOML: {exc}", file=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read: {exc}", file=path) from None


def load_scenario(
    path: str | Path,
    registries: Registries,
    overrides: Iterable[str] = (),
    *,
    strategy: str | None = None,
    perception: str | None = None,
    seed: int | None = None,
    caches: Caches | None = None,
) -> Scenario:
    """Read, override, parse and check a scenario file.

    Args:
        path: the scenario TOML file.
        registries: the plugins to resolve names against.
        overrides: ``--set`` strings, applied before validation.
        strategy, perception, seed: CLI choices that replace the file's.
        caches: the session's worlds and graphs (default: none kept).

    Raises:
        UserError: anything wrong with the file, its world or the overrides.
    """
    file = Path(path)
    overrides = list(overrides)
    raw = read_toml(file)
    raw = apply_overrides(raw, overrides, file=file)
    # which command-line option put each key there, so an error does not blame the file
    sources = {override_key(text): f"--set {text}" for text in overrides}
    for key, choice in (("strategy", strategy), ("perception", perception), ("seed", seed)):
        if choice is not None:
            raw[key] = choice
            sources[key] = f"--{key} {choice}"
    try:
        return _load(file, raw, registries, caches or Caches())
    except UserError as exc:
        _blame_option(exc, file, sources)
        raise


def _load(file: Path, raw: dict[str, Any], registries: Registries, caches: Caches) -> Scenario:
    spec = parse(ScenarioSpec, raw, file=file)
    if not spec.name:
        spec = replace(spec, name=file.stem)
    _check_plugins(spec, registries, file)
    _check_backends(spec, file)
    params = _plugin_params(spec, registries, file)
    world = load_world(
        resolve_world_path(spec.world, file), registries, file=file, field="world", caches=caches
    )
    _check_ids(spec, file)
    inflation = spec.navigation.robot_radius_m + spec.navigation.clearance_margin_m
    starts = tuple(
        _robot_point(world, r.start, inflation, file, f"robots[{i}].start")
        for i, r in enumerate(spec.robots)
    )
    tasks = {
        t.id: _robot_point(world, t.location, inflation, file, f"tasks[{i}].location")
        for i, t in enumerate(spec.tasks)
    }
    graphs: dict[float, nx.Graph] = {}
    people = tuple(
        _resolve_human(world, spec, i, file, graphs, caches) for i in range(len(spec.humans))
    )
    _check_starts_apart(spec, starts, people, file)
    _check_faults(spec, file)
    return Scenario(spec, file, world, starts, tasks, people, params)


def _check_backends(spec: ScenarioSpec, file: Path) -> None:
    """An optional compiled backend that is not installed is the user's to fix, here."""
    from desmrta.coordination.risk_compiled import available

    # (field, its value, the value that needs numba, the other values, the one to suggest)
    for name, value, needs, others, fallback in (
        ("market.risk_backend", spec.market.risk_backend, "numba", '"numpy"', '"numpy"'),
        (
            "tracking.backend",
            spec.tracking.backend,
            "compiled",
            '"batched" or "filterpy"',
            '"batched"',
        ),
    ):
        if value == needs and not available():
            raise SpecError(
                file=file,
                field=name,
                expected=f'{others}, or "{needs}" with numba installed',
                found=needs,
                hint="numba (a dependency of desmrta) does not import: reinstall it, or use "
                + fallback,
            )


def _check_starts_apart(
    spec: ScenarioSpec, starts: Sequence[XY], humans: Sequence[PersonPlan], file: Path
) -> None:
    """No robot starts inside a person: where a person stands at t = 0 (the first point of
    their route) is at least a robot's and a person's radius from every robot's start. A
    route drawn per run (``random_stops``) is checked by nobody here: it starts at a graph
    place, which keeps ``route_clearance_m`` from walls, not from robots."""
    least = spec.navigation.robot_radius_m + PERSON_RADIUS_M
    for i, xy in enumerate(starts):
        for j, h in enumerate(humans):
            if not h.route_xy:
                continue  # drawn per run, or a recording (its people enter when it says)
            d = math.dist(xy, h.route_xy[0])
            if d < least:
                raise SpecError(
                    file=file,
                    field=f"robots[{i}].start",
                    expected=f"a start at least {least:g} m from every person's start "
                    f"(robot radius + a person's {PERSON_RADIUS_M:g} m)",
                    found=list(xy),
                    hint=f"humans[{j}] ({h.spec.id!r}) starts {d:.3f} m from it",
                )


def _blame_option(exc: UserError, file: Path, sources: Mapping[str, str]) -> None:
    """Say which command-line option supplied the value an error in ``file`` is about."""
    if exc.file != str(file) or not exc.field:
        return
    for key in sorted(sources, key=len, reverse=True):  # the most specific key first
        option = sources[key]
        if exc.field == key or exc.field.startswith((f"{key}.", f"{key}[")):
            exc.annotate(f"from {option}")
            return


def load_world(
    path: Path,
    registries: Registries,
    *,
    file: Path | None,
    field: str,
    caches: Caches | None = None,
) -> World:
    """Load a world with the first loader (by name) that accepts ``path``.

    With ``caches``, a world already loaded from the same file (same modification time and
    size) with the same plugins is reused.
    """
    if not path.exists():
        raise SpecError(
            file=file,
            field=field,
            expected="a world folder or map file",
            found=str(path),
            hint="no such file or folder",
        )
    key = world_key(path, registries) if caches is not None else None
    cached = caches.world(key) if caches is not None else None
    if cached is not None:
        return cached
    for name in registries.world_loaders.names():
        # get(), not the entry: a loader name two plugins registered is an error, not a pick
        loader = registries.world_loaders.get(name, file=file, field=field)
        if loader.can_load(path):
            world = loader.load(path)
            shapely.prepare(world.free)  # every location and route check asks it "covers?"
            if caches is not None:
                caches.remember_world(key, world)
            return world
    raise UserError(
        f"no world loader reads {path} (loaders: {', '.join(registries.world_loaders.names())})",
        file=file,
        field=field,
    )


def world_key(path: Path, registries: Registries) -> tuple[Any, ...] | None:
    """What a loaded world is kept under: its file, that file's modification time and size,
    and the plugins that read it (``None``: a file that cannot be stat'ed)."""
    target = path / "map.geojson" if path.is_dir() else path
    try:
        st = target.stat()
    except OSError:
        return None
    return (str(target.resolve()), st.st_mtime_ns, st.st_size, id(registries))


def resolve_world_path(text: str, file: Path) -> Path:
    """The world a scenario file names, relative to the file's folder."""
    p = Path(text)
    return p if p.is_absolute() else (file.parent / p)


def _check_plugins(spec: ScenarioSpec, regs: Registries, file: Path) -> None:
    regs.strategies.entry(spec.strategy, file=str(file), field="strategy")
    regs.perception.entry(spec.perception, file=str(file), field="perception")
    regs.social_cost.entry(spec.social_cost, file=str(file), field="social_cost")
    regs.navigation.entry(spec.navigation.model, file=str(file), field="navigation.model")
    for i, h in enumerate(spec.humans):
        regs.human_motion.entry(h.motion, file=str(file), field=f"humans[{i}].motion")


def _plugin_params(spec: ScenarioSpec, regs: Registries, file: Path) -> dict[str, Any]:
    """Validate every ``[params.NAME]`` table against plugin NAME's ``Params`` dataclass."""
    kinds = (regs.strategies, regs.perception, regs.social_cost, regs.navigation, regs.human_motion)
    known: dict[str, Any] = {}
    for registry in kinds:
        for entry in registry.entries():
            known.setdefault(entry.name, entry.obj)
    for name in spec.params:
        if name not in known:
            err = UnknownNameError("plugin", name, known, file=file, field=f"params.{name}")
            hint = regs.missing_hint(name)
            if hint:
                err.annotate(hint)
            raise err
    used = {spec.strategy, spec.perception, spec.social_cost, spec.navigation.model}
    used |= {h.motion for h in spec.humans}
    out: dict[str, Any] = {}
    for name in sorted(used | set(spec.params)):
        params_cls = getattr(known[name], "Params", None)
        table = spec.params.get(name, {})
        if params_cls is None:
            if table:
                raise SpecError(
                    file=file, field=f"params.{name}", expected="no parameters", found=dict(table)
                )
            out[name] = None
        else:
            out[name] = parse(params_cls, dict(table), file=file, path=f"params.{name}")
    return out


def _check_ids(spec: ScenarioSpec, file: Path) -> None:
    groups: Sequence[tuple[str, Sequence[Any]]] = (
        ("robots", spec.robots),
        ("tasks", spec.tasks),
        ("humans", spec.humans),
    )
    for group, items in groups:
        seen: dict[str, int] = {}
        for i, item in enumerate(items):
            if item.id in seen:
                raise SpecError(
                    file=file,
                    field=f"{group}[{i}].id",
                    expected=f"an id unique among {group}",
                    found=item.id,
                    hint=f"{group}[{seen[item.id]}].id is {item.id!r} too",
                )
            seen[item.id] = i


def resolve_location(world: World, loc: Location, file: Path, field: str) -> XY:
    """A spot name or ``[x, y]`` as coordinates, checked to lie in the map's free space."""
    if isinstance(loc, str):
        if loc not in world.spots:
            raise UnknownNameError("spot", loc, world.spots, file=file, field=field)
        xy = world.spots[loc].xy
    else:
        xy = (float(loc[0]), float(loc[1]))
    point = shapely.Point(xy)
    if not world.free.covers(point):
        where = "outside the map" if not world.free.envelope.covers(point) else "inside an obstacle"
        raise SpecError(
            file=file,
            field=field,
            expected="a point in the map's free space",
            found=list(xy),
            hint=f"it is {where} of world {world.name!r}",
        )
    return xy


def _robot_point(world: World, loc: Location, inflation: float, file: Path, field: str) -> XY:
    xy = resolve_location(world, loc, file, field)
    clearance = world.clearance(xy)
    if clearance < inflation:
        raise SpecError(
            file=file,
            field=field,
            expected=f"a point at least {inflation:g} m from every wall (robot radius + margin)",
            found=list(xy),
            hint=f"it is {clearance:.3f} m from the nearest wall",
        )
    return xy


def _resolve_human(
    world: World,
    spec: ScenarioSpec,
    i: int,
    file: Path,
    graphs: dict[float, nx.Graph],
    caches: Caches,
) -> PersonPlan:
    h = spec.humans[i]
    base = f"humans[{i}]"
    draw: RouteDraw | None = None
    at: list[int] = []
    if h.routing == "graph":
        graph = graphs.get(h.route_clearance_m)
        if graph is None:
            graph = graphs[h.route_clearance_m] = caches.graph(world, h.route_clearance_m)
        if h.random_stops:
            draw = _route_draw(world, graph, h, file, base)
            route: tuple[XY, ...] = ()
            n_stops = h.random_stops
        else:
            route, at = _graph_route(world, graph, h, file, base)
            n_stops = len(at)
    else:
        if h.random_stops:
            raise SpecError(
                file=file,
                field=f"{base}.routing",
                expected='"graph" when random_stops is set (stops are drawn from its places)',
                found=h.routing,
            )
        route = tuple(
            resolve_location(world, loc, file, f"{base}.route[{j}]")
            for j, loc in enumerate(h.route)
        )
        n_stops = len(route)
    if h.motion == "scripted":
        if not route and draw is None:
            raise SpecError(
                file=file, field=f"{base}.route", expected="at least one waypoint", found=[]
            )
        if h.dynamics == "A" and n_stops < 2:
            raise SpecError(
                file=file,
                field=f"{base}.route",
                expected="at least two waypoints for dynamics 'A' (back and forth)",
                found=[list(p) for p in route],
            )
    if h.motion == "scripted" and h.routing == "straight":
        # graph legs are clear by construction
        for j in range(len(route) - 1):
            leg = shapely.LineString([route[j], route[j + 1]])
            if not world.free.covers(leg):
                raise UserError(
                    "expected every straight leg of the route in free space, found the leg "
                    f"from route[{j}] {list(route[j])} to route[{j + 1}] {list(route[j + 1])} "
                    "crossing a wall or obstacle; add a waypoint (e.g. at the door)",
                    file=file,
                    field=f"{base}.route",
                )
    if len(h.pauses_s) > n_stops:
        raise SpecError(
            file=file,
            field=f"{base}.pauses_s",
            expected=f"at most one pause per waypoint ({n_stops})",
            found=list(h.pauses_s),
        )
    for j, p in enumerate(h.pauses_s):
        if p < 0:
            raise SpecError(
                file=file, field=f"{base}.pauses_s[{j}]", expected="a number ≥ 0", found=p
            )
    speed = h.speed_mps  # each number is bounded by the spec; the pair must be in order
    if isinstance(speed, tuple) and not 0 < speed[0] <= speed[1]:
        raise SpecError(
            file=file,
            field=f"{base}.speed_mps",
            expected="[low, high] with 0 < low ≤ high",
            found=list(speed),
        )
    delay = h.start_delay_s
    if isinstance(delay, Distribution) and delay.kind == "uniform" and delay.low > delay.high:
        raise SpecError(
            file=file,
            field=f"{base}.start_delay_s.high",
            expected=f"a number ≥ low ({delay.low:g})",
            found=delay.high,
        )
    if isinstance(delay, float) and delay < 0:
        raise SpecError(
            file=file, field=f"{base}.start_delay_s", expected="a number ≥ 0", found=delay
        )
    if draw is not None:
        return PersonPlan(h, base, draw=draw)
    if h.routing == "graph":
        h = restate_for_expansion(h, at)
    return PersonPlan(h, base, route)


def _route_draw(world: World, graph: nx.Graph, h: HumanSpec, file: Path, base: str) -> RouteDraw:
    """A ``random_stops`` route, checked to be drawable whatever the seed.

    The stops are drawn per run, from the person's stream of the run's seed
    (:meth:`PersonPlan.resolve`), so the route changes with ``--seed`` and a study's run
    seeds, and never with other people.
    """
    if h.random_stops < 2:
        raise SpecError(
            file=file,
            field=f"{base}.random_stops",
            expected="0, or an integer ≥ 2 (a route joins two places at least)",
            found=h.random_stops,
        )
    if h.route:
        raise SpecError(
            file=file,
            field=f"{base}.route",
            expected="[] when random_stops is set (the stops are drawn)",
            found=list(h.route),
        )
    try:
        navgraph.route_places(graph)  # the draw's only failure depends on the graph alone
    except ValueError as exc:
        raise UserError(
            f"cannot draw a random route in world {world.name!r}: {exc}",
            file=file,
            field=f"{base}.random_stops",
        ) from None
    return RouteDraw(graph, h.random_stops, route_stream(h.id))


def _graph_route(
    world: World, graph: nx.Graph, h: HumanSpec, file: Path, base: str
) -> tuple[tuple[XY, ...], list[int]]:
    """A ``graph`` route: its places joined by shortest paths.

    Returns:
        The coordinates walked, and the index in them of each stop.
    """
    stops = []
    for j, loc in enumerate(h.route):
        field = f"{base}.route[{j}]"
        if isinstance(loc, str):
            if loc not in graph:
                raise UnknownNameError("place", loc, graph.nodes, file=file, field=field)
            stops.append(loc)
        else:
            xy = resolve_location(world, loc, file, field)
            graph = navgraph.attach(graph, field, xy)
            stops.append(field)
    for j in range(1, len(stops)):
        if not nx.has_path(graph, stops[j - 1], stops[j]):
            raise SpecError(
                file=file,
                field=f"{base}.route[{j}]",
                expected=f"a place reachable from route[{j - 1}] "
                f"({describe(h.route[j - 1])}) through the navigation graph",
                found=h.route[j],
                hint=_no_path_hint(graph, h, stops, j),
            )
    walked, at = navgraph.expand(graph, stops)
    return tuple(navgraph.positions(graph, walked)), at


def _no_path_hint(graph: nx.Graph, h: HumanSpec, stops: list[str], j: int) -> str:
    clearance_m = h.route_clearance_m
    for k in (j - 1, j):
        if graph.degree(stops[k]) == 0:
            return (
                f"{describe(h.route[k])} sees no other place with {clearance_m:g} m clearance "
                "(is it that close to a wall?); lower route_clearance_m or add a waypoint"
            )
    return (
        f"no chain of straight legs keeping {clearance_m:g} m from the walls joins them; "
        "check the doors between them, or lower route_clearance_m"
    )


def _check_faults(spec: ScenarioSpec, file: Path) -> None:
    """Faults must name robots of the scenario and sensible intervals."""
    robots = [r.id for r in spec.robots]
    f = spec.faults

    def robot(name: str, field: str) -> None:
        if name not in robots:
            raise UnknownNameError("robot", name, robots, file=file, field=field)

    for i, rf in enumerate(f.robot_failures):
        robot(rf.robot, f"faults.robot_failures[{i}].robot")
    for i, sd in enumerate(f.slowdowns):
        robot(sd.robot, f"faults.slowdowns[{i}].robot")
    for i, part in enumerate(f.partitions):
        seen: set[str] = set()
        for g, group in enumerate(part.groups):
            for j, name in enumerate(group):
                robot(name, f"faults.partitions[{i}].groups[{g}][{j}]")
                if name in seen:
                    raise UserError(
                        f"expected each robot in one group only, found {name!r} twice",
                        file=file,
                        field=f"faults.partitions[{i}].groups",
                    )
                seen.add(name)
        if part.to_s < part.from_s:
            raise SpecError(
                file=file,
                field=f"faults.partitions[{i}].to_s",
                expected=f"a time ≥ from_s ({part.from_s:g})",
                found=part.to_s,
            )
    lat = f.latency
    if lat is not None and lat.kind == "uniform" and lat.low > lat.high:
        raise SpecError(
            file=file,
            field="faults.latency.high",
            expected=f"a number ≥ low ({lat.low:g})",
            found=lat.high,
        )
