"""Human motion model ``scripted``: routes of waypoints with the paper's dynamics W, S, A.

- **W** walks the route once at its speed, pausing at waypoints, then stands at the end;
- **S** the same (a one-point route stands there from the start; a longer one walks there
  first, then stands);
- **A** walks back and forth along the route (e.g. across a corridor), ``cycles`` legs, or
  until the time limit when ``cycles = 0``.

Every person first stands at the route's start for a start delay drawn per run from the
person's own random stream (so adding a person never changes another's draw).

A ``routing = "graph"`` route arrives here already expanded to every waypoint walked (and a
random route already drawn, from stream ``route/<id>``): :mod:`desmrta.scenario.load` does both
when it loads the file, so every motion model gets coordinates and ``desmrta validate``
checks the route a run will walk.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from desmrta import (
    Distribution,
    HumanContext,
    HumanMotionModel,
    Registry,
    ResolvedHuman,
    Trajectory,
    hookimpl,
)


def draw(value: float | tuple[float, float] | Distribution, rng: np.random.Generator) -> float:
    """Draw a scalar: a number is fixed, ``[low, high]`` uniform, a table a distribution."""
    if isinstance(value, tuple):
        return float(rng.uniform(value[0], value[1]))
    if isinstance(value, Distribution):
        if value.kind == "fixed":
            return value.value
        if value.kind == "uniform":
            return float(rng.uniform(value.low, value.high))
        return max(0.0, float(rng.normal(value.mean, value.std)))
    return float(value)


def route_knots(
    route: Sequence[tuple[float, float]],
    speed_mps: float,
    pauses_s: Sequence[float],
    start_s: float,
    *,
    back_and_forth: bool,
    cycles: int,
    until_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Knot times and positions of a walk along ``route`` starting at ``start_s``."""
    pts = [np.asarray(p, dtype=float) for p in route]
    pause = list(pauses_s) + [0.0] * (len(pts) - len(pauses_s))
    times = [0.0, start_s] if start_s > 0 else [0.0]
    xy = [pts[0], pts[0]] if start_s > 0 else [pts[0]]
    t = start_s
    if pause[0] > 0:
        # a pause at the first waypoint is kept too (it only adds to the start delay)
        t += pause[0]
        times.append(t)
        xy.append(pts[0])
    order = list(range(len(pts)))
    legs = 0
    seq = order[1:]
    while True:
        t_pass = t
        for j in seq:
            leg = float(np.hypot(*(pts[j] - xy[-1])))
            t += leg / speed_mps
            times.append(t)
            xy.append(pts[j])
            if pause[j] > 0:
                t += pause[j]
                times.append(t)
                xy.append(pts[j])
            legs += 1
            if back_and_forth and cycles and legs >= cycles:
                break
        if not back_and_forth or (cycles and legs >= cycles) or t > until_s:
            break
        if t == t_pass:
            break  # coincident waypoints and no pauses: time never advances, stand for good
        order.reverse()
        seq = order[1:]
    return np.asarray(times), np.asarray(xy)


class ScriptedHumans:
    """Builds piecewise-linear trajectories from scenario routes."""

    Params = None

    def trajectories(self, humans: Sequence[ResolvedHuman], ctx: HumanContext) -> list[Trajectory]:
        out = []
        for h in humans:
            rng = ctx.streams.get(f"human/{h.spec.id}")
            delay = draw(h.spec.start_delay_s, rng)
            speed = draw(h.spec.speed_mps, rng)
            t, xy = route_knots(
                h.route_xy,
                speed,
                h.spec.pauses_s,
                delay,
                back_and_forth=h.spec.dynamics == "A",
                cycles=h.spec.cycles,
                until_s=ctx.time_limit_s,
            )
            out.append(Trajectory(h.spec.id, t, xy))
        return out


@hookimpl
def desmrta_register_human_motion(registry: Registry[HumanMotionModel]) -> None:
    registry.register(
        "scripted", ScriptedHumans(), description="waypoint routes with W/S/A dynamics"
    )
