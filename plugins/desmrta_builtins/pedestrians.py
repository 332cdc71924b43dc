"""Human motion model ``jupedsim``: people who walk their routes around each other and the robots.

The pedestrian dynamics are JuPedSim's (``jupedsim``, a maintained library with a C++ core):
``params.jupedsim.model`` picks one of its operational models,

- ``collision-free-speed`` — Tordeux et al.'s collision-free speed model
  (``CollisionFreeSpeedModelV2``: the variant whose repulsion parameters are per agent);
- ``social-force`` — Helbing and Molnár's social force model (``SocialForceModel``);
- ``anticipation-velocity`` — Xu et al.'s anticipation velocity model
  (``AnticipationVelocityModel``),

each with JuPedSim's default parameters. The walkable area is the world's free space.

A person walks the route a scripted person would (the same start delay and speed, drawn
from the same stream ``human/<id>``; the same W/S/A dynamics and pauses), but as a JuPedSim
agent steered waypoint by waypoint (a direct-steering journey: the strategic and tactical
levels are ours, the operational level JuPedSim's), so it gives way. A waypoint is reached
within ``arrive_m``; the last one of a walk (where the person then stands) within 5 cm.
JuPedSim walks an agent straight at its target, so a person who was pushed off their leg
round a corner (making way for a robot) and can no longer see the waypoint steers back to
the last place they saw it from: walking at it would press them into the wall for good,
beside the robot that waits for them (the hospital's standoffs, ``docs/model.md``).

**Robots** (and people another model walks) are *imposed agents*. JuPedSim cannot place an
agent (positions are read-only, and a new agent may not overlap an old one), so each is a
stand-in agent that the model cannot push and that every step is sent exactly where the
robot will be at the step's end: for the speed models a direct-steering agent whose
repulsions are zero and whose desired speed is the distance to go over dt; for the social
force model an agent of 10⁶ kg whose velocity is set to it. People see the stand-ins as
any other agent of the model. A stand-in's body is the robot's plus ``speed·dt`` (the
farthest a robot's command given within a step takes it from where the step was computed
for, :func:`desmrta.sim.kernel.crowd_process`), so a person who keeps off the stand-in
keeps off the robot. A stand-in falls behind only where its own model forbids the step:
the speed models stop an agent about to touch another, so a robot driving into a person's
body, or two robots driving through each other (``fmm`` does not avoid robots), leave
their stand-ins at the contact; a stand-in is put back where its robot is once JuPedSim
accepts an agent there. ``docs/performance.md`` gives the measured error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import shapely

from desmrta import (
    FloatArray,
    HumanContext,
    HumanMotionModel,
    ImposedAgent,
    Registry,
    ResolvedHuman,
    SpecError,
    Trajectory,
    hookimpl,
    spec_field,
)
from desmrta_builtins.humans import ScriptedHumans, draw

XY = tuple[float, float]

#: the last waypoint of a walk (where the person then stands) is reached this close
STAND_ARRIVE_M = 0.05
#: the walkable area is the free space opened by the body radius (by OPENING_M at least),
#: without holes smaller than SMALL_HOLE_M2 [m²], simplified to SIMPLIFY_M (see _walkable)
OPENING_M = 0.01
SMALL_HOLE_M2 = 0.01
SIMPLIFY_M = 0.05
#: walkable areas a process keeps (the oldest goes first)
WALKABLES_KEPT = 8
#: a stand-in farther than this from where it was sent is put there [m]
REPLACE_M = 0.01
#: the radius a stand-in is added with before it gets its body's
POINT_M = 0.001
#: the social force stand-in's mass [kg]: people's forces on it move it by < 1 µm a step
STAND_IN_MASS_KG = 1e6


@dataclass(frozen=True)
class JuPedSimParams:
    """Parameters of ``jupedsim`` (``[params.jupedsim]``)."""

    model: Literal["collision-free-speed", "social-force", "anticipation-velocity"] = spec_field(
        "collision-free-speed",
        doc="JuPedSim operational model: collision-free-speed, social-force or "
        "anticipation-velocity",
    )
    dt_s: float = spec_field(
        0.05, gt=0.0, le=0.1, doc="JuPedSim's time step (its own default is 0.01 s)"
    )
    radius_m: float = spec_field(0.25, gt=0.0, le=0.5, doc="a person's body radius")
    arrive_m: float = spec_field(
        0.3, gt=0.0, le=2.0, doc="a waypoint on the way is reached within this distance"
    )


class _Walk:
    """One person's plan: which waypoint next, how fast, when to stand."""

    def __init__(self, human: ResolvedHuman, delay_s: float, speed_mps: float, until_s: float):
        h = human.spec
        self.route = [(float(x), float(y)) for x, y in human.route_xy]
        n = len(self.route)
        self.pauses = list(h.pauses_s) + [0.0] * (n - len(h.pauses_s))
        self.speed = speed_mps
        # a pause at the first waypoint only adds to the start delay, as scripted
        self.hold_until = delay_s + self.pauses[0]
        self.until_s = until_s
        self.back_and_forth = h.dynamics == "A"
        self.cycles = h.cycles
        self.legs = 0
        self.step = 1
        self.j: int | None = 1 if n > 1 else None

    def leg_start(self) -> XY:
        """Where the current leg starts: the waypoint reached last (the start at first)."""
        assert self.j is not None
        return self.route[self.j - self.step]

    def last(self) -> bool:
        """The current target is where the person will stand."""
        if self.j is None:
            return True
        if not self.back_and_forth:
            return self.j == len(self.route) - 1
        return bool(self.cycles) and self.legs + 1 >= self.cycles

    def arrive(self, t: float) -> None:
        assert self.j is not None
        self.hold_until = t + self.pauses[self.j]
        self.legs += 1
        if self.last():
            self.j = None
            return
        nxt = self.j + self.step
        if not 0 <= nxt < len(self.route):
            self.step = -self.step
            nxt = self.j + self.step
        self.j = nxt

    def command(self, t: float, xy: XY, arrive_m: float) -> tuple[XY | None, float]:
        """Target and desired speed at ``t`` from ``xy`` (``None``: stand)."""
        if self.j is None or t < self.hold_until:
            return None, 0.0
        target = self.route[self.j]
        reach = STAND_ARRIVE_M if self.last() else arrive_m
        if math.hypot(target[0] - xy[0], target[1] - xy[1]) <= reach:
            self.arrive(t)
            return self.command(t, xy, arrive_m)
        return target, self.speed


class JuPedSimCrowd:
    """One run's JuPedSim simulation: the people, and the imposed agents' stand-ins."""

    def __init__(
        self,
        params: JuPedSimParams,
        walkable: Any,
        people: Sequence[tuple[ResolvedHuman, _Walk]],
        imposed: Sequence[ImposedAgent],
        file: Any,
        seed: int,
    ):
        # imported here, not with the plugin: every desmrta process loads the built-ins, and
        # JuPedSim's C++ core takes a tenth of a second to load where nobody walks under it
        import jupedsim as jps

        self.params = params
        self._dt = params.dt_s
        self.kind = params.model
        if self.kind == "social-force":
            model: Any = jps.SocialForceModel()
        elif self.kind == "anticipation-velocity":
            model = jps.AnticipationVelocityModel(rng_seed=seed)
        else:
            model = jps.CollisionFreeSpeedModelV2()
        self.sim = jps.Simulation(model=model, geometry=walkable, dt=self._dt)
        stage = self.sim.add_direct_steering_stage()
        self._journey = self.sim.add_journey(jps.JourneyDescription([stage]))
        self._stage = stage
        self._t = 0.0
        # a body outside the people's walkable area (a robot in a part of the map no person
        # can reach) gets no stand-in: it stays where it was last sent
        self._imposed: list[int | None] = []
        # a stand-in's body is its own and the farthest it can be off where the step was
        # computed for (a robot's command given within a step), so no person touches it
        self._radius = [
            (params.radius_m if a.radius_m is None else a.radius_m) + a.speed_mps * self._dt
            for a in imposed
        ]
        #: the area the people walk (see :func:`_walkable`)
        self.walkable = walkable
        #: how many times a stand-in was put back where it was sent, and how many times
        #: JuPedSim refused one that :meth:`_occupied` let through
        self.replaced = 0
        self.refused = 0
        self._sent = np.array([a.xy for a in imposed], dtype=float).reshape(-1, 2)
        for i, a in enumerate(imposed):
            radius = params.radius_m if a.radius_m is None else a.radius_m
            if not walkable.covers(shapely.Point(a.xy)):
                self._imposed.append(None)
                continue
            field = f"robots[{i}].start" if a.radius_m is not None else f"humans ({a.id!r})"
            aid = self._add(a.xy, radius, 0.0, stand_in=True, file=file, field=field)
            self.sim.agent(aid).model.radius = self._radius[i]
            self._imposed.append(aid)
        self._walks = [w for _, w in people]
        self._people: list[int] = []
        for h, w in people:
            self._people.append(
                self._add(
                    w.route[0],
                    params.radius_m,
                    0.0,
                    stand_in=False,
                    file=file,
                    field=f"{h.field_path}.route[0]",
                )
            )
        self._xy = self._read_positions()
        # a person pushed off their leg can lose sight of its end (JuPedSim's direct steering
        # walks straight at a target, through a wall if one is in the way): the last place
        # they saw it from, and on which leg (Walk.legs)
        shapely.prepare(walkable)
        self._seen: list[XY] = [w.route[0] for w in self._walks]
        self._seen_leg = [0] * len(self._walks)
        self._grid: list[tuple[XY, float]] = []
        self._target: dict[int, XY | None] = {}
        self._speed: dict[int, float] = {}

    @property
    def dt_s(self) -> float:
        return self._dt

    def _agent_parameters(self, xy: XY, radius: float, stand_in: bool) -> Any:
        import jupedsim as jps

        common = {
            "position": xy,
            "radius": radius,
            "journey_id": self._journey,
            "stage_id": self._stage,
            "desired_speed": 0.0,
        }
        if self.kind == "social-force":
            if stand_in:
                return jps.SocialForceModelAgentParameters(**common, mass=STAND_IN_MASS_KG)
            return jps.SocialForceModelAgentParameters(**common)
        if self.kind == "anticipation-velocity":
            if stand_in:
                # no repulsion, no wall buffer, and a reaction within one step: it goes
                # where it is sent
                return jps.AnticipationVelocityModelAgentParameters(
                    **common,
                    strength_neighbor_repulsion=0.0,
                    wall_buffer_distance=0.0,
                    reaction_time=min(self._dt, 1.0),
                    anticipation_time=0.0,
                    time_gap=0.1,
                )
            return jps.AnticipationVelocityModelAgentParameters(**common)
        if stand_in:
            return jps.CollisionFreeSpeedModelV2AgentParameters(
                **common,
                strength_neighbor_repulsion=0.0,
                strength_geometry_repulsion=0.0,
                time_gap=0.1,
            )
        return jps.CollisionFreeSpeedModelV2AgentParameters(**common)

    def _add(
        self, xy: XY, radius: float, speed: float, *, stand_in: bool, file: Any, field: str
    ) -> int:
        try:
            return int(self.sim.add_agent(self._agent_parameters(xy, radius, stand_in)))
        except RuntimeError as exc:
            # JuPedSim refuses a body that overlaps another or a wall: a user's placement
            raise SpecError(
                file=file,
                field=field,
                expected=f"a place where a body of radius {radius:g} m fits, clear of walls "
                "and of every robot and person",
                found=list(xy),
                hint=f"JuPedSim: {exc}",
            ) from None

    def positions(self) -> FloatArray:
        return self._xy.copy()

    def _read_positions(self) -> FloatArray:
        return np.array([self.sim.agent(i).position for i in self._people]).reshape(-1, 2)

    def imposed_positions(self) -> FloatArray:
        out = self._sent.copy()
        for k, aid in enumerate(self._imposed):
            if aid is not None:
                out[k] = self.sim.agent(aid).position
        return out

    def step(self, imposed_xy: FloatArray) -> FloatArray:
        dt = self._dt
        self._sent = np.asarray(imposed_xy, dtype=float).reshape(-1, 2).copy()
        for aid, (x, y) in zip(self._imposed, self._sent, strict=True):
            if aid is None:
                continue
            agent = self.sim.agent(aid)
            px, py = agent.position
            d = math.hypot(x - px, y - py)
            speed = min(d / dt, 10.0)
            if self.kind == "social-force":
                # the velocity is the stand-in's state: set it to the step's displacement;
                # a desired velocity equal to it leaves no driving force to change it
                agent.model.velocity = ((x - px) / dt, (y - py) / dt)
            if d > 1e-9:
                agent.target = (float(x), float(y))
            agent.model.desired_speed = speed if d > 1e-9 else 0.0
        out = self._xy
        # the neighbour grid JuPedSim builds at the start of this step (see _occupied)
        self._grid = [((float(p[0]), float(p[1])), self.params.radius_m) for p in out]
        self._grid += [
            (self.sim.agent(aid).position, self._radius[k])
            for k, aid in enumerate(self._imposed)
            if aid is not None
        ]
        commands = [
            walk.command(self._t, (out[k, 0], out[k, 1]), self.params.arrive_m)
            for k, walk in enumerate(self._walks)
        ]
        steer = self._in_sight(out, [c[0] for c in commands])
        for k, (aid, (target, speed)) in enumerate(zip(self._people, commands, strict=True)):
            target = steer[k]
            if target != self._target.get(aid) or speed != self._speed.get(aid):
                agent = self.sim.agent(aid)
                if target is not None:
                    agent.target = target
                agent.model.desired_speed = speed
                self._target[aid], self._speed[aid] = target, speed
        self.sim.iterate()
        self._t += dt
        self._xy = self._read_positions()
        self._replace_lagging()
        return self._xy.copy()

    def _in_sight(self, xy: FloatArray, targets: Sequence[XY | None]) -> list[XY | None]:
        """Where each person steers: their target, or, for one who cannot see it (pushed
        off their leg behind a corner, a robot or a crowd having made way for), back to the
        last place they saw it from, so they walk round the corner rather than into it.

        A person within a body's radius of their leg sees its end (a leg lies in the free
        space); others are tested, all in one vectorised call, only while off it.
        """
        steer = list(targets)
        off: list[int] = []
        for k, (walk, target) in enumerate(zip(self._walks, targets, strict=True)):
            if target is None:
                continue
            if self._seen_leg[k] != walk.legs:
                self._seen_leg[k] = walk.legs
                self._seen[k] = walk.leg_start()
            here = (float(xy[k, 0]), float(xy[k, 1]))
            if _to_segment_m(here, walk.leg_start(), target) <= self.params.radius_m:
                self._seen[k] = here
            else:
                off.append(k)
        if off:
            lines = shapely.linestrings([[(xy[k, 0], xy[k, 1]), targets[k]] for k in off])
            for k, sees in zip(off, shapely.covers(self.walkable, lines), strict=True):
                if sees:
                    self._seen[k] = (float(xy[k, 0]), float(xy[k, 1]))
                else:
                    steer[k] = self._seen[k]
        return steer

    def _replace_lagging(self) -> None:
        """Put a stand-in its model held back (two robots' stand-ins touching stop each
        other for good) where it was sent: a new agent, added as a point (JuPedSim refuses
        an agent that touches another), then given the body's radius; the old one goes at
        the start of the next step, before any interaction."""
        for k, aid in enumerate(self._imposed):
            if aid is None:
                continue
            x, y = self._sent[k]
            px, py = self.sim.agent(aid).position
            if math.hypot(x - px, y - py) <= REPLACE_M or self._occupied(x, y):
                continue
            try:
                new = int(self.sim.add_agent(self._agent_parameters((x, y), POINT_M, True)))
            except RuntimeError:
                self.refused += 1  # off the walkable area: next step
                continue
            self.sim.agent(new).model.radius = self._radius[k]
            self._grid.append(((float(x), float(y)), POINT_M))
            self.sim.mark_agent_for_removal(aid)
            self._imposed[k] = new
            self.replaced += 1

    def _occupied(self, x: float, y: float) -> bool:
        """JuPedSim would refuse a stand-in at ``(x, y)``, even as a point.

        It tests a new agent against its neighbour grid, which holds every agent as it was
        at the start of the last step (the stand-in to replace too, full size), so a
        stand-in is put back only once its robot is a body's radius away from it. Tested
        here because a refused ``add_agent`` costs what an accepted one does (a millisecond
        on a large map), and a stand-in held back would be tried every step.
        """
        return any(math.hypot(x - ox, y - oy) <= r + POINT_M for (ox, oy), r in self._grid)


class JuPedSimHumans:
    """Reactive people walking their scripted routes under a JuPedSim model."""

    Params = JuPedSimParams

    def __init__(self) -> None:
        # walkable areas by world, body radius and starts: a study runs one scenario many
        # times, and the opening of a large map takes most of a second
        self._walkables: dict[tuple[str, float, tuple[XY, ...]], Any] = {}

    def trajectories(self, humans: Sequence[ResolvedHuman], ctx: HumanContext) -> list[Trajectory]:
        """The plan: each walk as it would be with nobody in the way (the scripted twin)."""
        _check_routes(humans, ctx)
        return ScriptedHumans().trajectories(humans, ctx)

    def start(
        self, humans: Sequence[ResolvedHuman], ctx: HumanContext, imposed: Sequence[ImposedAgent]
    ) -> JuPedSimCrowd:
        params = ctx.params if isinstance(ctx.params, JuPedSimParams) else JuPedSimParams()
        _check_routes(humans, ctx)
        people = []
        for h in humans:
            rng = ctx.streams.get(f"human/{h.spec.id}")
            delay = draw(h.spec.start_delay_s, rng)  # the scripted twin's draws, in its order
            speed = draw(h.spec.speed_mps, rng)
            people.append((h, _Walk(h, delay, speed, ctx.time_limit_s)))
        seed = int(ctx.rng.integers(0, 2**63))
        return JuPedSimCrowd(
            params, self._walkable(params, humans, ctx), people, imposed, ctx.scenario_file, seed
        )

    def _walkable(
        self, params: JuPedSimParams, humans: Sequence[ResolvedHuman], ctx: HumanContext
    ) -> Any:
        starts = tuple((float(h.route_xy[0][0]), float(h.route_xy[0][1])) for h in humans)
        key = (ctx.world.content_hash, params.radius_m, starts)
        if not ctx.world.content_hash or key not in self._walkables:
            area = _walkable(ctx.world.free, params.radius_m, humans, ctx)
            if not ctx.world.content_hash:
                return area
            if len(self._walkables) >= WALKABLES_KEPT:
                del self._walkables[next(iter(self._walkables))]
            self._walkables[key] = area
        return self._walkables[key]


def _to_segment_m(p: XY, a: XY, b: XY) -> float:
    """Distance from ``p`` to the segment from ``a`` to ``b``."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    n2 = dx * dx + dy * dy
    u = 0.0 if n2 == 0.0 else min(1.0, max(0.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / n2))
    return math.hypot(p[0] - a[0] - u * dx, p[1] - a[1] - u * dy)


def _walkable(
    free: Any, radius_m: float, humans: Sequence[ResolvedHuman], ctx: HumanContext
) -> Any:
    """Where the people's bodies can be: the connected part of the free space they walk in
    (JuPedSim walks one), opened by the body radius, simplified.

    JuPedSim's cost grows with the walls near each person (every step, each person tests
    every wall within 4 m of its 4 m grid cell, once for itself and once per neighbour) and
    with the holes (its geometry build triangulates them), and a map polygonised from a
    raster has a staircase of 5 cm steps along every wall and specks of a few pixels. The
    opening (erode, then dilate, by ``radius_m``) loses no place a body fits: it fills the
    notches and gaps narrower than a body, the staircases' inner corners with them, and
    merges obstacles closer than a body's width (it also separates holes that touch at a
    point, on which JuPedSim 1.4.2's geometry builder segfaults). Then holes smaller than
    ``SMALL_HOLE_M2`` (four cells of a 0.05 m map: specks) go, and the simplification moves
    walls by at most ``SIMPLIFY_M`` (one cell).

    Raises:
        SpecError: a person starts in another part (the people of a run share one area), or
            closer to a wall than a body's radius.
    """
    starts = [shapely.Point(h.route_xy[0]) for h in humans]
    part = _part_of(
        free, starts, humans, ctx, "in the part of the free space where the other people walk"
    )
    opening = max(radius_m, OPENING_M)
    opened = _part_of(
        part.buffer(-opening, quad_segs=2).buffer(opening, quad_segs=2),
        starts,
        humans,
        ctx,
        f"where a body of radius {radius_m:g} m fits, clear of walls (and in the part of "
        "the free space where the other people walk)",
    )
    holes = [r for r in opened.interiors if shapely.Polygon(r).area >= SMALL_HOLE_M2]
    return shapely.Polygon(opened.exterior, holes).simplify(SIMPLIFY_M)


def _part_of(
    area: Any,
    starts: Sequence[Any],
    humans: Sequence[ResolvedHuman],
    ctx: HumanContext,
    where: str,
) -> Any:
    """The polygon of ``area`` where most people start; every one must start there."""
    parts = list(getattr(area, "geoms", [area]))
    part = max(parts, key=lambda g: sum(g.covers(p) for p in starts))
    for h, p in zip(humans, starts, strict=True):
        if not part.covers(p):
            raise SpecError(
                file=ctx.scenario_file,
                field=f"{h.field_path}.route[0]",
                expected=f"a start {where}",
                found=list(h.route_xy[0]),
                hint="JuPedSim walks one connected area",
            )
    return part


def _check_routes(humans: Sequence[ResolvedHuman], ctx: HumanContext) -> None:
    """Every route has waypoints (two for A) and every leg lies in the walkable area."""
    free = ctx.world.free
    for h in humans:
        route = h.route_xy
        if not route:
            raise SpecError(
                file=ctx.scenario_file,
                field=f"{h.field_path}.route",
                expected="at least one waypoint",
                found=[],
            )
        if h.spec.dynamics == "A" and len(route) < 2:
            raise SpecError(
                file=ctx.scenario_file,
                field=f"{h.field_path}.route",
                expected="at least two waypoints for dynamics 'A' (back and forth)",
                found=[list(p) for p in route],
            )
        for j in range(len(route) - 1):
            if not free.covers(shapely.LineString([route[j], route[j + 1]])):
                raise SpecError(
                    file=ctx.scenario_file,
                    field=f"{h.field_path}.route",
                    expected="every leg in the walkable area (the world's free space)",
                    found=f"the leg from {list(route[j])} to {list(route[j + 1])} crossing a "
                    "wall or obstacle",
                    hint='add a waypoint (e.g. at the door), or use routing = "graph"',
                )
        if not free.covers(shapely.Point(route[0])):
            raise SpecError(
                file=ctx.scenario_file,
                field=f"{h.field_path}.route[0]",
                expected="a start in the walkable area",
                found=list(route[0]),
            )


@hookimpl
def desmrta_register_human_motion(registry: Registry[HumanMotionModel]) -> None:
    registry.register(
        "jupedsim",
        JuPedSimHumans(),
        description="reactive people on their routes under a JuPedSim pedestrian model",
    )
