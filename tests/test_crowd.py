"""Ground-truth people: piecewise-linear trajectories evaluated for the whole crowd at once."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from desmrta.interfaces import Trajectory
from desmrta.people.crowd import Crowd


def _traj(pid: str, t: list[float], xy: list[list[float]], **kw: float) -> Trajectory:
    return Trajectory(pid, np.array(t, dtype=float), np.array(xy, dtype=float), **kw)


# walks (0, 0) → (4, 0) in [2, 6] s, pauses there until 8 s, then walks to (4, 3) by 11 s
WALKER = _traj("walker", [2.0, 6.0, 8.0, 11.0], [[0, 0], [4, 0], [4, 0], [4, 3]])


def test_positions_between_knots_are_linear() -> None:
    crowd = Crowd([WALKER])
    xy = crowd.positions_at(np.array([3.0, 4.5, 6.0, 7.0, 9.5, 11.0]))
    np.testing.assert_allclose(
        xy[:, 0], [[1.0, 0.0], [2.5, 0.0], [4.0, 0.0], [4.0, 0.0], [4.0, 1.5], [4.0, 3.0]]
    )


def test_positions_outside_the_knots_hold_the_ends() -> None:
    crowd = Crowd([WALKER])
    xy = crowd.positions_at(np.array([-100.0, 0.0, 2.0, 11.0, 12.0, 1e6]))
    np.testing.assert_allclose(
        xy[:, 0], [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [4.0, 3.0], [4.0, 3.0], [4.0, 3.0]]
    )


def test_velocities_are_the_slope_of_the_segment_in_use() -> None:
    crowd = Crowd([WALKER])
    v = crowd.velocities_at(np.array([0.0, 2.0, 3.0, 6.0, 7.0, 8.0, 10.0, 11.0, 20.0]))[:, 0]
    expected = [
        [0.0, 0.0],  # before the start: standing
        [1.0, 0.0],  # at a knot: the segment that begins there
        [1.0, 0.0],
        [0.0, 0.0],  # the pause
        [0.0, 0.0],
        [0.0, 1.0],
        [0.0, 1.0],
        [0.0, 0.0],  # at the last knot and after: standing
        [0.0, 0.0],
    ]
    np.testing.assert_allclose(v, expected)


def test_single_knot_trajectory_stands_still() -> None:
    crowd = Crowd([_traj("statue", [5.0], [[1.5, -2.0]])])
    times = np.array([-1.0, 5.0, 7.0])
    np.testing.assert_allclose(crowd.positions_at(times)[:, 0], [[1.5, -2.0]] * 3)
    np.testing.assert_allclose(crowd.velocities_at(times)[:, 0], np.zeros((3, 2)))


def test_absent_people_are_nan_and_still() -> None:
    visitor = _traj("visitor", [0.0, 10.0], [[0, 0], [10, 0]], t_enter=2.0, t_exit=5.0)
    crowd = Crowd([visitor, WALKER])
    times = np.array([1.0, 2.0, 3.0, 5.0, 6.0])
    xy = crowd.positions_at(times)
    v = crowd.velocities_at(times)
    absent = np.array([True, False, False, False, True])
    assert np.all(np.isnan(xy[absent, 0]))
    np.testing.assert_allclose(xy[~absent, 0], [[2.0, 0.0], [3.0, 0.0], [5.0, 0.0]])
    np.testing.assert_allclose(v[absent, 0], 0.0)
    np.testing.assert_allclose(v[~absent, 0], [[1.0, 0.0]] * 3)
    # the other person is unaffected
    assert not np.isnan(xy[:, 1]).any()
    np.testing.assert_allclose(xy[3, 1], [3.0, 0.0])


def test_positions_reuses_the_last_answer() -> None:
    crowd = Crowd([WALKER, _traj("b", [0.0, 1.0], [[0, 0], [0, 1]])])
    first = crowd.positions(4.0)
    np.testing.assert_allclose(first, [[2.0, 0.0], [0.0, 1.0]])
    assert crowd.positions(4.0) is first
    np.testing.assert_allclose(crowd.positions(9.5), [[4.0, 1.5], [0.0, 1.0]])


def test_empty_crowd() -> None:
    crowd = Crowd([])
    assert crowd.n == 0
    assert crowd.positions_at(np.array([0.0, 1.0])).shape == (2, 0, 2)
    assert crowd.velocities_at(np.array([0.0, 1.0])).shape == (2, 0, 2)
    assert crowd.positions(3.0).shape == (0, 2)


# -- the vectorised evaluation equals one np.interp per person ------------------------------


@st.composite
def _trajectory(draw: st.DrawFn, pid: str) -> Trajectory:
    n = draw(st.integers(1, 8))
    t0 = draw(st.floats(-50.0, 50.0))
    steps = draw(st.lists(st.floats(0.01, 20.0), min_size=n - 1, max_size=n - 1))
    t = t0 + np.concatenate(([0.0], np.cumsum(steps)))
    xy = draw(
        st.lists(
            st.tuples(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0)), min_size=n, max_size=n
        )
    )
    return Trajectory(pid, t, np.array(xy, dtype=float))


@st.composite
def _crowd_and_times(draw: st.DrawFn) -> tuple[list[Trajectory], np.ndarray]:
    people = [draw(_trajectory(f"h{i}")) for i in range(draw(st.integers(1, 6)))]
    knots = np.concatenate([p.t for p in people])
    lo, hi = float(knots.min()) - 10.0, float(knots.max()) + 10.0
    times = draw(
        st.lists(st.one_of(st.floats(lo, hi), st.sampled_from(knots.tolist())), max_size=20)
    )
    return people, np.array(times, dtype=float)


def _reference_velocity(p: Trajectory, t: float) -> np.ndarray:
    if not p.t[0] <= t < p.t[-1]:
        return np.zeros(2)
    k = int(np.searchsorted(p.t, t, side="right")) - 1
    return (p.xy[k + 1] - p.xy[k]) / (p.t[k + 1] - p.t[k])


@settings(max_examples=150, deadline=None)
@given(_crowd_and_times())
def test_crowd_equals_per_person_interp(case: tuple[list[Trajectory], np.ndarray]) -> None:
    people, times = case
    crowd = Crowd(people)
    xy = crowd.positions_at(times)
    v = crowd.velocities_at(times)
    assert xy.shape == v.shape == (len(times), len(people), 2)
    for h, p in enumerate(people):
        expected = np.column_stack(
            (np.interp(times, p.t, p.xy[:, 0]), np.interp(times, p.t, p.xy[:, 1]))
        )
        np.testing.assert_allclose(xy[:, h], expected, rtol=1e-9, atol=1e-7)
        for i, t in enumerate(times):
            # the velocity jumps at knots: compare only where the time is clearly on one side
            if np.min(np.abs(p.t - t)) > 1e-6 or t in p.t:
                np.testing.assert_allclose(v[i, h], _reference_velocity(p, t), rtol=1e-7, atol=1e-6)


@pytest.mark.parametrize("n_people", [1, 3, 40])
def test_many_people_with_different_knot_counts(n_people: int) -> None:
    rng = np.random.default_rng(n_people)
    people = []
    for h in range(n_people):
        n = int(rng.integers(1, 12))
        t = np.sort(rng.uniform(0.0, 600.0, n))
        people.append(Trajectory(f"h{h}", t, rng.uniform(-20.0, 20.0, (n, 2))))
    times = np.linspace(-5.0, 605.0, 500)
    xy = Crowd(people).positions_at(times)
    for h, p in enumerate(people):
        np.testing.assert_allclose(xy[:, h, 0], np.interp(times, p.t, p.xy[:, 0]), atol=1e-8)
        np.testing.assert_allclose(xy[:, h, 1], np.interp(times, p.t, p.xy[:, 1]), atol=1e-8)
