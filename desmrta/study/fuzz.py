"""Randomised fault schedules: draw them, run them, check the invariants, say how to replay.

A :class:`Schedule` is a set of ``--set`` overrides (message loss, a latency distribution
with jitter and reordering, robot failures, slow-downs, partitions that heal, people
walking back and forth across the robots' paths) plus a strategy and a seed, so every
failure is one ``desmrta run`` command away. Draws go through a :class:`Source`: a seeded
numpy Generator for ``desmrta fuzz``, hypothesis' data for the test suite (which then
shrinks a failure to a small schedule).

The oracle (:func:`check`) is the run record's ``invariants``, with three allowances that
no protocol can do without, each stated in the reproducer or in the trace:

- *latency*: a conflict needs a message each way to resolve; the run's own invariant
  allows for that (the grace grows with the latency bound, :func:`desmrta.sim.invariants.grace_s`),
  and the partition check below uses the same grace;
- *partitions*: a team cut in two for longer than the heartbeat time-out takes the other
  side for dead and re-claims its tasks, by design, so while cut off both sides may pursue
  and do one task. What must hold is that ownership converges after the heal: no two
  robots pursue a task for longer than the settle time (:func:`settle_s`) counted from it;
- *lost news*: a task may be done twice only when the second robot could not have heard of
  the first completion: it arrived within the settle time of the news becoming deliverable,
  or the robot that knew died (or was cut off) before it could tell.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from desmrta.api import default_session, run_scenario
from desmrta.errors import PluginError
from desmrta.scenario.load import read_toml
from desmrta.sim.invariants import SOUND, latency_bound_s
from desmrta.sim.results import RunOutcome
from desmrta.spec.model import LatencySpec

T = TypeVar("T")
XY = tuple[float, float]

#: what every run must report (``invariants`` of the run record)
EXPECTED: Mapping[str, bool] = SOUND


class Source(Protocol):
    """Where a schedule's random choices come from."""

    def real(self, low: float, high: float) -> float: ...

    def integer(self, low: int, high: int) -> int:
        """An integer in ``[low, high]``, both included."""
        ...

    def chance(self, p: float) -> bool: ...

    def choice(self, options: Sequence[T]) -> T: ...


@dataclass
class RngSource:
    """Draws from a numpy Generator (``desmrta fuzz --seed S``)."""

    rng: np.random.Generator

    def real(self, low: float, high: float) -> float:
        return float(self.rng.uniform(low, high))

    def integer(self, low: int, high: int) -> int:
        return int(self.rng.integers(low, high + 1))

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def choice(self, options: Sequence[T]) -> T:
        return options[int(self.rng.integers(len(options)))]


@dataclass(frozen=True)
class Target:
    """What a scenario offers schedules: its robots, a time scale, crossings of its paths.

    Attributes:
        scenario: the scenario file.
        robots: robot ids, in scenario order.
        horizon_s: faults are drawn in ``[0, horizon_s]`` (the fault-free mission time).
        crossings: two-point routes, each across some robot's path to some task.
        humans: the file's own people, as raw tables (added people extend the list).
        grace_s: the scenario's ``invariants.grace_s``.
        grace_per_latency: its ``invariants.grace_per_latency``.
        latency_s: its latency bound (``comms.latency_s``, or its ``faults.latency``'s).
        heartbeat_s: the period of heartbeats (a third of ``faults.heartbeat_timeout_s``).
        planning_s: the planning period.
    """

    scenario: Path
    robots: tuple[str, ...]
    horizon_s: float
    crossings: tuple[tuple[XY, XY], ...] = ()
    humans: tuple[Mapping[str, Any], ...] = ()
    grace_s: float = 1.5
    grace_per_latency: float = 2.0
    latency_s: float = 0.05
    heartbeat_s: float = 1.0
    planning_s: float = 0.5


def target(scenario: str | Path, *, horizon_s: float | None = None) -> Target:
    """Describe ``scenario`` for drawing schedules (one fault-free run sets the horizon).

    Raises:
        UserError: the scenario is wrong.
    """
    path = Path(scenario)
    session = default_session()
    sc = session.load(path)
    ctx = session.context(sc)
    if horizon_s is None:
        horizon_s = float(run_scenario(path).record["sim_time_s"])
    crossings = []
    for start in sc.robot_starts:
        for task in sc.task_xy:
            route = ctx.navigator.path(task, start)
            for frac in (0.3, 0.5, 0.7):
                c = _crossing(sc.world, route, frac)
                if c is not None:
                    crossings.append(c)
    spec = sc.spec
    return Target(
        path,
        tuple(r.id for r in spec.robots),
        max(1.0, horizon_s),
        tuple(dict.fromkeys(crossings)),
        tuple(read_toml(path).get("humans", [])),
        spec.invariants.grace_s,
        spec.invariants.grace_per_latency,
        latency_bound_s(spec),
        spec.faults.heartbeat_timeout_s / 3.0,
        1.0 / spec.rates.planning_hz,
    )


def _crossing(world: Any, route: np.ndarray, frac: float) -> tuple[XY, XY] | None:
    """A leg across ``route`` at ``frac`` of its length, ends clear of walls, in free space."""
    import shapely

    if len(route) < 3:
        return None
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))))
    k = int(np.clip(np.searchsorted(s, frac * s[-1]), 1, len(route) - 2))
    tangent = route[k + 1] - route[k - 1]
    norm = float(np.hypot(*tangent))
    if norm == 0:
        return None
    n = np.array([-tangent[1], tangent[0]]) / norm
    for half in (1.5, 1.2, 1.0, 0.8):
        a, b = route[k] + half * n, route[k] - half * n
        ends = (
            (round(float(a[0]), 2), round(float(a[1]), 2)),
            (round(float(b[0]), 2), round(float(b[1]), 2)),
        )
        if world.free.covers(shapely.LineString(ends)) and min(map(world.clearance, ends)) >= 0.25:
            return ends
    return None


@dataclass(frozen=True)
class Walker:
    """A person who walks back and forth across a robot's path until the run ends."""

    route: tuple[XY, XY]
    speed_mps: float
    start_delay_s: float


@dataclass(frozen=True)
class Schedule:
    """One drawn set of faults, under one strategy and seed."""

    strategy: str
    seed: int
    loss_probability: float = 0.0
    latency: Mapping[str, Any] | None = None
    robot_failures: tuple[Mapping[str, Any], ...] = ()
    slowdowns: tuple[Mapping[str, Any], ...] = ()
    partitions: tuple[Mapping[str, Any], ...] = ()
    walkers: tuple[Walker, ...] = ()

    def grace_s(self, tgt: Target) -> float:
        """The grace the run's invariant applies: the scenario's, plus its allowance for the
        schedule's latency (the same sum as :func:`desmrta.sim.invariants.grace_s`)."""
        bound = LatencySpec(**self.latency).bound_s() if self.latency else tgt.latency_s
        return tgt.grace_s + tgt.grace_per_latency * bound

    def settle_s(self, tgt: Target) -> float:
        """How long news needs once it can travel: the grace, a heartbeat (to hear that a
        teammate is back) and a planning step (to act on it)."""
        return self.grace_s(tgt) + tgt.heartbeat_s + tgt.planning_s

    def overrides(self, tgt: Target) -> list[str]:
        """The ``--set`` strings that put this schedule into the scenario."""
        out = []
        if self.loss_probability:
            out.append(f"comms.loss_probability={self.loss_probability!r}")
        if self.latency is not None:
            out.append(f"faults.latency={toml_inline(dict(self.latency))}")
        for key in ("robot_failures", "slowdowns", "partitions"):
            items = getattr(self, key)
            if items:
                out.append(f"faults.{key}={toml_inline([dict(i) for i in items])}")
        if self.walkers:
            people = [dict(h) for h in tgt.humans]
            for i, w in enumerate(self.walkers):
                people.append(
                    {
                        "id": f"fuzz_walker{i + 1}",
                        "dynamics": "A",
                        "route": [list(p) for p in w.route],
                        "speed_mps": w.speed_mps,
                        "start_delay_s": w.start_delay_s,
                    }
                )
            out.append(f"humans={toml_inline(people)}")
        return out

    def command(self, tgt: Target) -> str:
        """The one-line reproducer: ``desmrta run SCENARIO --strategy X --seed N --set …``."""
        parts = ["desmrta", "run", str(tgt.scenario), "--strategy", self.strategy]
        parts += ["--seed", str(self.seed)]
        for o in self.overrides(tgt):
            parts += ["--set", o]
        return shlex.join(parts)


def draw_schedule(
    src: Source, tgt: Target, strategy: str, *, max_latency_s: float = 1.0
) -> Schedule:
    """Draw one schedule for ``tgt``: each kind of fault is present or not, then its values.

    At least one robot survives; times fall within the target's horizon; partitions last
    0.5–20 s; a robot slows down once at most, to half speed at worst (compounded slow-downs
    could leave a lone survivor too slow to finish within the time limit, no invariant's
    fault).
    """
    h = tgt.horizon_s
    robots = list(tgt.robots)

    def t() -> float:
        return round(src.real(0.0, h), 2)

    def some(n: int) -> list[str]:
        pool = list(robots)
        out = []
        for _ in range(src.integer(0, n)):
            out.append(src.choice(pool))
            pool.remove(out[-1])
        return out

    seed = src.integer(0, 9999)
    loss = round(src.real(0.0, 0.3), 2) if src.chance(0.5) else 0.0
    latency: dict[str, Any] | None = None
    if src.chance(0.5):
        kind = src.choice(["fixed", "uniform", "exponential"])
        latency = {"kind": kind}
        if kind == "fixed":
            latency["value"] = round(src.real(0.0, max_latency_s), 2)
        elif kind == "uniform":
            low = round(src.real(0.0, max_latency_s), 2)
            latency.update(low=low, high=round(src.real(low, max_latency_s), 2))
        else:
            latency["mean"] = round(src.real(0.0, max_latency_s / 3), 2)
        latency["jitter_s"] = round(src.real(0.0, max_latency_s / 2), 2) if src.chance(0.5) else 0.0
        latency["reorder"] = src.chance(0.5)
    failures = [
        {"robot": r, "at_s": t(), "mode": src.choice(["announced", "silent"])}
        for r in some(len(robots) - 1)
    ]
    slowdowns = [
        {"robot": r, "at_s": t(), "speed_factor": round(src.real(0.5, 1.0), 2)}
        for r in some(min(2, len(robots)))
    ]
    partitions = []
    if len(robots) > 1 and src.chance(0.5):
        side: list[list[str]] = [[], []]
        for rid in robots:
            side[int(src.chance(0.5))].append(rid)
        if not side[0] or not side[1]:
            side = [robots[:1], robots[1:]]
        start = t()
        partitions.append(
            {"groups": side, "from_s": start, "to_s": round(start + src.real(0.5, 20.0), 2)}
        )
    walkers = []
    if tgt.crossings:
        for _ in range(src.integer(0, 2)):
            route = src.choice(tgt.crossings)
            walkers.append(Walker(route, round(src.real(0.5, 1.3), 2), round(src.real(0, h), 2)))
    return Schedule(
        strategy,
        seed,
        loss,
        latency,
        tuple(failures),
        tuple(slowdowns),
        tuple(partitions),
        tuple(walkers),
    )


@dataclass(frozen=True)
class Result:
    """One schedule's run and what it broke (empty: every invariant held)."""

    schedule: Schedule
    record: Mapping[str, Any]
    violations: tuple[str, ...] = field(default=())


def run_schedule(tgt: Target, schedule: Schedule) -> Result:
    """Run ``schedule`` on its target and check it (see :func:`check`); a plugin that
    raises is a failure of the run like a broken invariant, with the same reproducer."""
    try:
        outcome = run_scenario(
            tgt.scenario,
            strategy=schedule.strategy,
            seed=schedule.seed,
            overrides=schedule.overrides(tgt),
        )
    except PluginError as exc:
        return Result(schedule, {}, (f"plugin failure: {exc}",))
    return Result(schedule, outcome.record, tuple(check(tgt, schedule, outcome)))


def check(tgt: Target, schedule: Schedule, outcome: RunOutcome) -> list[str]:
    """The invariants ``outcome`` broke, with the allowances of the module's docstring."""
    inv = outcome.record["invariants"]
    out = [k for k in ("no_lost_task", "deadlock", "livelock") if inv[k] != EXPECTED[k]]
    windows = [
        (float(p["from_s"]), float(p["to_s"]), [list(g) for g in p["groups"]])
        for p in schedule.partitions
    ]
    settle = schedule.settle_s(tgt)
    if not windows:
        out += [] if inv["unique_owner"] else ["unique_owner"]
    elif late_conflicts(outcome.trace, windows, schedule.grace_s(tgt), settle):
        out.append("unique_owner after heal")
    if not (windows or schedule.robot_failures):
        out += [] if inv["no_duplicate_execution"] else ["no_duplicate_execution"]
    elif unexcused_duplicates(outcome.trace, windows, settle):
        out.append("no_duplicate_execution once the news could arrive")
    return out


Window = tuple[float, float, Sequence[Sequence[str]]]


def _split(windows: Sequence[Window], a: str, b: str, t: float) -> float | None:
    """The heal time of a partition separating ``a`` and ``b`` at ``t``, if any."""
    for lo, hi, groups in windows:
        if lo <= t < hi:
            sa = next((i for i, g in enumerate(groups) if a in g), None)
            sb = next((i for i, g in enumerate(groups) if b in g), None)
            if sa is not None and sb is not None and sa != sb:
                return hi
    return None


def pursuits(trace: Iterable[Mapping[str, Any]]) -> Iterator[tuple[str, str, float, float]]:
    """Every (robot, task, from, to) interval in which a robot drove to a task, read from
    the trace: a ``go`` starts one; the next ``go``, a ``drop``, its arrival or its failure
    ends it."""
    goal: dict[str, tuple[str, float]] = {}
    end = 0.0
    for e in trace:
        t = float(e["t"])
        end = max(end, t)
        kind, rid = e["kind"], e.get("robot")
        if not isinstance(rid, str) or (rid not in goal and kind != "go"):
            continue
        arrived = kind in ("task_done", "task_redone") and goal[rid][0] == e["task"]
        if kind in ("go", "drop", "robot_failed") or arrived:
            if rid in goal:
                task, since = goal.pop(rid)
                yield rid, task, since, t
            if kind == "go":
                goal[rid] = (e["task"], t)
    for rid, (task, since) in goal.items():
        yield rid, task, since, end


def late_conflicts(
    trace: Sequence[Mapping[str, Any]], windows: Sequence[Window], grace_s: float, settle_s: float
) -> list[dict[str, Any]]:
    """Two robots pursuing one task for longer than ``grace_s``, or, for a conflict that
    began while a partition cut them apart, for longer than ``settle_s`` after its heal."""
    by_task: dict[str, list[tuple[str, float, float]]] = {}
    for rid, task, a, b in pursuits(trace):
        by_task.setdefault(task, []).append((rid, a, b))
    out = []
    for task, spans in sorted(by_task.items()):
        for i, (r1, a1, b1) in enumerate(spans):
            for r2, a2, b2 in spans[i + 1 :]:
                lo, hi = max(a1, a2), min(b1, b2)
                if r1 == r2 or hi <= lo:
                    continue
                heal = next((w[1] for w in windows if w[0] <= lo < w[1]), None)
                allowed = grace_s if heal is None else heal - lo + settle_s
                if hi - lo > allowed + 1e-9:
                    out.append({"task": task, "robots": sorted((r1, r2)), "since_s": lo})
    return out


def unexcused_duplicates(
    trace: Sequence[Mapping[str, Any]], windows: Sequence[Window], settle_s: float
) -> list[dict[str, Any]]:
    """Tasks done a second time although the news of the first completion could have
    arrived: the second robot got there more than ``settle_s`` after the news became
    deliverable (the completion, or the heal of a partition between the two), and the
    robot that did it first was still alive ``settle_s`` after that."""
    first: dict[str, tuple[str, float]] = {}
    died = {e["robot"]: float(e["t"]) for e in trace if e["kind"] == "robot_failed"}
    out = []
    for e in trace:
        if e["kind"] == "task_done":
            first[e["task"]] = (e["robot"], float(e["t"]))
        elif e["kind"] == "task_redone" and e["task"] in first:
            r1, t_done = first[e["task"]]
            r2, t_redo = e["robot"], float(e["t"])
            reach = t_done
            while (heal := _split(windows, r1, r2, reach)) is not None:
                reach = heal
            if t_redo > reach + settle_s and died.get(r1, math.inf) > reach + settle_s:
                out.append({"task": e["task"], "robot": r2, "t": t_redo, "first": r1})
    return out


def fuzz(
    scenario: str | Path,
    strategies: Sequence[str],
    *,
    examples: int,
    seed: int,
    max_latency_s: float = 1.0,
) -> Iterator[tuple[Target, Result]]:
    """Draw ``examples`` schedules from ``seed`` and run each under every strategy."""
    tgt = target(scenario)
    src = RngSource(np.random.default_rng(seed))
    for _ in range(examples):
        base = draw_schedule(src, tgt, strategies[0], max_latency_s=max_latency_s)
        for name in strategies:
            yield tgt, run_schedule(tgt, replace(base, strategy=name))


def toml_inline(value: Any) -> str:
    """``value`` as one line of TOML (an inline table, array, string, number or boolean)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise ValueError(f"no TOML for {value!r}")
        return repr(value)
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {toml_inline(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_inline(v) for v in value) + "]"
    raise TypeError(f"no TOML for {type(value).__name__}")
