"""Randomised fault schedules: every strategy keeps the invariants (``desmrta.study.fuzz``).

Hypothesis draws schedules of message loss, latency (with jitter and reordering), robot
failures (announced or silent, never the whole team), partitions that heal, slow-downs and
people walking back and forth across the robots' paths, on R-II and the IPOL 5-task
ward, and runs each under every built-in strategy. A failure prints the ``desmrta run``
command that replays it. ``DESMRTA_FUZZ_EXAMPLES`` raises the number of schedules; with
the CI variable set the draws are the same on every run (tests/conftest.py).
"""

from __future__ import annotations

import functools
import json
import os
import shlex
import subprocess
import sys
import tomllib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from desmrta.cli.main import cli
from desmrta.study.fuzz import (
    RngSource,
    Schedule,
    Target,
    draw_schedule,
    late_conflicts,
    run_schedule,
    target,
    toml_inline,
    unexcused_duplicates,
)

T = TypeVar("T")
ROOT = Path(__file__).resolve().parents[1]
R2 = ROOT / "worlds" / "arena-r2" / "r-ii.toml"
IPOL5 = ROOT / "worlds" / "ipol" / "a-3-1-5.toml"
STRATEGIES = ("greedy", "non-adaptive", "arbr", "periodic", "event-only")
#: schedules per run of the suite, each run under every strategy (20: about 25 s on one core)
EXAMPLES = int(os.environ.get("DESMRTA_FUZZ_EXAMPLES", "20"))
TEST_PLUGINS = ROOT / "tests" / "plugins_for_tests"


@functools.cache
def _target(path: Path) -> Target:
    return target(path)


class DrawSource:
    """A :class:`desmrta.study.fuzz.Source` over hypothesis' ``draw``, so failures shrink."""

    def __init__(self, draw: Callable[[st.SearchStrategy[Any]], Any]):
        self.draw = draw

    def real(self, low: float, high: float) -> float:
        return float(self.draw(st.floats(low, high, allow_nan=False, allow_infinity=False)))

    def integer(self, low: int, high: int) -> int:
        return int(self.draw(st.integers(low, high)))

    def chance(self, p: float) -> bool:
        return bool(self.draw(st.booleans()))

    def choice(self, options: Any) -> Any:
        return self.draw(st.sampled_from(list(options)))


@st.composite
def cases(draw: Callable[[st.SearchStrategy[Any]], Any]) -> tuple[Target, Schedule]:
    """A scenario (R-II twice as often: its runs are five times cheaper) and a schedule."""
    path = draw(st.sampled_from([R2, R2, IPOL5]))
    tgt = _target(path)
    return tgt, draw_schedule(DrawSource(draw), tgt, STRATEGIES[0])


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(cases())
def test_random_fault_schedules_keep_the_invariants(case: tuple[Target, Schedule]) -> None:
    tgt, schedule = case
    for strategy in STRATEGIES:
        s = replace(schedule, strategy=strategy)
        result = run_schedule(tgt, s)
        note(f"{strategy}: {result.record['invariants']}")
        if result.violations:
            command = s.command(tgt)
            print(f"reproduce with: {command}")
            pytest.fail(f"{', '.join(result.violations)}; reproduce with: {command}")


# -- schedules -----------------------------------------------------------------------------------


def _tiny_target() -> Target:
    return Target(R2, ("robot1", "robot2", "robot3"), 20.0, (((1.0, 2.0), (3.0, 2.0)),))


def test_the_same_seed_draws_the_same_schedules() -> None:
    tgt = _tiny_target()

    def draws(seed: int) -> list[Schedule]:
        src = RngSource(np.random.default_rng(seed))
        return [draw_schedule(src, tgt, "greedy") for _ in range(20)]

    assert draws(4) == draws(4)
    assert draws(4) != draws(5)


def test_schedules_never_kill_the_whole_team_and_stay_in_range() -> None:
    tgt = _tiny_target()
    src = RngSource(np.random.default_rng(0))
    for _ in range(300):
        s = draw_schedule(src, tgt, "greedy")
        assert len({f["robot"] for f in s.robot_failures}) == len(s.robot_failures) < 3
        assert len({d["robot"] for d in s.slowdowns}) == len(s.slowdowns)
        assert all(0.5 <= d["speed_factor"] <= 1.0 for d in s.slowdowns)
        assert 0.0 <= s.loss_probability <= 0.3
        for p in s.partitions:
            assert p["from_s"] < p["to_s"] and all(p["groups"])
            assert sorted(r for g in p["groups"] for r in g) == list(tgt.robots)
        if s.latency and s.latency["kind"] == "uniform":
            assert s.latency["low"] <= s.latency["high"]


def test_a_schedule_round_trips_through_its_command() -> None:
    tgt = _target(R2)
    src = RngSource(np.random.default_rng(3))
    while not (s := draw_schedule(src, tgt, "greedy")).walkers or not s.latency:
        pass
    args = shlex.split(s.command(tgt))
    assert args[:6] == ["desmrta", "run", str(R2), "--strategy", "greedy", "--seed"]
    result = CliRunner().invoke(cli, [*args[1:], "--json"])
    assert result.exit_code == 0, result.output
    record = json.loads(result.stdout)
    assert record["invariants"] == run_schedule(tgt, s).record["invariants"]
    assert record["seed"] == s.seed


@pytest.mark.parametrize(
    "value",
    [
        {"kind": "uniform", "low": 0.1, "high": 0.5, "reorder": False},
        [{"groups": [["a"], ["b", "c"]], "from_s": 1.0, "to_s": 2}],
        ['say "hi"\\', 3, True, [1.5, 2.0]],
    ],
)
def test_toml_inline_is_toml(value: Any) -> None:
    assert tomllib.loads(f"v = {toml_inline(value)}")["v"] == value


# -- the oracle ----------------------------------------------------------------------------------


def _go(t: float, robot: str, task: str) -> dict[str, Any]:
    return {"t": t, "kind": "go", "robot": robot, "task": task}


def _done(t: float, robot: str, task: str, *, again: bool = False) -> dict[str, Any]:
    return {"t": t, "kind": "task_redone" if again else "task_done", "robot": robot, "task": task}


CUT = [(5.0, 25.0, [["r1"], ["r2"]])]


def test_a_conflict_inside_a_partition_is_excused_until_the_settle_time_after_the_heal() -> None:
    trace = [_go(0, "r1", "t1"), _go(10, "r2", "t1"), _done(27, "r1", "t1")]
    assert late_conflicts(trace, CUT, grace_s=1.5, settle_s=3.0) == []
    late = [_go(0, "r1", "t1"), _go(10, "r2", "t1"), _done(28.5, "r1", "t1")]
    assert late_conflicts(late, CUT, grace_s=1.5, settle_s=3.0) == [
        {"task": "t1", "robots": ["r1", "r2"], "since_s": 10}
    ]
    outside = [_go(0, "r1", "t1"), _go(30, "r2", "t1"), _done(31.6, "r1", "t1")]
    assert late_conflicts(outside, CUT, grace_s=1.5, settle_s=3.0) != []
    assert late_conflicts([*outside[:2], _done(31.4, "r1", "t1")], CUT, 1.5, 3.0) == []


def test_a_task_done_twice_is_excused_only_when_the_news_could_not_arrive() -> None:
    done_cut_off = [_done(10, "r1", "t1"), _done(26, "r2", "t1", again=True)]
    assert unexcused_duplicates(done_cut_off, CUT, settle_s=3.0) == []  # 1 s after the heal
    redone_late = [_done(10, "r1", "t1"), _done(40, "r2", "t1", again=True)]
    assert unexcused_duplicates(redone_late, CUT, settle_s=3.0) != []
    died = {"t": 24.0, "kind": "robot_failed", "robot": "r1", "mode": "silent"}
    assert unexcused_duplicates([redone_late[0], died, redone_late[1]], CUT, 3.0) == []
    no_cut = [_done(10, "r1", "t1"), _done(20, "r2", "t1", again=True)]
    assert unexcused_duplicates(no_cut, [], settle_s=3.0) != []


# -- the command ---------------------------------------------------------------------------------


def test_fuzz_command_passes_quietly_when_every_invariant_holds() -> None:
    result = CliRunner().invoke(
        cli, ["fuzz", str(R2), "--strategy", "greedy", "--examples", "2", "--seed", "1"]
    )
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert result.stderr == "fuzz: 2 schedule(s) × 1 strategy = 2 runs, 0 failed (seed 1)\n"


def test_fuzz_command_prints_a_reproducer_per_failure_and_exits_1() -> None:
    env = dict(os.environ, DESMRTA_PLUGINS="selfish_strategy")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(TEST_PLUGINS), env.get("PYTHONPATH")) if p)
    args = ["fuzz", str(R2), "--strategy", "selfish", "--examples", "2", "--seed", "1"]
    proc = subprocess.run(
        [sys.executable, "-m", "desmrta", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stdout.splitlines()
    assert lines and all(line.startswith("FAIL unique_owner") for line in lines)
    assert proc.stderr.endswith(f"= 2 runs, {len(lines)} failed (seed 1)\n")
    command = shlex.split(lines[0].split(": ", 1)[1])
    assert command[:5] == ["desmrta", "run", str(R2), "--strategy", "selfish"]
    replay = subprocess.run(
        [sys.executable, "-m", "desmrta", *command[1:], "--json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert replay.returncode == 0, replay.stderr
    assert json.loads(replay.stdout)["invariants"]["unique_owner"] is False
