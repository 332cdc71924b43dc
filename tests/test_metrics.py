"""M1–M5 (SPEC §9) and the ground-truth costmap they are computed from (the ROS proxemic
layer's rule: A = 77, σ² = 0.25 m², cutoff 10, velocity factor 5)."""

from __future__ import annotations

import math
from typing import cast

import numpy as np
import pytest
from desmrta_builtins.metrics import PaperMetrics
from desmrta_builtins.social_cost import ElongatedShape, IsotropicShape

from desmrta.interfaces import MetricInputs, SocialCostShape
from desmrta.people.social import costmap_values

A = 77.0
SIGMA = 0.5
CUTOFF = 10.0
# the shapes are frozen dataclasses: read-only ``amplitude``, which the protocol's plain
# attribute does not admit for mypy
ISOTROPIC = cast(SocialCostShape, IsotropicShape(A, SIGMA, CUTOFF, 5.0))
XS = np.round(np.arange(-30, 31) * 0.1, 10)  # a pass along x from -3 m to 3 m, 0.1 m a step


def _inputs(
    robot_xy: np.ndarray,
    moving: np.ndarray,
    human_xy: np.ndarray,
    human_vel: np.ndarray | None = None,
    shape: SocialCostShape = ISOTROPIC,
    holding: np.ndarray | None = None,
) -> MetricInputs:
    n_r, n_t = robot_xy.shape[:2]
    return MetricInputs(
        t=np.linspace(0.0, 0.1 * (n_t - 1), n_t),
        robot_ids=tuple(f"r{i}" for i in range(n_r)),
        robot_xy=robot_xy,
        robot_moving=moving,
        human_ids=tuple(f"h{i}" for i in range(human_xy.shape[1])),
        human_xy=human_xy,
        human_vel=np.zeros_like(human_xy) if human_vel is None else human_vel,
        social_cost=shape,
        distance_m=np.full(n_r, 6.0),
        mission_time_s=42.5,
        finished=True,
        robot_holding=holding,
    )


def _pass(y: float) -> np.ndarray:
    """(T, 2): a robot driving along the line at height ``y``."""
    return np.column_stack((XS, np.full(len(XS), y)))


def _static(*people: tuple[float, float]) -> np.ndarray:
    """(T, H, 2): people standing still for the whole pass."""
    return np.broadcast_to(np.array(people, dtype=float), (len(XS), len(people), 2)).copy()


def _cost(r2: np.ndarray) -> np.ndarray:
    """A standing person's costmap value at squared distance ``r2``: whole units, 0 below
    the cutoff."""
    v = A * np.exp(-0.5 * r2 / SIGMA**2)
    return np.where(v >= CUTOFF, np.floor(v), 0.0)


#: the radius of a standing person's social area: A·exp(−r²/2σ²) = cutoff
RADIUS = math.sqrt(-2 * SIGMA**2 * math.log(CUTOFF / A))


def test_the_social_area_of_a_standing_person_is_1_01_m() -> None:
    assert pytest.approx(1.0102, abs=1e-4) == RADIUS
    r = np.linspace(0.0, 2.0, 2001)
    points = np.column_stack((r, np.zeros_like(r)))
    vals = costmap_values(ISOTROPIC, points, np.zeros((1, 2)), np.zeros((1, 2)))
    inside = r[vals >= CUTOFF]
    assert inside.max() == pytest.approx(1.01, rel=0.01)
    assert vals[0] == 77.0
    assert set(np.unique(vals)) <= {0.0, *map(float, range(10, 78))}


def test_one_robot_passing_a_static_person() -> None:
    d = 0.4
    inputs = _inputs(_pass(0.0)[None], np.ones((1, len(XS)), bool), _static((0.0, d)))
    m = PaperMetrics().compute(inputs)
    assert m["M1"] == pytest.approx(6.0)
    assert m["M2"] == pytest.approx(42.5)
    assert m["M5"] == pytest.approx(d)
    assert m["M3"] == pytest.approx(float(_cost(XS**2 + d**2).sum()))
    # in the area where x² + d² ≤ 1.0102², i.e. |x| ≤ 0.928: the 19 samples -0.9 … 0.9
    assert m["M4"] == 19
    assert isinstance(m["M4"], int)


def test_a_stopped_robot_is_not_penalised() -> None:
    # a robot standing 0.1 m from a person, the whole run
    robot = np.broadcast_to([0.1, 0.0], (1, len(XS), 2)).copy()
    inputs = _inputs(robot, np.zeros((1, len(XS)), bool), _static((0.0, 0.0)))
    m = PaperMetrics().compute(inputs)
    assert m["M3"] == 0.0
    assert m["M4"] == 0
    assert m["M5"] is None


def test_the_robustness_column_counts_every_robot_holding_a_task() -> None:
    """Hand-built: a robot that drives, is stopped (whatever stopped it) next to a person,
    drives on, then has no task: M3–M5 count the driving only, the ``_held`` ones the stop
    too, and neither the time without a task."""
    n = len(XS)
    robot = _pass(0.0)
    robot[20:40] = [0.0, 0.0]  # stopped right on the person's position ... 0.3 m away
    moving = np.ones(n, bool)
    moving[20:40] = False
    holding = np.ones(n, bool)
    holding[50:] = False
    inputs = _inputs(robot[None], moving[None], _static((0.0, 0.3)), holding=holding[None])
    m = PaperMetrics().compute(inputs)
    cost = _cost(((robot - [0.0, 0.3]) ** 2).sum(axis=1))
    assert m["M3"] == pytest.approx(float(cost[moving].sum()))
    assert m["M3_held"] == pytest.approx(float(cost[holding].sum()))
    assert m["M4"] == int((cost[moving] > 0).sum())
    assert m["M4_held"] == int((cost[holding] > 0).sum())
    assert m["M4_held"] > m["M4"]
    assert m["M5_held"] == pytest.approx(0.3)
    d = np.hypot(robot[:, 0], robot[:, 1] - 0.3)
    assert m["M5"] == pytest.approx(float(d[moving].min()))


def test_only_moving_samples_count() -> None:
    moving = np.zeros((1, len(XS)), bool)
    moving[0, :25] = True  # x from -3.0 to -0.6
    inputs = _inputs(_pass(0.0)[None], moving, _static((0.0, 0.2)))
    m = PaperMetrics().compute(inputs)
    assert m["M3"] == pytest.approx(float(_cost(XS[:25] ** 2 + 0.04).sum()))
    assert m["M4"] == 4  # -0.9 … -0.6: |x| ≤ sqrt(1.0205 - 0.04) = 0.990
    assert m["M5"] == pytest.approx(math.hypot(0.6, 0.2))


def test_max_over_robots_for_m3_m4_min_for_m5() -> None:
    robots = np.stack([_pass(0.8), _pass(0.3), _pass(-2.0)])
    inputs = _inputs(robots, np.ones((3, len(XS)), bool), _static((0.0, 0.0)))
    m = PaperMetrics().compute(inputs)
    per_robot = [_cost(XS**2 + y**2) for y in (0.8, 0.3, -2.0)]
    assert m["M3"] == pytest.approx(float(per_robot[1].sum()))
    assert m["M3"] != pytest.approx(float(sum(c.sum() for c in per_robot)))
    assert m["M4"] == max(int((c > 0).sum()) for c in per_robot)
    assert m["M5"] == pytest.approx(0.3)


def test_a_stopped_robot_next_to_a_person_does_not_set_m5() -> None:
    stopped = np.broadcast_to([0.0, 0.05], (len(XS), 2))
    robots = np.stack([_pass(0.9), stopped])
    moving = np.stack([np.ones(len(XS), bool), np.zeros(len(XS), bool)])
    inputs = _inputs(robots, moving, _static((0.0, 0.0)))
    m = PaperMetrics().compute(inputs)
    assert m["M5"] == pytest.approx(0.9)
    assert m["M3"] == pytest.approx(float(_cost(XS**2 + 0.9**2).sum()))
    assert m["M4"] == int((_cost(XS**2 + 0.9**2) > 0).sum())


def test_several_people_combine_by_the_maximum() -> None:
    people = _static((0.0, 0.5), (0.5, -0.5))
    inputs = _inputs(_pass(0.0)[None], np.ones((1, len(XS)), bool), people)
    m = PaperMetrics().compute(inputs)
    cost = np.maximum(_cost(XS**2 + 0.25), _cost((XS - 0.5) ** 2 + 0.25))
    assert m["M3"] == pytest.approx(float(cost.sum()))
    assert m["M3"] < float((_cost(XS**2 + 0.25) + _cost((XS - 0.5) ** 2 + 0.25)).sum())
    assert m["M4"] == int((cost > 0).sum())
    assert m["M5"] == pytest.approx(0.5)


def test_absent_people_are_ignored() -> None:
    people = _static((0.0, 0.1), (0.0, 0.7))
    people[:, 0] = np.nan  # the close one never shows up
    vel = np.zeros_like(people)
    inputs = _inputs(_pass(0.0)[None], np.ones((1, len(XS)), bool), people, vel)
    m = PaperMetrics().compute(inputs)
    assert m["M5"] == pytest.approx(0.7)
    assert m["M3"] == pytest.approx(float(_cost(XS**2 + 0.49).sum()))


def test_no_humans() -> None:
    inputs = _inputs(_pass(0.0)[None], np.ones((1, len(XS)), bool), np.zeros((len(XS), 0, 2)))
    m = PaperMetrics().compute(inputs)
    assert m == {
        "M1": 6.0,
        "M2": 42.5,
        "M3": 0.0,
        "M4": 0,
        "M5": None,
        "M3_held": 0.0,
        "M4_held": 0,
        "M5_held": None,
    }


def test_a_moving_person_moving_robot() -> None:
    # a person walking alongside, 0.6 m to the side, 0.1 m behind at every sample (its
    # velocity is not given: still, round)
    people = np.column_stack((XS - 0.1, np.full(len(XS), 0.6)))[:, None, :]
    inputs = _inputs(_pass(0.0)[None], np.ones((1, len(XS)), bool), people)
    m = PaperMetrics().compute(inputs)
    assert m["M5"] == pytest.approx(math.hypot(0.1, 0.6))
    assert m["M3"] == pytest.approx(len(XS) * float(_cost(np.array(0.37))))
    assert m["M4"] == len(XS)


def test_long_runs_are_computed_in_chunks_with_the_same_result() -> None:
    import desmrta_builtins.metrics as metrics

    rng = np.random.default_rng(1)
    robots = np.stack([_pass(0.3), _pass(-0.4)])
    people = rng.uniform(-2, 2, (len(XS), 5, 2))
    vel = rng.uniform(-1, 1, (len(XS), 5, 2))
    inputs = _inputs(robots, np.ones((2, len(XS)), bool), people, vel)
    whole = PaperMetrics().compute(inputs)
    old = metrics._CHUNK_ELEMENTS
    try:
        metrics._CHUNK_ELEMENTS = 10  # one sample per chunk
        chunked = PaperMetrics().compute(inputs)
    finally:
        metrics._CHUNK_ELEMENTS = old
    assert chunked == pytest.approx(whole)


# -- the costmap -------------------------------------------------------------------------


def test_isotropic_costmap_values() -> None:
    points = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, -1.0], [3.0, 4.0]])
    humans = np.array([[0.0, 0.0]])
    vals = costmap_values(ISOTROPIC, points, humans, np.zeros((1, 2)))
    # 77·e^0 = 77, ⌊77·e^-0.5⌋ = 46, 77·e^-2 = 10.4 → 10, far: 0
    np.testing.assert_array_equal(vals, [77.0, 46.0, 10.0, 0.0])


def test_a_walking_persons_area_stretches_in_front_only() -> None:
    """The proxemic layer: in front (|angle| < 90°) the variance along the heading is
    σ²·(1 + 5·speed); behind, round."""
    humans = np.zeros((1, 2))
    vel = np.array([[1.0, 0.0]])  # walking along +x at 1 m/s: front variance 0.25·6 = 1.5
    points = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.9], [2.0, 0.0]])
    vals = costmap_values(ISOTROPIC, points, humans, vel)
    expected = [
        math.floor(A * math.exp(-1.0 / 3.0)),  # in front, 1 m: 1²/(2·1.5)
        math.floor(A * math.exp(-2.0)),  # behind, 1 m: round
        math.floor(A * math.exp(-0.81 / 0.5)),  # beside: across the heading, round
        math.floor(A * math.exp(-4.0 / 3.0)),  # in front, 2 m: still inside the area
    ]
    np.testing.assert_array_equal(vals, expected)
    # the front of the area at 1 m/s: √(2·1.5·ln 7.7) = 2.47 m
    r = np.linspace(0.0, 3.0, 3001)
    ahead = costmap_values(ISOTROPIC, np.column_stack((r, 0 * r)), humans, vel)
    assert r[ahead > 0].max() == pytest.approx(math.sqrt(2 * 1.5 * math.log(A / CUTOFF)), abs=2e-3)
    # the same for the elongated model: both share the ground truth
    shape = cast(SocialCostShape, ElongatedShape(A, 0.5, CUTOFF, 5.0, 1.0, 1.0))
    np.testing.assert_array_equal(costmap_values(shape, points, humans, vel), expected)


def test_costmap_broadcasts_leading_axes() -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform(-2, 2, (3, 5, 2))  # (R, T, 2)
    humans = rng.uniform(-2, 2, (5, 4, 2))  # (T, H, 2)
    vals = costmap_values(ISOTROPIC, points, humans[None], np.zeros((1, 5, 4, 2)))
    assert vals.shape == (3, 5)
    d2 = ((points[:, :, None, :] - humans[None]) ** 2).sum(-1)
    np.testing.assert_allclose(vals, _cost(d2).max(-1))
