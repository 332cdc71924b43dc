"""The navigation check: distances, paths and the safety rule on the tiny world, and a run."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from desmrta.plugins import Registries
from desmrta.spec.model import NavigationSpec
from desmrta.spec.world import World
from desmrta.testing.base import Subject, check_params, check_runs, is_real, with_plugin
from desmrta.testing.tiny import AROUND, NEAR, SEALED, START, scenario_file, tiny_world


def _check_navigator(s: Subject, nav: Any, spec: NavigationSpec, world: World) -> Any:
    distance = s.method(nav, "distance", "the navigator build() returned")
    path = s.method(nav, "path", "the navigator")
    must_halt = s.method(nav, "must_halt", "the navigator")
    tol = 2.0 * spec.resolution_m + 1e-6
    out: dict[str, Any] = {}
    for goal, xy in (("near", NEAR), ("around", AROUND)):
        call = f"distance({goal!r}, {START})"
        d = s.call(call, distance, goal, START)
        if not is_real(d) or not math.isfinite(d) or d < 0:
            s.fail(f"{call} = {d!r} for a reachable goal: expected a finite number ≥ 0")
        if d < math.dist(START, xy) - tol:
            s.fail(
                f"{call} = {d:.3f} m is shorter than the straight line "
                f"({math.dist(START, xy):.3f} m)"
            )
        here = s.call(f"distance({goal!r}, goal)", distance, goal, xy)
        if not is_real(here) or not 0 <= here <= tol:
            s.fail(f"distance({goal!r}, {xy}) at the goal itself = {here!r}: expected about 0")
        call = f"path({goal!r}, {START})"
        p = s.call(call, path, goal, START)
        if not isinstance(p, np.ndarray) or p.ndim != 2 or p.shape[1:] != (2,) or len(p) < 1:
            s.fail(f"{call} returned {getattr(p, 'shape', type(p).__name__)}: expected (N, 2)")
        if not np.isfinite(p).all():
            s.fail(f"{call} has non-finite waypoints")
        if math.dist(p[0], START) > tol:
            s.fail(f"{call} starts at {p[0].tolist()}, not at the start {START}")
        if math.dist(p[-1], xy) > tol:
            s.fail(f"{call} ends at {p[-1].tolist()}, not at the goal {xy}")
        gaps = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
        if len(gaps) and gaps.max() > 2.0 * spec.spacing_m + tol:
            s.fail(
                f"{call} has a step of {gaps.max():.3f} m: waypoints should be about "
                f"waypoint_spacing_m = {spec.spacing_m} m apart"
            )
        length = float(gaps.sum())
        if abs(length - d) > 0.1 * d + 4 * tol:
            s.fail(f"{call} is {length:.3f} m long but distance() says {d:.3f} m")
        outside = shapely.distance(world.free, shapely.points(p)) > tol
        if outside.any():
            k = int(np.argmax(outside))
            s.fail(f"{call} leaves the free space at waypoint {k} ({p[k].tolist()})")
        out[goal] = (d, p)
    d = s.call("distance('sealed', start)", distance, "sealed", START)
    if d != math.inf:
        s.fail(f"distance to a goal in a walled-in pocket = {d!r}: expected inf (unreachable)")
    for humans in (np.zeros((0, 2)), np.full((2, 2), np.nan), np.array([[1.3, 0.8]])):
        call = f"must_halt(xy, heading_rad, humans_xy of shape {humans.shape})"
        halt = s.call(call, must_halt, np.array(START), 0.0, humans)
        if not isinstance(halt, bool | np.bool_):
            s.fail(f"{call} returned {type(halt).__name__}: expected a bool")
        if np.isnan(humans).all() and halt:
            s.fail(f"{call} halts for nobody (no people, or only absent ones)")
    return out


def check_navigation(
    model: Any,
    name: str = "navigation-under-check",
    *,
    params: Mapping[str, Any] | None = None,
    registries: Registries | None = None,
    scenario: str | Path | None = None,
    run: bool = True,
    provider: str = "",
) -> None:
    """Check a :class:`~desmrta.interfaces.NavigationModel`.

    On the tiny world, verifies ``Params``; that ``build`` accepts goals some of which are
    unreachable; that ``distance`` is finite, ≥ 0, not shorter than the straight line and
    about 0 at the goal for reachable goals, and ``inf`` for a walled-in one; that ``path``
    gives finite (N, 2) waypoints in free space, from the start to the goal, spaced by about
    ``waypoint_spacing_m``, as long as ``distance`` says; that ``must_halt`` returns a bool
    and never halts for nobody; that a second build answers the same; and, with ``run``,
    that a run of the tiny scenario (or ``scenario``) with it finishes soundly and
    deterministically.

    Raises:
        ConformanceError: the first thing that failed.
    """
    s = Subject("navigation model", name, provider)
    parsed = check_params(s, model, params)
    build = s.method(model, "build", "the model")
    world = tiny_world()
    spec = NavigationSpec(model=name)
    goals = {"near": NEAR, "around": AROUND, "sealed": SEALED}
    answers = []
    for p in (parsed, parsed, None):
        nav = s.call("build(params, world, goals, nav)", build, p, world, goals, spec)
        answers.append(_check_navigator(s, nav, spec, world))
    for goal, (d, path) in answers[0].items():
        d2, path2 = answers[1][goal]
        if d != d2 or not np.array_equal(path, path2):
            s.fail(f"is not deterministic: two builds disagree on the way to {goal!r}")
    if run:
        regs = with_plugin(registries, "navigation", name, model)
        tables = {name: params} if params else None
        with scenario_file(scenario, navigation=name, params=tables) as path:
            check_runs(s, path, regs, overrides=[f"navigation.model={json.dumps(name)}"])
