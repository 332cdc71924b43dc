"""Turn a finished run into its record (the ``--json`` object) and its trace."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from desmrta._version import __version__
from desmrta.errors import PluginError
from desmrta.interfaces import MetricInputs

if TYPE_CHECKING:
    from desmrta.sim.views import FinishedRun


@dataclass(frozen=True, eq=False)
class RunOutcome:
    """What a run leaves: the record (``desmrta run --json``) and the trace events.

    The trace (events plus poses sampled every ``trace.pose_step_s``) is assembled the first
    time it is asked for: most runs of a study never write theirs.
    """

    record: Mapping[str, Any]
    make_trace: Callable[[], list[dict[str, Any]]] = field(repr=False)

    @functools.cached_property
    def trace(self) -> list[dict[str, Any]]:
        return self.make_trace()


def sample_times(end_s: float, step_s: float) -> np.ndarray:
    """Sample times 0, step, 2·step, … up to and including ``end_s``."""
    n = math.floor(end_s / step_s + 1e-9)
    return np.arange(n + 1) * step_s


def metric_inputs(run: FinishedRun, end_s: float, step_s: float) -> MetricInputs:
    """Ground truth of ``run`` sampled every ``step_s`` (one vectorised pass)."""
    ctx = run.ctx
    t = sample_times(end_s, step_s)
    xy = np.zeros((len(run.robots), len(t), 2))
    moving = np.zeros((len(run.robots), len(t)), dtype=bool)
    holding = np.zeros((len(run.robots), len(t)), dtype=bool)
    for r in run.robots:
        xy[r.index], moving[r.index], holding[r.index] = r.trajectory(t)
    human_xy, human_vel = ctx.crowd.states_at(t)
    return MetricInputs(
        t=t,
        robot_ids=run.robot_ids,
        robot_xy=xy,
        robot_moving=moving,
        robot_holding=holding,
        human_ids=ctx.crowd.ids,
        human_xy=human_xy,
        human_vel=human_vel,
        social_cost=ctx.social_cost,
        distance_m=np.array([r.distance_m for r in run.robots]),
        mission_time_s=_mission_time(run, end_s),
        finished=run.mission.finished,
    )


def _mission_time(run: FinishedRun, end_s: float) -> float:
    if not run.mission.finished:
        return end_s
    return max(t.done_at or 0.0 for t in run.mission.tasks.values())


def assemble(run: FinishedRun, end_s: float, checks: dict[str, Any] | None = None) -> RunOutcome:
    spec = run.spec
    inputs = metric_inputs(run, end_s, spec.rates.metric_step_s)
    metrics: dict[str, Any] = {}
    for name, metric in run.ctx.metrics:
        values = metric.compute(inputs)
        for key, value in values.items():
            if key in metrics:
                raise PluginError(f"metric {name!r} reports {key!r}, which another metric reports")
            metrics[key] = _clean(value)
    record: dict[str, Any] = {
        "desmrta_version": __version__,
        "scenario": spec.name,
        "strategy": spec.strategy,
        "perception": spec.perception,
        "seed": spec.seed,
        "finished": run.mission.finished,
        "sim_time_s": round(end_s, 6),
        # the crowd's size: a fleet-sizing study's other axis beside len(robots)
        "people": len(spec.humans),
        "metrics": metrics,
        "tasks": [
            {
                "id": t.id,
                "done": t.done_at is not None,
                "completed_by": t.done_by,
                "completed_at_s": None if t.done_at is None else round(t.done_at, 6),
            }
            for t in run.mission.tasks.values()
        ],
        "robots": [
            {
                "id": r.id,
                "distance_m": round(r.distance_m, 6),
                "waiting_time_s": round(r.waiting_time_s, 6),
                "stops": r.stops,
                "rebids": r.rebids,
                "halt_time_s": round(r.halt_time_s, 6),
                "halts": r.halts,
            }
            for r in run.robots
        ],
        "counters": {
            "active_coordinations": run.counters.get("active_coordinations", 0),
            "rebids": run.counters.get("rebids", 0),
            "messages_sent": run.bus.sent,
            "messages_lost": run.bus.lost,
            "duplicate_executions": run.mission.duplicate_executions,
            **{
                k: v
                for k, v in sorted(run.counters.items())
                if k not in ("active_coordinations", "rebids")
            },
        },
    }
    if checks is not None:
        record.update(checks)

    def make_trace() -> list[dict[str, Any]]:
        trace = list(run.trace.events)
        trace.extend(_pose_events(run, end_s, spec.trace.pose_step_s))
        trace.sort(key=lambda e: e["t"])  # stable: same-time events keep their order
        if not run.mission.finished:
            trace.append(
                {
                    "t": round(end_s, 6),
                    "kind": "time_limit",
                    "unfinished": [t.id for t in run.mission.tasks.values() if t.done_at is None],
                }
            )
        return trace

    return RunOutcome(record=record, make_trace=make_trace)


def _pose_events(run: FinishedRun, end_s: float, step_s: float) -> list[dict[str, Any]]:
    t = sample_times(end_s, step_s)
    robots = [r.trajectory(t)[0] for r in run.robots]
    humans = run.ctx.crowd.positions_at(t)
    out = []
    for k, tk in enumerate(t):
        at = round(float(tk), 6)
        event: dict[str, Any] = {
            "t": at,
            "kind": "poses",
            "robots": {r.id: _xy(robots[r.index][k]) for r in run.robots},
            "humans": {
                hid: _xy(humans[k, j])
                for j, hid in enumerate(run.ctx.crowd.ids)
                if not np.isnan(humans[k, j, 0])
            },
        }
        # headings and tracks, when sampled (runs whose trace is kept); the last sample,
        # at the run's end, may fall between two sampler steps and go without
        event.update(run.samples.get(at, {}))
        out.append(event)
    return out


def _xy(p: np.ndarray) -> list[float]:
    return [round(float(p[0]), 4), round(float(p[1]), 4)]


def _clean(value: Any) -> Any:
    if value is None:
        return None
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    f = float(value)
    if not math.isfinite(f):
        return None
    return round(f, 6)
