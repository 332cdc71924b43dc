"""Fast Marching distance fields to static goals, their cache, and paths by descent.

Tasks do not move, so the field of each goal is computed once per (grid, goal) and reused by
every robot, plan and planning step — in memory within a process, on disk across processes.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import tempfile
import zipfile
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import skfmm
from numpy.typing import NDArray

from desmrta.maps.grid import OccupancyGrid

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class DistanceField:
    """Geodesic distance [m] from every navigable cell to one goal (inf elsewhere)."""

    goal: tuple[float, float]
    grid: OccupancyGrid
    values: FloatArray
    grad_x: FloatArray
    grad_y: FloatArray

    @functools.cached_property
    def sampler(self) -> Callable[[float, float], tuple[float, float, float]]:
        """(x, y) → bilinear (value, ∂x, ∂y) over the finite cells among the four nearest."""
        return _sampler(self)

    def __getstate__(self) -> dict[str, Any]:
        # the cached sampler is a closure (not picklable): it is made again on first use
        state = dict(self.__dict__)
        state.pop("sampler", None)
        return state

    def at(self, xy: tuple[float, float]) -> float:
        """Distance from ``xy`` to the goal, bilinear over the navigable neighbours."""
        value, _, _ = self.sampler(xy[0], xy[1])
        return value

    def at_many(self, xy: FloatArray) -> FloatArray:
        """Distance from each point (N, 2), by the containing cell (vectorised)."""
        row, col = self.grid.cell_of(xy)
        return self.values[row, col]


def compute_field(grid: OccupancyGrid, goal: tuple[float, float]) -> DistanceField:
    """Solve the eikonal equation from ``goal`` on ``grid`` with scikit-fmm."""
    res = grid.resolution_m
    rows, cols = grid.shape
    xs = grid.origin[0] + (np.arange(cols) + 0.5) * res
    ys = grid.origin[1] + (np.arange(rows) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    # the zero level set is a small circle round the goal, so the front starts at sub-cell
    # accuracy instead of at the nearest cell centre
    r0 = res
    phi = np.hypot(gx - goal[0], gy - goal[1]) - r0
    masked = np.ma.MaskedArray(phi, mask=~grid.navigable)
    dist = skfmm.distance(masked, dx=res, order=2)
    values = np.where(np.ma.getmaskarray(dist), np.inf, np.ma.getdata(dist) + r0)
    values = np.where(grid.navigable, values, np.inf)
    return _with_gradient(goal, grid, values)


def _with_gradient(
    goal: tuple[float, float], grid: OccupancyGrid, values: FloatArray
) -> DistanceField:
    gxv, gyv = _gradient(values, grid.resolution_m)
    return DistanceField(goal, grid, values, gxv, gyv)


def _gradient(values: FloatArray, res: float) -> tuple[FloatArray, FloatArray]:
    """Central differences where both neighbours are finite, one-sided where one is."""
    finite = np.isfinite(values)
    v = np.where(finite, values, 0.0)
    grads = []
    for axis in (1, 0):
        fwd = np.roll(v, -1, axis=axis)
        bwd = np.roll(v, 1, axis=axis)
        ok_f = np.roll(finite, -1, axis=axis)
        ok_b = np.roll(finite, 1, axis=axis)
        # np.roll wraps; the grid's outer ring is never navigable, so wrapped values are inf
        g = np.where(
            ok_f & ok_b,
            (fwd - bwd) / (2 * res),
            np.where(ok_f, (fwd - v) / res, np.where(ok_b, (v - bwd) / res, 0.0)),
        )
        grads.append(np.where(finite, g, 0.0))
    return grads[0], grads[1]


def _sampler(f: DistanceField) -> Callable[[float, float], tuple[float, float, float]]:
    """:attr:`DistanceField.sampler`, with the grid's numbers bound once: a descent samples
    its field a few dozen times a path, and looking them up at every sample cost more than
    its arithmetic."""
    grid = f.grid
    res = grid.resolution_m
    ox, oy = grid.origin
    rows, cols = grid.shape
    # ``item`` reads a Python float: the path's descent samples the field a few hundred
    # thousand times a study, and numpy scalars cost more to index and to add than floats
    # (the same IEEE arithmetic, in the same order: the same paths to the last bit)
    value_at, gx_at, gy_at = f.values.item, f.grad_x.item, f.grad_y.item
    inf, floor = math.inf, math.floor

    def sample(x: float, y: float) -> tuple[float, float, float]:
        cx = (x - ox) / res - 0.5
        cy = (y - oy) / res - 0.5
        c0 = floor(cx)
        r0 = floor(cy)
        tx = cx - c0
        ty = cy - r0
        total_w = value = gx = gy = 0.0
        for r, wy in ((r0, 1.0 - ty), (r0 + 1, ty)):
            if not 0 <= r < rows:
                continue
            for c, wx in ((c0, 1.0 - tx), (c0 + 1, tx)):
                if not 0 <= c < cols:
                    continue
                v = value_at(r, c)
                if v == inf:
                    continue
                w = wx * wy
                total_w += w
                value += w * v
                gx += w * gx_at(r, c)
                gy += w * gy_at(r, c)
        if total_w <= 1e-12:
            return inf, 0.0, 0.0
        return value / total_w, gx / total_w, gy / total_w

    return sample


class Trails:
    """Descents already made towards one goal, indexed by the grid cells they cross.

    Descent is deterministic, so a new descent that enters a cell an earlier one crossed
    would follow it from there on: it stops and takes the earlier path's rest instead.
    Paths from nearby starts meet at the doors and corners they all wrap, so most of a
    planning step's paths cost a few steps.

    The index is one integer per grid cell (0: no trail; else the trail's number plus one
    in the high 32 bits and the segment's in the low), so indexing a trail is a few array
    operations and a lookup one read: a third of the memory of the goal's field itself.
    Zero for "none" lets the OS hand the array out as untouched zero pages: only the pages
    trails cross are ever written (filling a hospital map's 4.7 MB with -1 touched every
    page: 4 ms per task's field, most of it page faults).
    """

    def __init__(self, grid: OccupancyGrid):
        self.grid = grid
        self.paths: list[FloatArray] = []
        self.cells = np.zeros(grid.free.size, dtype=np.int64)

    def lookup(self, r: int, c: int) -> tuple[int, int] | None:
        rows, cols = self.grid.shape
        if not (0 <= r < rows and 0 <= c < cols):
            return None
        v: int = self.cells.item(r * cols + c)
        return None if v == 0 else ((v >> 32) - 1, v & 0xFFFFFFFF)

    def add(self, polyline: FloatArray, upto: int | None = None) -> None:
        """Index every cell the segments of ``polyline`` cross (first visitor wins).

        Args:
            polyline: a path ending at the goal; it is kept as the trail.
            upto: index only its first ``upto`` segments (the rest is indexed already).
        """
        tid = len(self.paths)
        self.paths.append(polyline)
        n_seg = len(polyline) - 1 if upto is None else min(upto, len(polyline) - 1)
        if n_seg <= 0:
            return
        res = self.grid.resolution_m
        a = polyline[:n_seg]
        b = polyline[1 : n_seg + 1]
        counts = np.maximum(1, (np.hypot(*(b - a).T) / res).astype(int) + 1)
        seg = np.repeat(np.arange(n_seg), counts)
        u = (np.arange(len(seg)) - np.repeat(np.cumsum(counts) - counts, counts)) / np.repeat(
            counts, counts
        )
        pts = a[seg] + u[:, None] * (b[seg] - a[seg])
        cols = ((pts[:, 0] - self.grid.origin[0]) / res).astype(np.int64)
        rows = ((pts[:, 1] - self.grid.origin[1]) / res).astype(np.int64)
        n_rows, n_cols = self.grid.shape
        inside = (rows >= 0) & (rows < n_rows) & (cols >= 0) & (cols < n_cols)
        code = (rows * n_cols + cols)[inside]
        # first visitor wins: a cell's first sample along this polyline, and only if no
        # earlier trail has it
        cell, first = np.unique(code, return_index=True)
        free = self.cells[cell] == 0
        self.cells[cell[free]] = ((tid + 1) << 32) | seg[inside][first[free]]


def descend(
    f: DistanceField,
    start: tuple[float, float],
    step_m: float | None = None,
    max_step_m: float | None = None,
    trails: Trails | None = None,
) -> FloatArray:
    """The path from ``start`` to the field's goal by gradient descent, as a polyline (N, 2).

    Every step stays in navigable cells. Where the interpolated gradient stalls (a saddle at
    a wall corner) or would leave them, the walk falls back to the lowest of the eight
    neighbouring cells, so it always terminates at the goal.

    With ``max_step_m``, steps grow up to that length where the robot is far from walls
    (half the clearance it has beyond its inflation): in open space the field is a cone and
    its descent a straight line, so long steps lose nothing, and a path costs a few dozen
    steps instead of one per cell. With ``trails``, the walk joins an earlier descent as soon
    as it enters a cell that one crossed (and the new part is added to the trails).

    Raises:
        ValueError: ``start`` is not connected to the goal.
    """
    res = f.grid.resolution_m
    h = step_m if step_m is not None else res
    x, y = start
    sample = f.sampler
    value, gx, gy = sample(x, y)
    if not math.isfinite(value):
        raise ValueError(f"{start} is not connected to the goal {f.goal}")
    pts = [(x, y)]
    limit = int(4 * value / h) + 4 * max(f.grid.shape)
    grid = f.grid
    spare = grid.spare_m.item
    navigable = grid.navigable.item
    origin_x, origin_y = grid.origin
    rows, cols = grid.shape
    for _ in range(limit):
        if value <= h:
            break
        step = h
        if max_step_m is not None and max_step_m > h:
            c = int((x - origin_x) / res)
            r = int((y - origin_y) / res)
            if 0 <= r < rows and 0 <= c < cols:
                step = min(max_step_m, max(h, 0.5 * spare(r, c)), value)
        norm = math.hypot(gx, gy)
        moved = False
        if norm > 1e-9:
            nx, ny = x - step * gx / norm, y - step * gy / norm
            nv, ngx, ngy = sample(nx, ny)
            # the sample extrapolates into a non-navigable cell from its navigable neighbours,
            # and along a wall the field's gradient leans into it: a step may not leave the
            # navigable cells, or the path would eat the clearance margin
            # (grid.is_navigable, inlined: a call per step is a fifth of the descent's time)
            nc = (nx - origin_x) / res
            nr = (ny - origin_y) / res
            if (
                nv < value - 0.25 * step
                and 0 <= nr < rows
                and 0 <= nc < cols
                and navigable(int(nr), int(nc))
            ):
                x, y, value, gx, gy = nx, ny, nv, ngx, ngy
                moved = True
        if not moved:
            x, y = _lowest_neighbour(f, x, y)
            value, gx, gy = sample(x, y)
        pts.append((x, y))
        if trails is not None:
            hit = _crossed(trails, pts[-2], pts[-1], res, origin_x, origin_y)
            if hit is not None:
                tid, i = hit
                # the whole joined path goes into the trails, so every trail ends at the goal;
                # only its new part needs indexing
                joined = np.vstack([np.asarray(pts, dtype=float), trails.paths[tid][i + 1 :]])
                trails.add(joined, upto=len(pts) - 1)
                return joined
    pts.append(f.goal)
    out = np.asarray(pts, dtype=float)
    if trails is not None:
        trails.add(out)
    return out


def _crossed(
    trails: Trails,
    a: tuple[float, float],
    b: tuple[float, float],
    res: float,
    ox: float,
    oy: float,
) -> tuple[int, int] | None:
    """The first indexed cell on the step from ``a`` to ``b``, if any."""
    n = max(1, int(math.hypot(b[0] - a[0], b[1] - a[1]) / res))
    rows, cols = trails.grid.shape
    cell_at = trails.cells.item
    for k in range(1, n + 1):
        u = k / n
        r = int((a[1] + u * (b[1] - a[1]) - oy) / res)
        c = int((a[0] + u * (b[0] - a[0]) - ox) / res)
        if 0 <= r < rows and 0 <= c < cols:
            v: int = cell_at(r * cols + c)
            if v:
                return (v >> 32) - 1, v & 0xFFFFFFFF
    return None


def _lowest_neighbour(f: DistanceField, x: float, y: float) -> tuple[float, float]:
    grid = f.grid
    r, c = grid.cell_of_point(x, y)
    best = (f.values[r, c], r, c)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            rr, cc = r + dr, c + dc
            if 0 <= rr < grid.shape[0] and 0 <= cc < grid.shape[1] and f.values[rr, cc] < best[0]:
                best = (f.values[rr, cc], rr, cc)
    _, r, c = best
    res = grid.resolution_m
    return grid.origin[0] + (c + 0.5) * res, grid.origin[1] + (r + 0.5) * res


def resample(polyline: FloatArray, spacing_m: float) -> FloatArray:
    """Points every ``spacing_m`` of arc length along ``polyline``, both ends kept."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    length = float(cum[-1])
    if length <= 1e-12:
        return polyline[[0, -1]].copy()
    n = max(1, math.ceil(length / spacing_m - 1e-9))
    s = np.minimum(np.arange(n + 1) * spacing_m, length)
    s[-1] = length
    out = np.column_stack((np.interp(s, cum, polyline[:, 0]), np.interp(s, cum, polyline[:, 1])))
    return out


class FieldCache:
    """Distance fields by (grid, goal): an in-memory LRU in front of an on-disk store.

    The disk store is ``directory/fields`` (``None``: fields are kept in memory only); the
    session that owns the cache chooses the folder (``DESMRTA_CACHE_DIR`` is read at the
    command line, not here). Files are written atomically, so workers of a study can share
    the store.
    """

    def __init__(self, max_items: int = 256, directory: Path | str | None = None):
        self._mem: OrderedDict[str, DistanceField] = OrderedDict()
        self.max_items = max_items
        self.directory = Path(directory) / "fields" if directory else None
        self.hits = 0
        self.disk_hits = 0
        self.misses = 0

    def get(self, grid: OccupancyGrid, goal: tuple[float, float]) -> DistanceField:
        key = _field_key(grid, goal)
        field = self._mem.get(key)
        if field is not None:
            self._mem.move_to_end(key)
            self.hits += 1
            return field
        field = self._load(key, grid, goal)
        if field is None:
            self.misses += 1
            field = compute_field(grid, goal)
            self._store(key, field)
        else:
            self.disk_hits += 1
        self._mem[key] = field
        if len(self._mem) > self.max_items:
            self._mem.popitem(last=False)
        return field

    def _path(self, key: str) -> Path | None:
        return self.directory / f"{key}.npy" if self.directory else None

    def _load(
        self, key: str, grid: OccupancyGrid, goal: tuple[float, float]
    ) -> DistanceField | None:
        path = self._path(key)
        if path is None or not path.exists():
            return None
        try:
            values = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            return None  # a torn, empty or foreign file: recompute and overwrite
        if not isinstance(values, np.ndarray):
            values.close()  # an .npz archive, not one of ours
            return None
        if values.shape != grid.shape or values.dtype != np.float64:
            return None
        return _with_gradient(goal, grid, values)

    def _store(self, key: str, field: DistanceField) -> None:
        path = self._path(key)
        if path is None:
            return
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        except OSError:
            return  # a read-only cache only costs recomputation
        try:
            with os.fdopen(fd, "wb") as fh:
                np.save(fh, field.values, allow_pickle=False)
            os.replace(tmp, path)
        except OSError:
            Path(tmp).unlink(missing_ok=True)


#: bump when compute_field's output changes, so stale cached fields are not reused
FIELD_FORMAT = "fmm-v1"


def _field_key(grid: OccupancyGrid, goal: tuple[float, float]) -> str:
    h = hashlib.sha256(FIELD_FORMAT.encode())
    h.update(grid.key.encode())
    h.update(np.array(goal, dtype=float).tobytes())
    return h.hexdigest()[:40]
