"""Free space of an occupancy grid as shapely polygons, and the world it makes.

The free cells are unioned exactly (runs of cells along each row, merged down the rows into
rectangles, then a coverage union), so every vertex lies on the cell lattice; the outline is
then simplified with Douglas–Peucker within a tolerance (half a cell by default), which keeps
a subset of those vertices, so the simplified boundary stays within the tolerance of the
cells' edges and never leaves the image's extent. Work is done in cell units (x = column,
y = row, row 0 at the bottom), where it is exact, and mapped to metres last.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import box
from shapely.geometry.base import BaseGeometry

from desmrta.errors import UserError
from desmrta.maps.rosmap import OccupancyMap
from desmrta.spec.world import Spot, World

COORD_DECIMALS = 6  # metres are rounded to the micrometre, the same way everywhere


def cell_union(mask: NDArray[np.bool_]) -> BaseGeometry:
    """The union of the ``True`` cells of ``mask``, in cell units.

    Cell ``(r, c)`` is the square ``[c, c + 1] × [r, r + 1]``.
    """
    rows, cols = mask.shape
    padded = np.zeros((rows, cols + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    step = np.diff(padded, axis=1)
    run_rows, run_starts = np.nonzero(step == 1)
    _, run_ends = np.nonzero(step == -1)  # row-major, so ends pair with starts
    bounds = np.searchsorted(run_rows, np.arange(rows + 1))
    rects: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}  # (first col, end col) → first row
    for r in range(rows + 1):
        lo, hi = (bounds[r], bounds[r + 1]) if r < rows else (0, 0)
        here = set(zip(run_starts[lo:hi].tolist(), run_ends[lo:hi].tolist(), strict=True))
        for span in [s for s in open_runs if s not in here]:
            rects.append((span[0], open_runs.pop(span), span[1], r))
        for span in here:
            open_runs.setdefault(span, r)
    if not rects:
        return shapely.Polygon()
    arr = np.asarray(rects, dtype=float)
    boxes = shapely.box(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])
    # the rectangles share (parts of) edges only, so the union adds no vertex off the lattice
    return shapely.union_all(boxes)


def free_space_cells(
    free: NDArray[np.bool_],
    simplify_cells: float,
    *,
    min_island_cells: float = 0.0,
    min_hole_cells: float = 0.0,
) -> BaseGeometry:
    """The free cells as (multi)polygons in cell units, simplified within ``simplify_cells``.

    Args:
        free: the free cells.
        simplify_cells: the Douglas–Peucker tolerance, in cells.
        min_island_cells: drop free regions smaller than this (area in cells).
        min_hole_cells: fill blocked specks enclosed by free space smaller than this.
    """
    geom = cell_union(free)
    if min_island_cells > 0 or min_hole_cells > 0:
        kept = []
        for poly in getattr(geom, "geoms", [geom]):
            if poly.area < min_island_cells:
                continue
            holes = [h for h in poly.interiors if shapely.Polygon(h).area >= min_hole_cells]
            kept.append(shapely.Polygon(poly.exterior, holes))
        geom = shapely.MultiPolygon(kept) if len(kept) != 1 else kept[0]
    if simplify_cells > 0 and not geom.is_empty:
        geom = shapely.simplify(geom, simplify_cells, preserve_topology=True)
    if not geom.is_valid:  # pragma: no cover - GEOS keeps topology; a safety net
        geom = shapely.make_valid(geom)
    return geom


def to_metres(geom: BaseGeometry, origin: tuple[float, float], resolution_m: float) -> BaseGeometry:
    """Map cell units to metres in the map frame (rounded to ``COORD_DECIMALS``)."""
    o = np.asarray(origin, dtype=float)

    def transform(coords: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.round(o + coords * resolution_m, COORD_DECIMALS)

    return shapely.transform(geom, transform)


def map_geometry(
    occ: OccupancyMap,
    *,
    lethal: int = 100,
    simplify_m: float | None = None,
    min_island_m2: float = 0.0,
    min_hole_m2: float = 0.0,
) -> tuple[BaseGeometry, BaseGeometry, BaseGeometry]:
    """The extent, the free space and the walls (occupied and unknown cells) of a map, in metres.

    Args:
        occ: the occupancy grid.
        lethal: cells at or above this occupancy are blocked (unknown always is).
        simplify_m: Douglas–Peucker tolerance; half a cell by default, 0 keeps every cell edge.
        min_island_m2: drop free regions smaller than this (speckle in unknown space).
        min_hole_m2: treat walls and unknown specks enclosed by free space and smaller than
            this as free (speckle in free space); 0 keeps every one.

    Returns:
        ``(extent, free, walls)`` with ``free = extent − walls``.

    Raises:
        UserError: the map has no free cell.
    """
    res = occ.meta.resolution_m
    tol_cells = 0.5 if simplify_m is None else simplify_m / res
    free_mask = ~occ.blocked(lethal)
    if not free_mask.any():
        raise UserError(
            "the map has no free cell (every pixel is occupied or unknown under its "
            f"thresholds: occupied_thresh {occ.meta.occupied_thresh:g}, "
            f"free_thresh {occ.meta.free_thresh:g}, negate {int(occ.meta.negate)})",
            file=occ.meta.file,
        )
    rows, cols = occ.shape
    extent_cells = box(0.0, 0.0, float(cols), float(rows))
    cell_area = res * res
    free_cells = free_space_cells(
        free_mask,
        tol_cells,
        min_island_cells=min_island_m2 / cell_area,
        min_hole_cells=min_hole_m2 / cell_area,
    )
    if free_cells.is_empty:
        raise UserError(
            f"no free region of the map is {min_island_m2:g} m² or larger", file=occ.meta.file
        )
    walls_cells = extent_cells.difference(free_cells)
    origin = (occ.meta.origin[0], occ.meta.origin[1])
    return (
        to_metres(extent_cells, origin, res),
        to_metres(free_cells, origin, res),
        to_metres(walls_cells, origin, res),
    )


def world_from_map(
    occ: OccupancyMap,
    *,
    name: str,
    source: Path,
    lethal: int = 100,
    simplify_m: float | None = None,
    spots: dict[str, Spot] | None = None,
) -> World:
    """A :class:`World` whose free space is the map's free cells; walls block line of sight."""
    extent, free, walls = map_geometry(occ, lethal=lethal, simplify_m=simplify_m)
    # as the GeoJSON loader does: everything outside the extent blocks line of sight too
    frame = extent.envelope.buffer(1.0, join_style="mitre")
    los_block = shapely.union_all([walls, frame.difference(extent)])
    key = f"{occ.digest}:{lethal}:{simplify_m}"
    digest = hashlib.sha256(key.encode()).hexdigest()[:32]
    return World(name, source, free, los_block, {}, {}, dict(spots or {}), digest)
