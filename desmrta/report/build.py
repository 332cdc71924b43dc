"""``desmrta report``: a study's journal → tables, figures and one self-contained HTML page."""

from __future__ import annotations

import json
import shlex
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from desmrta.errors import UserError
from desmrta.outputs import write_atomic
from desmrta.report import figures, tables
from desmrta.report.codes import Codes, metric_names, study_codes
from desmrta.report.page import Figure, render
from desmrta.report.stats import TEST, paired, table
from desmrta.study.journal import MANIFEST, latest_rows, read_rows

MAPS = "Paths and task timelines (cf. the paper's Figs. 2–4, 6 and 9)"
BOXES = "Metrics per code (cf. the paper's Figs. 5 and 8)"
RISKS = "Risk over time per robot and task (cf. Fig. 7)"
FLEET = "Tasks done, mission time and social cost against fleet size, per crowd level"
#: the files of the report, linked from the page
FILES = ("table.md", "table.csv", "comparisons.md", "comparisons.csv", "runs.csv")


@dataclass(frozen=True)
class ReportSummary:
    """What ``desmrta report`` wrote (``--json`` prints it, docs/run-record.md)."""

    out: Path
    study: str
    runs: int
    ok: int
    failed: int
    configurations: int
    comparisons: int
    files: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "report": str(self.out / "index.html"),
            "out": str(self.out),
            "study": self.study,
            "runs": self.runs,
            "ok": self.ok,
            "failed": self.failed,
            "configurations": self.configurations,
            "comparisons": self.comparisons,
            "files": list(self.files),
        }


def build_report(study_dir: str | Path, out: str | Path | None = None) -> ReportSummary:
    """Write the report of the study in ``study_dir`` (default folder ``DIR/report``).

    Raises:
        UserError: not a study folder, no finished runs, or ``out`` is a file.
    """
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
    info = tables.metric_info(metric_names(rows))
    label = tables.labels(info)
    # cells named and ordered as the study lists its strategies and perception models
    study = manifest.get("study")
    codes = study_codes(rows, study if isinstance(study, dict) else None)
    # the figures are most of a report's time: they are drawn on the other cores while
    # this process computes the tables and comparisons
    with _Drawing(_render, _figure_jobs(src, rows, manifest, label, codes, dest)) as drawing:
        trows = table(rows, list(label), codes)
        comps = paired(
            rows, seed=int(manifest.get("root_seed", 0)), metrics=list(label), codes=codes
        )
        head = provenance_markdown(manifest)
        texts = {
            "table.md": head + tables.table_markdown(trows, label),
            "table.csv": tables.table_csv(trows, label),
            "comparisons.md": head + tables.comparisons_markdown(comps, label, TEST),
            "comparisons.csv": tables.comparisons_csv(comps, info),
            "runs.csv": tables.runs_csv(rows, label, codes),
        }
        for name, text in texts.items():
            write_atomic(dest / name, text)
        images = _sections(drawing.results())
    _remove_stale(dest / "img", {p for f in images for p in (f.png, f.svg)})
    page = render(manifest, rows, trows, comps, label, images, FILES, TEST, rerun_command)
    write_atomic(dest / "index.html", page)
    written = [*FILES, "index.html"] + [
        str(p.relative_to(dest)) for f in images for p in (f.png, f.svg)
    ]
    ok = [r for r in rows if r.get("status") == "ok"]
    return ReportSummary(
        out=dest,
        study=str(manifest.get("study_name")),
        runs=len(rows),
        ok=len(ok),
        failed=len(rows) - len(ok),
        configurations=len({(r.scenario, r.params) for r in trows}),
        comparisons=len(comps),
        files=tuple(sorted(written)),
    )


def provenance_markdown(manifest: dict[str, Any]) -> str:
    """Which study, file hash, versions and seeds a table comes from (Markdown lines)."""
    return (
        f"Study {manifest.get('study_name')}: `{manifest.get('study_file')}` "
        f"(sha256 `{manifest.get('study_hash')}`), desmrta {manifest.get('desmrta_version')}, "
        f"root seed {manifest.get('root_seed')}, {manifest.get('runs_per_cell')} runs per cell. "
        f"Rerun: `{rerun_command(manifest)}`\n\n"
    )


def rerun_command(manifest: Mapping[str, Any]) -> str:
    """The commands that redo a study and its report from scratch."""
    cmd = ["desmrta", "study", "run", str(manifest.get("study_file")), "--out", "NEW_DIR"]
    if manifest.get("runs_override") is not None:
        cmd += ["--runs", str(manifest["runs_override"])]
    return shlex.join(cmd) + " && desmrta report NEW_DIR"


def _params(row: dict[str, Any]) -> str:
    return ",".join(f"{k}={v}" for k, v in sorted((row.get("params") or {}).items()))


def _configurations(rows: list[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """The ok runs by configuration (scenario, params), in the tables' order (by name), so
    the figures come in the order of Table II and the comparisons."""
    by: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in sorted(rows, key=lambda r: int(r["index"])):
        if r.get("status") == "ok" and r.get("scenario") is not None:
            by[(str(r["scenario"]), _params(r))].append(r)
    return dict(sorted(by.items()))


class _Box(NamedTuple):
    title: str
    rows: list[dict[str, Any]]
    labels: dict[str, str]
    codes: Codes
    png: Path


class _Fleet(NamedTuple):
    """A fleet-sizing figure: the runs of one world over several fleet sizes."""

    title: str
    rows: list[dict[str, Any]]
    labels: dict[str, str]
    codes: Codes
    png: Path


class _Config(NamedTuple):
    """A configuration's map figure and the risk plots of its chosen runs."""

    title: str
    world: Path | None
    runs: list[tuple[str, dict[str, Any], Path]]  # (caption, row, trace file) per code
    png: Path


def _figure_jobs(
    src: Path,
    rows: list[dict[str, Any]],
    manifest: dict[str, Any],
    label: dict[str, str],
    codes: Codes,
    dest: Path,
) -> list[_Box | _Config | _Fleet]:
    """What to draw: the fleet-sizing figure if the runs span fleet sizes, then
    configuration by configuration: its box plots, and its map and risk
    plots from the first kept trace of each code."""
    img = dest / "img"
    jobs: list[_Box | _Config | _Fleet] = []
    for k, ((scen, params), rs) in enumerate(_configurations(rows).items()):
        title = f"{scen}{' ' + params if params else ''}"
        jobs.append(_Box(title, rs, label, codes, img / f"box-{k}.png"))
        # per code, the first run that kept its trace (run 0 unless it failed)
        chosen: dict[str, tuple[str, dict[str, Any], Path]] = {}
        for r in sorted(rs, key=lambda r: (int(r["run"]), int(r["index"]))):
            c = codes.code(r["strategy"], r["perception"])
            trace = src / "traces" / f"{r['run_id']}.jsonl"
            if c not in chosen and trace.exists():
                chosen[c] = (f"{c}: run {r['run']} (seed {r['seed']})", r, trace)
        if chosen:
            ordered = [chosen[c] for c in sorted(chosen, key=codes.code_order)]
            world = _world_path(ordered[0][1], manifest)
            jobs.append(_Config(title, world, ordered, img / f"map-{k}.png"))
    fleet = _fleet_rows(rows, manifest)
    if fleet:
        jobs.insert(0, _Fleet("fleet sizing", fleet, label, codes, img / "fleet.png"))
    return jobs


def _fleet_rows(rows: list[dict[str, Any]], manifest: dict[str, Any]) -> list[dict[str, Any]]:
    """The ok runs of a fleet-sizing study, else [].

    A fleet-size comparison holds everything but the fleet: runs count when, in their
    world, at their crowd level (``people``) and task count, there are two fleet sizes or
    more. The paper's study has 2 and 3 robots, but in configurations that differ in their
    people and tasks too: a line through them would not be a fleet size's effect.
    """
    ok = [r for r in rows if r.get("status") == "ok" and r.get("robots") is not None]
    worlds: dict[str, Path | None] = {}
    groups: dict[tuple[str, int, int], list[dict[str, Any]]] = defaultdict(list)
    for r in ok:
        file = str(r.get("scenario_file"))
        if file not in worlds:
            worlds[file] = _world_path(r, manifest)
        key = (str(worlds[file]), int(r.get("people") or 0), len(r.get("tasks") or ()))
        groups[key].append(r)
    return [r for g in groups.values() if len({len(r["robots"]) for r in g}) >= 2 for r in g]


def _sections(drawn: list[list[Figure]]) -> list[Figure]:
    """The figures drawn, section by section, each in its configurations' order."""
    out: dict[str, list[Figure]] = {FLEET: [], MAPS: [], BOXES: [], RISKS: []}
    for made in drawn:
        for fig in made:
            out[fig.section].append(fig)
    return [fig for section in out.values() for fig in section]


def _world_path(row: dict[str, Any], manifest: dict[str, Any]) -> Path | None:
    """The world a study run used: its scenario file's ``world``, unless the study's
    ``set`` or grid replaced it; ``None`` when the scenario file is gone."""
    from desmrta.api import record_sources

    file = row.get("scenario_file")
    if not file or not Path(file).exists():
        return None
    study = manifest.get("study") or {}
    sets = [s for s in study.get("set") or [] if str(s).split("=", 1)[0].strip() == "world"]
    grid_world = (row.get("params") or {}).get("world")
    if grid_world is not None:
        sets.append(f"world={json.dumps(str(grid_world))}")
    try:
        return Path(record_sources(file, sets)["world_path"])
    except UserError:
        return None


def _render(job: _Box | _Config | _Fleet) -> list[Figure]:
    if isinstance(job, _Fleet):
        png, svg = figures.fleet_plot(job.title, job.rows, job.labels, job.png, job.codes)
        return [Figure(FLEET, job.title, job.title, png, svg)]
    if isinstance(job, _Box):
        png, svg = figures.boxplots(job.title, job.rows, job.labels, job.png, job.codes)
        return [Figure(BOXES, job.title, job.title, png, svg)]
    world, note = _load_world(job.world)
    runs = []
    made = []
    for caption, r, tpath in job.runs:
        trace = [
            json.loads(line) for line in tpath.read_text(encoding="utf-8").splitlines() if line
        ]
        runs.append((caption, r, trace))
        risk = job.png.with_name(f"risk-{r['run_id']}.png")
        title = f"{job.title} {caption}"
        drawn = figures.risk_plot(title, trace, risk)
        if drawn:
            made.append(Figure(RISKS, job.title, title, drawn[0], drawn[1]))
    png, svg = figures.map_figure(job.title + note, world, runs, job.png)
    return [Figure(MAPS, job.title, job.title + note, png, svg), *made]


def _load_world(path: Path | None) -> tuple[Any, str]:
    """The world at ``path`` and "", or ``None`` and why it is not drawn."""
    if path is None:
        return None, " (world not drawn: the scenario file is gone)"
    from desmrta.plugins import default_registries
    from desmrta.scenario.load import load_world

    try:
        return load_world(path, default_registries(), file=None, field="world"), ""
    except UserError as exc:
        return None, f" (world not drawn: {exc})"


class _Drawing:
    """``fn`` over ``jobs``, started on entry on every core where processes can be forked
    (each figure is drawn from its own rows and traces), in this process otherwise;
    :meth:`results` gives them in the jobs' order. Leaving the block stops the workers,
    also on an error."""

    def __init__(self, fn: Any, jobs: list[Any]):
        import multiprocessing as mp
        import os

        self._fn, self._jobs = fn, jobs
        self._pool: Any = None
        self._futures: dict[int, Any] = {}
        workers = min(len(jobs), os.cpu_count() or 1)
        if workers >= 2 and "fork" in mp.get_all_start_methods():
            from concurrent.futures import ProcessPoolExecutor

            # matplotlib imported once here, not once per worker
            figures._plt()
            self._pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("fork"))

    def __enter__(self) -> _Drawing:
        if self._pool is not None:
            # the largest jobs (a configuration's map and risk plots) first, so no core
            # idles at the end
            order = sorted(
                range(len(self._jobs)), key=lambda k: not isinstance(self._jobs[k], _Config)
            )
            self._futures = {k: self._pool.submit(self._fn, self._jobs[k]) for k in order}
        return self

    def results(self) -> list[list[Figure]]:
        if self._pool is None:
            return [self._fn(j) for j in self._jobs]
        return [self._futures[k].result() for k in range(len(self._jobs))]

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


def _remove_stale(img: Path, keep: set[Path]) -> None:
    """Drop figures an earlier report left in ``img/`` that this one did not draw."""
    for p in img.iterdir():
        if p.suffix in (".png", ".svg") and p not in keep:
            p.unlink()
