"""``desmrta report``: a study's journal → tables, figures and one self-contained HTML page."""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import shlex
from collections import defaultdict
from pathlib import Path
from typing import Any

from desmrta.errors import UserError
from desmrta.report import figures
from desmrta.report.stats import METRICS, Comparison, TableRow, code, paired, table
from desmrta.study.journal import MANIFEST, latest_rows, plugin_text, read_rows


def build_report(study_dir: str | Path, out: str | Path | None = None) -> Path:
    """Write the report of the study in ``study_dir`` and return its folder."""
    src = Path(study_dir)
    if not (src / MANIFEST).exists():
        raise UserError(
            "not a study folder (no manifest.json): run `desmrta study run` first", file=src
        )
    try:
        manifest = json.loads((src / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"unreadable manifest: {exc}", file=src / MANIFEST) from None
    # a retried run's earlier failed rows are history, not results
    rows = latest_rows(read_rows(src / "runs.jsonl")[0])
    if not rows:
        raise UserError("the study's journal has no finished runs yet", file=src / "runs.jsonl")
    dest = Path(out) if out is not None else src / "report"
    if dest.exists() and not dest.is_dir():
        raise UserError("expected a folder for --out, found a file", file=dest)
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "img").mkdir(exist_ok=True)
    trows = table(rows)
    comps = paired(rows, seed=int(manifest.get("root_seed", 0)))
    head = provenance_markdown(manifest)
    (dest / "table.md").write_text(head + table_markdown(trows), encoding="utf-8")
    _table_csv(trows, dest / "table.csv")
    (dest / "comparisons.md").write_text(head + comparisons_markdown(comps), encoding="utf-8")
    _comparisons_csv(comps, dest / "comparisons.csv")
    images = _figures(src, rows, dest)
    (dest / "index.html").write_text(
        _html(manifest, rows, trows, comps, images, dest), encoding="utf-8"
    )
    return dest


def _fmt(v: float | None, digits: int = 2) -> str:
    if v is None:
        return "–"
    if abs(v) >= 1000:
        return f"{v:.0f}"
    return f"{v:.{digits}f}"


def provenance_markdown(manifest: dict[str, Any]) -> str:
    """Which study, file hash, versions and seeds a table comes from (Markdown lines)."""
    return (
        f"Study {manifest.get('study_name')}: `{manifest.get('study_file')}` "
        f"(sha256 `{manifest.get('study_hash')}`), desmrta {manifest.get('desmrta_version')}, "
        f"root seed {manifest.get('root_seed')}, {manifest.get('runs_per_cell')} runs per cell. "
        f"Rerun: `{rerun_command(manifest)}`\n\n"
    )


def table_markdown(trows: list[TableRow]) -> str:
    head = (
        "| scenario | params | code | runs | finished | "
        + " | ".join(f"{m} median / mean" for m in METRICS)
        + " |\n"
    )
    sep = "|" + "---|" * (5 + len(METRICS)) + "\n"
    lines = [
        f"| {r.scenario} | {r.params or '–'} | {r.code} | {r.n} | {r.finished} | "
        + " | ".join(f"{_fmt(r.median[m])} / {_fmt(r.mean[m])}" for m in METRICS)
        + " |"
        for r in trows
    ]
    return head + sep + "\n".join(lines) + "\n"


def _table_csv(trows: list[TableRow], path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["scenario", "params", "code", "strategy", "perception", "runs", "finished"]
            + [f"{m}_{s}" for m in METRICS for s in ("median", "mean")]
        )
        for r in trows:
            w.writerow(
                [r.scenario, r.params, r.code, r.strategy, r.perception, r.n, r.finished]
                + [x for m in METRICS for x in (r.median[m], r.mean[m])]
            )


def comparisons_markdown(comps: list[Comparison]) -> str:
    head = (
        "| scenario | params | metric | B − A | pairs | mean difference | 95 % CI (bootstrap) "
        "| Wilcoxon p | note |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = [
        f"| {c.scenario} | {c.params or '–'} | {c.metric} | {c.b} − {c.a} | {c.n} | "
        f"{_fmt(c.mean_diff, 3)} | [{_fmt(c.ci_low, 3)}, {_fmt(c.ci_high, 3)}] | "
        f"{'–' if c.p_value is None else f'{c.p_value:.3g}'} | {c.note} |"
        for c in comps
    ]
    return head + "\n".join(lines) + "\n"


def _comparisons_csv(comps: list[Comparison], path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "scenario",
                "params",
                "metric",
                "a",
                "b",
                "pairs",
                "mean_diff",
                "ci_low",
                "ci_high",
                "p_value",
                "note",
            ]
        )
        for c in comps:
            w.writerow(
                [
                    c.scenario,
                    c.params,
                    c.metric,
                    c.a,
                    c.b,
                    c.n,
                    c.mean_diff,
                    c.ci_low,
                    c.ci_high,
                    c.p_value,
                    c.note,
                ]
            )


BOXES = "Metrics per code (cf. the paper's Figs. 5 and 8)"
TIMELINES = "Task assignment over time, waiting in yellow (cf. Figs. 6 and 9)"
RISKS = "Risk over time per robot and task (cf. Fig. 7)"


def _figures(src: Path, rows: list[dict[str, Any]], dest: Path) -> list[tuple[str, str, Path]]:
    """(section, caption, png) of every figure written, section by section."""
    ok = [r for r in rows if r.get("status") == "ok"]
    by_scen: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in ok:
        by_scen[str(r.get("scenario"))].append(r)
    jobs: list[_Job] = [
        ("box", scen, rs, src, dest / "img" / f"box-{i}.png")
        for i, (scen, rs) in enumerate(sorted(by_scen.items()))
    ]
    # the first run of each cell that finished and kept its trace (run 0 unless it failed)
    first: dict[str, dict[str, Any]] = {}
    for r in sorted(ok, key=lambda r: (int(r["run"]), int(r["index"]))):
        if r["cell"] not in first and (src / "traces" / f"{r['run_id']}.jsonl").exists():
            first[r["cell"]] = r
    for r in sorted(first.values(), key=lambda r: int(r["index"])):
        params = _params(r)
        title = (
            f"{r['scenario']}{' ' + params if params else ''} "
            f"{code(r['strategy'], r['perception'])} run {r['run']} (seed {r['seed']})"
        )
        jobs.append(("run", title, [r], src, dest / "img"))
    out: dict[str, list[tuple[str, str, Path]]] = {BOXES: [], TIMELINES: [], RISKS: []}
    for made in _map(_render, jobs):
        for fig in made:
            out[fig[0]].append(fig)
    return [fig for section in out.values() for fig in section]


#: ("box", scenario, its rows, study folder, png) or ("run", title, [row], study folder, img dir)
_Job = tuple[str, str, list[dict[str, Any]], Path, Path]


def _render(job: _Job) -> list[tuple[str, str, Path]]:
    kind, title, rs, src, target = job
    if kind == "box":
        figures.boxplots(title, rs, target)
        return [(BOXES, title, target)]
    r = rs[0]
    tpath = src / "traces" / f"{r['run_id']}.jsonl"
    trace = [json.loads(line) for line in tpath.read_text(encoding="utf-8").splitlines() if line]
    made = [(TIMELINES, title, target / f"timeline-{r['run_id']}.png")]
    figures.timeline(title, r, trace, made[0][2])
    risk = target / f"risk-{r['run_id']}.png"
    if figures.risk_plot(title, trace, risk):
        made.append((RISKS, title, risk))
    return made


def _map(fn: Any, jobs: list[_Job]) -> list[list[tuple[str, str, Path]]]:
    """``fn`` over ``jobs`` in order, on every core where processes can be forked: the
    figures are most of a report's time (54 of them for the paper study, 80 ms each),
    and each is drawn from its own rows and trace, so they are drawn side by side."""
    import multiprocessing as mp
    import os

    workers = min(len(jobs), os.cpu_count() or 1)
    if workers < 2 or "fork" not in mp.get_all_start_methods():
        return [fn(j) for j in jobs]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork")) as pool:
        return list(pool.map(fn, jobs, chunksize=1))


def _params(row: dict[str, Any]) -> str:
    return ",".join(f"{k}={v}" for k, v in sorted((row.get("params") or {}).items()))


def rerun_command(manifest: dict[str, Any]) -> str:
    """The commands that redo a study and its report from scratch."""
    cmd = ["desmrta", "study", "run", str(manifest.get("study_file")), "--out", "NEW_DIR"]
    if manifest.get("runs_override") is not None:
        cmd += ["--runs", str(manifest["runs_override"])]
    return shlex.join(cmd) + " && desmrta report NEW_DIR"


def _html(
    manifest: dict[str, Any],
    rows: list[dict[str, Any]],
    trows: list[TableRow],
    comps: list[Comparison],
    images: list[tuple[str, str, Path]],
    dest: Path,
) -> str:
    e = html.escape
    failed = [r for r in rows if r.get("status") != "ok"]
    seeds = sorted({int(r["seed"]) for r in rows if r.get("seed") is not None})
    plugins = manifest.get("plugins") or {}
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>desmrta report: {e(str(manifest.get('study_name')))}</title>",
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}"
        "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:2px 5px}"
        "img{max-width:100%;border:1px solid #eee}code{background:#f4f4f4}</style></head><body>",
        f"<h1>Study {e(str(manifest.get('study_name')))}</h1>",
        "<ul>",
        f"<li>study file <code>{e(str(manifest.get('study_file')))}</code>, sha256 "
        f"<code>{e(str(manifest.get('study_hash')))}</code></li>",
        f"<li>desmrta {e(str(manifest.get('desmrta_version')))}, Python "
        f"{e(str(manifest.get('python')))}, numpy {e(str(manifest.get('numpy')))}; plugins: "
        + e(", ".join(f"{k} ({plugin_text(v)})" for k, v in sorted(plugins.items())))
        + "</li>",
        f"<li>root seed {e(str(manifest.get('root_seed')))}; {manifest.get('runs_per_cell')} "
        f"runs per cell; run seeds {e(', '.join(str(s) for s in seeds[:12]))}"
        f"{' …' if len(seeds) > 12 else ''}</li>",
        f"<li>{len(rows)} runs in the journal, {len(failed)} failed; started "
        f"{e(str(manifest.get('started')))}, ended {e(str(manifest.get('ended')))}</li>",
        f"<li>rerun: <code>{e(rerun_command(manifest))}</code> (the results do not depend "
        "on --executor or --jobs)</li>",
        "</ul>",
        _html_failed(failed),
        "<h2>Paired comparisons (B − A, same seeds)</h2>",
        _html_table(
            [
                "scenario",
                "params",
                "metric",
                "B − A",
                "pairs",
                "mean diff",
                "95 % CI",
                "Wilcoxon p",
                "note",
            ],
            [
                [
                    c.scenario,
                    c.params or "–",
                    c.metric,
                    f"{c.b} − {c.a}",
                    str(c.n),
                    _fmt(c.mean_diff, 3),
                    f"[{_fmt(c.ci_low, 3)}, {_fmt(c.ci_high, 3)}]",
                    "–" if c.p_value is None else f"{c.p_value:.3g}",
                    c.note,
                ]
                for c in comps
            ],
        ),
        "<h2>Table II layout (median / mean)</h2>",
        _html_table(
            ["scenario", "params", "code", "runs", "finished", *METRICS],
            [
                [r.scenario, r.params or "–", r.code, str(r.n), str(r.finished)]
                + [f"{_fmt(r.median[m])} / {_fmt(r.mean[m])}" for m in METRICS]
                for r in trows
            ],
        ),
    ]
    section = None
    for sec, caption, png in images:
        if sec != section:
            parts.append(f"<h2>{e(sec)}</h2>")
            section = sec
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        parts.append(
            f"<figure><img alt='{e(caption)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{e(caption)}</figcaption></figure>"
        )
    parts.append("</body></html>")
    return "\n".join(parts)


def _html_failed(failed: list[dict[str, Any]]) -> str:
    if not failed:
        return ""
    body = []
    for r in sorted(failed, key=lambda r: int(r["index"])):
        last = (r.get("error") or "").strip().splitlines()[-1:] or [""]
        body.append([r["run_id"], str(r.get("strategy")), str(r.get("perception")), last[0]])
    return "<h2>Failed runs (not in the tables)</h2>" + _html_table(
        ["run", "strategy", "perception", "error"], body
    )


def _html_table(head: list[str], body: list[list[str]]) -> str:
    e = html.escape
    buf = io.StringIO()
    buf.write("<table><tr>" + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr>")
    for row in body:
        buf.write("<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>")
    buf.write("</table>")
    return buf.getvalue()
