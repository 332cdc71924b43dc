"""The static world: shapely free space and obstacles, rooms, doors and named spots."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import shapely
from shapely.geometry.base import BaseGeometry


@dataclass(frozen=True)
class Spot:
    """A named point of the map: a dock, a task location or a human waypoint."""

    name: str
    xy: tuple[float, float]
    role: str = "spot"


@dataclass(frozen=True)
class World:
    """A map in metres, in a local frame.

    Attributes:
        name: the world's name (its folder name by default).
        source: the file it was loaded from.
        free: the free space (polygon or multipolygon) robots and people move in.
        obstacles: walls and obstacles, the geometry that blocks line of sight.
        rooms: named room polygons (semantic; used by route generation and reports).
        doors: named door geometries (semantic).
        spots: named points.
        content_hash: a digest of the geometry, the key of every navigation cache.
    """

    name: str
    source: Path
    free: BaseGeometry
    obstacles: BaseGeometry
    rooms: Mapping[str, BaseGeometry] = field(default_factory=dict)
    doors: Mapping[str, BaseGeometry] = field(default_factory=dict)
    spots: Mapping[str, Spot] = field(default_factory=dict)
    content_hash: str = ""

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(min_x, min_y, max_x, max_y) of the free space."""
        b = self.free.bounds
        return (float(b[0]), float(b[1]), float(b[2]), float(b[3]))

    def clearance(self, xy: tuple[float, float]) -> float:
        """Distance from ``xy`` to the nearest wall or obstacle; negative outside free space."""
        point = shapely.Point(xy)
        if not self.free.covers(point):
            return -float(self.free.distance(point))
        return float(self.free.boundary.distance(point))
