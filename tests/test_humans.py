"""The ``scripted`` human motion model: knots of the W, S and A dynamics."""

from __future__ import annotations

import signal
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from types import FrameType
from typing import Literal

import numpy as np
import pytest
from desmrta_builtins.humans import ScriptedHumans, draw, route_knots
from shapely.geometry import box

from desmrta.interfaces import HumanContext, ResolvedHuman, Trajectory
from desmrta.people.crowd import Crowd
from desmrta.rng import Streams
from desmrta.spec.model import Distribution, HumanSpec
from desmrta.spec.world import World

XY = tuple[float, float]
ROUTE: tuple[XY, ...] = ((0.0, 0.0), (3.0, 0.0), (3.0, 4.0))  # legs of 3 m and 4 m


def _walk(
    route: Sequence[XY] = ROUTE,
    speed: float = 1.0,
    pauses: Sequence[float] = (),
    start: float = 0.0,
    *,
    back_and_forth: bool = False,
    cycles: int = 0,
    until: float = 600.0,
) -> tuple[np.ndarray, np.ndarray]:
    return route_knots(
        route, speed, pauses, start, back_and_forth=back_and_forth, cycles=cycles, until_s=until
    )


@contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """Fail instead of hanging (route generation used to loop forever on a still route)."""

    def alarm(signum: int, frame: FrameType | None) -> None:
        raise TimeoutError(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


# -- W and S: walk once, then stand -------------------------------------------------------


def test_w_walks_the_route_once_then_stands() -> None:
    t, xy = _walk()
    np.testing.assert_allclose(t, [0.0, 3.0, 7.0])
    np.testing.assert_allclose(xy, ROUTE)
    crowd = Crowd([Trajectory("h", t, xy)])
    xy_mid = crowd.positions_at(np.array([1.5, 5.0]))[:, 0]
    np.testing.assert_allclose(xy_mid, [[1.5, 0.0], [3.0, 2.0]])
    # standing at the end for ever after, still
    np.testing.assert_allclose(crowd.positions_at(np.array([7.0, 100.0]))[:, 0], [[3, 4]] * 2)
    np.testing.assert_allclose(crowd.velocities_at(np.array([8.0, 100.0]))[:, 0], 0.0)


def test_speed_scales_the_times() -> None:
    t, xy = _walk(speed=0.5)
    np.testing.assert_allclose(t, [0.0, 6.0, 14.0])
    np.testing.assert_allclose(xy, ROUTE)
    fast, _ = _walk(speed=1.3)
    np.testing.assert_allclose(fast, [0.0, 3.0 / 1.3, 7.0 / 1.3])


def test_start_delay_stands_at_the_start_first() -> None:
    t, xy = _walk(start=2.5)
    np.testing.assert_allclose(t, [0.0, 2.5, 5.5, 9.5])
    np.testing.assert_allclose(xy, [ROUTE[0], ROUTE[0], ROUTE[1], ROUTE[2]])
    v = Crowd([Trajectory("h", t, xy)]).velocities_at(np.array([1.0, 3.0]))[:, 0]
    np.testing.assert_allclose(v, [[0.0, 0.0], [1.0, 0.0]])


def test_pauses_add_time_at_their_waypoints() -> None:
    t, xy = _walk(pauses=(0.0, 5.0, 2.0), start=1.0)
    # start 1 s, arrive at route[1] at 4 s, leave at 9 s, arrive at route[2] at 13 s, 2 s more
    np.testing.assert_allclose(t, [0.0, 1.0, 4.0, 9.0, 13.0, 15.0])
    np.testing.assert_allclose(xy, [ROUTE[0], ROUTE[0], ROUTE[1], ROUTE[1], ROUTE[2], ROUTE[2]])
    crowd = Crowd([Trajectory("h", t, xy)])
    np.testing.assert_allclose(crowd.positions_at(np.array([6.0]))[0, 0], ROUTE[1])
    np.testing.assert_allclose(crowd.velocities_at(np.array([6.0, 10.0]))[:, 0], [[0, 0], [0, 1]])


def test_a_single_point_route_stands_from_the_start() -> None:
    t, xy = _walk(route=[(2.0, 1.0)], start=4.0)
    np.testing.assert_allclose(xy, [[2.0, 1.0]] * len(t))
    t0, xy0 = _walk(route=[(2.0, 1.0)])
    np.testing.assert_allclose(t0, [0.0])
    np.testing.assert_allclose(xy0, [[2.0, 1.0]])


# -- A: back and forth --------------------------------------------------------------------


def test_a_makes_cycles_legs() -> None:
    across = ((0.0, 0.0), (0.0, 2.0))
    t, xy = _walk(route=across, back_and_forth=True, cycles=3)
    np.testing.assert_allclose(t, [0.0, 2.0, 4.0, 6.0])
    np.testing.assert_allclose(xy, [across[0], across[1], across[0], across[1]])


def test_a_counts_legs_not_passes_on_a_longer_route() -> None:
    t, xy = _walk(back_and_forth=True, cycles=3)
    # out along both legs, then one leg back
    np.testing.assert_allclose(t, [0.0, 3.0, 7.0, 11.0])
    np.testing.assert_allclose(xy, [ROUTE[0], ROUTE[1], ROUTE[2], ROUTE[1]])


def test_a_without_cycles_walks_past_the_time_limit() -> None:
    across = ((0.0, 0.0), (0.0, 2.0))
    t, xy = _walk(route=across, speed=1.0, start=1.0, back_and_forth=True, until=9.0)
    np.testing.assert_allclose(t, [0.0, 1.0, 3.0, 5.0, 7.0, 9.0, 11.0])
    np.testing.assert_allclose(xy[:, 1], [0.0, 0.0, 2.0, 0.0, 2.0, 0.0, 2.0])
    assert t[-1] > 9.0  # so the person is still walking at the time limit


def test_a_pauses_at_both_ends() -> None:
    across = ((0.0, 0.0), (0.0, 2.0))
    t, xy = _walk(route=across, pauses=(1.0, 2.0), back_and_forth=True, cycles=2)
    # the first waypoint's pause also holds at the start, before the first crossing
    np.testing.assert_allclose(t, [0.0, 1.0, 3.0, 5.0, 7.0, 8.0])
    np.testing.assert_allclose(xy[:, 1], [0.0, 0.0, 2.0, 2.0, 0.0, 0.0])


def test_w_pause_at_first_waypoint_delays_the_walk() -> None:
    across = ((0.0, 0.0), (0.0, 2.0))
    t, xy = _walk(route=across, speed=1.0, start=1.0, pauses=(1.5,))
    np.testing.assert_allclose(t, [0.0, 1.0, 2.5, 4.5])
    np.testing.assert_allclose(xy[:, 1], [0.0, 0.0, 0.0, 2.0])


def test_a_on_a_still_route_terminates() -> None:
    with _time_limit(2.0):
        t, xy = _walk(route=((1.0, 1.0), (1.0, 1.0)), back_and_forth=True, until=600.0)
    np.testing.assert_allclose(xy, [[1.0, 1.0]] * len(t))
    assert len(t) < 10


# -- the model: a per-person stream draws speed and delay ---------------------------------


def _resolved(
    pid: str,
    speed_mps: float | tuple[float, float] = 1.0,
    start_delay_s: Distribution | None = None,
) -> ResolvedHuman:
    spec = HumanSpec(
        id=pid, route=ROUTE, speed_mps=speed_mps, start_delay_s=start_delay_s or Distribution()
    )
    return ResolvedHuman(spec, ROUTE, f"humans[{pid}]")


def _ctx(seed: int) -> HumanContext:
    free = box(-1.0, -1.0, 5.0, 5.0)
    world = World("room", Path("."), free, free.boundary)
    return HumanContext(
        world=world,
        rng=np.random.default_rng(0),
        time_limit_s=600.0,
        scenario_dir=Path("."),
        scenario_file=Path("scenario.toml"),
        streams=Streams(seed),
    )


def test_scripted_draws_delay_and_speed_per_person() -> None:
    humans = [
        _resolved("a", speed_mps=(0.6, 1.3), start_delay_s=Distribution("uniform", low=0, high=10)),
        _resolved("b", speed_mps=0.8, start_delay_s=Distribution("fixed", value=3.0)),
    ]
    trajs = ScriptedHumans().trajectories(humans, _ctx(7))
    a, b = trajs
    assert [tr.id for tr in trajs] == ["a", "b"]
    delay_a = a.t[1]
    assert 0.0 < delay_a < 10.0
    speed_a = 3.0 / (a.t[2] - a.t[1])
    assert 0.6 <= speed_a <= 1.3
    np.testing.assert_allclose(b.t, [0.0, 3.0, 3.0 + 3.0 / 0.8, 3.0 + 7.0 / 0.8])
    # the same seed gives the same draws; adding a person never changes another's draw
    again = ScriptedHumans().trajectories([_resolved("c"), *humans], _ctx(7))
    np.testing.assert_array_equal(again[1].t, a.t)
    other_seed = ScriptedHumans().trajectories(humans, _ctx(8))
    assert other_seed[0].t[1] != delay_a


def test_draw() -> None:
    rng = np.random.default_rng(1)
    assert draw(2.5, rng) == 2.5
    assert draw(Distribution("fixed", value=4.0), rng) == 4.0
    uniform = [draw((1.0, 2.0), rng) for _ in range(200)]
    assert min(uniform) >= 1.0 and max(uniform) <= 2.0 and np.std(uniform) > 0.2
    normal = [draw(Distribution("normal", mean=0.5, std=1.0), rng) for _ in range(200)]
    assert min(normal) == 0.0  # clipped, not negative
    assert np.mean(normal) > 0.5


@pytest.mark.parametrize("dynamics", ["W", "S"])
def test_w_and_s_do_not_alternate(dynamics: Literal["W", "S"]) -> None:
    spec = replace(_resolved("h").spec, dynamics=dynamics, start_delay_s=Distribution("fixed"))
    (traj,) = ScriptedHumans().trajectories([ResolvedHuman(spec, ROUTE, "h")], _ctx(1))
    np.testing.assert_allclose(traj.t, [0.0, 3.0, 7.0])
    np.testing.assert_allclose(traj.xy, ROUTE)
