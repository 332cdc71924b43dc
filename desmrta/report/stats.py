"""The numbers of a report: the Table II layout and paired comparisons between codes.

Codes share seeds (run r of every cell has the same seed), so two codes of a scenario are
compared run by run: the paired difference, a bootstrap 95 % confidence interval of its
mean, and a Wilcoxon signed-rank p-value, flagged when too few pairs make it meaningless.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

METRICS = ("M1", "M2", "M3", "M4", "M5")
STRATEGY_CODES = {"non-adaptive": "N", "arbr": "A"}
PERCEPTION_CODES = {"global": "G", "conic": "L"}
#: fewer pairs than this and a Wilcoxon p-value is flagged as not meaningful
MIN_PAIRS = 6


def code(strategy: str, perception: str) -> str:
    """The paper's scenario code (NG, NL, AG, AL), or ``strategy/perception`` otherwise."""
    s = STRATEGY_CODES.get(strategy)
    p = PERCEPTION_CODES.get(perception)
    return f"{s}{p}" if s and p else f"{strategy}/{perception}"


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


def table(rows: Iterable[Mapping[str, Any]]) -> list[TableRow]:
    """Median and mean of M1–M5 per configuration × code (ok runs only)."""
    groups: dict[tuple[str, str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("status") == "ok":
            groups[cell_key(r)].append(r)
    out = []
    for (scen, strat, perc, params), rs in sorted(groups.items(), key=_paper_order):
        med: dict[str, float | None] = {}
        mean: dict[str, float | None] = {}
        for m in METRICS:
            vals = np.array([v for v in (r["metrics"].get(m) for r in rs) if v is not None], float)
            med[m] = float(np.median(vals)) if len(vals) else None
            mean[m] = float(np.mean(vals)) if len(vals) else None
        out.append(
            TableRow(
                scen,
                params,
                code(strat, perc),
                strat,
                perc,
                len(rs),
                sum(bool(r.get("finished")) for r in rs),
                med,
                mean,
            )
        )
    return out


_CODE_RANK = {"NG": 0, "NL": 1, "AG": 2, "AL": 3}


def code_order(c: str) -> tuple[int, str]:
    """Sort key of codes as the paper lists them: NG, NL, AG, AL, then the others by name."""
    return (_CODE_RANK.get(c, 9), c)


def _paper_order(item: tuple[tuple[str, str, str, str], Any]) -> tuple[Any, ...]:
    """Sort cells as Table II does: by scenario and parameters, then NG, NL, AG, AL."""
    scen, strat, perc, params = item[0]
    return (scen, params, *code_order(code(strat, perc)))


@dataclass(frozen=True)
class Comparison:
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


def paired(
    rows: Iterable[Mapping[str, Any]], *, seed: int = 0, boot: int = 2000
) -> list[Comparison]:
    """B − A per metric for every pair of strategies (same perception) and of perception
    models (same strategy) within a scenario and grid values, paired by run number.

    A cell without a grid key another cell has (the key is scoped to that cell's strategy
    or perception: ``params.arbr.gamma_min`` in no non-adaptive cell) is compared with
    every cell whose other grid values match: non-adaptive once against each Γ_min of
    arbr. With an unscoped grid every cell has every key, and this is plain equality.
    """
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
        for ka, kb in _pairs(sorted(group, key=_baseline_first)):
            if ka not in own and kb not in own:
                continue  # compared in their own group
            ra, rb = group[ka], group[kb]
            common = sorted(set(ra) & set(rb))
            for m in METRICS:
                da = [(ra[i]["metrics"].get(m), rb[i]["metrics"].get(m)) for i in common]
                d = np.array([b - a for a, b in da if a is not None and b is not None], float)
                out.append(_compare(scen, params, m, code(*ka), code(*kb), d, rng, boot))
    return out


def _baseline_first(key: tuple[str, str]) -> tuple[int, str, int, str]:
    """Order cells so each difference reads B − A with the paper's baseline as A: the
    non-adaptive strategy before ARBR, global perception before conic."""
    strat_rank = {"non-adaptive": 0, "arbr": 1}
    perc_rank = {"global": 0, "conic": 1}
    return (strat_rank.get(key[0], 2), key[0], perc_rank.get(key[1], 2), key[1])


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
    d: np.ndarray,
    rng: np.random.Generator,
    boot: int,
) -> Comparison:
    n = len(d)
    if n == 0:
        return Comparison(scen, params, metric, a, b, 0, None, None, None, None, "no pairs")
    mean = float(d.mean())
    idx = rng.integers(0, n, size=(boot, n))
    means = d[idx].mean(axis=1)
    lo, hi = (float(x) for x in np.percentile(means, [2.5, 97.5]))
    note = ""
    p: float | None = None
    nonzero = int(np.count_nonzero(d))
    if nonzero == 0:
        note = "identical in every pair"
    else:
        try:
            p = signed_rank_p(d)
        except ValueError:
            p = None
        if n < MIN_PAIRS:
            note = f"only {n} pairs: p-value not meaningful"
        elif nonzero < MIN_PAIRS:
            # zero differences carry no rank: the test sees only the pairs that differ
            note = f"only {nonzero} of {n} pairs differ: p-value not meaningful"
    if p is not None and math.isnan(p):
        p = None
    return Comparison(scen, params, metric, a, b, n, mean, lo, hi, p, note)
