"""The report's one HTML page, in the order a reader reads it: a table of contents, the
Table II view, the paired comparisons by configuration, the figures, every run, and where
it all comes from.

Every string from a user's file (study, scenario, robot and task ids, parameters, plugin
names) goes through :func:`html.escape`; the page has no script and loads nothing: its
figures are embedded as PNG, and its links point at the files beside it.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from desmrta.report.stats import Comparison, TableRow
from desmrta.report.tables import COMPARISON_HEAD, comparison_cells, grouped, table_body, table_head
from desmrta.study.journal import plugin_text

STYLE = (
    "body{font-family:sans-serif;font-size:15px;line-height:1.4;max-width:1200px;margin:auto;"
    "padding:1em}table{border-collapse:collapse;font-size:13px;margin:.4em 0 1em}"
    "td,th{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}"
    "th{background:#f4f4f4}img{max-width:100%;border:1px solid #eee}code{background:#f4f4f4}"
    "figcaption{font-size:13px}nav li{margin:.1em 0}.same{color:#555;font-size:13px}"
)


class Figure(NamedTuple):
    """One figure of the report: its section, configuration, caption and two files."""

    section: str
    config: str
    caption: str
    png: Path
    svg: Path


def _e(value: object) -> str:
    return html.escape(str(value), quote=True)


def _table(head: Sequence[str], body: Sequence[Sequence[str]], *, id: str = "") -> str:
    buf = io.StringIO()
    buf.write(f"<table id='{_e(id)}'>" if id else "<table>")
    buf.write("<tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>")
    for row in body:
        buf.write("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>")
    buf.write("</table>")
    return buf.getvalue()


def _link(name: str) -> str:
    return f"<a href='{_e(name)}'>{_e(name)}</a>"


def render(
    manifest: Mapping[str, Any],
    rows: Sequence[Mapping[str, Any]],
    trows: Sequence[TableRow],
    comps: Sequence[Comparison],
    label: Mapping[str, str],
    images: Sequence[Figure],
    files: Sequence[str],
    test: str,
    rerun: Callable[[Mapping[str, Any]], str],
) -> str:
    """The page (see the module docstring)."""
    name = str(manifest.get("study_name"))
    failed = [r for r in rows if r.get("status") != "ok"]
    sections: list[tuple[str, str, str]] = [  # (id, heading, body)
        ("table-ii", "Table II layout (median / mean)", _table_ii(trows, label)),
        ("comparisons", "Paired comparisons (B − A, same seeds)", _comparisons(comps, label, test)),
    ]
    for k, heading in enumerate(dict.fromkeys(f.section for f in images)):
        sections.append(
            (f"figures-{k}", heading, _figures([f for f in images if f.section == heading]))
        )
    if failed:
        sections.append(("failed", "Failed runs (not in the tables)", _failed(failed)))
    sections.append(("runs", "Every run and the report's files", _files(rows, files)))
    sections.append(("provenance", "Provenance", _provenance(manifest, rows, rerun)))
    toc = "".join(f"<li><a href='#{sid}'>{_e(h)}</a></li>" for sid, h, _ in sections)
    parts = [
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>desmrta report: {_e(name)}</title><style>{STYLE}</style></head><body>",
        f"<h1>Study {_e(name)}</h1>",
        f"<p>{len(rows)} runs in the journal, {len(failed)} failed; "
        f"{len({(r.scenario, r.params) for r in trows})} configuration(s). Tables: "
        + ", ".join(_link(f) for f in files)
        + ".</p>",
        f"<nav id='contents'><h2>Contents</h2><ol>{toc}</ol></nav>",
    ]
    parts += [f"<section id='{sid}'><h2>{_e(h)}</h2>{body}</section>" for sid, h, body in sections]
    parts.append("</body></html>")
    return "\n".join(parts)


def _table_ii(trows: Sequence[TableRow], label: Mapping[str, str]) -> str:
    return _table(table_head(label), table_body(trows, label), id="table-ii-data")


def _comparisons(comps: Sequence[Comparison], label: Mapping[str, str], test: str) -> str:
    parts = [
        f"<p>Test: {_e(test)}. <b>Holm p</b>: adjusted by Holm's step-down method over all "
        f"{sum(c.p_value is not None for c in comps)} p-values of this report. <b>Median "
        "diff (HL)</b>: the Hodges–Lehmann estimate (median of the Walsh averages of the "
        "paired differences) with its distribution-free 95 % interval from the signed-rank "
        "distribution (none below 6 pairs); <b>mean diff</b>: with a percentile bootstrap "
        "95 % interval (scipy.stats.bootstrap, seeded by the study's root seed); <b>Cliff's "
        "δ</b>: P(B &gt; A) − P(B &lt; A) over all pairs of runs, read as negligible "
        "(|δ| &lt; 0.147), small (&lt; 0.33), medium (&lt; 0.474) or large (Romano et al. "
        "2006). The note says when a p-value rests on too few pairs, or how it was computed.</p>"
    ]
    for k, ((scen, params), pairs) in enumerate(grouped(comps).items()):
        title = f"{scen}{' ' + params if params else ''}"
        parts.append(f"<h3 id='comparisons-{k}'>{_e(title)}</h3>")
        for (a, b), cs in pairs.items():
            parts.append(f"<h4>{_e(b)} − {_e(a)}</h4>")
            shown = [comparison_cells(c, label) for c in cs if not c.identical]
            if shown:
                parts.append(_table(COMPARISON_HEAD, shown))
            same = [label.get(c.metric, c.metric) for c in cs if c.identical]
            if same:
                parts.append(f"<p class='same'>Identical in every pair: {_e(', '.join(same))}.</p>")
    return "".join(parts)


def _figures(images: Sequence[Figure]) -> str:
    parts = []
    for f in images:
        data = base64.b64encode(f.png.read_bytes()).decode("ascii")
        svg = f"img/{f.svg.name}"
        parts.append(
            f"<figure><img alt='{_e(f.caption)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{_e(f.caption)} · <a href='{_e(svg)}'>SVG</a></figcaption></figure>"
        )
    return "".join(parts)


def _failed(failed: Sequence[Mapping[str, Any]]) -> str:
    body = []
    for r in sorted(failed, key=lambda r: int(r["index"])):
        last = (r.get("error") or "").strip().splitlines()[-1:] or [""]
        body.append([str(r["run_id"]), str(r.get("strategy")), str(r.get("perception")), last[0]])
    return _table(["run", "strategy", "perception", "error"], body)


def _files(rows: Sequence[Mapping[str, Any]], files: Sequence[str]) -> str:
    what = {
        "table.md": "Table II layout, Markdown",
        "table.csv": "Table II layout, CSV (median and mean per metric)",
        "comparisons.md": "paired comparisons, Markdown",
        "comparisons.csv": "paired comparisons, CSV (every statistic, unrounded)",
        "runs.csv": "every run: configuration, seed, status, every metric and counter",
    }
    items = "".join(f"<li>{_link(f)}: {_e(what.get(f, ''))}</li>" for f in files)
    return (
        f"<p>The {len(rows)} runs of the journal, one row each, are in {_link('runs.csv')}. "
        "Every figure is also an SVG file in <code>img/</code>, linked under it.</p>"
        f"<ul>{items}</ul>"
    )


def _provenance(
    manifest: Mapping[str, Any],
    rows: Sequence[Mapping[str, Any]],
    rerun: Callable[[Mapping[str, Any]], str],
) -> str:
    seeds = sorted({int(r["seed"]) for r in rows if r.get("seed") is not None})
    plugins = ", ".join(
        f"{k} ({plugin_text(v)})" for k, v in sorted((manifest.get("plugins") or {}).items())
    )
    items = [
        f"study file <code>{_e(manifest.get('study_file'))}</code>, sha256 "
        f"<code>{_e(manifest.get('study_hash'))}</code>",
        f"desmrta {_e(manifest.get('desmrta_version'))}, Python {_e(manifest.get('python'))}, "
        f"numpy {_e(manifest.get('numpy'))}; plugins: {_e(plugins)}",
        f"root seed {_e(manifest.get('root_seed'))}; {_e(manifest.get('runs_per_cell'))} runs "
        f"per cell; run seeds {_e(', '.join(str(s) for s in seeds[:12]))}"
        + (" …" if len(seeds) > 12 else ""),
        f"started {_e(manifest.get('started'))}, ended {_e(manifest.get('ended'))}",
        f"rerun: <code>{_e(rerun(manifest))}</code> (the results do not depend on --executor "
        "or --jobs)",
    ]
    return "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"
