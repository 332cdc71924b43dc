"""The numbers of a report: the Table II layout and paired comparisons between codes.

Codes share seeds (run r of every cell has the same seed), so two codes of a scenario are
compared run by run. Each comparison gives the paired differences' Hodges–Lehmann median
with its distribution-free 95 % interval, their mean with a bootstrap 95 % interval
(``scipy.stats.bootstrap``), Cliff's delta, and the two-sided Wilcoxon signed-rank p-value,
raw and Holm-adjusted over every test of the report; p-values from too few pairs are
flagged as not meaningful.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from desmrta.report.codes import Codes, metric_names, study_codes

#: the test, as the report states it
TEST = (
    "two-sided Wilcoxon signed-rank test of the paired differences B − A (run r of both "
    "codes has the same seed), zero differences dropped (Wilcoxon's method)"
)
#: fewer pairs than this and a Wilcoxon p-value is flagged as not meaningful
MIN_PAIRS = 6


def cell_key(row: Mapping[str, Any]) -> tuple[str, str, str, str]:
    params = ",".join(f"{k}={v}" for k, v in sorted((row.get("params") or {}).items()))
    return (str(row.get("scenario")), str(row.get("strategy")), str(row.get("perception")), params)


@dataclass(frozen=True)
class TableRow:
    scenario: str
    params: str
    code: str
    strategy: str
    perception: str
    n: int
    finished: int
    median: Mapping[str, float | None]
    mean: Mapping[str, float | None]


def table(
    rows: Iterable[Mapping[str, Any]],
    metrics: Sequence[str] | None = None,
    codes: Codes | None = None,
) -> list[TableRow]:
    """Median and mean of each metric per configuration × code (ok runs only), in the
    Table II layout: by scenario and grid values, then the study's cells in order.

    Args:
        rows: journal rows.
        metrics: the columns (default: every metric of the runs, :func:`metric_names`).
        codes: how cells are named and ordered (default: :func:`study_codes` of the rows).
    """
    rows = list(rows)
    metrics = metric_names(rows) if metrics is None else metrics
    codes = study_codes(rows) if codes is None else codes
    groups: dict[tuple[str, str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("status") == "ok":
            groups[cell_key(r)].append(r)
    out = []
    for (scen, strat, perc, params), rs in sorted(
        groups.items(), key=lambda item: (item[0][0], item[0][3], *codes.cell_order(*item[0][1:3]))
    ):
        med: dict[str, float | None] = {}
        mean: dict[str, float | None] = {}
        for m in metrics:
            vals = np.array([v for v in (r["metrics"].get(m) for r in rs) if v is not None], float)
            med[m] = float(np.median(vals)) if len(vals) else None
            mean[m] = float(np.mean(vals)) if len(vals) else None
        out.append(
            TableRow(
                scen,
                params,
                codes.code(strat, perc),
                strat,
                perc,
                len(rs),
                sum(bool(r.get("finished")) for r in rs),
                med,
                mean,
            )
        )
    return out


@dataclass(frozen=True)
class Comparison:
    """B − A for one metric of one configuration, over the runs both codes finished.

    Attributes:
        n: pairs.
        mean_diff, ci_low, ci_high: mean difference and its bootstrap 95 % interval.
        hl, hl_low, hl_high: Hodges–Lehmann median difference and its interval from the
            signed-rank distribution; the interval is ``None`` with too few pairs for 95 %.
        hl_confidence: that interval's exact coverage (≥ 0.95; discrete steps).
        cliffs_delta: P(B > A) − P(B < A) over all run pairs, in [−1, 1].
        p_value: the Wilcoxon signed-rank p-value; ``p_holm`` adjusted by Holm's method
            over every p-value of the report (set by :func:`paired`).
        p_method: how ``p_value`` was computed (exact, or the normal approximation).
        note: why a p-value is not meaningful, or that every pair was identical.
    """

    scenario: str
    params: str
    metric: str
    a: str
    b: str
    n: int
    mean_diff: float | None
    ci_low: float | None
    ci_high: float | None
    p_value: float | None
    note: str
    hl: float | None = None
    hl_low: float | None = None
    hl_high: float | None = None
    hl_confidence: float | None = None
    cliffs_delta: float | None = None
    p_holm: float | None = None
    p_method: str = ""

    @property
    def identical(self) -> bool:
        return self.note == IDENTICAL


IDENTICAL = "identical in every pair"


def paired(
    rows: Iterable[Mapping[str, Any]],
    *,
    seed: int = 0,
    boot: int = 2000,
    metrics: Sequence[str] | None = None,
    codes: Codes | None = None,
) -> list[Comparison]:
    """B − A per metric for every pair of strategies (same perception) and of perception
    models (same strategy) within a scenario and grid values, paired by run number;
    p-values Holm-adjusted over all of them.

    A cell without a grid key another cell has (the key is scoped to that cell's strategy
    or perception: ``params.arbr.gamma_min`` in no non-adaptive cell) is compared with
    every cell whose other grid values match: non-adaptive once against each Γ_min of
    arbr. With an unscoped grid every cell has every key, and this is plain equality.

    A is the cell the study lists first (its first strategy, its first perception model:
    the paper's baselines, non-adaptive and global, in the paper's study files). ``metrics``
    and ``codes`` default as for :func:`table`.
    """
    rows = list(rows)
    metrics = metric_names(rows) if metrics is None else metrics
    codes = study_codes(rows) if codes is None else codes
    cells: dict[tuple[str, str], dict[tuple[str, str], dict[int, Mapping[str, Any]]]] = defaultdict(
        lambda: defaultdict(dict)
    )
    values: dict[str, dict[str, Any]] = {}
    for r in rows:
        if r.get("status") != "ok":
            continue
        scen, strat, perc, params = cell_key(r)
        cells[(scen, params)][(strat, perc)][int(r["run"])] = r
        values[params] = dict(r.get("params") or {})
    rng = np.random.default_rng(seed)
    out: list[Comparison] = []
    for scen, params in sorted(cells):
        grid = values[params]
        # this group's own cells, and those of a grid without some of its keys
        group = {
            k: runs
            for (sc, p), by_code in cells.items()
            if sc == scen and values[p].items() <= grid.items()
            for k, runs in by_code.items()
            if p == params or k not in cells[(scen, params)]
        }
        own = cells[(scen, params)]
        for ka, kb in _pairs(sorted(group, key=lambda k: codes.cell_order(*k))):
            if ka not in own and kb not in own:
                continue  # compared in their own group
            ra, rb = group[ka], group[kb]
            common = sorted(set(ra) & set(rb))
            for m in metrics:
                da = [(ra[i]["metrics"].get(m), rb[i]["metrics"].get(m)) for i in common]
                ab = np.array([(a, b) for a, b in da if a is not None and b is not None], float)
                ab = ab.reshape(-1, 2)
                out.append(
                    _compare(scen, params, m, codes.code(*ka), codes.code(*kb), ab, rng, boot)
                )
    adjusted = holm([c.p_value for c in out])
    return [dataclasses.replace(c, p_holm=q) for c, q in zip(out, adjusted, strict=True)]


def _pairs(keys: Sequence[tuple[str, str]]) -> list[tuple[tuple[str, str], tuple[str, str]]]:
    out = []
    for a, b in itertools.combinations(keys, 2):
        if a[1] == b[1] or a[0] == b[0]:  # differ in exactly one factor
            out.append((a, b))
    return out


def signed_rank_p(d: np.ndarray) -> float:
    """Two-sided p-value of the Wilcoxon signed-rank test of ``d`` (zeros dropped), equal
    to ``scipy.stats.wilcoxon(d, zero_method="wilcox").pvalue``.

    Where scipy answers with an exact permutation test (ties or zeros, at most 13 pairs:
    most comparisons of a study with 10 runs per cell), it calls the statistic once per
    sign pattern from Python, 2 s of a 240-run report; here the 2ⁿ sign patterns are
    enumerated in one product, with scipy's tolerance for comparing to the observed sum.
    Every other case goes to scipy.
    """
    from scipy.stats import rankdata, wilcoxon

    nz = d[d != 0]
    m = len(nz)
    ties = len(np.unique(np.abs(nz))) < m
    exact = len(d) <= 13 and m > 0 and (ties or m < len(d)) and bool(np.isfinite(d).all())
    if not exact:
        with warnings.catch_warnings():
            # tiny samples make scipy warn; the caller's note says what matters
            warnings.simplefilter("ignore")
            return float(wilcoxon(d, zero_method="wilcox").pvalue)
    ranks = rankdata(np.abs(nz))
    observed = float(ranks[nz > 0].sum())
    # row k: observation i counted positive when bit i of k is set
    positive = (np.arange(2**m)[:, None] >> np.arange(m)) & 1
    null = positive @ ranks
    gamma = abs(np.finfo(float).eps * 100 * observed)
    less = np.count_nonzero(null <= observed + gamma) / 2**m
    greater = np.count_nonzero(null >= observed - gamma) / 2**m
    return float(min(1.0, 2 * min(less, greater)))


def _compare(
    scen: str,
    params: str,
    metric: str,
    a: str,
    b: str,
    ab: np.ndarray,
    rng: np.random.Generator,
    boot: int,
) -> Comparison:
    d = ab[:, 1] - ab[:, 0]
    n = len(d)
    if n == 0:
        return Comparison(scen, params, metric, a, b, 0, None, None, None, None, "no pairs")
    mean = float(d.mean())
    lo, hi = mean_ci(d, rng, boot)
    hl, hl_lo, hl_hi, coverage = hodges_lehmann(d)
    delta = cliffs_delta(ab[:, 0], ab[:, 1])
    note = ""
    p: float | None = None
    method = ""
    nonzero = int(np.count_nonzero(d))
    if nonzero == 0:
        note = IDENTICAL
    else:
        try:
            p = signed_rank_p(d)
            method = p_method(d)
        except ValueError:
            p = None
        if n < MIN_PAIRS:
            note = f"only {n} pairs: p-value not meaningful"
        elif nonzero < MIN_PAIRS:
            # zero differences carry no rank: the test sees only the pairs that differ
            note = f"only {nonzero} of {n} pairs differ: p-value not meaningful"
    if p is not None and math.isnan(p):
        p, method = None, ""
    return Comparison(
        scen, params, metric, a, b, n, mean, lo, hi, p, note,
        hl=hl, hl_low=hl_lo, hl_high=hl_hi, hl_confidence=coverage,
        cliffs_delta=delta, p_method=method,
    )  # fmt: skip


def mean_ci(d: np.ndarray, rng: np.random.Generator, boot: int) -> tuple[float, float]:
    """Percentile bootstrap 95 % interval of the mean of ``d`` (``scipy.stats.bootstrap``)."""
    from scipy.stats import bootstrap

    if np.all(d == d[0]):
        # every resample is the same: scipy would warn of degenerate data, the answer is d
        return float(d[0]), float(d[0])
    res = bootstrap((d,), np.mean, n_resamples=boot, method="percentile", vectorized=True, rng=rng)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def hodges_lehmann(d: np.ndarray) -> tuple[float, float | None, float | None, float | None]:
    """The Hodges–Lehmann estimate of the median of ``d`` — the median of its n(n+1)/2
    Walsh averages (dᵢ + dⱼ)/2, i ≤ j — with the distribution-free interval that inverts
    the signed-rank test (Hollander & Wolfe, *Nonparametric Statistical Methods*, 3.2).

    Returns:
        (estimate, low, high, coverage): the interval is the k-th smallest and k-th largest
        Walsh average for the largest k with P(T < k) ≤ 2.5 % under the exact null of the
        signed-rank statistic T; its coverage 1 − 2·P(T < k) is at least 95 %. Fewer than 6
        pairs reach no 95 % interval: ``low``, ``high`` and ``coverage`` are ``None``.
    """
    n = len(d)
    i, j = np.triu_indices(n)
    walsh = np.sort((d[i] + d[j]) / 2.0)
    estimate = float(np.median(walsh))
    cdf = _signed_rank_cdf(n)
    # k = the number of sums t with P(T ≤ t) ≤ 0.025 (T's support starts at 0)
    k = int(np.searchsorted(cdf, 0.025, side="right"))
    if k == 0:
        return estimate, None, None, None
    return estimate, float(walsh[k - 1]), float(walsh[-k]), float(1.0 - 2.0 * cdf[k - 1])


def _signed_rank_cdf(n: int) -> np.ndarray:
    """P(T ≤ t) for t = 0 … n(n+1)/2, T the signed-rank statistic of n untied pairs: the
    counts of subsets of {1, …, n} by their sum, built one rank at a time."""
    counts = np.zeros(n * (n + 1) // 2 + 1)
    counts[0] = 1.0
    for r in range(1, n + 1):
        counts[r:] = counts[r:] + counts[:-r].copy()
    return np.cumsum(counts) / 2.0**n


def cliffs_delta(a: np.ndarray, b: np.ndarray) -> float:
    """Cliff's delta of ``b`` against ``a``: P(B > A) − P(B < A) over all n_a·n_b pairs of
    runs, from the Mann–Whitney U of ``scipy.stats.mannwhitneyu`` (δ = 2U/(n_a n_b) − 1)."""
    from scipy.stats import mannwhitneyu

    if np.all(a == a[0]) and np.all(b == a[0]):
        return 0.0
    u = float(mannwhitneyu(b, a, alternative="two-sided", method="asymptotic").statistic)
    return 2.0 * u / (len(a) * len(b)) - 1.0


def delta_magnitude(delta: float) -> str:
    """Romano et al. (2006)'s reading of |δ|: negligible, small, medium or large."""
    x = abs(delta)
    if x < 0.147:
        return "negligible"
    if x < 0.33:
        return "small"
    if x < 0.474:
        return "medium"
    return "large"


def holm(ps: Sequence[float | None]) -> list[float | None]:
    """Holm's step-down adjustment of the p-values ``ps`` (``None`` is not a test): the
    i-th smallest of m becomes max over j ≤ i of min(1, (m − j + 1)·p₍ⱼ₎)."""
    tested = [(p, k) for k, p in enumerate(ps) if p is not None]
    m = len(tested)
    out: list[float | None] = [None] * len(ps)
    running = 0.0
    for rank, (p, k) in enumerate(sorted(tested)):
        running = max(running, min(1.0, (m - rank) * p))
        out[k] = running
    return out


def p_method(d: np.ndarray) -> str:
    """How :func:`signed_rank_p` computes the p-value of ``d``: scipy's choice, stated."""
    nz = d[d != 0]
    ties = len(np.unique(np.abs(nz))) < len(nz)
    if not ties and len(nz) == len(d) and len(d) <= 50:
        return "exact"
    if len(d) <= 13:
        return "exact (all 2ⁿ sign patterns)"
    return "normal approximation"
