"""Ground-truth people as one vectorised piecewise-linear function of time.

No SimPy process per person: poses are evaluated for all people at once, when perception
or the metric sampler asks.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from desmrta.interfaces import FloatArray, Trajectory


class Crowd:
    """All people of a run.

    Knots of every person are concatenated with a per-person time offset, so one
    ``searchsorted`` locates the segment of every (time, person) query.
    """

    def __init__(self, trajectories: Sequence[Trajectory]):
        self.ids = tuple(t.id for t in trajectories)
        self.n = len(trajectories)
        self._last_t: float | None = None
        self._last_xy: FloatArray = np.zeros((self.n, 2))
        if self.n == 0:
            self._t = np.zeros(0)
            return
        lo = min(float(t.t[0]) for t in trajectories)
        hi = max(float(t.t[-1]) for t in trajectories)
        self._span = (hi - lo) + 1.0
        self._lo = lo
        offsets = np.arange(self.n) * self._span
        counts = np.array([len(t.t) for t in trajectories])
        self._start = np.concatenate(([0], np.cumsum(counts)[:-1]))
        self._end = self._start + counts - 1
        self._offsets = offsets
        self._t = np.concatenate(
            [t.t - lo + off for t, off in zip(trajectories, offsets, strict=True)]
        )
        self._xy = np.concatenate([t.xy for t in trajectories])
        self._enter = np.array([t.t_enter for t in trajectories])
        self._exit = np.array([t.t_exit for t in trajectories])
        # the bounds _locate clips to, once: it runs on every perception tick of the run
        self._first_t = self._t[self._start][None, :]
        self._last_t_knot = self._t[self._end][None, :]
        self._idx_lo = self._start[None, :]
        self._idx_hi = np.maximum(self._end - 1, self._start)[None, :]
        self._end_row = self._end[None, :]

    def _locate(self, times: FloatArray) -> tuple[np.ndarray, np.ndarray, FloatArray]:
        """Segment start index, interpolation weight and the shifted query per (time, person)."""
        q = (np.asarray(times, dtype=float)[:, None] - self._lo) + self._offsets[None, :]
        # np.minimum(np.maximum(…)) is np.clip's arithmetic without its dispatch
        q = np.minimum(np.maximum(q, self._first_t), self._last_t_knot)
        idx = np.searchsorted(self._t, q, side="right") - 1
        idx = np.minimum(np.maximum(idx, self._idx_lo), self._idx_hi)
        nxt = np.minimum(idx + 1, self._end_row)
        t0 = self._t[idx]
        t1 = self._t[nxt]
        dt = t1 - t0
        w = np.where(dt > 0, (q - t0) / np.where(dt > 0, dt, 1.0), 0.0)
        return idx, nxt, w

    def positions_at(self, times: FloatArray) -> FloatArray:
        """(T, H, 2) positions at each time; NaN where a person is absent."""
        return self.states_at(times, velocities=False)[0]

    def velocities_at(self, times: FloatArray) -> FloatArray:
        """(T, H, 2) velocities (the slope of the segment in use; 0 outside the knots)."""
        return self.states_at(times)[1]

    def states_at(
        self, times: FloatArray, *, velocities: bool = True
    ) -> tuple[FloatArray, FloatArray]:
        """Positions and velocities (T, H, 2) from one segment search (the metric sampler
        needs both for every sample of the run)."""
        times = np.asarray(times, dtype=float)
        if self.n == 0:
            empty = np.zeros((len(times), 0, 2))
            return empty, empty.copy()
        idx, nxt, w = self._locate(times)
        absent = (times[:, None] < self._enter[None, :]) | (times[:, None] > self._exit[None, :])
        xy = self._xy[idx] * (1.0 - w)[..., None] + self._xy[nxt] * w[..., None]
        xy[absent] = np.nan
        if not velocities:
            return xy, np.zeros(0)
        q = (times[:, None] - self._lo) + self._offsets[None, :]
        inside = (q >= self._first_t) & (q < self._last_t_knot)
        dt = (self._t[nxt] - self._t[idx])[..., None]
        v = np.where(dt > 0, (self._xy[nxt] - self._xy[idx]) / np.where(dt > 0, dt, 1.0), 0.0)
        v[~inside | absent] = 0.0
        return xy, v

    def positions(self, t: float) -> FloatArray:
        """(H, 2) positions at ``t``; the last answer is reused, since robots sense in step."""
        if self._last_t != t:
            self._last_xy = self.positions_at(np.array([t]))[0]
            self._last_t = t
        return self._last_xy
