"""Faults end to end: failures, partitions, loss and latency, and the invariants' verdicts.

Each test pins one mechanism found by the fault fuzzer (``desmrta fuzz``, tests/test_fuzz.py)
with the smallest run that showed it.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, cast

import pytest
from desmrta_builtins.strategies.greedy import Greedy

from desmrta.api import run_scenario
from desmrta.interfaces import Message
from desmrta.sim.agent import RobotAgent
from desmrta.sim.results import RunOutcome
from desmrta.study.fuzz import late_conflicts, pursuits

WORLDS = Path(__file__).resolve().parents[1] / "worlds"
R2 = WORLDS / "arena-r2" / "r-ii.toml"
IPOL5 = WORLDS / "ipol" / "a-3-1-5.toml"
STRATEGIES = ("greedy", "non-adaptive", "arbr", "periodic", "event-only")
MARKETS = STRATEGIES[1:]


@functools.cache
def _run(scenario: Path, strategy: str, seed: int, *overrides: str) -> RunOutcome:
    return run_scenario(scenario, strategy=strategy, seed=seed, overrides=overrides)


# -- the invariant monitor ---------------------------------------------------------------------

TWO_DIE = 'faults.robot_failures=[{robot="robot2", at_s=30, mode="silent"}, {robot="robot3", at_s=45, mode="silent"}]'  # noqa: E501


@pytest.mark.parametrize("strategy", ["non-adaptive", "greedy"])
def test_a_lone_survivor_crossing_the_ward_is_not_deadlocked(strategy: str) -> None:
    # Before: the monitor summed the distance of the living only, so each death looked like
    # going backwards and robot1 had to out-drive the dead before moving counted: the run
    # was stopped as a deadlock at t = 89.5 s while robot1 drove to task3.
    o = _run(IPOL5, strategy, 0, TWO_DIE)
    inv = o.record["invariants"]
    assert not inv["deadlock"], o.record["invariant_details"]["deadlock"]
    assert o.record["finished"] and inv["no_lost_task"]
    assert {t["completed_by"] for t in o.record["tasks"]} >= {"robot1"}


def test_a_run_where_nobody_can_move_on_is_still_a_deadlock() -> None:
    # the other side of the fix: robot2 dies at once, and a person stands for good on
    # robot1's path to task1 (halfway there); robot1 halts, no one moves, and that is
    # reported after the window rather than waited out to the time limit
    o = _run(
        R2,
        "non-adaptive",
        1,
        'faults.robot_failures=[{robot="robot2", at_s=0.5, mode="announced"}]',
        'humans=[{id="blocker", dynamics="S", route=[[1.79, 2.84]], start_delay_s=0}]',
        "invariants.deadlock_window_s=10",
    )
    inv = o.record["invariants"]
    assert inv["deadlock"] and not inv["livelock"] and not inv["no_lost_task"]
    (r1,) = [r for r in o.record["invariant_details"]["deadlock"]["robots"] if not r["dead"]]
    assert (r1["robot"], r1["goal"], r1["halted"]) == ("robot1", "task1", True)
    assert o.record["sim_time_s"] < 20


@pytest.mark.parametrize(
    ("limit_s", "window_s", "livelock"),
    [
        (30.0, 60.0, False),  # tasks done up to the horizon: too short a run, no livelock
        (28.0, 3.0, True),  # the last task done 3.5 s before the horizon: a stalled mission
    ],
)
def test_the_horizon_with_tasks_open_is_a_livelock_only_when_the_mission_stalled(
    limit_s: float, window_s: float, livelock: bool
) -> None:
    o = _run(
        IPOL5,
        "non-adaptive",
        0,
        f"time_limit_s={limit_s}",
        f"invariants.deadlock_window_s={window_s}",
    )
    inv, details = o.record["invariants"], o.record["invariant_details"]
    assert not o.record["finished"] and not inv["no_lost_task"] and not inv["deadlock"]
    assert inv["livelock"] is livelock
    assert details["horizon_reached"] is True
    done = [t["completed_at_s"] for t in o.record["tasks"] if t["done"]]
    assert details["last_task_done_s"] == round(max(done), 3)
    assert (limit_s - details["last_task_done_s"] >= window_s) is livelock


def test_a_task_released_within_the_window_before_the_horizon_is_no_stall() -> None:
    # the last task done 6.5 s before the horizon, but task3 released 2 s before it: the
    # robots have something new to do, so the mission has not stalled
    o = _run(
        IPOL5,
        "non-adaptive",
        0,
        "time_limit_s=28",
        "invariants.deadlock_window_s=3",
        "tasks[2].release_s=26.0",
    )
    inv, details = o.record["invariants"], o.record["invariant_details"]
    assert details["horizon_reached"] and 28.0 - details["last_task_done_s"] > 3.0
    assert not inv["livelock"] and not inv["no_lost_task"]


def test_a_finished_run_did_not_reach_its_horizon() -> None:
    o = _run(R2, "non-adaptive", 0)
    assert o.record["finished"]
    assert o.record["invariant_details"]["horizon_reached"] is False


# -- partitions ----------------------------------------------------------------------------------

PARTITION = 'faults.partitions=[{groups=[["robot1"], ["robot2", "robot3"]], from_s=5, to_s=25}]'


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_after_a_partition_heals_no_task_is_done_twice(strategy: str) -> None:
    # Cut off for 20 s, each side takes the other for dead and re-claims its tasks (by
    # design). Before: a robot that did a task while cut off never told the other side,
    # whose plans kept holding it, so robot2 drove on and did task1 again at t = 44.5 s.
    o = _run(IPOL5, strategy, 1, PARTITION)
    assert o.record["finished"]
    assert o.record["counters"]["duplicate_executions"] == 0
    windows = [(5.0, 25.0, [["robot1"], ["robot2", "robot3"]])]
    assert late_conflicts(o.trace, windows, grace_s=1.5, settle_s=3.0) == []


def test_while_cut_off_both_sides_may_pursue_one_task() -> None:
    # the documented trade-off: the record says so, and only during the partition
    o = _run(IPOL5, "non-adaptive", 1, PARTITION)
    conflicts = o.record["invariant_details"]["owner_conflicts"]
    assert not o.record["invariants"]["unique_owner"]
    assert conflicts and all(5.0 <= c["since_s"] < 25.0 for c in conflicts)


# -- loss and latency ----------------------------------------------------------------------------

LOSSY_LATE = (
    "comms.loss_probability=0.25",
    'faults.latency={kind="uniform", low=0.7, high=0.76, jitter_s=0.49, reorder=false}',
)


@pytest.mark.parametrize("strategy", ["periodic", "event-only"])
def test_a_lost_plan_is_repeated_at_the_next_planning_step(strategy: str) -> None:
    # Before: periodic and event-only sent their plan only when they replanned, so once
    # robot1's plan for task3 was lost, robot2 drove to task3 as well until robot1 got
    # there (an owner conflict of 2.7 s; event-only, seed 8738).
    o = _run(R2, strategy, 8738, *LOSSY_LATE)
    assert o.record["invariants"]["unique_owner"], o.record["invariant_details"]
    steps = o.record["sim_time_s"] * 2
    sent = sum(1 for e in o.trace if e["kind"] == "plan")
    assert o.record["counters"]["messages_sent"] > steps > sent  # plans go out every step


def test_pursuits_read_from_the_trace_match_the_goals() -> None:
    o = _run(R2, "non-adaptive", 1)
    spans = list(pursuits(o.trace))
    done = {t["id"]: t["completed_by"] for t in o.record["tasks"]}
    ends = {(r, task) for r, task, _, _ in spans}
    assert {(r, t) for t, r in done.items()} <= ends
    assert all(a <= b for _, _, a, b in spans)


# -- greedy: what it knows done -------------------------------------------------------------------


class _Agent:
    """The slice of RobotAgent greedy uses, on a line: each task at a fixed distance."""

    def __init__(self, robot_id: str, distances: dict[str, float]):
        self.id = robot_id
        self.known_done: set[str] = set()
        self.goal: str | None = None
        self.sent: list[tuple[str, dict[str, Any]]] = []
        self._distances = distances

    def presumed_dead(self) -> set[str]:
        return set()

    def open_tasks(self) -> list[str]:
        return [t for t in self._distances if t not in self.known_done]

    def distance(self, task: str, xy: Any = None) -> float:
        return self._distances[task]

    def go_to(self, task: str) -> None:
        self.goal = task

    def drop_goal(self, reason: str = "") -> None:
        self.goal = None

    def broadcast(self, kind: str, **payload: Any) -> None:
        self.sent.append((kind, payload))

    def send(self, dst: str, kind: str, **payload: Any) -> None:
        self.sent.append((kind, payload))

    def trace(self, kind: str, **fields: Any) -> None:
        pass


def test_an_idle_greedy_robot_repeats_what_it_knows_done() -> None:
    # Before: a robot with nothing left to claim said nothing, so when its "done" was lost
    # the team learnt of the task only from its claim going stale at its death, and did the
    # task again (IPOL, robot3's task4, found by the fuzzer).
    robot3 = Greedy().create(None, "robot3")
    a3 = _Agent("robot3", {"task4": 2.0})
    robot3.claims["task4"] = (9.0, "robot2")  # the last open task is someone else's
    a3.known_done.add("task5")
    robot3.on_planning_step(cast(RobotAgent, a3), 1)
    assert a3.sent == [("claim", {"task": None, "cost": None, "done": ["task5"]})]
    robot2 = Greedy().create(None, "robot2")
    a2 = _Agent("robot2", {"task4": 1.0, "task5": 3.0})
    robot2.on_message(
        cast(RobotAgent, a2),
        Message("claim", "robot3", "robot2", 1.0, {"task": "task5", "cost": 1.0}),
    )
    assert robot2.claims["task5"] == (1.0, "robot3")
    robot2.on_message(
        cast(RobotAgent, a2), Message("claim", "robot3", "robot2", 2.0, a3.sent[0][1])
    )
    assert "task5" in a2.known_done and "task5" not in robot2.claims


def test_one_owner_conflict_is_reported_once_whatever_the_planning_rate() -> None:
    """An overlap that outlasts the grace is one violation, not one per planning step (the
    old check compared the rounded start it recorded with the raw one: at 3 Hz, 1/3 s steps,
    R-I's single overlap was reported seven times)."""
    o = run_scenario(
        WORLDS / "arena-r1" / "r-i.toml",
        strategy="non-adaptive",
        seed=1,
        overrides=[
            "rates.planning_hz=3",
            'faults.latency={kind="fixed", value=2.0}',
            "invariants.grace_per_latency=0",
        ],
    )
    conflicts = o.record["invariant_details"]["owner_conflicts"]
    assert conflicts, "2 s latency must leave two robots on task1 past a fixed 1.5 s grace"
    starts = [(c["task"], c["since_s"]) for c in conflicts]
    assert len(starts) == len(set(starts))


@pytest.mark.parametrize("latency_s", [0.5, 1.0, 2.0])
def test_a_conflict_resolves_within_the_latency_scaled_grace(latency_s: float) -> None:
    """R-I's robots both start for task1; each learns of the other only when its plan
    arrives (L plus jitter), and the loser acts at its next planning step. The conflict is
    longer than L (it is real) and shorter than the grace the invariant allows for that
    latency (1.5 s + 2 × (L + jitter)), so the run keeps a unique owner."""
    lat = f'faults.latency={{kind="fixed", value={latency_s}, jitter_s={latency_s / 2}}}'
    for seed in (1, 2, 3):
        o = run_scenario(
            WORLDS / "arena-r1" / "r-i.toml", strategy="arbr", seed=seed, overrides=[lat]
        )
        d = o.record["invariant_details"]
        assert d["grace_s"] == pytest.approx(1.5 + 2 * 1.5 * latency_s)
        assert latency_s <= d["longest_conflict_s"] <= latency_s * 1.5 + 0.5 + 1e-9
        assert o.record["invariants"]["unique_owner"], d["owner_conflicts"]
        assert o.record["invariants"]["no_duplicate_execution"]


def test_an_owner_conflict_is_a_pair_timed_from_goal_changes() -> None:
    """A and B drive to T from 0 s; B turns away at 0.6 s and C joins at 0.8 s. Two short
    conflicts (0.6 s, then A with C), not one 1.5 s violation; A with C becomes one when
    it outlives the 1.2 s grace, timed from 0.8 s; a robot that dies ends its conflicts."""
    from types import SimpleNamespace

    import simpy

    from desmrta.sim.invariants import Monitor, _check_owners, watch

    events: list[dict[str, Any]] = []
    trace = SimpleNamespace(event=lambda t, kind, **kw: events.append({"t": t, **kw}))
    robots = {rid: SimpleNamespace(id=rid, dead=False, on_goal=None) for rid in "ABC"}
    spec = SimpleNamespace(
        faults=SimpleNamespace(latency=None),
        comms=SimpleNamespace(latency_s=0.0),
        invariants=SimpleNamespace(grace_s=1.2, grace_per_latency=2.0),
    )
    run = SimpleNamespace(spec=spec, robots=list(robots.values()), trace=trace)
    mon = Monitor(stop=simpy.Environment().event())
    watch(cast(Any, run), mon)

    def goal(rid: str, old: str | None, new: str | None, t: float) -> None:
        robots[rid].on_goal(robots[rid], old, new, t)

    goal("A", None, "T", 0.0)
    goal("B", None, "T", 0.0)
    _check_owners(cast(Any, run), mon, 0.5)
    goal("B", "T", "U", 0.6)
    goal("C", None, "T", 0.8)
    for t in (1.0, 1.5):
        _check_owners(cast(Any, run), mon, t)
    assert mon.violations == []
    assert mon.longest_conflict == (pytest.approx(0.7), "T")  # A with C, so far
    _check_owners(cast(Any, run), mon, 2.5)
    assert mon.violations == [{"task": "T", "robots": ["A", "C"], "since_s": 0.8}]
    _check_owners(cast(Any, run), mon, 3.0)  # still going: reported once
    robots["C"].dead = True
    goal("C", "T", None, 3.2)
    assert len(mon.violations) == 1 and len(events) == 1
    assert mon.longest_conflict == (pytest.approx(2.4), "T")
    assert mon.pursuing["T"] == {"A": 0.0}
