"""A robot's analytic motion and its motion process, driven in a bare SimPy environment."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import simpy
from hypothesis import given, settings
from hypothesis import strategies as st

from desmrta.sim.robot import Robot, motion_process

SPEED = 0.5
# 3 m along x, then 4 m along y: 7 m, 14 s at 0.5 m/s
PATH = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
LENGTH = 7.0


class _Driven:
    """A robot with its motion process, recording arrivals."""

    def __init__(self, env: simpy.Environment, path: np.ndarray = PATH, goal: str = "T"):
        self.env = env
        self.robot = Robot("r1", 0, (float(path[0, 0]), float(path[0, 1])), 0.0, SPEED)
        self.arrivals: list[tuple[float, str | None]] = []
        self.robot.proc = env.process(motion_process(env, self.robot, self._arrived))
        self.robot.follow(env.now, path, goal)

    def _arrived(self, robot: Robot, goal: str | None) -> None:
        self.arrivals.append((self.env.now, goal))

    def run(self, until: float) -> None:
        self.env.run(until=until)


def _on_path(s: float, path: np.ndarray = PATH) -> np.ndarray:
    """The point at arc length ``s`` along ``path``."""
    for p, q in itertools.pairwise(path):
        seg = float(np.hypot(*(q - p)))
        if s <= seg:
            return p + (q - p) * (s / seg)
        s -= seg
    return path[-1]


def test_arrives_after_length_over_speed(env: simpy.Environment) -> None:
    d = _Driven(env)
    assert d.robot.length == pytest.approx(LENGTH)
    assert d.robot.time_to_goal() == pytest.approx(LENGTH / SPEED)
    d.run(until=3.0)
    assert d.robot.position(3.0) == pytest.approx((1.5, 0.0))
    assert d.robot.heading(3.0) == pytest.approx(0.0)
    assert d.robot.position(8.0) == pytest.approx((3.0, 1.0))
    assert d.robot.heading(8.0) == pytest.approx(math.pi / 2)
    d.run(until=30.0)
    assert d.arrivals == [(pytest.approx(14.0), "T")]
    assert d.robot.distance_m == pytest.approx(LENGTH)
    assert d.robot.position(30.0) == pytest.approx((3.0, 4.0))
    assert not d.robot.moving and d.robot.goal is None
    assert d.robot.heading(30.0) == pytest.approx(math.pi / 2)  # the last one, once still
    assert d.robot.waiting_time_s == 0.0 and d.robot.halt_time_s == 0.0


def test_stop_and_resume(env: simpy.Environment) -> None:
    d = _Driven(env)
    d.run(until=2.0)
    d.robot.set_stopped(2.0, True)
    d.run(until=5.0)
    assert d.robot.position(5.0) == pytest.approx((1.0, 0.0))
    assert not d.robot.moving and d.robot.stopped
    assert d.arrivals == []
    d.robot.set_stopped(5.0, False)
    d.run(until=30.0)
    assert d.arrivals == [(pytest.approx(17.0), "T")]
    assert d.robot.waiting_time_s == pytest.approx(3.0)
    assert d.robot.stops == 1
    assert d.robot.distance_m == pytest.approx(LENGTH)


def test_halt_and_clear(env: simpy.Environment) -> None:
    d = _Driven(env)
    d.run(until=4.0)
    d.robot.set_halted(4.0, True)
    d.robot.set_halted(4.0, True)  # no change: not a second halt
    d.run(until=6.0)
    assert d.robot.position(6.0) == pytest.approx((2.0, 0.0))
    d.robot.set_halted(6.0, False)
    d.run(until=30.0)
    assert d.arrivals == [(pytest.approx(16.0), "T")]
    assert d.robot.halts == 1
    assert d.robot.halt_time_s == pytest.approx(2.0)
    assert d.robot.waiting_time_s == 0.0


def test_reroute_midway(env: simpy.Environment) -> None:
    d = _Driven(env)
    d.run(until=4.0)
    here = d.robot.position(4.0)
    assert here == pytest.approx((2.0, 0.0))
    d.robot.follow(4.0, np.array([here, (2.0, -3.0)]), "U")
    d.run(until=30.0)
    assert d.arrivals == [(pytest.approx(10.0), "U")]  # never at T
    assert d.robot.distance_m == pytest.approx(2.0 + 3.0)
    assert d.robot.position(30.0) == pytest.approx((2.0, -3.0))


def test_waiting_counts_only_while_stopped_with_a_goal(env: simpy.Environment) -> None:
    d = _Driven(env)
    d.run(until=2.0)
    d.robot.set_stopped(2.0, True)
    d.run(until=4.5)
    d.robot.clear(4.5)  # stopped, but no goal any more
    d.run(until=20.0)
    assert d.robot.waiting_time_s == pytest.approx(2.5)
    assert d.robot.distance_m == pytest.approx(1.0)
    assert d.arrivals == []
    # stopped without a goal, then given one while still stopped: waiting starts again
    d.robot.follow(20.0, np.array([d.robot.position(20.0), (1.0, 1.0)]), "V")
    d.run(until=21.0)
    d.robot.set_stopped(21.0, False)
    d.run(until=30.0)
    assert d.robot.waiting_time_s == pytest.approx(3.5)
    assert d.arrivals == [(pytest.approx(23.0), "V")]
    assert d.robot.distance_m == pytest.approx(2.0)


@pytest.mark.parametrize("command", ["stop", "halt"])
def test_a_command_at_the_arrival_instant_still_arrives(
    env: simpy.Environment, command: str
) -> None:
    # 1 m at 0.5 m/s: the arrival timeout is due at 2 s, the very instant of the command;
    # the robot used to freeze at the end of its path without ever arriving
    d = _Driven(env, np.array([[0.0, 0.0], [1.0, 0.0]]))
    d.run(until=2.0)
    if command == "stop":
        d.robot.set_stopped(2.0, True)
    else:
        d.robot.set_halted(2.0, True)
    d.run(until=3.0)
    assert d.arrivals == [(pytest.approx(2.0), "T")]
    assert d.robot.goal is None
    assert d.robot.distance_m == pytest.approx(1.0)


def test_trajectory_reproduces_the_analytic_motion(env: simpy.Environment) -> None:
    d = _Driven(env)
    d.run(until=5.0)
    d.robot.set_stopped(5.0, True)
    d.run(until=7.0)
    d.robot.set_stopped(7.0, False)
    d.run(until=30.0)
    times = np.linspace(0.0, 20.0, 401)
    xy, moving, _holding = d.robot.trajectory(times)
    # moving 0–5 s and 7–16 s
    active = np.clip(times, 0, 5) + np.clip(times - 7.0, 0, None)
    expected = np.array([_on_path(SPEED * a) for a in np.minimum(active, LENGTH / SPEED)])
    np.testing.assert_allclose(xy, expected, atol=1e-9)
    np.testing.assert_array_equal(moving, ((times < 5.0) | (times >= 7.0)) & (times < 16.0))


# -- any sequence of commands -------------------------------------------------------------


_COMMANDS = st.lists(
    st.tuples(st.floats(0.05, 25.0), st.sampled_from(["stop", "resume", "halt", "unhalt"])),
    max_size=12,
    unique_by=lambda c: round(c[0], 3),
)


def _reference(commands: list[tuple[float, str]]) -> dict[str, object]:
    """Arrival time, waiting and halt time, and the moving intervals, by bookkeeping alone."""
    need = LENGTH / SPEED
    t, done = 0.0, 0.0
    stopped = halted = False
    waiting = halting = 0.0
    intervals: list[tuple[float, float]] = []
    for tc, kind in [*sorted(commands), (math.inf, "end")]:
        if not (stopped or halted):
            end = min(tc, t + (need - done))
            intervals.append((t, end))
            done += end - t
            if done >= need - 1e-12:
                return {"arrival": end, "waiting": waiting, "halt": halting, "moving": intervals}
        elif stopped:  # a strategy's stop takes precedence over a safety halt during it
            waiting += tc - t
        else:
            halting += tc - t
        t = tc
        stopped = {"stop": True, "resume": False}.get(kind, stopped)
        halted = {"halt": True, "unhalt": False}.get(kind, halted)
    raise AssertionError("unreachable: the last command resumes everything")


@settings(max_examples=60, deadline=None)
@given(_COMMANDS)
def test_any_command_sequence(commands: list[tuple[float, str]]) -> None:
    commands = [*commands, (26.0, "resume"), (26.5, "unhalt")]
    env = simpy.Environment()
    d = _Driven(env)
    for tc, kind in sorted(commands):
        d.run(until=tc)
        if d.robot.goal is None:
            break
        if kind in ("stop", "resume"):
            d.robot.set_stopped(tc, kind == "stop")
        else:
            d.robot.set_halted(tc, kind == "halt")
    d.run(until=200.0)
    ref = _reference(commands)
    assert len(d.arrivals) == 1
    assert d.arrivals[0][0] == pytest.approx(ref["arrival"], abs=1e-9)
    assert d.robot.distance_m == pytest.approx(LENGTH, abs=1e-9)
    assert d.robot.waiting_time_s == pytest.approx(ref["waiting"], abs=1e-9)
    assert d.robot.halt_time_s == pytest.approx(ref["halt"], abs=1e-9)

    intervals = ref["moving"]
    assert isinstance(intervals, list)
    times = np.linspace(0.0, 60.0, 1201) + 0.0123
    active = sum(np.clip(times, a, b) - a for a, b in intervals)
    expected = np.array([_on_path(SPEED * a) for a in active])
    xy, moving, _holding = d.robot.trajectory(times)
    np.testing.assert_allclose(xy, expected, atol=1e-9)
    expected_moving = np.zeros(len(times), dtype=bool)
    for a, b in intervals:
        expected_moving |= (times >= a) & (times < b)
    np.testing.assert_array_equal(moving, expected_moving)


def test_a_driven_robot_counts_as_moving_only_with_a_velocity() -> None:
    """The metrics' moving flag (SPEC §9) is motion, not intent: a driven robot its
    strategy sets going again holds no velocity until its planner's next tick, and a
    metric sample between the two (A W-2-2-1 run's ARBR resume at 20.0 s, the planner's
    tick 1.4e-14 s later) must not count a robot at rest as moving."""
    robot = Robot("r1", 0, (0.0, 0.0), 0.0, SPEED)
    robot.driven = True
    robot.follow(0.0, PATH, "T")
    robot.drive(0.0, (0.5, 0.0))
    robot.set_stopped(1.0, True)
    robot.set_stopped(2.0, False)  # going, not yet moving
    assert robot.moving and not robot.in_motion
    robot.drive(2.0 + 1.4e-14, (0.5, 0.0))
    assert robot.in_motion
    robot.set_stopped(3.0, True)  # a last knot: the log interpolates between knots
    xy, moving, _ = robot.trajectory(np.array([0.5, 1.5, 2.0, 2.5]))
    assert moving.tolist() == [True, False, False, True]
    np.testing.assert_allclose(xy[:, 0], [0.25, 0.5, 0.5, 0.75])
