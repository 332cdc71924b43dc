"""Per-robot people tracking: constant-velocity Kalman filters, batched over people.

Each tracked person has the filter of filterpy's ``KalmanFilter`` with state
``[x, y, vx, vy]``, white-acceleration process noise and the Joseph-form update (the test
suite checks the batched arithmetic against filterpy to 1e-9). Measurements carry their
observation time: one older than the track's state (a teammate's message that arrived
late) is inserted in time order and the track is re-filtered from its last checkpoint, so
a late measurement gives the estimate a timely one would have.

The arithmetic of a batch is numpy's (the default), one compiled loop
(``tracking.backend = "compiled"``, :mod:`desmrta.people.filter_compiled`: equal to
rounding), or filterpy's own filter per person (:class:`FilterpyTracker`).
"""

from __future__ import annotations

import bisect
import copy
import functools
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from desmrta.interfaces import BoolArray, FloatArray
from desmrta.people.filter_compiled import predict_update
from desmrta.spec.model import TrackingSpec

_H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
_I4 = np.eye(4)


def transition(dt: FloatArray) -> FloatArray:
    """(N, 4, 4) constant-velocity transition matrices for time steps ``dt`` (N,)."""
    dt = np.asarray(dt, dtype=float)
    f = np.broadcast_to(_I4, (*dt.shape, 4, 4)).copy()
    f[..., 0, 2] = dt
    f[..., 1, 3] = dt
    return f


def process_noise(dt: FloatArray, q: float) -> FloatArray:
    """(N, 4, 4) discretised white-acceleration noise of spectral density ``q`` [m²/s³]."""
    dt = np.asarray(dt, dtype=float)
    out = np.zeros((*dt.shape, 4, 4))
    a, b, c = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt
    for i in (0, 1):
        out[..., i, i] = a
        out[..., i, i + 2] = b
        out[..., i + 2, i] = b
        out[..., i + 2, i + 2] = c
    return out


@dataclass
class _History:
    """A track's measurements since its checkpoint, with the posterior after each."""

    t: list[float] = field(default_factory=list)
    z: list[FloatArray] = field(default_factory=list)
    x: list[FloatArray] = field(default_factory=list)
    p: list[FloatArray] = field(default_factory=list)


class Tracker:
    """The people one robot tracks, from its own detections and its teammates'.

    Args:
        spec: noise, process noise and lost time-out.
    """

    def __init__(self, spec: TrackingSpec):
        self.spec = spec
        self.r = spec.noise_m**2 if spec.noise_m > 0 else 1e-6
        self.q = spec.process_noise
        self.v0 = spec.initial_speed_std_mps
        self.window_s = spec.lost_timeout_s
        self._compiled = spec.backend == "compiled"
        self.ids: list[str] = []
        self._index: dict[str, int] = {}
        self.x = np.zeros((0, 4))
        self.p = np.zeros((0, 4, 4))
        self.t = np.zeros(0)
        self.last_seen = np.zeros(0)
        self.last_direct = np.full(0, -np.inf)
        self.first_seen = np.zeros(0)
        self._hist: list[_History] = []
        self._checkpoint: list[tuple[FloatArray, FloatArray, float] | None] = []
        # bounded: strategies that never read events must not grow memory
        self.events: deque[tuple[float, str, str]] = deque(maxlen=4096)
        self.late_measurements = 0
        self._received: list[Mapping[str, Any]] = []

    # -- updates ------------------------------------------------------------------------

    def update(
        self, t_obs: float, ids: Sequence[str], z: FloatArray, *, direct: bool = True
    ) -> None:
        """Fuse detections (M, 2) of people ``ids`` observed at ``t_obs``."""
        z = np.asarray(z, dtype=float).reshape(-1, 2)
        index = self._index
        idx = [index.get(pid, -1) for pid in ids]
        if idx and -1 not in idx:
            # the common case, every person tracked already: the general path below without
            # its bookkeeping lists (the same updates, in the same order)
            rows = np.array(idx)
            late = self.t[rows] > t_obs
            if not late.any():
                self._batch_update(rows, t_obs, z.copy())
                self._touch(rows, t_obs, direct)
                return
        if -1 in idx:
            for j, pid in enumerate(ids):
                if idx[j] == -1:
                    self._new_track(pid, t_obs, z[j])
                    idx[j] = -2  # initialised by this very measurement
        known = [j for j, i in enumerate(idx) if i >= 0]
        if known:
            rows = np.array([idx[j] for j in known])
            late = self.t[rows] > t_obs
            if late.any():
                for j, i, is_late in zip(known, rows.tolist(), late.tolist(), strict=True):
                    if is_late:
                        self.late_measurements += 1
                        self._insert_late(i, t_obs, z[j])
                keep = ~late
                rows = rows[keep]
                known = [j for j, k in zip(known, keep.tolist(), strict=True) if k]
            if len(rows):
                self._batch_update(rows, t_obs, z[known])
        self._touch(np.array([index[pid] for pid in ids]), t_obs, direct)

    def _touch(self, rows: np.ndarray, t_obs: float, direct: bool) -> None:
        """Tracks ``rows`` were measured at ``t_obs`` (by this robot itself if ``direct``)."""
        self.last_seen[rows] = np.maximum(self.last_seen[rows], t_obs)
        if direct:
            self.last_direct[rows] = np.maximum(self.last_direct[rows], t_obs)

    def update_shared(self, payload: Mapping[str, Any], now: float) -> None:
        """Fuse a teammate's ``detections`` message (stamped with its observation time)."""
        ids = payload.get("ids", [])
        if ids:
            self.update(float(payload["t_obs"]), ids, np.asarray(payload["xy"]), direct=False)

    def receive_shared(self, payload: Mapping[str, Any]) -> None:
        """Keep a teammate's ``detections`` message for :meth:`fuse_received`
        (``tracking.fuse_shared = "per_tick"``)."""
        if payload.get("ids"):
            self._received.append(payload)

    def fuse_received(self) -> None:
        """Fuse the detections kept since the last call, in as few batched updates as the
        measurements allow: by observation time, oldest first, and within one time in
        rounds of distinct people, each person's measurements in the order they arrived
        (so a track sees the measurements a message-by-message fusion would, in order)."""
        if not self._received:
            return
        # per observation time: rounds of (person, position), and how many each person has
        by_time: dict[float, tuple[list[list[tuple[str, Any]]], dict[str, int]]] = {}
        for payload in self._received:
            rounds, count = by_time.setdefault(float(payload["t_obs"]), ([], {}))
            for pid, xy in zip(payload["ids"], payload["xy"], strict=True):
                k = count.get(pid, 0)
                count[pid] = k + 1
                if k == len(rounds):
                    rounds.append([])
                rounds[k].append((pid, xy))
        self._received.clear()
        for t_obs in sorted(by_time):
            for r in by_time[t_obs][0]:
                ids = [pid for pid, _ in r]
                self.update(t_obs, ids, np.array([xy for _, xy in r]), direct=False)

    def prune(self, now: float) -> list[str]:
        """Drop tracks unseen for longer than the lost time-out; returns the dropped ids."""
        if not self.ids:
            return []
        stale = now - self.last_seen > self.spec.lost_timeout_s
        if not stale.any():
            return []
        dropped = [pid for pid, s in zip(self.ids, stale, strict=True) if s]
        keep = ~stale
        self.ids = [pid for pid, k in zip(self.ids, keep, strict=True) if k]
        self._index = {pid: j for j, pid in enumerate(self.ids)}
        self.x, self.p, self.t = self.x[keep], self.p[keep], self.t[keep]
        self.last_seen, self.last_direct = self.last_seen[keep], self.last_direct[keep]
        self.first_seen = self.first_seen[keep]
        self._hist = [h for h, k in zip(self._hist, keep, strict=True) if k]
        self._checkpoint = [c for c, k in zip(self._checkpoint, keep, strict=True) if k]
        for pid in dropped:
            self.events.append((now, "lost", pid))
        return dropped

    def _new_track(self, pid: str, t_obs: float, z: FloatArray) -> None:
        x0, p0 = self._initial(z)
        self._index[pid] = len(self.ids)
        self.ids.append(pid)
        self.x = np.vstack([self.x, x0[None]])
        self.p = np.concatenate([self.p, p0[None]])
        self.t = np.append(self.t, t_obs)
        self.last_seen = np.append(self.last_seen, t_obs)
        self.last_direct = np.append(self.last_direct, -np.inf)
        self.first_seen = np.append(self.first_seen, t_obs)
        self._hist.append(_History([t_obs], [z.copy()], [x0], [p0]))
        self._checkpoint.append(None)
        self.events.append((t_obs, "seen", pid))

    def _initial(self, z: FloatArray) -> tuple[FloatArray, FloatArray]:
        x0 = np.array([z[0], z[1], 0.0, 0.0])
        p0 = np.diag([self.r, self.r, self.v0**2, self.v0**2])
        return x0, p0

    def _filter(
        self, idx: np.ndarray, x: FloatArray, p: FloatArray, dt: FloatArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Predict states ``x`` (N, 4), ``p`` (N, 4, 4) of tracks ``idx`` by ``dt`` (N,),
        then fuse measurements ``z`` (N, 2): the one place the filter's arithmetic runs."""
        if self._compiled:
            return predict_update(x, p, dt, z, self.q, self.r)
        x, p = _predict(x, p, dt, self.q)
        return _update(x, p, z, self.r)

    def _batch_update(self, idx: np.ndarray, t_obs: float, z: FloatArray) -> None:
        dt = t_obs - self.t[idx]
        x, p = self._filter(idx, self.x[idx], self.p[idx], dt, z)
        self.x[idx] = x
        self.p[idx] = p
        self.t[idx] = t_obs
        horizon = t_obs - self.window_s
        # the history is folded lazily: once it reaches a window further back than needed,
        # and before a late measurement reads it (_insert_late). Folds at increasing
        # horizons compose (the checkpoint is the last measurement before the latest
        # horizon either way), so the history and checkpoint a late measurement meets are
        # those of a fold at every update, at a thirtieth of the folds
        stale = horizon - self.window_s
        hist = self._hist
        # iterating the arrays yields their rows as views, as z[j] would, for less
        for i, zj, xj, pj in zip(idx.tolist(), z, x, p, strict=True):
            h = hist[i]
            h.t.append(t_obs)
            h.z.append(zj)
            h.x.append(xj)
            h.p.append(pj)
            if h.t[0] < stale:
                self._fold(i, horizon)

    def _fold(self, i: int, horizon: float) -> None:
        """Move track ``i``'s measurements older than ``horizon`` into its checkpoint."""
        h = self._hist[i]
        n = bisect.bisect_left(h.t, horizon)
        if n > 0 and n < len(h.t):
            self._checkpoint[i] = (h.x[n - 1], h.p[n - 1], h.t[n - 1])
            del h.t[:n], h.z[:n], h.x[:n], h.p[:n]

    def _insert_late(self, i: int, t_obs: float, z: FloatArray) -> None:
        h = self._hist[i]
        # the fold the track's last update would have made (see _batch_update)
        self._fold(i, float(self.t[i]) - self.window_s)
        cp = self._checkpoint[i]
        if cp is not None and t_obs <= cp[2]:
            return  # older than the re-filtering window: its information is already stale
        k = bisect.bisect_right(h.t, t_obs)
        h.t.insert(k, t_obs)
        h.z.insert(k, z.copy())
        h.x.insert(k, np.zeros(4))
        h.p.insert(k, np.zeros((4, 4)))
        if k == 0 and cp is None:
            x, p = self._initial(z)
            start = 1
        elif k == 0:
            assert cp is not None
            x, p, _ = cp
            x, p = x.copy(), p.copy()
            start = 0
        else:
            x, p = h.x[k - 1].copy(), h.p[k - 1].copy()
            start = k
        if start == 1:
            h.x[0], h.p[0] = x, p
        t_prev = h.t[start - 1] if start > 0 else (cp[2] if cp is not None else h.t[0])
        for j in range(start, len(h.t)):
            dt = np.array([h.t[j] - t_prev])
            xs, ps = self._filter(np.array([i]), x[None], p[None], dt, h.z[j][None])
            x, p = xs[0], ps[0]
            h.x[j], h.p[j] = x, p
            t_prev = h.t[j]
        self.x[i], self.p[i], self.t[i] = x, p, h.t[-1]

    # -- queries ------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.ids)

    def predict(self, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predicted position means (N, T, 2) and covariances (N, T, 2, 2) at ``times`` (T,)."""
        mean, (xx, xy, yy) = self.predict_blocks(times)
        cov = np.empty((*xx.shape, 2, 2))
        cov[..., 0, 0], cov[..., 1, 1] = xx, yy
        cov[..., 0, 1] = cov[..., 1, 0] = xy
        return mean, cov

    def predict_blocks(
        self, times: FloatArray
    ) -> tuple[FloatArray, tuple[FloatArray, FloatArray, FloatArray]]:
        """:meth:`predict` with the covariances as their three distinct entries (xx, xy, yy),
        each (N, T): what the risk needs, without the (N, T, 2, 2) array (at 200 people
        and a robot's 8 paths the 2 × 2 blocks were a fifth of a hospital run)."""
        times = np.asarray(times, dtype=float)
        n = len(self.ids)
        if n == 0:
            z = np.zeros((0, len(times)))
            return np.zeros((0, len(times), 2)), (z, z, z)
        dt = np.maximum(times[None, :] - self.t[:, None], 0.0)  # (N, T)
        mean = self.x[:, None, :2] + dt[..., None] * self.x[:, None, 2:]
        p = self.p[:, None]  # (N, 1, 4, 4)
        q = self.q * dt**3 / 3.0
        # the position block of F P Fᵀ + Q, F = [[I, dt·I], [0, I]], entry by entry (the
        # same operations in the same order as the block form: equal to the last bit)
        xx = p[..., 0, 0] + dt * (p[..., 0, 2] + p[..., 2, 0]) + dt * dt * p[..., 2, 2] + q
        xy = p[..., 0, 1] + dt * (p[..., 0, 3] + p[..., 2, 1]) + dt * dt * p[..., 2, 3]
        yy = p[..., 1, 1] + dt * (p[..., 1, 3] + p[..., 3, 1]) + dt * dt * p[..., 3, 3] + q
        return mean, (xx, xy, yy)

    def cv_state(self) -> tuple[FloatArray, FloatArray, FloatArray, float]:
        """The constant-velocity filter's state: means (N, 4), covariances (N, 4, 4), their
        times (N,) and the process noise q; what a compiled predictor needs."""
        return self.x, self.p, self.t, self.q

    def speeds(self) -> FloatArray:
        """Estimated speed of each track (N,)."""
        return np.hypot(self.x[:, 2], self.x[:, 3])

    def velocities(self) -> FloatArray:
        return self.x[:, 2:].copy()

    def moving(self) -> BoolArray:
        """Whether each track's speed is non-zero at ``motion_confidence`` (N,).

        The test is v̂ᵀ P_v⁻¹ v̂ ≥ χ²₂(c) = −2 ln(1 − c): a standing person's estimated
        velocity is noise of covariance P_v, so its statistic is χ² with 2 degrees of
        freedom and it counts as moving in a fraction 1 − c of the steps, whatever the
        noise level (its raw speed exceeds 5 cm/s most of the time)."""
        if not len(self.ids):
            return np.zeros(0, dtype=bool)
        threshold = -2.0 * math.log1p(-self.spec.motion_confidence)
        vx, vy = self.x[:, 2], self.x[:, 3]
        a, b, d = self.p[:, 2, 2], self.p[:, 2, 3], self.p[:, 3, 3]
        stat = (d * vx * vx - 2.0 * b * vx * vy + a * vy * vy) / (a * d - b * b)
        return np.asarray(stat >= threshold)

    def pop_events(self) -> list[tuple[float, str, str]]:
        """Events since the last call: (t, "seen" | "lost", person id)."""
        out = list(self.events)
        self.events.clear()
        return out

    def snapshot(self) -> Tracker:
        """The tracks as they are now, for queries (prediction, speeds, motion): updates
        write into ``x``, ``p`` and ``t`` in place and append to ``ids``, so those are
        copied; the rest is only read by the queries (or rebuilt, never changed in place)."""
        snap = copy.copy(self)
        snap.events = deque(maxlen=self.events.maxlen)  # its own: popping it pops nothing here
        snap.ids = list(self.ids)
        snap.x, snap.p, snap.t = self.x.copy(), self.p.copy(), self.t.copy()
        snap.first_seen = self.first_seen.copy()
        return snap


class FilterpyTracker(Tracker):
    """:class:`Tracker` with one ``filterpy.kalman.KalmanFilter`` per person doing the
    arithmetic (``tracking.backend = "filterpy"``): the reference the batched filter is
    checked against, selectable for a whole run. Everything else — track bookkeeping,
    late measurements, time-outs — is the batched tracker's, so the two differ only in
    the filter's arithmetic (by rounding: filterpy's Joseph-form update and its
    prediction, one person and one time at a time, many times slower).
    """

    def __init__(self, spec: TrackingSpec):
        super().__init__(spec)
        from filterpy.kalman import KalmanFilter

        self._make = KalmanFilter
        self._kf: dict[str, Any] = {}

    def _person(self, i: int) -> Any:
        pid = self.ids[i]
        kf = self._kf.get(pid)
        if kf is None:
            kf = self._make(dim_x=4, dim_z=2)
            kf.H = _H.copy()
            kf.R = self.r * np.eye(2)
            self._kf[pid] = kf
        return kf

    def _filter(
        self, idx: np.ndarray, x: FloatArray, p: FloatArray, dt: FloatArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        x_out, p_out = np.empty_like(x), np.empty_like(p)
        for j, i in enumerate(idx.tolist()):
            kf = self._person(i)
            # the filter restarts from the state given: a late measurement re-filters a
            # track from an earlier posterior than the filter's own
            kf.x = x[j].reshape(4, 1).copy()
            kf.P = p[j].copy()
            step = np.array([dt[j]])
            kf.predict(F=transition(step)[0], Q=process_noise(step, self.q)[0])
            kf.update(z[j])
            x_out[j], p_out[j] = kf.x[:, 0], kf.P
        return x_out, p_out

    def prune(self, now: float) -> list[str]:
        dropped = super().prune(now)
        for pid in dropped:
            self._kf.pop(pid, None)
        return dropped

    def predict_blocks(
        self, times: FloatArray
    ) -> tuple[FloatArray, tuple[FloatArray, FloatArray, FloatArray]]:
        times = np.asarray(times, dtype=float)
        n, k = len(self.ids), len(times)
        mean = np.zeros((n, k, 2))
        xx, xy, yy = np.zeros((n, k)), np.zeros((n, k)), np.zeros((n, k))
        for i in range(n):
            kf = self._person(i)
            kf.x = self.x[i].reshape(4, 1).copy()
            kf.P = self.p[i].copy()
            # never backwards: a time before the track's state is the state itself
            dt = np.maximum(times - self.t[i], 0.0)
            for j, (f, q) in enumerate(zip(transition(dt), process_noise(dt, self.q), strict=True)):
                x, p = kf.get_prediction(F=f, Q=q)
                mean[i, j] = x[:2, 0]
                xx[i, j], xy[i, j], yy[i, j] = p[0, 0], p[0, 1], p[1, 1]
        return mean, (xx, xy, yy)


def make_tracker(spec: TrackingSpec) -> Tracker:
    """The tracker ``spec.backend`` names: the batched filter (its predict and update in
    numpy, or compiled), or filterpy's per person."""
    return FilterpyTracker(spec) if spec.backend == "filterpy" else Tracker(spec)


def _predict(
    x: FloatArray, p: FloatArray, dt: FloatArray, q: float
) -> tuple[FloatArray, FloatArray]:
    """x ← F x, P ← F P Fᵀ + Q (filterpy's predict with the constant-velocity F and Q).

    The tracking step runs on every perception tick of every robot, mostly for a handful
    of people whose tracks share one time step: then F and Q are built once and applied
    to all tracks in two batched products.
    """
    dt = np.asarray(dt, dtype=float)
    if len(dt) and (dt == dt[0]).all():
        f, ft, qm = _fq(float(dt[0]), q)
        return x @ ft, f @ p @ ft + qm
    d = dt[:, None, None]
    x = x.copy()
    x[:, :2] += d[:, :, 0] * x[:, 2:]
    a, b = p[:, :2, :2], p[:, :2, 2:]
    c, e = p[:, 2:, :2], p[:, 2:, 2:]
    eye = np.eye(2)
    out = np.empty_like(p)
    out[:, :2, :2] = a + d * (b + c) + d * d * e + (q * d**3 / 3.0) * eye
    out[:, :2, 2:] = b + d * e + (q * d**2 / 2.0) * eye
    out[:, 2:, :2] = c + d * e + (q * d**2 / 2.0) * eye
    out[:, 2:, 2:] = e + (q * d) * eye
    return x, out


@functools.lru_cache(maxsize=256)
def _fq(dt: float, q: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """F, Fᵀ and Q for one step: perception ticks repeat a few step lengths all run long."""
    f = transition(np.array([dt]))[0]
    return f, f.T.copy(), process_noise(np.array([dt]), q)[0]


def _update(x: FloatArray, p: FloatArray, z: FloatArray, r: float) -> tuple[FloatArray, FloatArray]:
    """Kalman update with position measurements.

    With the optimal gain K the Joseph form filterpy uses, (I−KH)P(I−KH)ᵀ + KRKᵀ, equals
    (I−KH)P; the short form is computed and symmetrised (equal to filterpy's to rounding,
    checked to 1e-9 in the tests). The innovation covariance is 2×2, so its inverse is
    written out.
    """
    y = z - x[:, :2]
    s00 = p[:, 0, 0] + r
    s01 = p[:, 0, 1]
    s11 = p[:, 1, 1] + r
    det = s00 * s11 - s01 * s01
    s_inv = np.empty((len(x), 2, 2))
    s_inv[:, 0, 0] = s11 / det
    s_inv[:, 0, 1] = s_inv[:, 1, 0] = -s01 / det
    s_inv[:, 1, 1] = s00 / det
    k = p[:, :, :2] @ s_inv  # (N, 4, 2)
    x = x + (k @ y[:, :, None])[:, :, 0]
    p = p - k @ p[:, :2, :]
    p = 0.5 * (p + np.swapaxes(p, -1, -2))
    return x, p
