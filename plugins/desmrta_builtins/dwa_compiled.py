"""The ``fmm-dwa`` tick's rollouts and scoring as one compiled loop (``backend = "numba"``).

:meth:`desmrta_builtins.dwa.DWANavigator._choose` scores a tick's ~55 velocity samples ×
15 rollout points × a few laser returns and tracks in about 150 numpy passes; at those
sizes each pass costs its call, not its arithmetic, and the tick was most of an
``fmm-dwa`` run. Here the same model runs point by point in registers: the laser's line
of sight, the matching of returns to tracks, the walls, the standing returns, the walking
people's predicted positions, passive safety, progress, path, nearness and social cost.

Every operation is the numpy path's, in the same order: products and sums as numpy
evaluates them left to right, a sum over a row in numpy's pairwise order
(:func:`_pairwise_sum`), ``exp`` and ``hypot`` from the C library as numpy calls them on a
machine without AVX-512 (numpy has its own ``exp`` there), so the chosen velocity is the
numpy path's to the last bit on such a machine (tested: commands and whole runs), and
equal to rounding elsewhere. numpy stays the reference (``backend = "numpy"``).

numba compiles the loop on first use (6–9 s here) and caches the machine code on disk
(``NUMBA_CACHE_DIR``, else next to this file or in the user's cache folder), so a study's
workers compile it once per machine.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba.extending import register_jitable

from desmrta import FloatArray

_KERNEL: Any = None
#: Rollout points the loop takes: numpy sums a longer row in halves (recursively), which
#: this loop does not reproduce; a longer horizon runs the numpy path.
MAX_POINTS = 128


class Consts(NamedTuple):
    """A navigator's constants, the same every tick."""

    accel_mps2: float
    rollout_step_s: float
    origin_x: float  # the grid's corner [m]
    origin_y: float
    resolution_m: float
    pad_x: float  # the padded masks' corner [m]
    pad_y: float
    inv_res: float
    pad_cols: int
    laser_range2: float  # squared [m²]
    clear_person_m: float
    clear_robot_m: float
    gate2: float  # squared track gate [m²]
    goal_tolerance_m: float
    set_off_speed_mps: float
    path_reach: int  # path points read for the distance off the path
    weight_progress: float
    weight_speed: float
    weight_path: float
    weight_obstacle: float
    obstacle_ramp_m: float
    weight_social: float
    social_s2: float  # σ_s² [m²]
    scan_velocity: bool


def kernel() -> Any:
    """:func:`tick`, compiled (once per process; from the disk cache when it is there)."""
    global _KERNEL
    if _KERNEL is None:
        import numba

        _KERNEL = numba.njit(cache=True, nogil=True)(tick)
    return _KERNEL


@register_jitable
def _pairwise_sum(a: FloatArray, n: int) -> float:  # pragma: no cover - compiled
    """``a[:n].sum()`` in numpy's order for ``n`` ≤ :data:`MAX_POINTS`: plain below 8
    elements, else 8 running sums (numpy's ``pairwise_sum`` within one block)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    i = 8
    while i < n - n % 8:
        r0, r1, r2, r3 = r0 + a[i], r1 + a[i + 1], r2 + a[i + 2], r3 + a[i + 3]
        r4, r5, r6, r7 = r4 + a[i + 4], r5 + a[i + 5], r6 + a[i + 6], r7 + a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@register_jitable
def _field(values: FloatArray, c: Consts, x: float, y: float) -> float:  # pragma: no cover
    """The goal's distance field at (x, y), bilinear between cell centres, the cell's own
    value where that is not finite (``DWANavigator._field_at``)."""
    nr, nc = values.shape
    gx = (x - c.origin_x) / c.resolution_m
    gy = (y - c.origin_y) / c.resolution_m
    u = gx - 0.5
    w = gy - 0.5
    cb = min(max(math.floor(u), 0), nc - 2)
    rb = min(max(math.floor(w), 0), nr - 2)
    fu = min(max(u - cb, 0.0), 1.0)
    fw = min(max(w - rb, 0.0), 1.0)
    v00, v01 = values[rb, cb], values[rb, cb + 1]
    v10, v11 = values[rb + 1, cb], values[rb + 1, cb + 1]
    bi = (v00 * (1 - fu) + v01 * fu) * (1 - fw) + (v10 * (1 - fu) + v11 * fu) * fw
    if np.isfinite(bi):
        return bi
    col = math.floor(gx)
    row = math.floor(gy)
    if row < 0 or row >= nr or col < 0 or col >= nc:
        return np.inf
    return values[row, col]


@register_jitable
def _padded(mask: np.ndarray, c: Consts, x: float, y: float) -> Any:  # pragma: no cover
    """A padded mask's value at (x, y) (the cell by truncation: the pad keeps it > 0)."""
    col = int((x - c.pad_x) * c.inv_res)
    row = int((y - c.pad_y) * c.inv_res)
    flat = min(max(row * c.pad_cols + col, 0), mask.shape[0] - 1)
    return mask[flat]


@register_jitable
def _returns(
    x0: FloatArray,
    humans: FloatArray,
    robots: FloatArray,
    free: np.ndarray,
    los_w: FloatArray,
    c: Consts,
) -> tuple[FloatArray, FloatArray, np.ndarray]:  # pragma: no cover - compiled
    """The laser returns (M, 2) in range and line of sight, their clearances (M,), and
    which are people (``DWANavigator._laser``)."""
    n_h, n_all = humans.shape[0], humans.shape[0] + robots.shape[0]
    out = np.empty((n_all, 2))
    clear = np.empty(n_all)
    person = np.empty(n_all, dtype=np.bool_)
    bx, by = x0[0] - c.pad_x, x0[1] - c.pad_y
    m = 0
    for i in range(n_all):
        px, py = (
            (humans[i, 0], humans[i, 1]) if i < n_h else (robots[i - n_h, 0], robots[i - n_h, 1])
        )
        dx, dy = px - x0[0], py - x0[1]
        if not dx * dx + dy * dy <= c.laser_range2:  # NaN (absent): not seen
            continue
        seen = True
        for w in los_w:
            col = int((bx + w * dx) * c.inv_res)
            row = int((by + w * dy) * c.inv_res)
            if not free[min(max(row * c.pad_cols + col, 0), free.shape[0] - 1)]:
                seen = False
                break
        if seen:
            out[m, 0], out[m, 1] = px, py
            person[m] = i < n_h
            clear[m] = c.clear_person_m if i < n_h else c.clear_robot_m
            m += 1
    return out[:m], clear[:m], person[:m]


@register_jitable
def _drift(
    obs: FloatArray, person: np.ndarray, t_mean: FloatArray, t_vel: FloatArray, c: Consts
) -> FloatArray:  # pragma: no cover - compiled
    """The velocity (M, 2) of the track each person's return matches: its nearest track
    now within the gate, the nearer return taking a track two are nearest to; zero for
    no match, and for other robots (``DWANavigator._match``)."""
    m_n, n_t = obs.shape[0], t_mean.shape[0]
    out = np.zeros((m_n, 2))
    if n_t == 0:
        return out
    nearest = np.full(m_n, -1)
    dist = np.zeros(m_n)
    for i in range(m_n):
        if not person[i]:
            continue
        best, d_best = 0, np.inf
        for j in range(n_t):
            dx = obs[i, 0] - t_mean[j, 0, 0]
            dy = obs[i, 1] - t_mean[j, 0, 1]
            d = dx * dx + dy * dy
            if d < d_best or j == 0:
                best, d_best = j, d
        if d_best <= c.gate2:
            nearest[i], dist[i] = best, d_best
    for i in range(m_n):
        j = nearest[i]
        if j < 0:
            continue
        taken = False
        for k in range(m_n):
            # another return nearer this track (or as near and first) takes it
            if k != i and nearest[k] == j and (dist[k] < dist[i] or (dist[k] == dist[i] and k < i)):
                taken = True
                break
        if not taken:
            out[i, 0], out[i, 1] = t_vel[j, 0], t_vel[j, 1]
    return out


def tick(
    x0: FloatArray,
    vel: FloatArray,
    tk: FloatArray,
    period_s: float,
    values: FloatArray,
    navigable: np.ndarray,
    clearance: FloatArray,
    free: np.ndarray,
    clear0: float,
    humans: FloatArray,
    robots: FloatArray,
    los_w: FloatArray,
    t_mean: FloatArray,
    t_xx: FloatArray,
    t_xy: FloatArray,
    t_yy: FloatArray,
    t_vel: FloatArray,
    path: FloatArray,
    f0: float,
    far: bool,
    scale: float,
    vmax: float,
    v0: float,
    scan: FloatArray,
    scan_dt_s: float,
    c: Consts,
) -> tuple[int, bool, float, float, FloatArray, FloatArray]:  # pragma: no cover - compiled
    """One tick's choice among the candidate velocities ``vel`` (S, 2) from ``x0``.

    ``navigable``, ``clearance`` and ``free`` are the padded masks; ``clear0`` the
    robot's clearance when it is off the inflated grid (NaN when on it); the tracks are
    the robot's within range, now and at the rollout times ``tk`` (K,), with the velocity
    each keeps; ``scan`` the robot's previous laser scan, ``scan_dt_s`` before (empty:
    none to use). Returns the best candidate (-1: none admissible), whether candidate 0
    is admissible, the best one's progress and its speed, every candidate's cost (S,)
    (inf: not admissible), and this tick's laser returns (the next tick's scan).
    """
    n_s, k_n = vel.shape[0], tk.shape[0]
    a = c.accel_mps2
    speed = np.empty(n_s)
    for s in range(n_s):
        speed[s] = np.hypot(vel[s, 0], vel[s, 1])
    # walls: the rollouts' first point off the inflated grid
    first_s = np.full(n_s, k_n)
    on_grid = np.isnan(clear0)
    for s in range(n_s):
        for k in range(k_n):
            px, py = x0[0] + vel[s, 0] * tk[k], x0[1] + vel[s, 1] * tk[k]
            off = not _padded(navigable, c, px, py)
            if off and not on_grid:
                off = not _padded(clearance, c, px, py) >= clear0
            if off:
                first_s[s] = k
                break
    obs, clear, person = _returns(x0, humans, robots, free, los_w, c)
    drift = _drift(obs, person, t_mean, t_vel, c)
    if c.scan_velocity:
        _scan_drift(obs, scan, scan_dt_s, c.gate2, drift)
    m_n = obs.shape[0]
    walking = np.empty(m_n, dtype=np.bool_)
    need = np.empty(m_n)
    for m in range(m_n):
        walking[m] = drift[m, 0] != 0 or drift[m, 1] != 0
        r0x, r0y = obs[m, 0] - x0[0], obs[m, 1] - x0[1]
        d0 = np.sqrt(r0x * r0x + r0y * r0y)
        need[m] = clear[m] if walking[m] else min(clear[m], d0 - 1e-6)
    # d (S, K, M): rollout point to each return's predicted position
    d = np.empty((n_s, k_n, m_n))
    first_d = np.full(n_s, k_n)
    any_walking = walking.any()
    passive_ok = np.ones(n_s, dtype=np.bool_)
    for s in range(n_s):
        for k in range(k_n):
            px, py = x0[0] + vel[s, 0] * tk[k], x0[1] + vel[s, 1] * tk[k]
            for m in range(m_n):
                rx = px - (obs[m, 0] + tk[k] * drift[m, 0])
                ry = py - (obs[m, 1] + tk[k] * drift[m, 1])
                d[s, k, m] = np.sqrt(rx * rx + ry * ry)
                if d[s, k, m] < need[m]:
                    if walking[m]:
                        first_d[s] = min(first_d[s], k)
                    else:
                        first_s[s] = min(first_s[s], k)
        if any_walking:
            passive_ok[s] = _passive(x0, vel, speed, s, tk, period_s, obs, drift, need, walking, a)
            if v0 <= c.set_off_speed_mps:
                passive_ok[s] = passive_ok[s] and (speed[s] < 1e-3 or first_d[s] == k_n)
    ok = np.empty(n_s, dtype=np.bool_)
    for s in range(n_s):
        free_m = speed[s] * first_s[s] * c.rollout_step_s
        need_m = speed[s] * period_s + speed[s] * speed[s] / (2.0 * a)
        ok[s] = (first_s[s] == k_n or free_m >= need_m - 1e-9) and passive_ok[s]
    cost = np.full(n_s, np.inf)
    if not ok.any():
        return -1, False, 0.0, 0.0, cost, obs
    progress = np.empty(n_s)
    social = np.zeros(n_s)
    per_k = np.empty(k_n)
    for s in range(n_s):
        good = min(first_s[s], first_d[s])
        last = max(good - 1, 0)
        some = good > 0
        kb = last
        f_best = f0
        if some:
            if far:
                f_best = _field(values, c, x0[0] + vel[s, 0] * tk[kb], x0[1] + vel[s, 1] * tk[kb])
            else:
                k_min, f_min = 0, np.inf
                for k in range(k_n):
                    f = np.inf
                    if k < good:
                        f = _field(values, c, x0[0] + vel[s, 0] * tk[k], x0[1] + vel[s, 1] * tk[k])
                    if np.isnan(f_min):
                        break
                    if f < f_min or np.isnan(f):
                        k_min, f_min = k, f
                kb = k_min if f_min <= c.goal_tolerance_m else last
                f_best = _field(values, c, x0[0] + vel[s, 0] * tk[kb], x0[1] + vel[s, 1] * tk[kb])
        n_up = kb + 1 if some else 0
        ex, ey = x0[0], x0[1]
        if some:
            ex, ey = x0[0] + vel[s, 0] * tk[kb], x0[1] + vel[s, 1] * tk[kb]
        if np.isfinite(f0):
            progress[s] = (f0 - f_best) / scale
        else:
            progress[s] = -f_best / scale if np.isfinite(f_best) else -1.0
        cost[s] = -c.weight_progress * progress[s]
        cost[s] -= c.weight_speed * (speed[s] if progress[s] > 0 else 0.0) / max(vmax, 1e-9)
        off2 = np.inf
        for j in range(min(c.path_reach, path.shape[0])):
            dx, dy = ex - path[j, 0], ey - path[j, 1]
            off2 = min(off2, dx * dx + dy * dy)
        cost[s] += c.weight_path * np.sqrt(off2)
        if m_n:
            near = 0.0
            for k in range(n_up):
                for m in range(m_n):
                    ramp = min(max(1.0 - (d[s, k, m] - clear[m]) / c.obstacle_ramp_m, 0.0), 1.0)
                    near = max(near, ramp)
            cost[s] += c.weight_obstacle * near
        if c.weight_social > 0 and t_mean.shape[0]:
            _social_per_k(x0, vel, s, tk, t_mean, t_xx, t_xy, t_yy, c.social_s2, per_k)
            if n_up > 0:
                for k in range(n_up, k_n):
                    per_k[k] = per_k[k] * 0.0
                social[s] = _pairwise_sum(per_k, k_n) / n_up
            else:
                social[s] = per_k[0]
            cost[s] += c.weight_social * social[s]
        if not ok[s]:
            cost[s] = np.inf
    best = 0
    for s in range(n_s):
        if np.isnan(cost[s]):
            best = s
            break
        if cost[s] < cost[best]:
            best = s
    return best, ok[0], progress[best], speed[best], cost, obs


@register_jitable
def _scan_drift(
    obs: FloatArray, scan: FloatArray, dt_s: float, gate2: float, drift: FloatArray
) -> None:  # pragma: no cover - compiled
    """A return no track predicts walking takes its velocity from the previous scan: its
    nearest previous return within the gate (``DWANavigator._scan_velocity``)."""
    for m in range(obs.shape[0]):
        if drift[m, 0] != 0 or drift[m, 1] != 0 or scan.shape[0] == 0:
            continue
        best, d_best = 0, np.inf
        for j in range(scan.shape[0]):
            rx, ry = obs[m, 0] - scan[j, 0], obs[m, 1] - scan[j, 1]
            d = rx * rx + ry * ry
            if d < d_best or j == 0:
                best, d_best = j, d
        if d_best <= gate2:
            drift[m, 0] = (obs[m, 0] - scan[best, 0]) / dt_s
            drift[m, 1] = (obs[m, 1] - scan[best, 1]) / dt_s


@register_jitable
def _passive(
    x0: FloatArray,
    vel: FloatArray,
    speed: FloatArray,
    s: int,
    tk: FloatArray,
    period_s: float,
    obs: FloatArray,
    drift: FloatArray,
    need: FloatArray,
    walking: np.ndarray,
    a: float,
) -> bool:  # pragma: no cover - compiled
    """Whether candidate ``s`` is passively safe against the walking returns: holding it
    one period, then braking, it is at rest before it comes within their clearance
    (``DWANavigator._passive``)."""
    sp = max(speed[s], 1e-9)
    half_a = 0.5 * a
    for k in range(tk.shape[0]):
        if not (tk[k] <= period_s + sp / a + 1e-9 and sp > 1e-6):
            continue  # at rest by then
        tau = min(max(tk[k] - period_s, 0.0), sp / a)
        g = min(tk[k], period_s) + tau - half_a * tau * tau / sp
        bx, by = x0[0] + vel[s, 0] * g, x0[1] + vel[s, 1] * g
        for m in range(obs.shape[0]):
            if not walking[m]:
                continue
            rx = bx - (obs[m, 0] + tk[k] * drift[m, 0])
            ry = by - (obs[m, 1] + tk[k] * drift[m, 1])
            if rx * rx + ry * ry < need[m] * need[m]:
                return False
    return True


@register_jitable
def _social_per_k(
    x0: FloatArray,
    vel: FloatArray,
    s: int,
    tk: FloatArray,
    mean: FloatArray,
    xx: FloatArray,
    xy: FloatArray,
    yy: FloatArray,
    s2: float,
    out: FloatArray,
) -> None:  # pragma: no cover - compiled
    """The expected social cost of the tracks at each of rollout ``s``'s points, summed
    over the tracks in their order (``DWANavigator._social``)."""
    for k in range(tk.shape[0]):
        px, py = x0[0] + vel[s, 0] * tk[k], x0[1] + vel[s, 1] * tk[k]
        total = 0.0
        for h in range(mean.shape[0]):
            a, b, cc = xx[h, k + 1] + s2, xy[h, k + 1], yy[h, k + 1] + s2
            det = a * cc - b * b
            gain = s2 / np.sqrt(det)
            dx, dy = px - mean[h, k + 1, 0], py - mean[h, k + 1, 1]
            q = (cc * dx * dx - 2 * b * dx * dy + a * dy * dy) / det
            total += gain * np.exp(-0.5 * q)
        out[k] = total
