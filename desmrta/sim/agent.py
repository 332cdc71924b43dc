"""What a strategy sees of its robot: the one API strategies are written against."""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import simpy

from desmrta.interfaces import FloatArray, SocialCostShape

if TYPE_CHECKING:
    from desmrta.people.tracking import Tracker
    from desmrta.sim.robot import Robot
    from desmrta.sim.views import AgentRun
    from desmrta.spec.model import MarketSpec

XY = tuple[float, float]


class RobotAgent:
    """One robot as its strategy knows it: own pose, tasks, paths, teammates and messages.

    Ground truth about people or other robots is not reachable from here; a strategy knows
    only what its robot perceives, tracks and is told.
    """

    def __init__(self, run: AgentRun, robot: Robot, rng: np.random.Generator, tracker: Tracker):
        self._run = run
        self._robot = robot
        self.rng = rng
        self.tracker = tracker
        self.known_done: set[str] = set()
        self.memory: dict[str, Any] = {}
        self.last_heard: dict[str, float] = {}
        self.announced_dead: set[str] = set()

    # -- who and where --------------------------------------------------------------------

    @property
    def id(self) -> str:
        return self._robot.id

    @property
    def team(self) -> tuple[str, ...]:
        """Every robot id of the team, this one included, in scenario order."""
        return self._run.robot_ids

    @property
    def now(self) -> float:
        return float(self._run.env.now)

    @property
    def speed_mps(self) -> float:
        return self._robot.speed_mps

    @property
    def market(self) -> MarketSpec:
        return self._run.spec.market

    @property
    def social_cost(self) -> SocialCostShape:
        """The run's social cost model (the proxemic Gaussian risk is computed with)."""
        return self._run.social_cost

    @property
    def waypoint_spacing_m(self) -> float:
        """Arc length between the waypoints of :meth:`path` (the risk sums over them)."""
        return self._run.spec.navigation.spacing_m

    @property
    def planning_period_s(self) -> float:
        return 1.0 / self._run.spec.rates.planning_hz

    def position(self) -> XY:
        return self._robot.position(self._run.env.now)

    def heading(self) -> float:
        return self._robot.heading(self._run.env.now)

    @property
    def goal(self) -> str | None:
        """The task the robot is driving to, if any."""
        return self._robot.goal

    @property
    def is_stopped(self) -> bool:
        return self._robot.stopped

    @property
    def is_moving(self) -> bool:
        return self._robot.moving

    def presumed_dead(self) -> set[str]:
        """Teammates that announced their failure, or (where failures or partitions are
        injected) have been silent longer than the heartbeat time-out."""
        out = set(self.announced_dead)
        run = self._run
        if run.failure_detection:
            timeout = run.spec.faults.heartbeat_timeout_s
            now = self.now
            for rid in run.robot_ids:
                if rid != self.id and now - self.last_heard.get(rid, 0.0) > timeout:
                    out.add(rid)
        return out

    # -- tasks and paths ------------------------------------------------------------------

    def tasks(self) -> Mapping[str, XY]:
        """Released tasks by id (done ones included)."""
        return self._run.released

    def open_tasks(self) -> list[str]:
        """Released tasks this robot does not know to be done, in scenario order."""
        return [t for t in self._run.released if t not in self.known_done]

    def distance(self, task_id: str, xy: XY | None = None) -> float:
        """FMM path length [m] from ``xy`` (default: here) to the task; inf if unreachable."""
        return self._run.navigator.distance(task_id, xy if xy is not None else self.position())

    def distance_between(self, from_task: str, to_task: str) -> float:
        """FMM path length [m] from one task's location to another's."""
        run = self._run
        key = (from_task, to_task)
        d = run.between.get(key)
        if d is None:
            d = run.between[key] = run.navigator.distance(to_task, run.released[from_task])
        return d

    def path(self, task_id: str, xy: XY | None = None) -> FloatArray:
        """Waypoints (N, 2) from ``xy`` (default: here) to the task."""
        if xy is None:
            # the path the robot is on already leads there: its rest is that task's path
            rest = self._robot.remaining_path(self._run.env.now, task_id)
            if rest is not None:
                return rest
        return self._run.navigator.path(task_id, xy if xy is not None else self.position())

    def waypoint_times(self, path: FloatArray, start_s: float | None = None) -> FloatArray:
        """Arrival time at each waypoint of ``path`` at this robot's speed."""
        seg = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
        t0 = self.now if start_s is None else start_s
        return t0 + np.concatenate(([0.0], np.cumsum(seg))) / self._robot.speed_mps

    # -- actions --------------------------------------------------------------------------

    def go_to(self, task_id: str) -> None:
        """Drive to ``task_id`` along its FMM path (resumes a stopped robot)."""
        run = self._run
        robot = self._robot
        if robot.goal == task_id and robot.path is not None and not robot.stopped:
            return
        path = self.path(task_id)
        if robot.stopped:
            robot.set_stopped(run.env.now, False)
        robot.follow(run.env.now, path, task_id)
        run.trace.event(run.env.now, "go", robot=self.id, task=task_id, path_m=robot.length)
        if robot.length <= 1e-9:
            # already there: arrival is an event of its own, not a re-entrant call
            run.schedule(0.0, lambda: run.arrived_now(robot))

    def stop(self, reason: str = "") -> None:
        """Stop where it is, keeping its goal (the strategy's Stop)."""
        if not self._robot.stopped:
            self._robot.set_stopped(self._run.env.now, True)
            self._run.trace.event(self.now, "stop", robot=self.id, task=self.goal, reason=reason)

    def resume(self) -> None:
        """Go on towards the goal after a stop."""
        if self._robot.stopped:
            self._robot.set_stopped(self._run.env.now, False)
            self._run.trace.event(self.now, "resume", robot=self.id, task=self.goal)

    def drop_goal(self, reason: str = "") -> None:
        """Give up the current goal and stand still."""
        if self._robot.goal is not None:
            self._run.trace.event(self.now, "drop", robot=self.id, task=self.goal, reason=reason)
            self._robot.clear(self._run.env.now)
            self._robot.stopped = False

    # -- messages, time, bookkeeping --------------------------------------------------------

    def send(self, dst: str, kind: str, **payload: Any) -> None:
        self._run.bus.send(self.id, dst, kind, payload)

    def broadcast(self, kind: str, **payload: Any) -> None:
        self._run.bus.broadcast(self.id, kind, payload)

    def after(self, delay_s: float, callback: Callable[[], None]) -> None:
        """Call ``callback`` after ``delay_s`` of simulated time (time-outs, retries)."""
        self._run.schedule(delay_s, callback)

    def trace(self, kind: str, **fields: Any) -> None:
        self._run.trace.event(self.now, kind, robot=self.id, **fields)

    def count(self, counter: str, n: int = 1) -> None:
        """Add to a run counter (``rebids`` and ``active_coordinations`` are reported)."""
        self._run.counters[counter] = self._run.counters.get(counter, 0) + n
        if counter == "rebids":
            self._robot.rebids += n


def timer_process(
    env: simpy.Environment, delay_s: float, callback: Callable[[], None]
) -> Generator[simpy.Event, None, None]:
    yield env.timeout(max(0.0, delay_s))
    callback()


def heading_vector(theta: float) -> FloatArray:
    return np.array([math.cos(theta), math.sin(theta)])
