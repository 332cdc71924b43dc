"""The inflated grid as ``fmm-dwa``'s local planner reads it: padded masks, a goal's field.

Rollout points and laser rays are read against the inflated grid's masks, padded once per
grid so that they need no bounds test a tick; progress against the goal's FMM distance
field, bilinear between cell centres.
"""

from __future__ import annotations

import math

import numpy as np

from desmrta import FloatArray
from desmrta.maps import OccupancyGrid


class PaddedGrid:
    """The inflated grid's masks, flattened and padded by more than any rollout (5 m/s,
    the fastest robot a scenario may declare, over the horizon) or laser ray reaches, so
    the points of a tick need no bounds test; once per grid and reach, not per run.

    Attributes:
        grid: the inflated grid.
        origin: (2,) the padded grid's corner [m].
        cols: the padded grid's columns.
        navigable: the padded inflated grid, flat (off the map: not navigable).
        clearance_m: the padded clearance to walls, flat (off the map: -inf).
        free: the padded free cells, flat (off the map the lasers see through: nothing
            there blocks them).
    """

    def __init__(self, grid: OccupancyGrid, horizon_s: float, laser_range_m: float):
        reach_m = max(5.0 * horizon_s, laser_range_m)
        pad = math.ceil(reach_m / grid.resolution_m) + 2
        self.grid = grid
        self.origin: FloatArray = np.asarray(grid.origin, dtype=float) - pad * grid.resolution_m
        self.cols = int(grid.shape[1]) + 2 * pad
        self.navigable: np.ndarray = np.pad(grid.navigable, pad, constant_values=False).ravel()
        self.clearance_m: FloatArray = np.pad(
            grid.clearance_m, pad, constant_values=-np.inf
        ).ravel()
        self.free: np.ndarray = np.pad(grid.free, pad, constant_values=True).ravel()
        self._ox, self._oy = float(grid.origin[0]), float(grid.origin[1])
        self._nr, self._nc = int(grid.shape[0]), int(grid.shape[1])
        self._inv_res = 1.0 / grid.resolution_m

    def start_clearance(self, x: float, y: float) -> float:
        """NaN where (x, y) is on the inflated grid, else the clearance of its cell (-inf
        off the map): off the grid, only points at least as clear are fine."""
        r0, c0, in0 = self.cell(x, y)
        if in0 and self.grid.navigable[r0, c0]:
            return math.nan
        return float(self.grid.clearance_m[r0, c0]) if in0 else -math.inf

    def cell(self, x: float, y: float) -> tuple[int, int, bool]:
        """The grid cell (row, col) of one point, and whether it is on the grid."""
        res = self.grid.resolution_m
        col = math.floor((x - self._ox) / res)
        row = math.floor((y - self._oy) / res)
        return row, col, 0 <= row < self._nr and 0 <= col < self._nc

    def field_point(self, values: FloatArray, x: float, y: float) -> float:
        """:meth:`field_at` at one point, in plain floats (one a tick)."""
        res = self.grid.resolution_m
        u = (x - self._ox) / res - 0.5
        w = (y - self._oy) / res - 0.5
        c0 = min(max(math.floor(u), 0), self._nc - 2)
        r0 = min(max(math.floor(w), 0), self._nr - 2)
        fu = min(max(u - c0, 0.0), 1.0)
        fw = min(max(w - r0, 0.0), 1.0)
        v00, v01 = float(values[r0, c0]), float(values[r0, c0 + 1])
        v10, v11 = float(values[r0 + 1, c0]), float(values[r0 + 1, c0 + 1])
        bi = (v00 * (1 - fu) + v01 * fu) * (1 - fw) + (v10 * (1 - fu) + v11 * fu) * fw
        if math.isfinite(bi):
            return bi
        row, col, inside = self.cell(x, y)
        return float(values[row, col]) if inside else math.inf

    def off_grid(self, pts: FloatArray, x0x: float, x0y: float) -> np.ndarray:
        """Which rollout points ``pts`` (S, K, 2) are off the inflated grid; from a cell
        already off it (a robot pushed there), only points at least as clear as where it
        is are fine."""
        cell = ((pts - self.origin) * self._inv_res).astype(np.intp)  # > 0: floor
        flat = cell[..., 1] * self.cols + cell[..., 0]
        r0, c0, in0 = self.cell(x0x, x0y)
        if in0 and self.grid.navigable[r0, c0]:
            off: np.ndarray = ~self.navigable.take(flat, mode="clip")
            return off
        clear0 = self.grid.clearance_m[r0, c0] if in0 else -math.inf
        nav = self.navigable.take(flat, mode="clip")
        off = ~nav & ~(self.clearance_m.take(flat, mode="clip") >= clear0)
        return off

    def field_at(self, values: FloatArray, pts: FloatArray) -> FloatArray:
        """The goal's distance field at ``pts`` (..., 2), bilinear between cell centres
        (the cell's own value next to non-navigable cells): progress must not come in
        5 cm steps."""
        res = self.grid.resolution_m
        gx = (pts[..., 0] - self._ox) / res
        gy = (pts[..., 1] - self._oy) / res
        u = gx - 0.5
        w = gy - 0.5
        cb = np.minimum(np.maximum(np.floor(u).astype(np.intp), 0), self._nc - 2)
        rb = np.minimum(np.maximum(np.floor(w).astype(np.intp), 0), self._nr - 2)
        fu = np.minimum(np.maximum(u - cb, 0.0), 1.0)
        fw = np.minimum(np.maximum(w - rb, 0.0), 1.0)
        flat = rb * self._nc + cb
        flat_values = values.ravel()
        v00 = flat_values.take(flat)
        v01 = flat_values.take(flat + 1)
        v10 = flat_values.take(flat + self._nc)
        v11 = flat_values.take(flat + (self._nc + 1))
        # inf next to non-navigable cells makes NaN here (the caller ignores the warning)
        bi = (v00 * (1 - fu) + v01 * fu) * (1 - fw) + (v10 * (1 - fu) + v11 * fu) * fw
        fine = np.isfinite(bi)
        if fine.all():
            return bi
        col = np.floor(gx).astype(np.intp)
        row = np.floor(gy).astype(np.intp)
        inside = (row >= 0) & (row < self._nr) & (col >= 0) & (col < self._nc)
        row = np.minimum(np.maximum(row, 0), self._nr - 1)
        col = np.minimum(np.maximum(col, 0), self._nc - 1)
        own = np.where(inside, values[row, col], np.inf)
        out: FloatArray = np.where(fine, bi, own)
        return out
