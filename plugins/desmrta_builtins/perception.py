"""Perception models: ``global`` (every person, every update; the paper's G) and ``conic``
(the MBot's RGB-D cone facing the direction of travel, blocked by walls; the paper's L).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from desmrta import BoolArray, FloatArray, PerceptionModel, Registry, World, hookimpl, spec_field


class GlobalPerceiver:
    def visible(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> BoolArray:
        return ~np.isnan(humans_xy[:, 0])


class GlobalPerception:
    Params = None
    code = "G"  # the paper's: reports name its cells NG and AG

    def build(self, params: Any, world: World) -> GlobalPerceiver:
        return GlobalPerceiver()


@dataclass(frozen=True)
class ConicParams:
    """Parameters of ``conic`` (``[params.conic]``); defaults are the MBot's cameras."""

    fov_deg: float = spec_field(65.0, gt=0.0, le=360.0, doc="full opening angle of the cone")
    range_m: float = spec_field(
        4.0,
        gt=0.0,
        le=100.0,
        doc="sensing range",
        why="RGB-D cameras see people to about 5 m, lidars to 30–100 m",
    )
    occlusion: bool = spec_field(True, doc="walls and obstacles block the line of sight")


#: side of the squares line of sight clips the walls to [m]
TILE_M = 2.0


class SightTiles:
    """The walls near each ``TILE_M`` square of the map, for line of sight.

    A ray from a robot in a square to a person within ``range_m`` lies inside the square
    grown by the range, where the walls clipped to the square grown by a little more are
    the walls themselves (the clip only cuts edges at its border, metres away): its
    intersection test is the same, on about 1 200 vertices instead of the map's 17 074
    (the hospital's 637 wall polygons; about ten times faster per test). Squares
    are clipped on first use, and a clip GEOS calls invalid is redone by an overlay.
    """

    def __init__(self, obstacles: Any, range_m: float):
        self.obstacles = obstacles
        self.grow_m = range_m + 0.5
        self._tiles: dict[tuple[int, int], Any] = {}

    def near(self, x: float, y: float) -> Any:
        """The walls, clipped and prepared, for rays from ``(x, y)`` within the range."""
        key = (math.floor(x / TILE_M), math.floor(y / TILE_M))
        walls = self._tiles.get(key)
        if walls is None:
            g = self.grow_m
            x0, y0 = key[0] * TILE_M - g, key[1] * TILE_M - g
            x1, y1 = x0 + TILE_M + 2 * g, y0 + TILE_M + 2 * g
            walls = shapely.clip_by_rect(self.obstacles, x0, y0, x1, y1)
            if not shapely.is_valid(walls):
                walls = shapely.intersection(self.obstacles, shapely.box(x0, y0, x1, y1))
            shapely.prepare(walls)
            self._tiles[key] = walls
        return walls


class ConicPerceiver:
    """People inside the cone and in line of sight.

    Range and field of view are tested first, vectorised; only the people who pass them
    get a (vectorised, prepared-geometry) line-of-sight test against the walls near the
    robot (:class:`SightTiles`).
    """

    def __init__(self, params: ConicParams, world: World):
        self.params = params
        self.half_fov = math.radians(params.fov_deg) / 2.0
        self.cos_half = math.cos(self.half_fov)
        self.range2 = params.range_m**2
        self.tiles = SightTiles(world.obstacles, params.range_m)

    def visible(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> BoolArray:
        d = humans_xy - xy
        dist2 = d[:, 0] ** 2 + d[:, 1] ** 2
        with np.errstate(invalid="ignore"):
            in_range = dist2 <= self.range2
            along = d[:, 0] * math.cos(heading_rad) + d[:, 1] * math.sin(heading_rad)
            in_cone = along >= self.cos_half * np.sqrt(dist2)
        mask = in_range & in_cone  # NaN (absent people) compare False
        if not self.params.occlusion or not mask.any():
            return mask
        idx = np.nonzero(mask)[0]
        coords = np.empty((len(idx), 2, 2))
        coords[:, 0, :] = xy
        coords[:, 1, :] = humans_xy[idx]
        rays = shapely.linestrings(coords)
        blocked = shapely.intersects(rays, self.tiles.near(float(xy[0]), float(xy[1])))
        mask[idx[blocked]] = False
        return mask


class ConicPerception:
    Params = ConicParams
    code = "L"  # the paper's (local perception): NL and AL

    def build(self, params: Any, world: World) -> ConicPerceiver:
        return ConicPerceiver(params or ConicParams(), world)


@hookimpl
def desmrta_register_perception(registry: Registry[PerceptionModel]) -> None:
    registry.register("global", GlobalPerception(), description="every person, every update")
    registry.register(
        "conic",
        ConicPerception(),
        description="RGB-D cone (65°, 4 m) along the direction of travel, occluded by walls",
    )
