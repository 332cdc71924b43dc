"""The report's statistics: Table II's median and mean, paired differences and their tests,
effect sizes, task timelines, and the figures' order."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import wilcoxon

# the fixtures and helpers shared with test_report.py, defined there
from test_report import (  # noqa: F401
    PAPER,
    embedded_pngs,
    invoke,
    metrics,
    row,
    study,
)

from desmrta.report.codes import study_codes
from desmrta.report.figures import task_segments
from desmrta.report.stats import MIN_PAIRS, paired, table


def test_table_gives_median_and_mean_per_code_in_the_studys_order() -> None:
    rows = [row("arbr", "conic", r, metrics(v)) for r, v in enumerate([1.0, 2.0, 3.0, 10.0])]
    rows += [row("non-adaptive", "global", r, metrics(5.0, M5=None)) for r in range(3)]
    rows.append(row("non-adaptive", "global", 3, metrics(7.0, M5=None), finished=False))
    rows.append(row("arbr", "conic", 9, status="error"))
    rows.append(row("greedy", "global", 0, metrics(2.0), params={"comms.loss": 0.1}))
    # the paper's study lists non-adaptive and global first, though the journal has arbr first
    paper = {"strategies": ["non-adaptive", "arbr"], "perceptions": ["global", "conic"]}
    t = table(rows, codes=study_codes(rows, paper))
    assert [(r.code, r.params, r.n, r.finished) for r in t] == [
        ("NG", "", 4, 3),
        ("AL", "", 4, 4),  # the failed run is not counted
        ("greedy/global", "comms.loss=0.1", 1, 1),
    ]
    ng, al, _ = t
    assert (al.median["M1"], al.mean["M1"]) == (2.5, 4.0)
    assert (ng.median["M1"], ng.mean["M1"]) == (5.0, 5.5)
    assert ng.median["M5"] is None and ng.mean["M5"] is None  # no run had a value


def test_paired_differences_with_bootstrap_ci_and_wilcoxon() -> None:
    a = [10.0, 12.0, 11.0, 15.0, 9.0, 14.0, 13.0, 10.5]
    d = [1.5, -0.5, 2.0, 3.0, 0.75, 1.25, 2.5, -1.0]
    rows = [row("non-adaptive", "global", r, metrics(v)) for r, v in enumerate(a)]
    rows += [
        row("arbr", "global", r, metrics(v + x)) for r, (v, x) in enumerate(zip(a, d, strict=True))
    ]
    rows.append(row("arbr", "global", 99, metrics(1000.0)))  # unpaired: ignored
    comps = {c.metric: c for c in paired(rows, seed=1)}
    c = comps["M1"]
    assert (c.a, c.b, c.n) == ("NG", "AG", 8)  # B − A with the paper's baseline as A
    assert c.mean_diff == pytest.approx(np.mean(d))
    assert c.ci_low is not None and c.ci_high is not None
    assert c.ci_low < c.mean_diff < c.ci_high
    assert c.ci_high - c.ci_low < 4 * np.std(d) / np.sqrt(len(d)) * 1.96
    assert c.p_value == pytest.approx(wilcoxon(d).pvalue)
    assert c.note == ""
    assert paired(rows, seed=1) == paired(rows, seed=1)  # the bootstrap is seeded
    m2 = comps["M2"]  # 1.0 everywhere
    assert (m2.mean_diff, m2.ci_low, m2.ci_high, m2.p_value) == (0.0, 0.0, 0.0, None)
    assert m2.note == "identical in every pair"


def test_constant_differences_have_a_point_ci() -> None:
    rows = [row("non-adaptive", "global", r, metrics(1.0)) for r in range(7)]
    rows += [row("non-adaptive", "conic", r, metrics(3.0)) for r in range(7)]
    c = next(c for c in paired(rows) if c.metric == "M1")
    assert (c.a, c.b, c.mean_diff, c.ci_low, c.ci_high) == ("NG", "NL", 2.0, 2.0, 2.0)
    assert c.p_value is not None and c.p_value < 0.05 and c.note == ""


def test_too_few_pairs_are_flagged() -> None:
    n = MIN_PAIRS - 1
    rows = [row("non-adaptive", "global", r, metrics(1.0)) for r in range(n)]
    rows += [row("arbr", "global", r, metrics(2.0 + r)) for r in range(n)]
    c = next(c for c in paired(rows) if c.metric == "M1")
    assert c.n == n and c.note == f"only {n} pairs: p-value not meaningful"
    # enough pairs, but most of them equal: the signed-rank test sees only the others
    rows = [row("non-adaptive", "global", r, metrics(1.0)) for r in range(10)]
    rows += [row("arbr", "global", r, metrics(1.0 + (r < 2))) for r in range(10)]
    c = next(c for c in paired(rows) if c.metric == "M1")
    assert c.note == "only 2 of 10 pairs differ: p-value not meaningful"


def test_only_codes_that_differ_in_one_factor_are_compared() -> None:
    rows = [
        row(s, p, r, metrics(float(r + i)))
        for i, (s, p) in enumerate(
            [("non-adaptive", "global"), ("non-adaptive", "conic"), ("arbr", "global"),
             ("arbr", "conic")]
        )
        for r in range(3)
    ]  # fmt: skip
    pairs = sorted({(c.a, c.b) for c in paired(rows)})
    assert pairs == [("AG", "AL"), ("NG", "AG"), ("NG", "NL"), ("NL", "AL")]
    assert len(paired(rows)) == 4 * len(PAPER)  # paired's default: every metric of the runs


def test_a_cell_without_a_scoped_grid_key_is_compared_with_each_of_its_values() -> None:
    # params.arbr.gamma_min scoped to arbr: N cells have no gamma, A cells one each
    rows = []
    for r in range(3):
        for p in ("global", "conic"):
            rows.append(row("non-adaptive", p, r, metrics(10.0 + r), params={"loss": 0.1}))
            for g in (1.0, 2.0):
                arbr = {"loss": 0.1, "params.arbr.gamma_min": g}
                rows.append(row("arbr", p, r, metrics(10.0 + r + g), params=arbr))
        # another loss value is another configuration: never compared with loss 0.1
        rows.append(row("arbr", "global", r, metrics(0.0), params={"loss": 0.2, "g": 1}))
    got = sorted({(c.params, c.a, c.b) for c in paired(rows)})
    assert got == [
        ("loss=0.1", "NG", "NL"),
        ("loss=0.1,params.arbr.gamma_min=1.0", "AG", "AL"),
        ("loss=0.1,params.arbr.gamma_min=1.0", "NG", "AG"),
        ("loss=0.1,params.arbr.gamma_min=1.0", "NL", "AL"),
        ("loss=0.1,params.arbr.gamma_min=2.0", "AG", "AL"),
        ("loss=0.1,params.arbr.gamma_min=2.0", "NG", "AG"),
        ("loss=0.1,params.arbr.gamma_min=2.0", "NL", "AL"),
    ]
    ng_ag = [c for c in paired(rows) if (c.a, c.b, c.metric) == ("NG", "AG", "M1")]
    assert [c.mean_diff for c in ng_ag] == [1.0, 2.0]  # each gamma against the same N runs


def test_grid_values_that_are_tables_pair_like_any_other() -> None:
    latency = {"faults.latency": {"kind": "fixed", "value": 0.1}}
    rows = [row(s, "global", r, metrics(r + (s == "arbr")), params=latency) for r in range(3)
            for s in ("non-adaptive", "arbr")]  # fmt: skip
    [c] = [c for c in paired(rows) if c.metric == "M1"]
    assert (c.a, c.b, c.mean_diff) == ("NG", "AG", 1.0)


# --- timelines ----------------------------------------------------------------------------


def test_task_segments_split_driving_and_waiting() -> None:
    trace = [
        {"t": 0.0, "kind": "go", "robot": "r1", "task": "T1"},
        {"t": 0.0, "kind": "go", "robot": "r2", "task": "T2"},
        {"t": 0.5, "kind": "poses", "robots": {}, "humans": {}},
        {"t": 2.0, "kind": "stop", "robot": "r1", "task": "T1", "reason": "person"},
        {"t": 5.0, "kind": "resume", "robot": "r1", "task": "T1"},
        {"t": 6.0, "kind": "drop", "robot": "r2", "task": "T2", "reason": "sold"},
        {"t": 7.0, "kind": "go", "robot": "r2", "task": "T1"},
        {"t": 8.0, "kind": "stop", "robot": "r2", "task": "T1"},
        {"t": 9.0, "kind": "go", "robot": "r2", "task": "T3"},  # going on ends the wait
        {"t": 10.0, "kind": "task_done", "robot": "r1", "task": "T1"},
        {"t": 10.5, "kind": "go", "robot": "ghost", "task": "T9"},  # not in the run
        {"t": 11.0, "kind": "stop", "robot": "r2", "task": "T3"},
    ]
    segs, waits = task_segments(trace, ["r1", "r2"], 12.0)
    assert segs == {
        "r1": [(0.0, 10.0, "T1")],
        "r2": [(0.0, 6.0, "T2"), (7.0, 9.0, "T1"), (9.0, 12.0, "T3")],
    }
    assert waits == {"r1": [(2.0, 5.0)], "r2": [(8.0, 9.0), (11.0, 12.0)]}  # to the end


def test_the_small_study_timelines_match_its_records(study: tuple[Path, Path]) -> None:
    out, _ = study
    for trace_file in (out / "traces").iterdir():
        rec = next(
            r
            for r in map(json.loads, (out / "runs.jsonl").read_text().splitlines())
            if r["run_id"] == trace_file.stem
        )
        trace = [json.loads(line) for line in trace_file.read_text().splitlines()]
        robots = [r["id"] for r in rec["robots"]]
        segs, waits = task_segments(trace, robots, rec["sim_time_s"])
        done = {t["id"]: t for t in rec["tasks"]}
        for task in done.values():  # the completer's last segment ends at completion
            last = segs[task["completed_by"]][-1]
            assert last[2] == task["id"] and last[1] == pytest.approx(task["completed_at_s"])
        for r in rec["robots"]:
            waited = sum(t1 - t0 for t0, t1 in waits[r["id"]])
            assert waited == pytest.approx(r["waiting_time_s"], abs=1e-6)


def test_report_needs_no_shared_state(study: tuple[Path, Path], tmp_path: Path) -> None:
    """The study folder alone makes the same report, wherever it is moved."""
    out, rep = study
    moved = tmp_path / "moved"
    shutil.copytree(out, moved, ignore=shutil.ignore_patterns("report"))
    assert invoke("report", moved).exit_code == 0
    assert (moved / "report" / "table.csv").read_bytes() == (rep / "table.csv").read_bytes()
    a = (moved / "report" / "index.html").read_text()
    b = (rep / "index.html").read_text()
    assert embedded_pngs(a) == embedded_pngs(b)  # figures are deterministic


def test_signed_rank_p_equals_scipys_wilcoxon() -> None:
    """The enumerated sign-flip test gives scipy's p-value, ties and zeros included (the
    cases scipy answers by a permutation test) and without them (passed to scipy)."""
    import warnings

    from scipy.stats import wilcoxon

    from desmrta.report.stats import signed_rank_p

    rng = np.random.default_rng(7)
    checked = 0
    # scipy's reference is the slow permutation test (60 ms at 10 pairs): mostly small
    # samples, a few at scipy's limit of 13 pairs and beyond it
    sizes = [int(n) for n in rng.integers(1, 11, size=160)] + [12, 13, 13, 14, 20, 30] * 2
    for trial, n in enumerate(sizes):
        draws = [
            rng.normal(size=n),
            rng.integers(-3, 4, size=n).astype(float),
            np.round(rng.normal(size=n), 1),
            rng.choice([0.0, 1.5, -1.5, 2.0, -0.5], size=n),
        ]
        d = draws[trial % 4]
        if not np.count_nonzero(d):
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = float(wilcoxon(d, zero_method="wilcox").pvalue)
        assert signed_rank_p(d) == pytest.approx(ref, rel=1e-12), d
        checked += 1
    assert checked > 150


# --- effect sizes and multiplicity -----------------------------------------------------------


def test_hodges_lehmann_is_the_median_of_walsh_averages_with_the_signed_rank_interval() -> None:
    from itertools import combinations_with_replacement, product

    from desmrta.report.stats import hodges_lehmann

    d = np.array([1.5, -0.5, 2.0, 3.0, 0.75, 1.25, 2.5, -1.0, 0.1, 4.0])
    walsh = sorted((a + b) / 2 for a, b in combinations_with_replacement(d, 2))
    est, lo, hi, coverage = hodges_lehmann(d)
    assert est == pytest.approx(np.median(walsh))
    # n = 10: P(T ≤ 8) = 25/1024 ≤ 2.5 % < P(T ≤ 9): the 9th smallest and largest of 55
    # (Hollander & Wolfe's table: n = 10, two-sided 95 %, C = 9)
    assert (lo, hi) == (walsh[8], walsh[-9])
    assert coverage == pytest.approx(1 - 2 * 25 / 1024)
    # the exact null distribution by brute force over all 2¹⁰ sign patterns
    sums = [sum(r for r, s in zip(range(1, 11), signs, strict=True) if s)
            for signs in product([0, 1], repeat=10)]  # fmt: skip
    assert sum(t <= 8 for t in sums) == 25
    # five pairs reach no 95 % interval (P(T = 0) = 1/32 > 2.5 %); six do
    assert hodges_lehmann(d[:5])[1:] == (None, None, None)
    six = sorted((a + b) / 2 for a, b in combinations_with_replacement(d[:6], 2))
    assert hodges_lehmann(d[:6])[1:3] == (six[0], six[-1])  # P(T = 0) = 1/64: k = 1


def test_cliffs_delta_counts_dominance_over_all_pairs() -> None:
    from desmrta.report.stats import cliffs_delta, delta_magnitude

    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = rng.integers(0, 5, 7).astype(float), rng.integers(0, 5, 7).astype(float)
        brute = (np.sign(b[:, None] - a[None, :])).mean()
        assert cliffs_delta(a, b) == pytest.approx(brute)
    assert cliffs_delta(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == 1.0
    assert cliffs_delta(np.array([2.0, 2.0]), np.array([2.0, 2.0])) == 0.0
    assert [delta_magnitude(x) for x in (0.1, -0.2, 0.4, -0.9)] == [
        "negligible",
        "small",
        "medium",
        "large",
    ]


def test_holm_adjusts_step_down_and_keeps_the_order() -> None:
    from desmrta.report.stats import holm

    # m = 4 tests: 4·0.01, 3·0.02, max(2·0.03, 0.06), max(0.04, 0.06); None is no test
    assert holm([0.03, None, 0.01, 0.04, 0.02]) == pytest.approx([0.06, None, 0.04, 0.06, 0.06])
    assert holm([0.5, 0.9]) == [1.0, 1.0]  # capped at 1
    assert holm([]) == []


def test_paired_comparisons_carry_effect_sizes_and_holm_p_values() -> None:
    from desmrta.report.stats import holm, p_method

    a = [10.0, 12.0, 11.0, 15.0, 9.0, 14.0, 13.0, 10.5]
    d = [1.5, -0.5, 2.0, 3.0, 0.75, 1.25, 2.5, -1.0]
    rows = [row("non-adaptive", "global", r, metrics(v, M3=v)) for r, v in enumerate(a)]
    rows += [row("arbr", "global", r, metrics(v + x, M3=v - 2 * x))
             for r, (v, x) in enumerate(zip(a, d, strict=True))]  # fmt: skip
    comps = paired(rows, seed=1)
    c = next(c for c in comps if c.metric == "M1")
    assert c.hl is not None and c.hl_low is not None and c.hl_high is not None
    assert c.hl_low <= c.hl <= c.hl_high and c.hl_confidence is not None
    assert c.cliffs_delta is not None and -1.0 <= c.cliffs_delta <= 1.0
    assert c.p_method == p_method(np.array(d)) == "exact"
    assert [x.p_holm for x in comps] == holm([x.p_value for x in comps])
    # M3's differences are −2 × M1's: the same ranks, the same p; two tests, so Holm
    # doubles both (M2, M4 and M5 are identical in every pair: no test)
    m3 = next(c for c in comps if c.metric == "M3")
    assert c.p_value is not None and m3.p_value == pytest.approx(c.p_value)
    assert c.p_holm == pytest.approx(2 * c.p_value) and m3.p_holm == pytest.approx(c.p_holm)
    assert sum(x.p_value is not None for x in comps) == 2
    assert p_method(np.array([1.0, 1.0, 2.0])) == "exact (all 2ⁿ sign patterns)"
    assert p_method(np.arange(1.0, 60.0)) == "normal approximation"


def test_a_metric_without_info_keeps_its_bare_name() -> None:
    from desmrta.interfaces import MetricInfo
    from desmrta.report.tables import labels, metric_info

    info = metric_info(["M1", "M4", "third_party_value"])
    assert info["M1"] == MetricInfo("total distance travelled", "m")
    assert info["third_party_value"] is None
    assert labels(info) == {
        "M1": "M1 total distance travelled [m]",
        "M4": "M4 max metric steps in a social area [steps]",
        "third_party_value": "third_party_value",
    }


def test_a_study_whose_scenario_files_are_gone_still_gets_its_maps(
    study: tuple[Path, Path], tmp_path: Path
) -> None:
    """The journal names the scenario file the world came from; moved to a machine without
    it, the report draws the paths on white and says why."""
    out, _ = study
    moved = tmp_path / "moved"
    shutil.copytree(out, moved, ignore=shutil.ignore_patterns("report"))
    journal = moved / "runs.jsonl"
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    for r in rows:
        r["scenario_file"] = str(tmp_path / "gone" / "r-i.toml")
    journal.write_text("".join(json.dumps(r) + "\n" for r in rows))
    result = invoke("report", moved)
    assert result.exit_code == 0, result.output
    page = (moved / "report" / "index.html").read_text()
    assert "R-I (world not drawn: the scenario file is gone)" in page
    assert (moved / "report" / "img" / "map-0.svg").is_file()


def test_figures_come_in_the_order_of_table_ii(tmp_path: Path) -> None:
    src = tmp_path / "study"
    src.mkdir()
    (src / "manifest.json").write_text(json.dumps({"study_name": "order", "root_seed": 1}))
    rows = [row("non-adaptive", "global", r, metrics(1.0 + r), scenario="Zeta") for r in range(2)]
    rows += [row("non-adaptive", "global", r, metrics(2.0), scenario="Alpha") for r in range(2)]
    for k, r in enumerate(rows):
        r["index"] = k  # the study ran Zeta first
    (src / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert invoke("report", src).exit_code == 0
    page = (src / "report" / "index.html").read_text()
    table = page[page.index("<h2>Table II") : page.index("<h2>Paired")]
    figs = page[page.index("<h2>Metrics per code") :]
    assert table.index(">Alpha<") < table.index(">Zeta<")
    assert figs.index("alt='Alpha'") < figs.index("alt='Zeta'")
