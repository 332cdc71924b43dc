"""Navigation model ``fmm-dwa``: the paper's FMM global path with a Dynamic Window local planner.

The MOnarCH navigation of the paper (§IV-B): Fast Marching gives the global path (the same
empty-map descent as ``fmm``: bids and risk are unchanged) and a Dynamic Window Approach
steers the robot along it "for guidance and obstacle avoidance". Every control tick the
planner samples velocities (vx, vy) the omni-directional MBot can reach within one period
at its acceleration limit, rolls each out at constant velocity over the horizon, and
keeps the best admissible one:

- *admissible*: the robot can follow it for one period and still brake to a stop before it
  leaves the inflated grid (the robot radius plus margin from every wall) or comes closer to
  a laser return than the clearance (person: robot radius + person radius + margin; robot:
  two radii + margin). From inside a clearance (a person walked up) only motion that does
  not close in further is admissible, so the robot backs away rather than freezes. The
  lasers (the MBot's two, 360°, ``laser_range_m``) see true positions, blocked by walls, as
  obstacles only: legs, not identities, velocities or personal space;
- *score*: progress along the global plan (the drop of the goal's FMM distance field: the
  global path is that field's descent), distance from the global path, the expected social
  cost of the people in the robot's own tracks (its perception and what teammates shared,
  with the tracker's covariance: the paper's expectation-based social costmap), nearness to
  laser returns beyond the clearance, and speed.

No admissible motion leaves the robot standing (the kernel reports it as a halt): a person
in a corridor too narrow to pass makes it wait.

The rollouts and their scores run as one compiled loop (``backend = "numba"``, the
default: :mod:`desmrta_builtins.dwa_compiled`), the same operations as the numpy passes of
:meth:`DWANavigator._choose`, which stay the reference (``backend = "numpy"``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from desmrta import (
    FloatArray,
    LocalView,
    NavigationModel,
    NavigationSpec,
    Registry,
    World,
    hookimpl,
)
from desmrta.maps import OccupancyGrid
from desmrta_builtins.dwa_grid import PaddedGrid
from desmrta_builtins.dwa_params import DWAParams
from desmrta_builtins.navigation import FMMNavigation, FMMNavigator

__all__ = ["DWANavigation", "DWANavigator", "DWAParams"]

XY = tuple[float, float]
#: rollout points the compiled loop takes (``dwa_compiled.MAX_POINTS``; tested equal)
MAX_COMPILED_POINTS = 128


@dataclass(frozen=True)
class _Tracks:
    """The robot's tracks near it at one tick: means (H, 1 + K, 2) and covariance entries
    (H, 1 + K) now and at each rollout time, and the velocity (H, 2) each keeps."""

    mean: FloatArray
    xx: FloatArray
    xy: FloatArray
    yy: FloatArray
    vel: FloatArray


class DWANavigator:
    """The ``fmm`` navigator's distances and paths, and a DWA that steers along them."""

    def __init__(
        self,
        fmm: FMMNavigator,
        nav: NavigationSpec,
        params: DWAParams,
        padded: PaddedGrid | None = None,
    ):
        self.fmm = fmm
        self.grid = fmm.grid
        self.nav = nav
        self.params = params
        k = max(1, round(params.horizon_s / params.rollout_step_s))
        self._tk: FloatArray = params.rollout_step_s * np.arange(1, k + 1, dtype=float)
        n = params.samples
        self._unit = np.stack(np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n)), -1)
        self._unit = self._unit.reshape(-1, 2)
        self._tk3 = self._tk[None, :, None]
        #: now and every rollout time, for one prediction of the tracks a tick
        self._t0k: FloatArray = np.concatenate(([0.0], self._tk))
        self._los_w = np.linspace(0.0, 1.0, 24)[1:-1]
        k1 = len(self._t0k)
        self._no_tracks = (np.zeros((0, k1, 2)), np.zeros((0, k1)), np.zeros((0, 2)))
        g = self.grid
        self._spacing = max(nav.spacing_m, 1e-3)
        self._reach = max(2, int(3.0 / self._spacing))
        self._inv_res = 1.0 / g.resolution_m
        pad = (
            padded if padded is not None else PaddedGrid(g, params.horizon_s, params.laser_range_m)
        )
        self._pad = pad
        self._pad_origin = pad.origin
        self._ncp = pad.cols
        self._nav_pad = pad.navigable
        self._clear_pad = pad.clearance_m
        self._free_pad = pad.free
        self._compiled: Any = None
        #: each robot's previous laser scan: (time, returns)
        self._scans: dict[str, tuple[float, FloatArray]] = {}
        if params.backend == "numba" and len(self._tk) <= MAX_COMPILED_POINTS:
            from desmrta_builtins import dwa_compiled

            self._compiled = dwa_compiled.kernel()
            r = nav.robot_radius_m
            self._consts = dwa_compiled.Consts(
                accel_mps2=params.accel_mps2,
                rollout_step_s=params.rollout_step_s,
                origin_x=float(g.origin[0]),
                origin_y=float(g.origin[1]),
                resolution_m=g.resolution_m,
                pad_x=float(pad.origin[0]),
                pad_y=float(pad.origin[1]),
                inv_res=self._inv_res,
                pad_cols=pad.cols,
                laser_range2=params.laser_range_m**2,
                clear_person_m=r + params.person_radius_m + params.person_margin_m,
                clear_robot_m=2 * r + params.robot_margin_m,
                gate2=params.track_gate_m**2,
                goal_tolerance_m=params.goal_tolerance_m,
                set_off_speed_mps=params.set_off_speed_mps,
                path_reach=self._reach,
                weight_progress=params.weight_progress,
                weight_speed=params.weight_speed,
                weight_path=params.weight_path,
                weight_obstacle=params.weight_obstacle,
                obstacle_ramp_m=params.obstacle_ramp_m,
                weight_social=params.weight_social,
                social_s2=params.social_sigma_m**2,
                scan_velocity=params.scan_velocity,
            )

    # -- the global part: fmm's own -------------------------------------------------------

    def distance(self, goal: str, xy: XY) -> float:
        return self.fmm.distance(goal, xy)

    def path(self, goal: str, xy: XY) -> FloatArray:
        return self.fmm.path(goal, xy)

    def must_halt(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> bool:
        return False  # the local planner keeps its distance itself

    # -- the local planner ----------------------------------------------------------------

    def command(self, view: LocalView) -> tuple[float, float] | None:
        # one context a tick, not one per operation: the field is inf off the inflated grid
        # (inf·0 in its interpolation), and absent people are NaN rows
        with np.errstate(invalid="ignore"):
            return self._command(view)

    def _command(self, view: LocalView) -> tuple[float, float] | None:
        p = self.params
        x0 = view.xy
        x0x, x0y = float(x0[0]), float(x0[1])
        end = view.path[-1]
        d_end = math.hypot(float(end[0]) - x0x, float(end[1]) - x0y)
        if d_end <= p.goal_tolerance_m:
            return None
        values = self.fmm.field(view.goal).values
        f0 = self._pad.field_point(values, x0x, x0y)
        if not math.isfinite(f0):
            # off the inflated grid (a robot that stopped in a cell next to it): measure
            # progress from the nearest navigable cell's distance, or standing (progress 0)
            # beats every rollout back onto the grid and the robot never leaves
            f0 = self.fmm.distance(view.goal, (x0x, x0y))
        vmax = view.speed_mps
        # brake for the goal: never faster than stopping at the end allows
        to_go = max(d_end, f0 if math.isfinite(f0) else 0.0)
        vcap = min(vmax, math.sqrt(2.0 * p.accel_mps2 * to_go))
        vel = self._candidates(view, vcap)
        if d_end <= vcap * view.period_s:
            # the last step: land on the end of the path (the field is too coarse to tell
            # the last centimetres apart)
            vel = np.vstack([vel, ((end - x0) / view.period_s)[None]])
        tracks = self._tracks(view)
        scale = max(vmax * p.horizon_s, 1e-9)
        # no rollout can reach the goal: only the last good points' field is read
        far = f0 - vmax * p.horizon_s > p.goal_tolerance_m + 0.1
        if self._compiled is not None:
            choice = self._choose_compiled(view, vel, values, f0, far, tracks)
        else:
            choice = self._choose(view, vel, values, f0, far, tracks)
        best, ok0, prog, speed_best, _ = choice
        if best < 0:
            # nothing admissible: brake as hard as the window allows (the first candidate)
            v = vel[0]
            return (float(v[0]), float(v[1]))
        v = vel[best]
        if speed_best < 1e-3:
            return (0.0, 0.0)  # standing: the kernel reports the robot halted
        standing = abs(view.velocity[0]) + abs(view.velocity[1]) < 1e-9
        if standing and ok0 and prog * scale < p.resume_progress_m:
            # hysteresis: a waiting robot sets off again only for real progress, not to
            # shuffle millimetres between two equally bad spots (a livelock the deadlock
            # guard could not tell from driving); standing must be safe (candidate 0 of a
            # standing robot is standing still)
            return (0.0, 0.0)
        return (float(v[0]), float(v[1]))

    def _choose(
        self,
        view: LocalView,
        vel: FloatArray,
        values: FloatArray,
        f0: float,
        far: bool,
        tracks: _Tracks | None,
    ) -> tuple[int, bool, float, float, FloatArray]:
        """The best admissible candidate of ``vel`` (S, 2) (-1: none), whether candidate 0
        is admissible, the best one's progress and speed, and every candidate's cost (S,)
        (inf: not admissible): the numpy reference."""
        p = self.params
        x0 = view.xy
        x0x, x0y = float(x0[0]), float(x0[1])
        vmax = view.speed_mps
        n_s, k_n = len(vel), len(self._tk)
        pts = x0 + vel[:, None, :] * self._tk3  # (S, K, 2)
        static_bad = self._pad.off_grid(pts, x0x, x0y)  # (S, K)
        obs, clear, drift = self._laser(view, tracks)
        dyn_bad = np.zeros((n_s, k_n), dtype=bool)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        passive_ok: np.ndarray | bool = True
        if len(obs):
            # where each return will be at each rollout time: people the robot tracks as
            # walking at their track's velocity, everything else where the laser sees it
            o = obs + self._tk[:, None, None] * drift  # (K, M, 2)
            rel = pts[:, :, None, :] - o  # (S, K, M, 2)
            d = np.sqrt(np.einsum("skmi,skmi->skm", rel, rel))
            r0 = obs - x0
            d0 = np.sqrt(np.einsum("mi,mi->m", r0, r0))
            # from inside a standing thing's clearance (someone walked up and stopped)
            # only not closing in is fine, so the robot backs off rather than freezes; a
            # walking person inside it is waited for (below: passive safety)
            walking = drift.any(axis=1)
            need = np.where(walking, clear, np.minimum(clear, d0 - 1e-6))
            hit = d < need
            if not walking.all():
                static_bad = static_bad | hit[..., ~walking].any(axis=-1)
            if walking.any():
                dyn_bad = np.asarray(hit[..., walking].any(axis=-1))
                passive_ok = self._passive(vel, speed, o[:, walking], clear[walking], view)
                v0 = math.hypot(float(view.velocity[0]), float(view.velocity[1]))
                if v0 <= p.set_off_speed_mps:
                    # braking from a creep takes a few centimetres, so passive safety would
                    # let a standing or creeping robot set off into a walking person's way;
                    # it moves only on a rollout clear of every walking person's predicted
                    # positions over the whole horizon, and otherwise stays at rest (whoever
                    # then walks into it does so of their own accord)
                    passive_ok = passive_ok & ((speed < 1e-3) | ~dyn_bad.any(axis=1))
        first_s = np.where(static_bad.any(axis=1), static_bad.argmax(axis=1), k_n)
        first_d = np.where(dyn_bad.any(axis=1), dyn_bad.argmax(axis=1), k_n)
        # a wall or a standing obstacle: fine if the robot can still brake before it (the
        # rollout's first point too close is beyond one period and the braking distance);
        # a walking person keeps walking while the robot brakes: fine if the robot, braking
        # after one period, is at rest before it comes too close to their predicted
        # positions (passive safety: if someone still walks into it, it stands)
        free_m = speed * first_s * p.rollout_step_s
        need_m = speed * view.period_s + speed**2 / (2.0 * p.accel_mps2)
        ok = ((first_s == k_n) | (free_m >= need_m - 1e-9)) & passive_ok
        if not ok.any():
            return -1, False, 0.0, 0.0, np.full(n_s, np.inf)
        good = np.minimum(first_s, first_d)  # rollout points before the first bad one
        # progress: the drop of the goal's distance to the last good point of the rollout,
        # or to its nearest point to the goal for a rollout that reaches the goal (one that
        # passes the goal is not worse than one that stops on it); the rest of the score
        # reads the rollout up to that point only
        ks = np.arange(k_n)[None, :]
        rows = np.arange(n_s)
        last = np.maximum(good - 1, 0)
        some = good > 0
        if far:
            kb = last
            f_best = np.where(some, self._pad.field_at(values, pts[rows, kb]), f0)
        else:
            f = np.where(ks < good[:, None], self._pad.field_at(values, pts), np.inf)
            k_min = f.argmin(axis=1)
            reaches = f[rows, k_min] <= p.goal_tolerance_m
            kb = np.where(reaches, k_min, last)
            f_best = np.where(some, f[rows, kb], f0)
        upto = (ks <= kb[:, None]) & some[:, None]  # (S, K)
        p_end = np.where(some[:, None], pts[rows, kb], x0)
        scale = max(vmax * p.horizon_s, 1e-9)
        if math.isfinite(f0):
            progress = (f0 - f_best) / scale
        else:
            progress = np.where(np.isfinite(f_best), -f_best / scale, -1.0)
        # speed counts only towards the goal: fleeing is no reward
        cost = -p.weight_progress * progress
        cost -= p.weight_speed * np.where(progress > 0, speed, 0.0) / max(vmax, 1e-9)
        cost += p.weight_path * self._off_path(p_end, view.path)
        if len(obs):
            ramp = np.minimum(np.maximum(1.0 - (d - clear) / p.obstacle_ramp_m, 0.0), 1.0)
            near = np.where(upto[..., None], ramp, 0.0).max(axis=(1, 2))
            cost += p.weight_obstacle * near
        if p.weight_social > 0 and tracks is not None:
            cost += p.weight_social * self._social(tracks, pts, upto)
        cost = np.where(ok, cost, np.inf)
        best = int(np.argmin(cost))
        return best, bool(ok[0]), float(progress[best]), float(speed[best]), cost

    def _choose_compiled(
        self,
        view: LocalView,
        vel: FloatArray,
        values: FloatArray,
        f0: float,
        far: bool,
        tracks: _Tracks | None,
    ) -> tuple[int, bool, float, float, FloatArray]:
        """:meth:`_choose` as one compiled loop (:mod:`desmrta_builtins.dwa_compiled`)."""
        x0x, x0y = float(view.xy[0]), float(view.xy[1])
        clear0 = self._pad.start_clearance(x0x, x0y)
        if tracks is None:
            t_mean, t_cov, t_vel = self._no_tracks
            t_xx = t_xy = t_yy = t_cov
        else:
            t_mean, t_vel = tracks.mean, tracks.vel
            t_xx, t_xy, t_yy = tracks.xx, tracks.xy, tracks.yy
        # python's math.hypot, as the numpy path's set-off test (numpy's hypot may differ)
        v0 = math.hypot(float(view.velocity[0]), float(view.velocity[1]))
        scan, scan_dt = self._no_tracks[2], 0.0
        prev = self._scans.get(view.robot_id)
        if prev is not None and 0.0 < view.now - prev[0] <= 1.5 * view.period_s:
            scan, scan_dt = prev[1], view.now - prev[0]
        best, ok0, prog, speed, cost, obs = self._compiled(
            np.ascontiguousarray(view.xy, dtype=float),
            np.ascontiguousarray(vel, dtype=float),
            self._tk,
            float(view.period_s),
            np.ascontiguousarray(values, dtype=float),
            self._nav_pad,
            self._clear_pad,
            self._free_pad,
            clear0,
            np.ascontiguousarray(view.humans_xy, dtype=float).reshape(-1, 2),
            np.ascontiguousarray(view.robots_xy, dtype=float).reshape(-1, 2),
            self._los_w,
            np.ascontiguousarray(t_mean, dtype=float),
            np.ascontiguousarray(t_xx, dtype=float),
            np.ascontiguousarray(t_xy, dtype=float),
            np.ascontiguousarray(t_yy, dtype=float),
            np.ascontiguousarray(t_vel, dtype=float),
            np.ascontiguousarray(view.path, dtype=float),
            float(f0),
            bool(far),
            max(view.speed_mps * self.params.horizon_s, 1e-9),
            float(view.speed_mps),
            v0,
            np.ascontiguousarray(scan, dtype=float),
            scan_dt,
            self._consts,
        )
        if self.params.scan_velocity:
            self._scans[view.robot_id] = (view.now, obs)
        return int(best), bool(ok0), float(prog), float(speed), cost

    def _passive(
        self,
        vel: FloatArray,
        speed: FloatArray,
        walkers: FloatArray,
        need: FloatArray,
        view: LocalView,
    ) -> np.ndarray:
        """Which candidates (S,) are passively safe against the walking people: holding the
        velocity one period, then braking at ``accel_mps2`` along it, the robot comes no
        closer than ``need`` (M,) to anyone's predicted position ``walkers`` (K, M, 2)
        before it is at rest."""
        a = self.params.accel_mps2
        period = view.period_s
        s = np.maximum(speed, 1e-9)[:, None]
        tau = np.minimum(np.maximum(self._tk - period, 0.0), s / a)  # braking time (S, K)
        g = np.minimum(self._tk, period) + tau - 0.5 * a * tau * tau / s  # distance / speed
        b = view.xy + vel[:, None, :] * g[..., None]  # (S, K, 2)
        rel = b[:, :, None, :] - walkers
        close = (np.einsum("skmi,skmi->skm", rel, rel) < need * need).any(axis=-1)
        # (S, K): before it is at rest (a candidate that stands is at rest from the start)
        moving = (self._tk <= period + s / a + 1e-9) & (s > 1e-6)
        ok: np.ndarray = ~(close & moving).any(axis=1)
        return ok

    def _candidates(self, view: LocalView, vcap: float) -> FloatArray:
        """Velocities (S, 2) reachable within one period: the window's grid, the hardest
        braking (first), and the pure pursuit of the global path (near and far carrots)."""
        p = self.params
        dv = p.accel_mps2 * view.period_s
        v0x, v0y = float(view.velocity[0]), float(view.velocity[1])
        x0x, x0y = float(view.xy[0]), float(view.xy[1])
        rows = [(v0x - min(max(v0x, -dv), dv), v0y - min(max(v0y, -dv), dv))]
        # the far carrot is at most vcap·horizon along the path: only that much is read
        path = view.path[: int(vcap * p.horizon_s / self._spacing) + 3]
        if len(path) > 1:
            seg = path[1:] - path[:-1]
            cum = np.sqrt(np.einsum("ij,ij->i", seg, seg)).cumsum()
            reach = (vcap * view.period_s, vcap * p.horizon_s)
            last = len(path) - 1
            for j in np.searchsorted(cum, reach).tolist():
                ux, uy = path[min(j + 1, last)].tolist()
                ux, uy = ux - x0x, uy - x0y
                norm = math.hypot(ux, uy)
                if norm > 1e-9:
                    wx = min(max(ux / norm * vcap - v0x, -dv), dv)
                    wy = min(max(uy / norm * vcap - v0y, -dv), dv)
                    rows.append((v0x + wx, v0y + wy))
        carrots = np.array(rows[1:]).reshape(-1, 2)  # none when the path ends here
        vel = np.concatenate((np.array(rows[:1]), (v0x, v0y) + dv * self._unit, carrots))
        sp = np.sqrt(vel[:, 0] ** 2 + vel[:, 1] ** 2)
        vel *= (vcap / np.maximum(sp, vcap))[:, None]
        if p.min_speed_mps > 0.0:
            # a creep is neither progress nor safety: whoever it closes in on gets no
            # warning from it (candidate 0, braking, stays: it is how the robot stops)
            sp = np.minimum(sp, vcap)
            # never above what the window reaches from rest in one period along an axis,
            # or a standing robot could never set off
            floor = min(p.min_speed_mps, vcap, dv)
            keep = (sp < 1e-3) | (sp >= floor - 1e-12)
            keep[0] = True
            vel = vel[keep]
        return vel

    def _tracks(self, view: LocalView) -> _Tracks | None:
        """The robot's own tracks within ``social_range_m``, predicted now and at every
        rollout time, with the velocity each is predicted to keep (zero for one the
        tracker's own test finds standing: its estimated velocity is noise)."""
        tracker = view.tracker
        if not len(tracker):
            return None
        mean, (xx, xy, yy) = tracker.predict_blocks(view.now + self._t0k)
        near = np.hypot(mean[:, 0, 0] - view.xy[0], mean[:, 0, 1] - view.xy[1])
        keep = near <= self.params.social_range_m
        if not keep.any():
            return None
        vel = np.where(tracker.moving()[:, None], tracker.velocities(), 0.0)
        if keep.all():
            return _Tracks(mean, xx, xy, yy, vel)
        return _Tracks(mean[keep], xx[keep], xy[keep], yy[keep], vel[keep])

    def _laser(
        self, view: LocalView, tracks: _Tracks | None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Laser returns: people and other robots within range and in line of sight, the
        clearance each needs, and the velocity (M, 2) each is predicted to keep: a
        person's return takes the velocity of the track it matches (the nearest track
        now, within ``track_gate_m``, one return per track), anything else stands."""
        p = self.params
        xy = view.humans_xy
        n_h = len(xy)
        if len(view.robots_xy):
            xy = np.concatenate((xy, view.robots_xy))
        d = xy - view.xy
        keep = np.einsum("ij,ij->i", d, d) <= p.laser_range_m**2  # NaN (absent): False
        idx = np.flatnonzero(keep)
        if not len(idx):
            if p.scan_velocity:
                self._scans[view.robot_id] = (view.now, xy[:0])
            return xy[:0], np.zeros(0), np.zeros((0, 2))
        # line of sight on the grid's free cells: the lasers do not see through walls
        ray = (view.xy - self._pad_origin) + self._los_w[None, :, None] * d[idx, None, :]
        cell = (ray * self._inv_res).astype(np.intp)  # (M, L, 2): col, row; > 0: floor
        seen = self._free_pad.take(cell[..., 1] * self._ncp + cell[..., 0], mode="clip")
        idx = idx[seen.all(axis=1)]
        person = idx < n_h
        r = self.nav.robot_radius_m
        clear = np.where(
            person, r + p.person_radius_m + p.person_margin_m, 2 * r + p.robot_margin_m
        )
        obs = xy[idx]
        drift = np.zeros((len(idx), 2))
        if tracks is not None and person.any():
            drift[person] = self._match(obs[person], tracks)
        if p.scan_velocity:
            # a return no track predicts walking (none matches it, or its track's motion
            # test finds it standing: a track lost for a while, or just started) takes the
            # velocity the lasers measure
            scanned = self._scan_velocity(view, obs)
            use = ~drift.any(axis=1) & np.isfinite(scanned[:, 0])
            drift[use] = scanned[use]
        return obs, clear, drift

    def _scan_velocity(self, view: LocalView, obs: FloatArray) -> FloatArray:
        """The velocity (M, 2) of each return from the robot's previous scan, one control
        period ago: the nearest previous return within ``track_gate_m`` (the lasers give
        points, not identities), NaN for none or a scan older than 1.5 periods."""
        prev = self._scans.get(view.robot_id)
        self._scans[view.robot_id] = (view.now, obs)
        out = np.full((len(obs), 2), np.nan)
        if prev is None or not len(prev[1]) or not len(obs):
            return out
        dt = view.now - prev[0]
        if not 0.0 < dt <= 1.5 * view.period_s:
            return out
        rel = obs[:, None, :] - prev[1][None, :, :]  # (M, M_prev, 2)
        dist = np.einsum("mni,mni->mn", rel, rel)
        j = dist.argmin(axis=1)
        hit = dist[np.arange(len(obs)), j] <= self.params.track_gate_m**2
        out[hit] = rel[hit, j[hit]] / dt
        return out

    def _match(self, returns: FloatArray, tracks: _Tracks) -> FloatArray:
        """The velocity (M, 2) of the track each return matches: its nearest track now,
        within the gate; of two returns nearest to one track, the nearer takes it; zero
        for no match."""
        now = tracks.mean[:, 0]
        dx = returns[:, None, 0] - now[None, :, 0]
        dy = returns[:, None, 1] - now[None, :, 1]
        dist = dx * dx + dy * dy  # (M, N)
        j = dist.argmin(axis=1)
        dj = dist[np.arange(len(returns)), j]
        hit = dj <= self.params.track_gate_m**2
        out = np.zeros((len(returns), 2))
        if not hit.any():
            return out
        i = np.flatnonzero(hit)
        if np.bincount(j[i]).max() > 1:
            i = i[np.argsort(dj[i], kind="stable")]
            i = i[np.unique(j[i], return_index=True)[1]]
        out[i] = tracks.vel[j[i]]
        return out

    def _off_path(self, p_end: FloatArray, path: FloatArray) -> FloatArray:
        """Distance (S,) from each rollout's end to the nearest of the path's next points."""
        reach = path[: self._reach]
        dx = p_end[:, None, 0] - reach[None, :, 0]
        dy = p_end[:, None, 1] - reach[None, :, 1]
        return np.sqrt((dx * dx + dy * dy).min(axis=1))

    def _social(self, tracks: _Tracks, pts: FloatArray, upto: np.ndarray) -> FloatArray:
        """Mean over the rollout's points ``upto`` (S,) of the expected social cost of the
        tracked people: the social Gaussian (peak 1, σ_s) convolved with each track's
        position density (a standing robot: its own position's)."""
        s2 = self.params.social_sigma_m**2
        mean = tracks.mean[:, 1:]
        a, b, c = tracks.xx[:, 1:] + s2, tracks.xy[:, 1:], tracks.yy[:, 1:] + s2  # S + Σ
        det = a * c - b * b
        gain = s2 / np.sqrt(det)  # sqrt(det S / det(S + Σ))
        dx = pts[:, None, :, 0] - mean[None, :, :, 0]  # (S, H, K)
        dy = pts[:, None, :, 1] - mean[None, :, :, 1]
        q = (c * dx * dx - 2 * b * dx * dy + a * dy * dy) / det
        per_k = (gain * np.exp(-0.5 * q)).sum(axis=1)  # (S, K)
        n = upto.sum(axis=1)
        here = per_k[:, 0]  # a rollout with no good point: judge where it starts
        val: FloatArray = np.where(n > 0, (per_k * upto).sum(axis=1) / np.maximum(n, 1), here)
        return val


class DWANavigation:
    """Factory of :class:`DWANavigator`: ``fmm``'s grids and fields, shared by the process."""

    Params = DWAParams

    def __init__(self) -> None:
        self._fmm = FMMNavigation()
        # keyed by the grid object (fmm keeps one per world for the process) and the reach
        self._padded: dict[tuple[int, float, float], tuple[OccupancyGrid, PaddedGrid]] = {}

    def build(
        self, params: Any, world: World, goals: Mapping[str, XY], nav: NavigationSpec
    ) -> DWANavigator:
        p = params or DWAParams()
        fmm = self._fmm.build(p, world, goals, nav)
        key = (id(fmm.grid), p.horizon_s, p.laser_range_m)
        hit = self._padded.get(key)
        if hit is None or hit[0] is not fmm.grid:
            hit = (fmm.grid, PaddedGrid(fmm.grid, p.horizon_s, p.laser_range_m))
            self._padded[key] = hit
        return DWANavigator(fmm, nav, p, hit[1])


@hookimpl
def desmrta_register_navigation(registry: Registry[NavigationModel]) -> None:
    registry.register(
        "fmm-dwa",
        DWANavigation(),
        description="the paper's: Fast Marching global path, Dynamic Window local planner",
    )
