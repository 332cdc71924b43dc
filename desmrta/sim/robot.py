"""A robot's body: analytic motion along a path, and the process that moves it.

Between commands a moving robot's position is a closed-form function of time, so the
motion process sleeps until the arrival time; stop, resume, halt and re-route interrupt it.
A *driven* robot (a navigation model with a local planner) moves instead at the velocity
its control process last commanded: still closed-form (a straight line) between ticks, and
its progress along the global path is the projection of its position on that path.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator

import numpy as np
import simpy

from desmrta.interfaces import FloatArray

XY = tuple[float, float]


class Robot:
    """State of one robot's body (not its decisions: those are its strategy's).

    Attributes:
        distance_m: arc length travelled so far.
        waiting_time_s: time spent stopped by its strategy while holding a goal.
        halt_time_s: time spent halted by the local safety rule.
        stops: how many times its strategy stopped it.
        halts: how many times the safety rule halted it.
    """

    def __init__(self, robot_id: str, index: int, start: XY, heading_rad: float, speed_mps: float):
        self.id = robot_id
        self.index = index
        self.speed_mps = speed_mps
        self.xy_ref: XY = start
        self.t_ref = 0.0
        self.s_ref = 0.0
        self.heading_rad = heading_rad
        self.path: FloatArray | None = None
        self._cum: FloatArray = np.zeros(1)
        self.length = 0.0
        self.goal: str | None = None
        #: called as ``(robot, old goal, new goal, now)`` whenever the goal changes (the
        #: invariant monitor times owner conflicts by it)
        self.on_goal: Callable[[Robot, str | None, str | None, float], None] | None = None
        self.stopped = False
        self.halted = False
        self.distance_m = 0.0
        self.waiting_time_s = 0.0
        self.halt_time_s = 0.0
        self.stops = 0
        self.halts = 0
        self.rebids = 0
        self.dead = False
        self.proc: simpy.Process | None = None
        self._interrupt_pending = False
        self.log_t: list[float] = [0.0]
        self.log_xy: list[XY] = [start]
        #: whether the robot is in motion after each knot (:attr:`in_motion`)
        self.log_moving: list[bool] = [False]
        self.log_holding: list[bool] = [False]
        #: driven by a local planner's velocity commands rather than along its path
        self.driven = False
        #: the commanded velocity (vx, vy) of a driven robot [m/s]
        self.vel: XY = (0.0, 0.0)

    # -- state ----------------------------------------------------------------------------

    @property
    def moving(self) -> bool:
        if self.driven:
            # its control process, not the arc length, decides when it has arrived
            return self.path is not None and not self.stopped and not self.halted
        return (
            self.path is not None
            and not self.stopped
            and not self.halted
            and self.s_ref < self.length
        )

    @property
    def in_motion(self) -> bool:
        """Whether the robot is actually moving: what the metrics count (SPEC §9). A driven
        robot its strategy has just set going holds no velocity until its planner's next
        tick (up to one control period): going, but not yet moving."""
        if self.driven:
            return self.moving and (self.vel[0] != 0.0 or self.vel[1] != 0.0)
        return self.moving

    def arc_at(self, t: float) -> float:
        if not self.moving or self.driven:
            return self.s_ref
        return min(self.length, self.s_ref + self.speed_mps * (t - self.t_ref))

    def position(self, t: float) -> XY:
        """True position at ``t`` (≥ the last command's time)."""
        if not self.moving or self.path is None:
            return self.xy_ref
        if self.driven:
            dt = t - self.t_ref
            return (self.xy_ref[0] + self.vel[0] * dt, self.xy_ref[1] + self.vel[1] * dt)
        return self._point_at(self.arc_at(t))

    def heading(self, t: float) -> float:
        """Direction of travel at ``t`` [rad]; the last one while stopped."""
        if not self.moving or self.path is None or self.driven:
            return self.heading_rad
        return self._heading_at(self.arc_at(t))

    def remaining_path(self, t: float, goal: str) -> FloatArray | None:
        """The rest of the current path (from here) if it leads to ``goal``, else None."""
        if self.path is None or self.goal != goal:
            return None
        s = self.arc_at(t)
        i = int(np.searchsorted(self._cum, s, side="right"))
        here = np.array([self.position(t)])
        return np.vstack([here, self.path[i:]]) if i < len(self.path) else here

    def time_to_goal(self) -> float:
        return (self.length - self.s_ref) / self.speed_mps

    def _segment(self, s: float) -> int:
        i = int(np.searchsorted(self._cum, s, side="right")) - 1
        return max(0, min(i, len(self._cum) - 2))

    def _point_at(self, s: float) -> XY:
        assert self.path is not None
        i = self._segment(s)
        seg = self._cum[i + 1] - self._cum[i]
        w = 0.0 if seg <= 0 else (s - self._cum[i]) / seg
        p = self.path[i] + w * (self.path[i + 1] - self.path[i])
        return (float(p[0]), float(p[1]))

    def _heading_at(self, s: float) -> float:
        assert self.path is not None
        i = self._segment(s)
        d = self.path[i + 1] - self.path[i]
        if abs(d[0]) + abs(d[1]) < 1e-12:
            return self.heading_rad
        return math.atan2(float(d[1]), float(d[0]))

    # -- commands (called by the kernel on behalf of the strategy or the safety rule) --------

    def freeze(self, now: float) -> None:
        """Advance the analytic state to ``now``, logging the path vertices passed."""
        dt = now - self.t_ref
        if self.driven and self.moving and self.path is not None:
            if dt > 0:
                x = self.position(now)
                self.distance_m += math.hypot(x[0] - self.xy_ref[0], x[1] - self.xy_ref[1])
                self.xy_ref = x
                self.s_ref = self._project(x)
        elif self.moving and self.path is not None:
            s_new = self.arc_at(now)
            lo = int(np.searchsorted(self._cum, self.s_ref, side="right"))
            hi = int(np.searchsorted(self._cum, s_new, side="left"))
            for j in range(lo, hi):
                tj = self.t_ref + (self._cum[j] - self.s_ref) / self.speed_mps
                self._log(tj, (float(self.path[j][0]), float(self.path[j][1])), True)
            self.distance_m += s_new - self.s_ref
            self.heading_rad = self._heading_at(s_new)
            self.s_ref = s_new
            self.xy_ref = self._point_at(s_new)
        elif dt > 0 and self.goal is not None:
            # a strategy's stop is a decision (the paper's waiting); a safety halt during it
            # changes nothing, so the stop takes precedence in the accounting
            if self.stopped:
                self.waiting_time_s += dt
            elif self.halted:
                self.halt_time_s += dt
        self.t_ref = now

    def _project(self, xy: XY) -> float:
        """Arc length of the point of the path nearest ``xy``, searched a little behind and
        some way ahead of the last one (a driven robot leaves its path only locally)."""
        assert self.path is not None
        i0 = self._segment(self.s_ref)
        lo, hi = max(0, i0 - 20), min(len(self.path) - 1, i0 + 200)
        a = self.path[lo:hi]
        ab = self.path[lo + 1 : hi + 1] - a
        pa = np.array(xy) - a
        len2 = np.einsum("ij,ij->i", ab, ab)
        # np.minimum/maximum rather than np.clip: this runs every control tick
        w = np.minimum(np.maximum(np.einsum("ij,ij->i", pa, ab) / np.maximum(len2, 1e-300), 0), 1)
        d = w[:, None] * ab - pa
        k = int(np.argmin(np.einsum("ij,ij->i", d, d)))
        return float(self._cum[lo + k] + w[k] * math.sqrt(len2[k]))

    def drive(self, now: float, vel: XY) -> None:
        """Hold velocity ``vel`` [m/s] from ``now`` on (a driven robot's control tick)."""
        self.freeze(now)
        self.vel = vel
        if abs(vel[0]) + abs(vel[1]) > 1e-9:
            # the camera faces the direction of travel (SPEC §3)
            self.heading_rad = math.atan2(vel[1], vel[0])
        # the motion process of a driven robot only idles: no need to wake it
        self._changed(now, wake=False)

    def follow(self, now: float, path: FloatArray, goal: str) -> None:
        """Start along ``path`` (N, 2), whose first point is the robot's position."""
        self.freeze(now)
        self.path = np.asarray(path, dtype=float)
        seg = np.hypot(*np.diff(self.path, axis=0).T) if len(self.path) > 1 else np.zeros(0)
        if len(self.path) == 1:
            self.path = np.vstack([self.path, self.path])
            seg = np.zeros(1)
        self._cum = np.concatenate(([0.0], np.cumsum(seg)))
        self.length = float(self._cum[-1])
        self.s_ref = 0.0
        self._set_goal(goal, now)
        self._changed(now)

    def _set_goal(self, goal: str | None, now: float) -> None:
        old, self.goal = self.goal, goal
        if old != goal and self.on_goal is not None:
            self.on_goal(self, old, goal, now)

    def clear(self, now: float) -> None:
        """Drop the goal and stand still."""
        self.freeze(now)
        self.vel = (0.0, 0.0)
        self.path = None
        self._set_goal(None, now)
        self.halted = False
        self.length = self.s_ref = 0.0
        self._changed(now)

    def set_stopped(self, now: float, stopped: bool) -> None:
        self.freeze(now)
        if stopped and not self.stopped:
            self.stops += 1
            self.vel = (0.0, 0.0)
        self.stopped = stopped
        self._changed(now)

    def set_speed(self, now: float, speed_mps: float) -> None:
        """Change speed from ``now`` on (a slow-down fault)."""
        self.freeze(now)
        self.speed_mps = speed_mps
        self._changed(now)

    def kill(self, now: float) -> None:
        """The robot fails: it stops where it is, for good."""
        self.freeze(now)
        self.vel = (0.0, 0.0)
        self.dead = True
        self.path = None
        self._set_goal(None, now)
        self.length = self.s_ref = 0.0
        self._changed(now)

    def set_halted(self, now: float, halted: bool) -> None:
        if halted == self.halted:
            return
        self.freeze(now)
        if halted:
            self.halts += 1
            self.vel = (0.0, 0.0)
        self.halted = halted
        self._changed(now)

    def arrive(self, now: float) -> str | None:
        """Finish the current path; returns the goal reached."""
        self.freeze(now)
        self.vel = (0.0, 0.0)
        self.s_ref = self.length
        if self.path is not None:
            end = self.path[-1]
            self.xy_ref = (float(end[0]), float(end[1]))
        goal = self.goal
        self.path = None
        self._set_goal(None, now)
        self.halted = False
        self.length = self.s_ref = 0.0
        self._changed(now)
        return goal

    def _log(self, t: float, xy: XY, moving_after: bool) -> None:
        self.log_t.append(t)
        self.log_xy.append(xy)
        self.log_moving.append(moving_after)
        self.log_holding.append(self.goal is not None)

    def _changed(self, now: float, wake: bool = True) -> None:
        self._log(now, self.xy_ref, self.in_motion)
        proc = self.proc
        if not wake:
            return
        if proc is None or not proc.is_alive or self._interrupt_pending:
            return
        if proc.env.active_process is proc:
            return  # the motion process itself re-reads the state after its callback
        self._interrupt_pending = True
        proc.interrupt("command")

    def trajectory(self, times: FloatArray) -> tuple[FloatArray, np.ndarray, np.ndarray]:
        """Positions (T, 2), moving flags (T,) and holding-a-goal flags (T,) at ``times``
        from the motion log."""
        lt = np.asarray(self.log_t)
        lxy = np.asarray(self.log_xy)
        lm = np.asarray(self.log_moving)
        lh = np.asarray(self.log_holding)
        # several knots may share a time (commands in one instant): the last one holds
        idx = np.searchsorted(lt, times, side="right") - 1
        idx = np.clip(idx, 0, len(lt) - 1)
        nxt = np.minimum(idx + 1, len(lt) - 1)
        t0 = lt[idx]
        t1 = lt[nxt]
        dt = t1 - t0
        w = np.where(dt > 0, (times - t0) / np.where(dt > 0, dt, 1.0), 0.0)
        w = np.where(lm[idx], np.clip(w, 0.0, 1.0), 0.0)
        xy = lxy[idx] * (1 - w)[:, None] + lxy[nxt] * w[:, None]
        return xy, lm[idx], lh[idx]


def motion_process(
    env: simpy.Environment, robot: Robot, on_arrival: Callable[[Robot, str | None], None]
) -> Generator[simpy.Event, None, None]:
    """Move ``robot``: sleep until arrival or until a command interrupts."""
    while not robot.dead:
        try:
            if robot.driven:
                yield env.event()  # its control process drives it and completes arrivals
            elif robot.moving:
                yield env.timeout(robot.time_to_goal())
                goal = robot.arrive(env.now)
                on_arrival(robot, goal)
            elif robot.path is not None and 0.0 < robot.length <= robot.s_ref:
                # a command froze the robot at the very instant it reached the end of its
                # path, before the arrival timeout fired: it has arrived all the same
                goal = robot.arrive(env.now)
                on_arrival(robot, goal)
            else:
                yield env.event()  # idle until a command interrupts
        except simpy.Interrupt:
            robot._interrupt_pending = False
