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
    spec_field,
)
from desmrta_builtins.navigation import FMMNavigation, FMMNavigator, FMMParams

XY = tuple[float, float]


@dataclass(frozen=True)
class DWAParams(FMMParams):
    """Parameters of ``fmm-dwa`` (``[params.fmm-dwa]``): the ``fmm`` global path's, and the
    local planner's. The paper gives the MBot's footprint and speed; the rest are ours."""

    accel_mps2: float = spec_field(
        1.0, gt=0.0, le=10.0, doc="acceleration limit per axis (the dynamic window)"
    )
    horizon_s: float = spec_field(1.5, gt=0.0, le=5.0, doc="rollout horizon of each sample")
    rollout_step_s: float = spec_field(0.1, gt=0.0, le=1.0, doc="time between rollout points")
    samples: int = spec_field(7, ge=2, le=25, doc="velocity samples per axis of the window")
    laser_range_m: float = spec_field(4.0, gt=0.0, doc="range of the lasers (360°)")
    person_radius_m: float = spec_field(0.25, ge=0.0, le=1.0, doc="a person's body radius")
    person_margin_m: float = spec_field(
        0.2, ge=0.0, le=2.0, doc="clearance kept beyond robot + person radii"
    )
    robot_margin_m: float = spec_field(
        0.1, ge=0.0, le=2.0, doc="clearance kept beyond two robots' radii"
    )
    goal_tolerance_m: float = spec_field(
        0.05, gt=0.0, le=0.4, doc="arrived when this close to the end of the path"
    )
    resume_progress_m: float = spec_field(
        0.05, ge=0.0, doc="a waiting robot sets off when a rollout gains this much"
    )
    social_sigma_m: float = spec_field(
        0.5, gt=0.0, doc="σ of the social Gaussian in the social cost (SPEC §6: σ_s)"
    )
    social_range_m: float = spec_field(6.0, gt=0.0, doc="tracked people farther are ignored")
    weight_progress: float = spec_field(1.0, ge=0.0, doc="score of progress along the plan")
    weight_path: float = spec_field(0.5, ge=0.0, doc="cost per metre off the global path")
    weight_social: float = spec_field(1.0, ge=0.0, doc="cost of expected social cost")
    weight_obstacle: float = spec_field(0.5, ge=0.0, doc="cost of nearness to laser returns")
    obstacle_ramp_m: float = spec_field(
        0.5, gt=0.0, doc="laser returns closer than clearance + this add nearness cost"
    )
    weight_speed: float = spec_field(0.1, ge=0.0, doc="score of speed")


class DWANavigator:
    """The ``fmm`` navigator's distances and paths, and a DWA that steers along them."""

    def __init__(self, fmm: FMMNavigator, nav: NavigationSpec, params: DWAParams):
        self.fmm = fmm
        self.grid = fmm.grid
        self.nav = nav
        self.params = params
        k = max(1, round(params.horizon_s / params.rollout_step_s))
        self._tk: FloatArray = params.rollout_step_s * np.arange(1, k + 1, dtype=float)
        n = params.samples
        self._unit = np.stack(np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n)), -1)
        self._unit = self._unit.reshape(-1, 2)
        self._los_w = np.linspace(0.0, 1.0, 24)[1:-1]
        g = self.grid
        self._origin = np.array(g.origin)
        self._shape = np.array(g.shape)

    # -- the global part: fmm's own -------------------------------------------------------

    def distance(self, goal: str, xy: XY) -> float:
        return self.fmm.distance(goal, xy)

    def path(self, goal: str, xy: XY) -> FloatArray:
        return self.fmm.path(goal, xy)

    def must_halt(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> bool:
        return False  # the local planner keeps its distance itself

    # -- the local planner ----------------------------------------------------------------

    def command(self, view: LocalView) -> tuple[float, float] | None:
        p = self.params
        x0 = view.xy
        end = view.path[-1]
        d_end = math.hypot(end[0] - x0[0], end[1] - x0[1])
        if d_end <= p.goal_tolerance_m:
            return None
        field = self.fmm.field(view.goal)
        f0 = float(self._field_at(field.values, x0[None])[0])
        vmax = view.speed_mps
        # brake for the goal: never faster than stopping at the end allows
        to_go = max(d_end, f0 if math.isfinite(f0) else 0.0)
        vcap = min(vmax, math.sqrt(2.0 * p.accel_mps2 * to_go))
        vel = self._candidates(view, vcap)
        if d_end <= vcap * view.period_s:
            # the last step: land on the end of the path (the field is too coarse to tell
            # the last centimetres apart)
            vel = np.vstack([vel, ((end - x0) / view.period_s)[None]])
        pts = x0 + vel[:, None, :] * self._tk[None, :, None]  # (S, K, 2)
        bad = self._wall_bad(pts, x0)
        obs, clear = self._laser(view)
        near = np.zeros(len(vel))
        if len(obs):
            d = np.linalg.norm(pts[:, :, None, :] - obs[None, None], axis=-1)  # (S, K, M)
            d0 = np.linalg.norm(x0 - obs, axis=-1)
            bad |= (d < np.minimum(clear, d0 - 1e-6)).any(axis=-1)
        k_n = len(self._tk)
        good = np.where(bad.any(axis=1), bad.argmax(axis=1), k_n)  # points before the first bad
        speed = np.hypot(vel[:, 0], vel[:, 1])
        free_m = speed * good * p.rollout_step_s
        need_m = speed * view.period_s + speed**2 / (2.0 * p.accel_mps2)
        ok = (good == k_n) | (free_m >= need_m - 1e-9)
        if not ok.any():
            # nothing admissible: brake as hard as the window allows (the first candidate)
            v = vel[0]
            return (float(v[0]), float(v[1]))
        # progress: the drop of the goal's distance to the last good point of the rollout,
        # or to its nearest point to the goal for a rollout that reaches the goal (one that
        # passes the goal is not worse than one that stops on it); the rest of the score
        # reads the rollout up to that point only
        f = self._field_at(field.values, pts)
        f = np.where(np.arange(k_n)[None, :] < good[:, None], f, np.inf)
        rows = np.arange(len(vel))
        k_min = f.argmin(axis=1)
        reaches = f[rows, k_min] <= p.goal_tolerance_m
        kb = np.where(reaches, k_min, np.maximum(good - 1, 0))
        f_best = np.where(good > 0, f[rows, kb], f0)
        upto = (np.arange(k_n)[None, :] <= kb[:, None]) & (good > 0)[:, None]  # (S, K)
        p_end = np.where((good > 0)[:, None], pts[np.arange(len(vel)), kb], x0)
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
            ramp = np.clip(1.0 - (d - clear) / p.obstacle_ramp_m, 0.0, 1.0)  # (S, K, M)
            near = np.where(upto[..., None], ramp, 0.0).max(axis=(1, 2))
            cost += p.weight_obstacle * near
        if p.weight_social > 0 and len(view.tracker):
            cost += p.weight_social * self._social(view, pts, upto)
        cost = np.where(ok, cost, np.inf)
        best = int(np.argmin(cost))
        v = vel[best]
        if speed[best] < 1e-3:
            return (0.0, 0.0)  # standing: the kernel reports the robot halted
        standing = abs(view.velocity[0]) + abs(view.velocity[1]) < 1e-9
        if standing and progress[best] * scale < p.resume_progress_m:
            # hysteresis: a waiting robot sets off again only for real progress, not to
            # shuffle millimetres between two equally bad spots (a livelock the deadlock
            # guard could not tell from driving)
            return (0.0, 0.0)
        return (float(v[0]), float(v[1]))

    def _candidates(self, view: LocalView, vcap: float) -> FloatArray:
        """Velocities (S, 2) reachable within one period: the window's grid, the hardest
        braking (first), and the pure pursuit of the global path (near and far carrots)."""
        p = self.params
        dv = p.accel_mps2 * view.period_s
        v0 = view.velocity
        brake = v0 - np.clip(v0, -dv, dv)
        window = v0 + dv * self._unit
        path = view.path
        seg = np.hypot(*np.diff(path[:64], axis=0).T) if len(path) > 1 else np.zeros(0)
        cum = np.concatenate(([0.0], np.cumsum(seg)))
        x0 = view.xy
        carrots = []
        for reach in (vcap * view.period_s, vcap * p.horizon_s):
            j = min(int(np.searchsorted(cum, reach)), len(cum) - 1)
            u = path[j] - x0
            n = math.hypot(u[0], u[1])
            if n > 1e-9:
                carrots.append(v0 + np.clip(u / n * vcap - v0, -dv, dv))
        vel = np.vstack([brake[None], window, *(c[None] for c in carrots)])
        sp = np.hypot(vel[:, 0], vel[:, 1])
        over = sp > vcap
        vel[over] *= (vcap / sp[over])[:, None]
        return vel

    def _cells(self, pts: FloatArray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        res = self.grid.resolution_m
        col = np.floor((pts[..., 0] - self._origin[0]) / res).astype(np.intp)
        row = np.floor((pts[..., 1] - self._origin[1]) / res).astype(np.intp)
        inside = (row >= 0) & (row < self._shape[0]) & (col >= 0) & (col < self._shape[1])
        return np.clip(row, 0, self._shape[0] - 1), np.clip(col, 0, self._shape[1] - 1), inside

    def _field_at(self, values: FloatArray, pts: FloatArray) -> FloatArray:
        """The distance field at ``pts`` (..., 2), bilinear between cell centres (the cell's
        own value next to non-navigable cells): progress must not come in 5 cm steps."""
        res = self.grid.resolution_m
        u = (pts[..., 0] - self._origin[0]) / res - 0.5
        w = (pts[..., 1] - self._origin[1]) / res - 0.5
        c0 = np.clip(np.floor(u).astype(np.intp), 0, self._shape[1] - 2)
        r0 = np.clip(np.floor(w).astype(np.intp), 0, self._shape[0] - 2)
        fu = np.clip(u - c0, 0.0, 1.0)
        fw = np.clip(w - r0, 0.0, 1.0)
        v00 = values[r0, c0]
        v01 = values[r0, c0 + 1]
        v10 = values[r0 + 1, c0]
        v11 = values[r0 + 1, c0 + 1]
        with np.errstate(invalid="ignore"):
            bi = (v00 * (1 - fu) + v01 * fu) * (1 - fw) + (v10 * (1 - fu) + v11 * fu) * fw
        row, col, inside = self._cells(pts)
        own = np.where(inside, values[row, col], np.inf)
        out: FloatArray = np.where(np.isfinite(bi), bi, own)
        return out

    def _wall_bad(self, pts: FloatArray, x0: FloatArray) -> np.ndarray:
        """(S, K) rollout points off the inflated grid; from a cell already off it (a robot
        pushed there), only points at least as clear as where it is are fine."""
        row, col, inside = self._cells(pts)
        nav = self.grid.navigable[row, col] & inside
        r0, c0, in0 = self._cells(x0[None])
        if in0[0] and self.grid.navigable[r0[0], c0[0]]:
            return ~nav
        clear0 = self.grid.clearance_m[r0[0], c0[0]]
        return ~nav & ~(inside & (self.grid.clearance_m[row, col] >= clear0))

    def _laser(self, view: LocalView) -> tuple[FloatArray, FloatArray]:
        """Laser returns: people and other robots within range and in line of sight, and
        the clearance each needs."""
        p = self.params
        r = self.nav.robot_radius_m
        objs = [view.humans_xy, view.robots_xy]
        need = [
            np.full(len(view.humans_xy), r + p.person_radius_m + p.person_margin_m),
            np.full(len(view.robots_xy), 2 * r + p.robot_margin_m),
        ]
        xy = np.vstack(objs)
        clear = np.concatenate(need)
        if not len(xy):
            return xy, clear
        d = xy - view.xy
        with np.errstate(invalid="ignore"):
            keep = np.hypot(d[:, 0], d[:, 1]) <= p.laser_range_m  # NaN (absent): False
        if not keep.any():
            return xy[:0], clear[:0]
        xy, clear, d = xy[keep], clear[keep], d[keep]
        # line of sight on the grid's free cells: the lasers do not see through walls
        ray = view.xy + self._los_w[None, :, None] * d[:, None, :]
        row, col, inside = self._cells(ray)
        seen = (self.grid.free[row, col] | ~inside).all(axis=1)
        return xy[seen], clear[seen]

    def _off_path(self, p_end: FloatArray, path: FloatArray) -> FloatArray:
        """Distance (S,) from each rollout's end to the nearest of the path's next points."""
        reach = path[: max(2, int(3.0 / max(self.nav.spacing_m, 1e-3)))]
        d = p_end[:, None, :] - reach[None]
        return np.sqrt(np.einsum("spk,spk->sp", d, d).min(axis=1))

    def _social(self, view: LocalView, pts: FloatArray, upto: np.ndarray) -> FloatArray:
        """Mean over the rollout's points ``upto`` (S,) of the expected social cost of the
        tracked people: the social Gaussian (peak 1, σ_s) convolved with each track's
        position density (a standing robot: its own position's)."""
        p = self.params
        mean, (xx, xy, yy) = view.tracker.predict_blocks(view.now + self._tk)
        near = np.hypot(*(mean[:, 0] - view.xy).T) <= p.social_range_m
        if not near.any():
            return np.zeros(len(pts))
        mean, xx, xy, yy = mean[near], xx[near], xy[near], yy[near]
        s2 = p.social_sigma_m**2
        a, b, c = xx + s2, xy, yy + s2  # S + Σ, (H, K)
        det = a * c - b * b
        gain = s2 / np.sqrt(det)  # sqrt(det S / det(S + Σ))
        d = pts[:, None] - mean[None]  # (S, H, K, 2)
        dx, dy = d[..., 0], d[..., 1]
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

    def build(
        self, params: Any, world: World, goals: Mapping[str, XY], nav: NavigationSpec
    ) -> DWANavigator:
        p = params or DWAParams()
        return DWANavigator(self._fmm.build(p, world, goals, nav), nav, p)


@hookimpl
def desmrta_register_navigation(registry: Registry[NavigationModel]) -> None:
    registry.register(
        "fmm-dwa",
        DWANavigation(),
        description="the paper's: Fast Marching global path, Dynamic Window local planner",
    )
