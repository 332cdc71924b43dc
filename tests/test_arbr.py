"""ARBR's rebid trigger RBRT (Algorithm 2, eqs. 3–6) and its filtered risk history."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from desmrta_builtins.strategies.arbr import (
    ARBRParams,
    RiskHistory,
    Trigger,
    Windows,
    rbrt,
    samples,
)

P = ARBRParams()  # Table I: α = 0.1, Γ_min = 5, K = 2 steps = 1 s at 2 Hz, Σ = 0.05
ABSOLUTE = replace(P, variation="absolute")  # eq. 3's letter

# the active task, every condition met: risk up by 8 (≥ max(0.1·2, 5)) over 5 steps of
# 0.5 s, rising, with a fast person (σ = 0.5 > Σ)
ACTIVE = Trigger(
    gamma_f=10.0,
    gamma_b=2.0,
    t=5.0,
    t_b=2.5,
    trend=1.0,
    sigma=0.5,
    new_static_risk=False,
    is_active=True,
    cost=20.0,
    active_cost=20.0,
)
# another task, every condition met: risk down by 8, falling, uncertain, cheaper than the
# active task
INACTIVE = replace(
    ACTIVE, gamma_f=2.0, gamma_b=10.0, trend=-1.0, is_active=False, cost=8.0, active_cost=12.0
)

CASES: list[tuple[str, Trigger, bool]] = [
    # -- active task ---------------------------------------------------------------------
    ("active/all-conditions", ACTIVE, True),
    # eq. 3: |γ_f − γ_b| ≥ max(α·γ_b, Γ_min)
    ("active/variation-below-gamma-min", replace(ACTIVE, gamma_f=6.9), False),
    ("active/variation-equals-gamma-min", replace(ACTIVE, gamma_f=7.0), True),
    ("active/alpha-term-dominates-below", replace(ACTIVE, gamma_b=100.0, gamma_f=109.0), False),
    ("active/alpha-term-dominates-equal", replace(ACTIVE, gamma_b=100.0, gamma_f=110.0), True),
    # the prose: the active task fires on a rise only (eq. 3's |·| also on a drop, below)
    ("active/a-drop-does-not-fire", replace(ACTIVE, gamma_f=2.0, gamma_b=10.0), False),
    ("active/no-variation", replace(ACTIVE, gamma_f=2.0), False),
    # eq. 3: k − k_b ≥ K, in seconds (K = 1 s)
    ("active/one-step-since-bid", replace(ACTIVE, t=3.0), False),
    ("active/same-step-as-bid", replace(ACTIVE, t=2.5), False),
    ("active/K-since-bid", replace(ACTIVE, t=3.5), True),
    # steps on multiples of a period in floating point: 0.1 + 0.2 s after a bid is 0.3 s
    ("active/K-since-bid-in-floating-point", replace(ACTIVE, t_b=0.1, t=0.1 + 1.0 - 1e-12), True),
    # eq. 5: trend > 0 for the active task
    ("active/trend-zero", replace(ACTIVE, trend=0.0), False),
    ("active/trend-negative", replace(ACTIVE, trend=-1.0), False),
    # σ > Σ or a newly seen static person adds risk
    ("active/sigma-at-threshold", replace(ACTIVE, sigma=0.05), False),
    ("active/sigma-just-above", replace(ACTIVE, sigma=0.051), True),
    ("active/certain-no-static", replace(ACTIVE, sigma=0.0), False),
    ("active/certain-new-static", replace(ACTIVE, sigma=0.0, new_static_risk=True), True),
    # the cost condition applies to other tasks only
    ("active/costlier-still-fires", replace(ACTIVE, cost=50.0, active_cost=20.0), True),
    # -- another (inactive) task -------------------------------------------------------------
    ("inactive/all-conditions", INACTIVE, True),
    ("inactive/variation-below-gamma-min", replace(INACTIVE, gamma_f=5.1), False),
    ("inactive/variation-equals-gamma-min", replace(INACTIVE, gamma_f=5.0), True),
    ("inactive/alpha-term-dominates", replace(INACTIVE, gamma_b=80.0, gamma_f=72.5), False),
    ("inactive/alpha-term-met", replace(INACTIVE, gamma_b=80.0, gamma_f=72.0), True),
    ("inactive/a-rise-does-not-fire", replace(INACTIVE, gamma_f=18.0, trend=-1.0), False),
    ("inactive/one-step-since-bid", replace(INACTIVE, t=3.0), False),
    ("inactive/K-since-bid", replace(INACTIVE, t=3.5), True),
    # eq. 4: trend < 0 for another task
    ("inactive/trend-zero", replace(INACTIVE, trend=0.0), False),
    ("inactive/trend-positive", replace(INACTIVE, trend=1.0), False),
    ("inactive/sigma-at-threshold", replace(INACTIVE, sigma=0.05), False),
    ("inactive/certain-no-static", replace(INACTIVE, sigma=0.0), False),
    ("inactive/certain-new-static", replace(INACTIVE, sigma=0.0, new_static_risk=True), True),
    # eq. 6: the reduced-cost flag: only a task cheaper than the active one
    ("inactive/costs-as-much-as-active", replace(INACTIVE, cost=12.0), False),
    ("inactive/costlier-than-active", replace(INACTIVE, cost=15.0), False),
    ("inactive/just-cheaper", replace(INACTIVE, cost=11.99), True),
]


@pytest.mark.parametrize(
    ("trigger", "expected"), [(t, e) for _, t, e in CASES], ids=[c[0] for c in CASES]
)
def test_rbrt(trigger: Trigger, expected: bool) -> None:
    assert rbrt(trigger, P) is expected


# eq. 3's letter, |γ_f − γ_b|: a variation either way counts (the sensitivity reading)
ABSOLUTE_CASES: list[tuple[str, Trigger, bool]] = [
    ("active/a-drop-fires", replace(ACTIVE, gamma_f=2.0, gamma_b=10.0), True),
    ("active/a-rise-fires", ACTIVE, True),
    ("active/small-drop", replace(ACTIVE, gamma_f=6.0, gamma_b=10.0), False),
    ("inactive/a-rise-fires", replace(INACTIVE, gamma_f=18.0), True),
    ("inactive/a-drop-fires", INACTIVE, True),
]


@pytest.mark.parametrize(
    ("trigger", "expected"),
    [(t, e) for _, t, e in ABSOLUTE_CASES],
    ids=[c[0] for c in ABSOLUTE_CASES],
)
def test_rbrt_absolute_variation(trigger: Trigger, expected: bool) -> None:
    assert rbrt(trigger, ABSOLUTE) is expected


WINDOW_CASES = [
    # (span s, planning rate Hz, least, steps): Table I's K = 2 steps and the 3-sample
    # filters are 1 s and 1.5 s at the default 2 Hz; the spans keep their meaning at others
    (1.0, 2.0, 1, 2),
    (1.5, 2.0, 1, 3),
    (1.5, 4.0, 1, 6),
    (1.5, 1.0, 1, 2),
    (1.5, 0.5, 1, 1),
    (1.5, 0.5, 2, 2),
    (0.1, 2.0, 1, 1),
]


@pytest.mark.parametrize(("span", "hz", "least", "steps"), WINDOW_CASES)
def test_windows_in_seconds_become_planning_steps(
    span: float, hz: float, least: int, steps: int
) -> None:
    assert samples(span, hz, least) == steps


def test_windows_of_the_table_i_defaults() -> None:
    assert Windows.of(P, 2.0) == Windows(3, 3, 3)
    assert Windows.of(P, 4.0) == Windows(6, 6, 6)


def test_rbrt_case_ids_are_unique() -> None:
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))


def test_rbrt_reads_its_thresholds_from_the_params() -> None:
    small = replace(ACTIVE, gamma_f=5.5, gamma_b=2.0)  # a variation of 3.5
    assert not rbrt(small, P)
    assert rbrt(small, replace(P, gamma_min=3.0))
    assert not rbrt(replace(ACTIVE, t=4.0), replace(P, k_min_s=2.0))
    assert rbrt(replace(ACTIVE, t=4.5), replace(P, k_min_s=2.0))
    assert not rbrt(replace(ACTIVE, sigma=0.5), replace(P, sigma_min=0.5))
    assert not rbrt(replace(ACTIVE, gamma_b=50.0, gamma_f=58.0), replace(P, alpha=0.2))


def _history(raw: list[float], p: ARBRParams = P) -> RiskHistory:
    h = RiskHistory(Windows.of(p, 2.0))
    for g in raw:
        h.add(g)
    return h


def test_history_median_then_moving_average() -> None:
    h = _history([1.0, 2.0, 3.0, 4.0, 5.0])
    assert h.raw == [1.0, 2.0, 3.0, 4.0, 5.0]
    # median over the last ≤ 3 raw samples
    assert h.median == pytest.approx([1.0, 1.5, 2.0, 3.0, 4.0])
    # mean over the last ≤ 3 medians
    assert h.filtered == pytest.approx([1.0, 1.25, 1.5, 6.5 / 3.0, 3.0])


def test_history_median_rejects_a_one_sample_spike() -> None:
    h = _history([0.0, 0.0, 9.0, 0.0, 0.0, 0.0])
    assert h.median == [0.0] * 6
    assert h.filtered == [0.0] * 6
    assert h.trend() == 0.0


def test_history_without_a_median_averages_the_spike() -> None:
    p = replace(P, median_window_s=0.5)
    h = _history([0.0, 0.0, 9.0, 0.0, 0.0], p)
    assert h.median == h.raw
    assert h.filtered == pytest.approx([0.0, 0.0, 3.0, 3.0, 3.0])


def test_history_step_is_delayed_by_the_filters() -> None:
    h = _history([0.0, 0.0, 0.0, 6.0, 6.0, 6.0, 6.0, 6.0])
    # the median lets the step through after two samples, the average ramps it over three
    assert h.median == pytest.approx([0, 0, 0, 0, 6, 6, 6, 6])
    assert h.filtered == pytest.approx([0, 0, 0, 0, 2, 4, 6, 6])


def test_trend_is_the_least_squares_slope_of_the_filtered_signal() -> None:
    assert RiskHistory(Windows.of(P, 2.0)).trend() == 0.0
    assert _history([4.0]).trend() == 0.0  # one sample: no slope
    h = _history([1.0, 2.0, 3.0, 4.0, 5.0])
    # last 3 filtered samples: 1.5, 6.5/3, 3 → slope (3 − 1.5) / 2
    assert h.trend() == pytest.approx(0.75)
    assert _history([5.0, 4.0, 3.0, 2.0, 1.0]).trend() == pytest.approx(-0.75)
    assert _history([2.0] * 6).trend() == pytest.approx(0.0)
    # two samples: their difference
    assert _history([1.0, 3.0]).trend() == pytest.approx(0.5)  # filtered 1, 1.5


def test_trend_window_sets_how_far_back_the_fit_reaches() -> None:
    p = replace(P, median_window_s=0.5, average_window_s=0.5, trend_window_s=2.5)
    h = _history([0.0, 1.0, 2.0, 3.0, 10.0], p)
    # slope of 0, 1, 2, 3, 10 over x = −2…2: Σ x·y / Σ x² = (−0 − 1 + 0 + 3 + 20) / 10
    assert h.trend() == pytest.approx(2.2)
    assert _history([0.0, 1.0, 2.0, 3.0, 10.0], replace(p, trend_window_s=1.0)).trend() == (
        pytest.approx(7.0)
    )


# -- static people (eq. 4's D_k) ----------------------------------------------------------


class _Tracks:
    """The two things ``ARBRRobot._still`` reads of a tracker, set by hand."""

    def __init__(self, ids: list[str]):
        self.ids = ids
        self.first_seen = np.zeros(len(ids))
        self.motion = np.zeros(len(ids), dtype=bool)

    def __len__(self) -> int:
        return len(self.ids)

    def moving(self) -> np.ndarray:
        return self.motion


class _Agent:
    def __init__(self, tracker: _Tracks):
        self.tracker = tracker
        self.now = 0.0


def test_still_episodes_are_debounced_and_counted() -> None:
    from desmrta_builtins.strategies.arbr import ARBRRobot

    robot = ARBRRobot("robot1", P)  # static_after_s = 0.5
    tracks = _Tracks(["h"])
    agent = _Agent(tracks)
    # (time, test says moving, expected still episode or None)
    steps = [
        (0.0, False, None),  # too young to classify
        (0.5, False, 0),  # standing from the start: episode 0
        (1.0, True, 0),  # one step of apparent motion: filter noise, still episode 0
        (1.5, False, 0),
        (2.0, True, 0),  # walks off ...
        (2.5, True, None),  # ... for static_after_s: moving
        (3.0, False, None),  # stops: not yet
        (3.5, False, 1),  # standing again for static_after_s: a new episode (newly static)
        (4.0, False, 1),
    ]
    for t, moving, expected in steps:
        agent.now = t
        tracks.motion[0] = moving
        still = robot._still(agent)  # type: ignore[arg-type]
        assert still.get("h") == (None if expected is None else ("h", expected)), t


def test_a_standing_persons_track_is_rarely_moving() -> None:
    """Eq. 4's static condition must survive tracker noise: the raw speed of a standing
    person's track exceeds Σ = 0.05 m/s most of the time, the motion test (χ², 99 %) says
    'moving' in about 1 % of the steps."""
    from desmrta.people.tracking import Tracker
    from desmrta.spec.model import TrackingSpec

    rng = np.random.default_rng(7)
    tr = Tracker(TrackingSpec())
    fast, moving, n = 0, 0, 0
    for k in range(3000):
        t = k * 0.1
        tr.update(t, ["h"], rng.normal([2.0, 3.0], 0.05, size=(1, 2)))
        if t >= 2.0:  # past the prior's transient
            n += 1
            fast += int(tr.speeds()[0] > 0.05)
            moving += int(tr.moving()[0])
    assert fast / n > 0.5
    assert moving / n < 0.03
    # a walking person is moving at once
    walker = Tracker(TrackingSpec())
    for k in range(20):
        walker.update(k * 0.1, ["w"], np.array([[0.1 * k, 0.0]]) + rng.normal(0, 0.05, (1, 2)))
    assert walker.moving()[0]


def test_history_of_long_zero_runs_equals_the_filters_bit_for_bit() -> None:
    """A run of zeros long enough to fill every window skips the filters (a far task's
    risk is never evaluated): each stage, and the trend, are those the filters give."""

    class Reference(RiskHistory):
        def add(self, gamma: float) -> None:
            self.zeros = -(10**9)  # never long enough: always the filters
            super().add(gamma)

    rng = np.random.default_rng(5)
    for p in (P, replace(P, median_window_s=0.5), replace(P, trend_window_s=3.0)):
        w = Windows.of(p, 2.0)
        raw: list[float] = []
        while len(raw) < 400:
            raw += [0.0] * int(rng.integers(0, 25)) + list(rng.uniform(0, 9, rng.integers(0, 6)))
        fast, ref = RiskHistory(w), Reference(w)
        slopes: list[tuple[bytes, bytes]] = []
        for g in raw:
            fast.add(g)
            ref.add(g)
            slopes.append((np.float64(fast.trend()).tobytes(), np.float64(ref.trend()).tobytes()))
        assert (fast.raw, fast.median, fast.filtered) == (ref.raw, ref.median, ref.filtered)
        assert all(a == b for a, b in slopes)
        # the shortcut was taken: runs of zeros longer than every window together
        runs = "".join("0" if g == 0.0 else "x" for g in raw).split("x")
        assert sum(max(0, len(r) - (w.median + w.average + w.trend)) for r in runs) > 20


def test_the_trend_of_two_and_three_samples_is_numpys_fit_bit_for_bit() -> None:
    """The plain-float slope of the default windows against the least-squares fit in numpy
    (mean, centred abscissae, dot products), on random and on tied values."""

    def numpy_fit(y: list[float]) -> float:
        x = np.arange(len(y), dtype=float)
        x -= x.mean()
        return float(np.dot(x, np.asarray(y) - np.mean(y)) / np.dot(x, x))

    rng = np.random.default_rng(11)
    h = RiskHistory(Windows.of(P, 2.0))
    for scale in (1e-3, 1.0, 37.0, 1e4):
        for k in range(20000):
            n = 2 + k % 2
            if k % 5 == 4:
                y = list(rng.choice([0.0, 1.5, scale, 2 * scale / 3], n))
            elif k % 5 == 3:
                # tiny and subnormal values, where a decreasing pair's slope rounds to ±0
                y = list(rng.choice([0.0, 5e-324, 1e-323, 2.2250738585072024e-308], n))
            else:
                y = list(rng.uniform(0.0, scale, n))
            h.filtered = y
            assert np.float64(h._fit(3)).tobytes() == np.float64(numpy_fit(y)).tobytes(), y
