"""The report's tables as Markdown and CSV: Table II, the paired comparisons, every run.

Metric columns are labelled with the metric plugin's title and unit
(:class:`desmrta.interfaces.MetricInfo`), e.g. ``M1 total distance travelled [m]``; a
metric whose plugin declares none (or is no longer installed) keeps its bare name.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from desmrta.interfaces import MetricInfo
from desmrta.report.codes import Codes, study_codes
from desmrta.report.stats import Comparison, TableRow, delta_magnitude

#: counters of the run record, one column each in runs.csv
COUNTERS = (
    "active_coordinations",
    "rebids",
    "messages_sent",
    "messages_lost",
    "duplicate_executions",
)


def metric_info(names: Iterable[str]) -> dict[str, MetricInfo | None]:
    """What the installed metric plugins say about each of ``names`` (``None``: nothing)."""
    from desmrta.plugins import default_registries

    known: dict[str, MetricInfo] = {}
    for entry in default_registries().metrics.entries():
        for name, info in (getattr(entry.obj, "info", None) or {}).items():
            known.setdefault(str(name), info)
    return {n: known.get(n) for n in names}


def labels(info: Mapping[str, MetricInfo | None]) -> dict[str, str]:
    """``M1 total distance travelled [m]`` per metric; the bare name without an info."""
    return {n: (i.label(n) if i is not None else n) for n, i in info.items()}


def fmt(v: float | None, digits: int = 2) -> str:
    if v is None:
        return "–"
    if abs(v) >= 1000:
        return f"{v:.0f}"
    return f"{v:.{digits}f}"


def fmt_p(p: float | None) -> str:
    return "–" if p is None else f"{p:.3g}"


def interval(lo: float | None, hi: float | None, digits: int = 3) -> str:
    return "–" if lo is None or hi is None else f"[{fmt(lo, digits)}, {fmt(hi, digits)}]"


def md_cell(text: str) -> str:
    """A Markdown table cell: a ``|`` in a user's name would split the row."""
    return text.replace("|", "\\|").replace("\n", " ")


def md_table(head: Sequence[str], body: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(md_cell(h) for h in head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(md_cell(c) for c in row) + " |" for row in body]
    return "\n".join(lines) + "\n"


def csv_text(head: Sequence[str], body: Iterable[Sequence[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    w.writerows(body)
    return buf.getvalue()


# --- Table II -----------------------------------------------------------------------------


def table_head(label: Mapping[str, str]) -> list[str]:
    return ["scenario", "params", "code", "runs", "finished"] + [
        f"{label[m]} median / mean" for m in label
    ]


def table_body(trows: Sequence[TableRow], label: Mapping[str, str]) -> list[list[str]]:
    return [
        [r.scenario, r.params or "–", r.code, str(r.n), str(r.finished)]
        + [f"{fmt(r.median[m])} / {fmt(r.mean[m])}" for m in label]
        for r in trows
    ]


def table_markdown(trows: Sequence[TableRow], label: Mapping[str, str]) -> str:
    return md_table(table_head(label), table_body(trows, label))


def table_csv(trows: Sequence[TableRow], label: Mapping[str, str]) -> str:
    head = ["scenario", "params", "code", "strategy", "perception", "runs", "finished"]
    head += [f"{label[m]} {stat}" for m in label for stat in ("median", "mean")]
    return csv_text(
        head,
        (
            [r.scenario, r.params, r.code, r.strategy, r.perception, r.n, r.finished]
            + [x for m in label for x in (r.median[m], r.mean[m])]
            for r in trows
        ),
    )


# --- comparisons --------------------------------------------------------------------------

COMPARISON_HEAD = [
    "metric",
    "pairs",
    "median diff (HL) [95 % CI]",
    "mean diff [95 % CI, bootstrap]",
    "Cliff's δ",
    "Wilcoxon p",
    "Holm p",
    "note",
]


def comparison_cells(c: Comparison, label: Mapping[str, str]) -> list[str]:
    hl = fmt(c.hl, 3) + " " + interval(c.hl_low, c.hl_high)
    delta = (
        "–"
        if c.cliffs_delta is None
        else f"{c.cliffs_delta:+.2f} ({delta_magnitude(c.cliffs_delta)})"
    )
    return [
        label.get(c.metric, c.metric),
        str(c.n),
        hl,
        f"{fmt(c.mean_diff, 3)} {interval(c.ci_low, c.ci_high)}",
        delta,
        fmt_p(c.p_value),
        fmt_p(c.p_holm),
        c.note or c.p_method,
    ]


def grouped(
    comps: Sequence[Comparison],
) -> dict[tuple[str, str], dict[tuple[str, str], list[Comparison]]]:
    """Comparisons by configuration (scenario, params), then by pair (A, B), in order."""
    out: dict[tuple[str, str], dict[tuple[str, str], list[Comparison]]] = {}
    for c in comps:
        out.setdefault((c.scenario, c.params), {}).setdefault((c.a, c.b), []).append(c)
    return out


def comparisons_markdown(comps: Sequence[Comparison], label: Mapping[str, str], test: str) -> str:
    parts = [f"B − A per configuration and pair of codes. Test: {test}.\n"]
    for (scen, params), pairs in grouped(comps).items():
        parts.append(f"\n## {md_cell(scen)}{' ' + md_cell(params) if params else ''}\n")
        for (a, b), cs in pairs.items():
            parts.append(f"\n### {b} − {a}\n\n")
            shown = [c for c in cs if not c.identical]
            if shown:
                parts.append(md_table(COMPARISON_HEAD, (comparison_cells(c, label) for c in shown)))
            same = [label.get(c.metric, c.metric) for c in cs if c.identical]
            if same:
                parts.append(f"\nIdentical in every pair: {md_cell(', '.join(same))}.\n")
    return "".join(parts)


def comparisons_csv(comps: Sequence[Comparison], info: Mapping[str, MetricInfo | None]) -> str:
    head = [
        "scenario", "params", "metric", "title", "unit", "a", "b", "pairs",
        "hl_median_diff", "hl_ci_low", "hl_ci_high", "hl_ci_coverage",
        "mean_diff", "ci_low", "ci_high", "cliffs_delta", "delta_magnitude",
        "p_value", "p_holm", "p_method", "note",
    ]  # fmt: skip

    def row(c: Comparison) -> list[Any]:
        i = info.get(c.metric)
        return [
            c.scenario, c.params, c.metric, i.title if i else "", i.unit if i else "",
            c.a, c.b, c.n, c.hl, c.hl_low, c.hl_high, c.hl_confidence,
            c.mean_diff, c.ci_low, c.ci_high, c.cliffs_delta,
            "" if c.cliffs_delta is None else delta_magnitude(c.cliffs_delta),
            c.p_value, c.p_holm, c.p_method, c.note,
        ]  # fmt: skip

    return csv_text(head, (row(c) for c in comps))


# --- every run ----------------------------------------------------------------------------


def runs_csv(
    rows: Sequence[Mapping[str, Any]], label: Mapping[str, str], codes: Codes | None = None
) -> str:
    """One row per run of the journal (failed ones too), in run order: its configuration,
    seed, status, every metric and every counter."""
    codes = study_codes(rows) if codes is None else codes
    head = ["run_id", "scenario", "params", "code", "strategy", "perception", "run", "seed",
            "status", "finished", "sim_time_s", "wall_s"]  # fmt: skip
    head += [label[m] for m in label] + [f"counters.{k}" for k in COUNTERS]

    def cells(r: Mapping[str, Any]) -> list[Any]:
        params = ",".join(f"{k}={v}" for k, v in sorted((r.get("params") or {}).items()))
        m = r.get("metrics") or {}
        c = r.get("counters") or {}
        return [
            r.get("run_id"), r.get("scenario"), params,
            codes.code(str(r.get("strategy")), str(r.get("perception"))), r.get("strategy"),
            r.get("perception"), r.get("run"), r.get("seed"), r.get("status"),
            r.get("finished"), r.get("sim_time_s"), r.get("wall_s"),
        ] + [m.get(k) for k in label] + [c.get(k) for k in COUNTERS]  # fmt: skip

    ordered = sorted(rows, key=lambda r: int(r.get("index", 0)))
    return csv_text(head, (cells(r) for r in ordered))
