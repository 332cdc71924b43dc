"""Rasterise a world to an occupancy grid, inflated by the robot's radius."""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy import ndimage

from desmrta.spec.world import World


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A boolean raster of where the robot's centre may be.

    Cell ``(row, col)`` has its centre at ``origin + ((col + 0.5)·res, (row + 0.5)·res)``.

    Attributes:
        origin: (x, y) of the grid's lower-left corner.
        resolution_m: cell size.
        free: (rows, cols) cells whose centre lies in free space.
        clearance_m: (rows, cols) distance from each cell centre to the nearest non-free cell edge.
        inflation_m: the clearance a cell needs to be navigable.
        navigable: ``clearance_m ≥ inflation_m``: cells the robot's centre may occupy.
        key: digest of the navigable mask, origin and resolution (the cache key).
    """

    origin: tuple[float, float]
    resolution_m: float
    free: NDArray[np.bool_]
    clearance_m: NDArray[np.float64]
    inflation_m: float
    navigable: NDArray[np.bool_]
    key: str

    @property
    def shape(self) -> tuple[int, int]:
        shape: tuple[int, int] = self.free.shape  # a plain attribute read: hot in path descent
        return shape

    def cell_of(self, xy: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Row and column of the cells containing points (N, 2), clipped to the grid."""
        pts = np.atleast_2d(np.asarray(xy, dtype=float))
        col = np.floor((pts[:, 0] - self.origin[0]) / self.resolution_m).astype(np.intp)
        row = np.floor((pts[:, 1] - self.origin[1]) / self.resolution_m).astype(np.intp)
        np.clip(row, 0, self.shape[0] - 1, out=row)
        np.clip(col, 0, self.shape[1] - 1, out=col)
        return row, col

    def cell_of_point(self, x: float, y: float) -> tuple[int, int]:
        """:meth:`cell_of` for one point, in plain floats: the same arithmetic without
        numpy's per-call cost (one point per path and per descent fallback)."""
        rows, cols = self.free.shape
        col = math.floor((x - self.origin[0]) / self.resolution_m)
        row = math.floor((y - self.origin[1]) / self.resolution_m)
        return min(max(row, 0), rows - 1), min(max(col, 0), cols - 1)

    @functools.cached_property
    def spare_m(self) -> NDArray[np.float64]:
        """Clearance beyond the inflation (how far a descent may step without risk)."""
        return self.clearance_m - self.inflation_m

    def is_navigable(self, xy: tuple[float, float]) -> bool:
        """Whether a robot centred at ``xy`` keeps its clearance."""
        x, y = xy
        c = (x - self.origin[0]) / self.resolution_m
        r = (y - self.origin[1]) / self.resolution_m
        if not (0 <= r < self.shape[0] and 0 <= c < self.shape[1]):
            return False
        return bool(self.navigable[int(r), int(c)])

    def clearance_at(self, xy: tuple[float, float]) -> float:
        return float(self.clearance_m[self.cell_of_point(float(xy[0]), float(xy[1]))])


def rasterise(world: World, resolution_m: float, inflation_m: float) -> OccupancyGrid:
    """Rasterise ``world`` at ``resolution_m`` and mark cells with ``inflation_m`` clearance.

    Args:
        world: the map.
        resolution_m: cell size.
        inflation_m: robot radius plus margin; cells closer to a wall are not navigable.
    """
    min_x, min_y, max_x, max_y = world.bounds
    pad = resolution_m  # one empty ring so the map edge counts as a wall
    ox, oy = min_x - pad, min_y - pad
    cols = int(np.ceil((max_x - ox + pad) / resolution_m))
    rows = int(np.ceil((max_y - oy + pad) / resolution_m))
    xs = ox + (np.arange(cols) + 0.5) * resolution_m
    ys = oy + (np.arange(rows) + 0.5) * resolution_m
    gx, gy = np.meshgrid(xs, ys)
    free = shapely.contains_xy(world.free, gx, gy)
    # distance from a free cell centre to the nearest blocked cell centre, less half a cell:
    # the distance to that cell's edge, i.e. to the wall as rasterised.
    clearance = ndimage.distance_transform_edt(free) * resolution_m - 0.5 * resolution_m
    clearance = np.where(free, clearance, 0.0)
    navigable = clearance >= inflation_m
    digest = hashlib.sha256()
    digest.update(np.packbits(navigable).tobytes())
    digest.update(np.array([ox, oy, resolution_m, inflation_m, rows, cols], dtype=float).tobytes())
    return OccupancyGrid(
        origin=(float(ox), float(oy)),
        resolution_m=float(resolution_m),
        free=free,
        clearance_m=clearance,
        inflation_m=float(inflation_m),
        navigable=navigable,
        key=digest.hexdigest()[:32],
    )
