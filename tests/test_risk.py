"""Risk of planned paths (SPEC §6, eq. 2): the closed form against quadrature and a naive loop."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import dblquad
from scipy.stats import multivariate_normal

from desmrta.coordination.risk import gaussian_overlap, path_risks

Predict = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
#: the proxemic costmap's cutoff over its peak: a person impacts a path whose waypoint it
#: reaches with this overlap (the default social cost model's 10 / 77)
IMPACT = 10.0 / 77.0


def _spd(sd1: float, sd2: float, angle: float) -> np.ndarray:
    """A 2×2 covariance with standard deviations ``sd1``, ``sd2`` along axes turned by ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return rot @ np.diag([sd1**2, sd2**2]) @ rot.T


def _covariance(lo: float, hi: float) -> st.SearchStrategy[np.ndarray]:
    sd = st.floats(lo, hi)
    return st.builds(_spd, sd, sd, st.floats(0.0, math.pi))


def _xy(bound: float) -> st.SearchStrategy[np.ndarray]:
    c = st.floats(-bound, bound)
    return st.builds(lambda x, y: np.array([x, y]), c, c)


def _quadrature(xw: np.ndarray, mu: np.ndarray, sigma: np.ndarray, s: np.ndarray) -> float:
    """∬ N(x_w − x)·𝒩(x; μ, Σ) dx by adaptive quadrature, N the social Gaussian of peak 1.

    The integration variable is centred and whitened on the product of the two Gaussians
    (x = m + L·u, L Lᵀ its covariance), so the quadrature sees its mass wherever x_w lies;
    |u| ≤ 10 leaves out e⁻⁵⁰ of it. Only the integration frame uses Gaussian algebra: the
    value comes from the integrand itself.
    """
    s_inv = np.linalg.inv(s)
    sig_inv = np.linalg.inv(sigma)
    prod = np.linalg.inv(s_inv + sig_inv)
    m = prod @ (s_inv @ xw + sig_inv @ mu)
    lower = np.linalg.cholesky(prod)
    (l00, _), (l10, l11) = lower
    # scalar arithmetic: the integrand is evaluated ~10⁴ times per example
    (a, b), (_, c) = s_inv
    (p, q), (_, r) = sig_inv
    norm = 1.0 / (2.0 * math.pi * math.sqrt(np.linalg.det(sigma)))
    mx, my, ux, uy, wx, wy = *m, *mu, *xw

    def integrand(v: float, u: float) -> float:
        x = mx + l00 * u
        y = my + l10 * u + l11 * v
        dx, dy = wx - x, wy - y
        ex, ey = x - ux, y - uy
        social = math.exp(-0.5 * (a * dx * dx + 2.0 * b * dx * dy + c * dy * dy))
        return social * norm * math.exp(-0.5 * (p * ex * ex + 2.0 * q * ex * ey + r * ey * ey))

    value, _err = dblquad(integrand, -10.0, 10.0, -10.0, 10.0, epsabs=0.0, epsrel=1e-10)
    return float(value * l00 * l11)


@settings(max_examples=40, deadline=None)
@given(
    s=_covariance(0.2, 1.5),
    sigma=_covariance(0.02, 1.2),
    mu=_xy(3.0),
    offset=_xy(2.0),
)
def test_overlap_closed_form_equals_quadrature(
    s: np.ndarray, sigma: np.ndarray, mu: np.ndarray, offset: np.ndarray
) -> None:
    xw = mu + offset
    closed = gaussian_overlap(xw[None, :], mu[None, None, :], sigma[None, None], s[None])
    assert closed.shape == (1, 1)
    assert closed[0, 0] == pytest.approx(_quadrature(xw, mu, sigma, s), rel=1e-6)


def test_overlap_of_a_point_on_a_perfectly_known_person_is_one() -> None:
    s = np.eye(2)[None] * 0.25
    out = gaussian_overlap(np.zeros((1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2, 2)), s)
    assert out[0, 0] == pytest.approx(1.0, rel=1e-12)


def _static_person(xy: tuple[float, float], cov: np.ndarray | None = None) -> Predict:
    """A tracker's ``predict`` for one person standing at ``xy`` (known exactly by default)."""
    c = np.zeros((2, 2)) if cov is None else cov

    def predict(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(times)
        return np.broadcast_to(xy, (1, n, 2)).copy(), np.broadcast_to(c, (1, n, 2, 2)).copy()

    return predict


def _one_pass(spacing: float) -> float:
    """Risk of a straight pass, 10 m each side, through a known person standing on it."""
    xs = np.arange(-round(10 / spacing), round(10 / spacing) + 1) * spacing
    path = np.column_stack((xs, np.zeros_like(xs)))
    times = np.arange(len(xs)) * 0.5
    risk = path_risks(
        [path],
        [times],
        _static_person((0.0, 0.0)),
        np.eye(2)[None] * 0.25,
        np.zeros(1),
        impact_level=IMPACT,
    )
    return float(risk.gamma[0])


@pytest.mark.parametrize("spacing", [0.05, 0.1, 0.25])
def test_one_pass_through_a_known_static_person_is_1_2533_over_the_spacing(
    spacing: float,
) -> None:
    # SPEC §6: σ_s = 0.5 m: Σₖ exp(−(Δs·k)²/(2·0.25)) ≈ σ_s·√(2π) / Δs = 1.2533 / Δs (25 at
    # the default 0.05 m, the grid resolution)
    assert _one_pass(spacing) == pytest.approx(0.5 * math.sqrt(2 * math.pi) / spacing, rel=0.01)


def test_one_pass_at_0_25_m_is_about_five() -> None:
    # Σₖ exp(−k²/8) = √(8π) to machine precision (the earlier spec's spacing)
    assert _one_pass(0.25) == pytest.approx(math.sqrt(8.0 * math.pi), rel=1e-9)
    assert _one_pass(0.25) == pytest.approx(5.01, abs=0.005)


def _moving_people(rng: np.random.Generator, n: int) -> tuple[Predict, np.ndarray]:
    """``predict`` of ``n`` people moving at constant velocity with growing uncertainty."""
    p0 = rng.uniform(-3.0, 3.0, (n, 2))
    v = rng.uniform(-1.0, 1.0, (n, 2))
    c0 = np.array([_spd(*rng.uniform(0.02, 0.3, 2), rng.uniform(0, math.pi)) for _ in range(n)])
    cv = np.array([_spd(*rng.uniform(0.01, 0.2, 2), rng.uniform(0, math.pi)) for _ in range(n)])

    def predict(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(times, dtype=float)
        means = p0[:, None, :] + t[None, :, None] * v[:, None, :]
        covs = c0[:, None] + (t**2)[None, :, None, None] * cv[:, None]
        return means, covs

    return predict, np.hypot(v[:, 0], v[:, 1])


def _naive(
    paths: list[np.ndarray],
    times: list[np.ndarray],
    predict: Predict,
    social: np.ndarray,
    reduce: Callable[[float, float], float] = lambda a, b: a + b,
) -> np.ndarray:
    """(P, N) per-person risk (or, with ``reduce=max``, the largest overlap at one waypoint),
    one (path, waypoint, person) at a time, with scipy's pdf."""
    n = social.shape[0]
    out = np.zeros((len(paths), n))
    for i, (path, ts) in enumerate(zip(paths, times, strict=True)):
        for w, tw in zip(path, ts, strict=True):
            means, covs = predict(np.array([tw]))
            for h in range(n):
                s = social[h]
                pdf = multivariate_normal(means[h, 0], s + covs[h, 0]).pdf(w)
                overlap = 2.0 * math.pi * math.sqrt(np.linalg.det(s)) * pdf
                out[i, h] = reduce(out[i, h], overlap)
    return out


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_paths=st.integers(1, 4), n_people=st.integers(1, 4))
def test_path_risks_equal_a_naive_triple_loop(seed: int, n_paths: int, n_people: int) -> None:
    rng = np.random.default_rng(seed)
    predict, speeds = _moving_people(rng, n_people)
    social = np.array(
        [_spd(*rng.uniform(0.3, 1.0, 2), rng.uniform(0, math.pi)) for _ in range(n_people)]
    )
    paths, times = [], []
    for _ in range(n_paths):
        w = int(rng.integers(1, 12))
        start = rng.uniform(-3.0, 3.0, 2)
        paths.append(start + np.cumsum(rng.uniform(-0.25, 0.25, (w, 2)), axis=0))
        times.append(np.sort(rng.uniform(0.0, 5.0, w)))
    risk = path_risks(paths, times, predict, social, speeds, impact_level=IMPACT)
    want = _naive(paths, times, predict, social)
    peak = _naive(paths, times, predict, social, reduce=np.maximum)
    np.testing.assert_allclose(risk.per_human, want, rtol=1e-9, atol=1e-300)
    # per_human sums to gamma
    np.testing.assert_allclose(risk.gamma, risk.per_human.sum(axis=1), rtol=1e-12)
    np.testing.assert_allclose(risk.gamma, want.sum(axis=1), rtol=1e-9)
    # sigma: the largest speed among the people whose overlap reaches the impact level at
    # one waypoint
    np.testing.assert_array_equal(risk.impacts, peak >= IMPACT)
    for i in range(n_paths):
        contributing = speeds[peak[i] >= IMPACT]
        assert risk.sigma[i] == pytest.approx(contributing.max() if contributing.size else 0.0)


def test_sigma_is_the_largest_speed_among_contributing_people() -> None:
    path = np.column_stack((np.arange(9) * 0.25, np.zeros(9)))
    people = np.array([[1.0, 0.2], [1.0, -0.3], [1.0, 40.0]])  # the last is far away
    speeds = np.array([0.3, 0.7, 2.0])

    def predict(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(times)
        return np.repeat(people[:, None, :], n, axis=1), np.zeros((3, n, 2, 2))

    risk = path_risks(
        [path, path + np.array([0.0, 100.0])],
        [np.zeros(9), np.zeros(9)],
        predict,
        np.broadcast_to(np.eye(2) * 0.25, (3, 2, 2)).copy(),
        speeds,
        impact_level=IMPACT,
    )
    assert risk.per_human[0, 2] < 1e-100
    assert risk.sigma[0] == pytest.approx(0.7)  # not 2.0: that person adds nothing
    assert risk.gamma[1] == pytest.approx(0.0, abs=1e-12)
    assert risk.sigma[1] == 0.0  # nobody contributes to the far path


def test_the_impact_level_sets_who_contributes() -> None:
    path = np.array([[0.0, 0.0]])
    social = np.eye(2)[None] * 0.25
    # one waypoint 1 m from a known person: overlap exp(−2) ≈ 0.135, just above 10 / 77
    # (the costmap's social area reaches 1.01 m)
    predict = _static_person((1.0, 0.0))
    low = path_risks([path], [np.zeros(1)], predict, social, np.array([0.4]), impact_level=IMPACT)
    assert low.sigma[0] == 0.4 and low.impacts[0, 0]
    high = path_risks([path], [np.zeros(1)], predict, social, np.array([0.4]), impact_level=0.2)
    assert not high.impacts[0, 0]
    assert high.sigma[0] == 0.0
    assert high.gamma[0] == pytest.approx(math.exp(-2.0))


def test_no_paths() -> None:
    risk = path_risks(
        [], [], _static_person((0.0, 0.0)), np.eye(2)[None], np.ones(1), impact_level=IMPACT
    )
    assert risk.gamma.shape == (0,)
    assert risk.per_human.shape == (0, 1)
    assert risk.sigma.shape == (0,)


def test_no_people() -> None:
    def nobody(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise AssertionError("predict must not be called without people")

    path = np.zeros((3, 2))
    risk = path_risks(
        [path, path],
        [np.zeros(3)] * 2,
        nobody,
        np.zeros((0, 2, 2)),
        np.zeros(0),
        impact_level=IMPACT,
    )
    np.testing.assert_array_equal(risk.gamma, [0.0, 0.0])
    assert risk.per_human.shape == (2, 0)
    np.testing.assert_array_equal(risk.sigma, [0.0, 0.0])


@pytest.mark.parametrize("where", ["first", "middle", "last", "only"])
def test_a_path_without_waypoints_has_no_risk(where: str) -> None:
    path = np.column_stack((np.arange(5) * 0.25, np.zeros(5)))
    empty = np.zeros((0, 2))
    layout = {
        "first": [empty, path, path],
        "middle": [path, empty, path],
        "last": [path, path, empty],
        "only": [empty],
    }[where]
    times = [np.zeros(len(p)) for p in layout]
    predict = _static_person((0.5, 0.0))
    social = np.eye(2)[None] * 0.25
    risk = path_risks(layout, times, predict, social, np.array([1.0]), impact_level=IMPACT)
    alone = path_risks(
        [path], [np.zeros(5)], predict, social, np.array([1.0]), impact_level=IMPACT
    ).gamma[0]
    for i, p in enumerate(layout):
        assert risk.gamma[i] == pytest.approx(alone if len(p) else 0.0)
        assert risk.sigma[i] == (1.0 if len(p) else 0.0)


def test_the_risk_from_covariance_entries_equals_the_risk_from_the_blocks() -> None:
    """The market passes the tracker's ``predict_blocks`` (the three entries of each 2 × 2
    covariance); the risk must be the one of the full blocks to the last bit."""
    from desmrta.people.tracking import Tracker
    from desmrta.spec.model import TrackingSpec

    rng = np.random.default_rng(11)
    ids = [f"h{i}" for i in range(9)]
    tracker = Tracker(TrackingSpec())
    for k in range(15):
        tracker.update(0.1 * k, ids, rng.normal(0.0, 3.0, (9, 2)))
    ts = np.sort(rng.uniform(0.0, 20.0, 50))
    mean, cov = tracker.predict(ts)
    mean_b, (xx, xy, yy) = tracker.predict_blocks(ts)
    assert np.array_equal(mean, mean_b)
    assert np.array_equal(cov[..., 0, 0], xx) and np.array_equal(cov[..., 1, 1], yy)
    assert np.array_equal(cov[..., 0, 1], xy) and np.array_equal(cov[..., 1, 0], xy)
    paths = [rng.uniform(-5.0, 5.0, (n, 2)) for n in (0, 7, 30)]
    times = [np.sort(rng.uniform(0.0, 20.0, len(p))) for p in paths]
    social = np.broadcast_to(np.eye(2) * 0.4, (9, 2, 2)).copy()
    full = path_risks(paths, times, tracker.predict, social, tracker.speeds(), impact_level=IMPACT)
    blocks = path_risks(
        paths, times, tracker.predict_blocks, social, tracker.speeds(), impact_level=IMPACT
    )
    assert np.array_equal(full.gamma, blocks.gamma)
    assert np.array_equal(full.per_human, blocks.per_human)
