"""Navigation model ``fmm``: Fast Marching paths on the inflated map, and a safety halt.

Paths are planned in the empty map (no people), as in the paper; the local rule halts a
robot while a person's centre is within ``safety_radius_m`` in its front half-plane.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from desmrta import (
    FloatArray,
    NavigationModel,
    NavigationSpec,
    Registry,
    World,
    hookimpl,
    spec_field,
)
from desmrta.maps import (
    DistanceField,
    FieldCache,
    OccupancyGrid,
    Trails,
    descend,
    rasterise,
    resample,
)

XY = tuple[float, float]


@dataclass(frozen=True)
class FMMParams:
    """Parameters of the ``fmm`` navigation model (``[params.fmm]``)."""

    descent_step_m: float = spec_field(0.05, gt=0.0, doc="gradient-descent step of path extraction")
    path_cache_size: int = spec_field(4096, ge=0, doc="paths kept per run, keyed by start cell")
    adaptive_step: bool = spec_field(
        True, doc="longer descent steps (up to max_step_m) far from walls"
    )
    max_step_m: float = spec_field(
        0.25,
        gt=0.0,
        doc="longest descent step far from walls (the field is a cone there: a straight "
        "line); the waypoints are then sampled along the descent at the waypoint spacing",
    )
    join_trails: bool = spec_field(
        True, doc="a descent that meets an earlier one to the same goal follows it"
    )


class FMMNavigator:
    """Distances and paths from the distance field of each goal."""

    def __init__(
        self,
        grid: OccupancyGrid,
        goals: Mapping[str, XY],
        nav: NavigationSpec,
        params: FMMParams,
        cache: FieldCache,
    ):
        self.grid = grid
        self.nav = nav
        self.params = params
        self._cache = cache
        self._last_snap: tuple[XY, XY] | None = None
        self._goals = {g: self._snap(xy) for g, xy in goals.items()}
        self._fields: dict[str, DistanceField] = {}
        self._paths: dict[tuple[str, int, int], FloatArray] = {}
        self._trails: dict[str, Trails] = {}

    def field(self, goal: str) -> DistanceField:
        f = self._fields.get(goal)
        if f is None:
            f = self._cache.get(self.grid, self._goals[goal])
            self._fields[goal] = f
        return f

    def distance(self, goal: str, xy: XY) -> float:
        return self.field(goal).at(self._snap(xy))

    def path(self, goal: str, xy: XY) -> FloatArray:
        start = self._snap(xy)
        key = (goal, *self.grid.cell_of_point(start[0], start[1]))
        cached = self._paths.get(key)
        if cached is None:
            trails = None
            if self.params.join_trails:
                trails = self._trails.get(goal)
                if trails is None:
                    trails = self._trails[goal] = Trails(self.grid)
            poly = descend(
                self.field(goal),
                start,
                self.params.descent_step_m,
                # the descent's own step is decoupled from the waypoint spacing: long
                # steps in open space cost nothing in geometry and five times fewer field
                # samples than steps of the grid's 0.05 m
                max_step_m=self.params.max_step_m if self.params.adaptive_step else None,
                trails=trails,
            )
            cached = resample(poly, self.nav.spacing_m)
            if len(self._paths) < self.params.path_cache_size:
                self._paths[key] = cached
        # a cached path starts at its cell's first visitor: start it here instead
        out = cached.copy()
        out[0] = xy
        return out

    def must_halt(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> bool:
        if humans_xy.shape[0] == 0 or self.nav.safety_radius_m <= 0:
            return False
        d = humans_xy - xy
        dist2 = np.einsum("ij,ij->i", d, d)
        ahead = d[:, 0] * math.cos(heading_rad) + d[:, 1] * math.sin(heading_rad) > 0
        close = dist2 < self.nav.safety_radius_m**2
        return bool(np.any(close & ahead))

    def _snap(self, xy: XY) -> XY:
        """``xy`` itself if navigable, else the nearest navigable cell centre (rasterisation)."""
        key = (float(xy[0]), float(xy[1]))
        last = self._last_snap
        if last is not None and last[0] == key:
            # a planning step asks for every open task's distance from one point
            return last[1]
        out = self._snap_new(key)
        self._last_snap = (key, out)
        return out

    def _snap_new(self, xy: XY) -> XY:
        if self.grid.is_navigable(xy):
            return (float(xy[0]), float(xy[1]))
        r0, c0 = self.grid.cell_of_point(float(xy[0]), float(xy[1]))
        res = self.grid.resolution_m
        for radius in range(1, 6):
            rs = slice(max(0, r0 - radius), r0 + radius + 1)
            cs = slice(max(0, c0 - radius), c0 + radius + 1)
            window = self.grid.navigable[rs, cs]
            if window.any():
                rr, cc = np.nonzero(window)
                rr = rr + rs.start
                cc = cc + cs.start
                k = int(np.argmin((rr - r0) ** 2 + (cc - c0) ** 2))
                return (
                    self.grid.origin[0] + (cc[k] + 0.5) * res,
                    self.grid.origin[1] + (rr[k] + 0.5) * res,
                )
        return (float(xy[0]), float(xy[1]))


class FMMNavigation:
    """Factory of :class:`FMMNavigator`; keeps grids for the whole process.

    Fields come from the session's cache (``fields``, on disk when the session has a cache
    folder); a caller that gives none gets this factory's own, kept in memory.
    """

    Params = FMMParams

    def __init__(self) -> None:
        self.cache = FieldCache()
        self._grids: dict[tuple[str, float, float], OccupancyGrid] = {}

    def build(
        self,
        params: Any,
        world: World,
        goals: Mapping[str, XY],
        nav: NavigationSpec,
        *,
        fields: FieldCache | None = None,
    ) -> FMMNavigator:
        inflation = nav.robot_radius_m + nav.clearance_margin_m
        key = (world.content_hash, nav.resolution_m, inflation)
        grid = self._grids.get(key)
        if grid is None:
            grid = rasterise(world, nav.resolution_m, inflation)
            self._grids[key] = grid
        cache = fields if fields is not None else self.cache
        return FMMNavigator(grid, goals, nav, params or FMMParams(), cache)


@hookimpl
def desmrta_register_navigation(registry: Registry[NavigationModel]) -> None:
    registry.register(
        "fmm",
        FMMNavigation(),
        description="Fast Marching paths in the empty map; halt for people ahead",
    )
