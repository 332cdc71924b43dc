"""Invariants checked in every run, and the guards that stop a run that cannot end well.

- ``unique_owner``: no task is pursued (driven to) by two living robots for longer than
  the time a distributed conflict needs to resolve: ``invariants.grace_s`` (planning steps,
  time-outs) plus ``invariants.grace_per_latency`` message-latency bounds, because two
  robots that claim a task in the same instant learn of each other only when a plan
  arrives, and a claim made on a stale plan needs a message each way (:func:`grace_s`);
- ``no_duplicate_execution``: no robot reaches a task that was already done;
- ``no_lost_task``: every task is done, unless no living robot can reach it (reported as
  infeasible);
- ``deadlock``: tasks are open, no robot is executing a plan, and no living robot has
  moved for ``invariants.deadlock_window_s``; the run stops and reports who waits for what;
- ``livelock``: the run reached its simulated horizon with tasks open while robots were
  still active and no task had been done or released for ``invariants.deadlock_window_s``
  (robots busy, mission stalled), or its computation passed the wall-clock guard
  ``invariants.wall_limit_s``. A run still doing tasks when the horizon came is not a
  livelock but too short or too small a fleet: it fails ``no_lost_task`` and its details
  say ``horizon_reached`` and when the last task was done (a fleet-sizing study's runs
  with too few robots end this way).
"""

from __future__ import annotations

import time
from collections.abc import Generator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import simpy

if TYPE_CHECKING:
    from desmrta.sim.views import InvariantRun
    from desmrta.spec.model import ScenarioSpec


#: each invariant of the run record, and the value it has in a sound run
SOUND: Mapping[str, bool] = MappingProxyType(
    {
        "unique_owner": True,
        "no_duplicate_execution": True,
        "no_lost_task": True,
        "deadlock": False,
        "livelock": False,
    }
)


def latency_bound_s(spec: ScenarioSpec) -> float:
    """A message delay few messages exceed: ``faults.latency``'s bound, or else the fixed
    ``comms.latency_s``."""
    lat = spec.faults.latency
    return lat.bound_s() if lat is not None else spec.comms.latency_s


def grace_s(spec: ScenarioSpec) -> float:
    """How long two robots may pursue one task before it is an owner conflict."""
    return spec.invariants.grace_s + spec.invariants.grace_per_latency * latency_bound_s(spec)


@dataclass
class Monitor:
    stop: simpy.Event
    grace: float = 0.0
    wall_start: float = field(default_factory=time.perf_counter)
    #: task → robot → since when it pursues the task (living robots only)
    pursuing: dict[str, dict[str, float]] = field(default_factory=dict)
    #: conflicts already reported: (task, robot, robot, start)
    reported: set[tuple[str, str, str, float]] = field(default_factory=set)
    violations: list[dict[str, Any]] = field(default_factory=list)
    #: the longest time two robots pursued one task (resolved or not), and which
    longest_conflict: tuple[float, str] = (0.0, "")
    deadlock: dict[str, Any] | None = None
    wall_tripped: bool = False
    _last_distance: float = 0.0
    _last_progress_t: float = 0.0


def watch(run: InvariantRun, mon: Monitor) -> None:
    """Time owner conflicts from the robots' goal changes (exact, and rare events), so a
    conflict is a pair of robots pursuing one task together, from the later of their two
    starts until the first of them turns away or dies."""
    mon.grace = grace_s(run.spec)

    def goal_changed(robot: Any, old: str | None, new: str | None, now: float) -> None:
        if old is not None:
            others = mon.pursuing.get(old, {})
            since = others.pop(robot.id, now)
            for other, other_since in others.items():
                _conflict(run, mon, old, (robot.id, other), max(since, other_since), now)
        if new is not None and not robot.dead:
            mon.pursuing.setdefault(new, {})[robot.id] = now

    for r in run.robots:
        r.on_goal = goal_changed


def monitor_process(
    env: simpy.Environment, run: InvariantRun, mon: Monitor
) -> Generator[Any, None, None]:
    spec = run.spec.invariants
    period = 1.0 / run.spec.rates.planning_hz
    while True:
        yield env.timeout(period)
        now = float(env.now)
        _check_owners(run, mon, now)
        # the dead keep their distance in the sum: leaving it out would make a failure look
        # like going backwards, and the survivors would have to make up for it before any
        # progress counted (a lone survivor driving across the map was called deadlocked)
        moved = sum(
            r.distance_m + (r.arc_at(now) - r.s_ref if r.moving else 0.0) for r in run.robots
        )
        done = sum(t.done_at is not None for t in run.mission.tasks.values())
        progress = moved + 1000.0 * done
        if progress > mon._last_distance + 1e-9:
            mon._last_distance = progress
            mon._last_progress_t = now
        elif now - mon._last_progress_t >= spec.deadlock_window_s and not run.mission.finished:
            mon.deadlock = {"since_s": round(mon._last_progress_t, 3), "robots": _state(run)}
            run.trace.event(now, "deadlock", **mon.deadlock)
            mon.stop.succeed()
            return
        if time.perf_counter() - mon.wall_start > spec.wall_limit_s:
            mon.wall_tripped = True
            run.trace.event(
                now, "wall_limit", wall_s=round(time.perf_counter() - mon.wall_start, 3)
            )
            mon.stop.succeed()
            return


def _check_owners(run: InvariantRun, mon: Monitor, now: float) -> None:
    """Report the conflicts still going on that have outlived the grace."""
    for task, who in mon.pursuing.items():
        if len(who) < 2:
            continue
        robots = sorted(who)
        for i, a in enumerate(robots):
            for b in robots[i + 1 :]:
                _conflict(run, mon, task, (a, b), max(who[a], who[b]), now)


def _conflict(
    run: InvariantRun, mon: Monitor, task: str, pair: tuple[str, str], start: float, now: float
) -> None:
    """Two robots pursued ``task`` together from ``start`` until ``now`` (so far)."""
    _note_length(mon, task, now - start)
    a, b = sorted(pair)
    key = (task, a, b, start)
    # one violation per conflict, however often it is seen
    if now - start > mon.grace and key not in mon.reported:
        mon.reported.add(key)
        since = round(start, 3)
        mon.violations.append({"task": task, "robots": [a, b], "since_s": since})
        run.trace.event(now, "owner_conflict", task=task, robots=[a, b], since_s=since)


def _note_length(mon: Monitor, task: str, length: float) -> None:
    if length > mon.longest_conflict[0]:
        mon.longest_conflict = (length, task)


def _state(run: InvariantRun) -> list[dict[str, Any]]:
    out = []
    for r, strategy in zip(run.robots, run.strategies, strict=True):
        entry: dict[str, Any] = {
            "robot": r.id,
            "dead": r.dead,
            "goal": r.goal,
            "stopped": r.stopped,
            "halted": r.halted,
            "plan": None,
        }
        # a strategy says what it is doing through its optional snapshot(), plain data
        snapshot = getattr(strategy, "snapshot", None)
        if snapshot is not None:
            entry.update(snapshot())
        out.append(entry)
    return out


def report(run: InvariantRun, mon: Monitor, end: float) -> dict[str, Any]:
    """The ``invariants`` entry of the run record, and its details."""
    tasks = run.mission.tasks
    open_tasks = [t.id for t in tasks.values() if t.done_at is None]
    living = [r for r in run.robots if not r.dead]
    infeasible = [
        t
        for t in open_tasks
        if all(run.navigator.distance(t, r.position(end)) == float("inf") for r in living)
    ]
    hit_limit = bool(open_tasks) and mon.deadlock is None and not mon.wall_tripped
    done_at = [t.done_at for t in tasks.values() if t.done_at is not None]
    last_done = max(done_at) if done_at else None
    # a stalled mission: nothing done, and nothing new to do, for a deadlock window before
    # the horizon (a task released late restarts the clock: robots on their way to it are
    # busy, not stalled)
    released = [t.release_s for t in tasks.values() if t.release_s <= end]
    since = max([0.0, *released, *done_at])
    stalled = end - since >= run.spec.invariants.deadlock_window_s
    flags = {
        "unique_owner": not mon.violations,
        "no_duplicate_execution": run.mission.duplicate_executions == 0,
        "no_lost_task": all(t in infeasible for t in open_tasks),
        "deadlock": mon.deadlock is not None,
        "livelock": mon.wall_tripped or (hit_limit and bool(living) and stalled),
    }
    details = {
        "grace_s": round(mon.grace, 4),
        "longest_conflict_s": round(mon.longest_conflict[0], 4),
        "owner_conflicts": mon.violations,
        "infeasible_tasks": infeasible,
        "deadlock": mon.deadlock,
        "wall_limit_tripped": mon.wall_tripped,
        "horizon_reached": hit_limit,
        "last_task_done_s": None if last_done is None else round(last_done, 3),
    }
    return {"invariants": flags, "invariant_details": details}
