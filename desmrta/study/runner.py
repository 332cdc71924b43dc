"""``desmrta study run``: check everything, then run the grid, journaling each run.

Order matters for "nothing half-written": every scenario of the grid is loaded and
checked and the executor is started (a cluster reached) before the output folder is
touched; only then are the manifest and journal written.
"""

from __future__ import annotations

import datetime as dt
import json
import platform
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from desmrta._version import __version__
from desmrta.api import session_for
from desmrta.errors import SpecError, UserError
from desmrta.outputs import atomic_path
from desmrta.plugins import default_registries, source_hash
from desmrta.scenario.load import read_toml
from desmrta.study.journal import (
    JOURNAL,
    MANIFEST,
    Journal,
    latest_rows,
    plugin_text,
    write_json_atomic,
    write_lines_atomic,
)
from desmrta.study.progress import Progress
from desmrta.study.spec import RunTask, Study, grid_scope, load_study
from desmrta.study.worker import execute


@dataclass(frozen=True)
class StudyResult:
    planned: int
    ran: int
    skipped: int
    failed: list[dict[str, Any]]
    out: Path
    retried: int = 0
    #: one phrase per plugin that changed since the journal began (accepted to get here)
    plugin_changes: tuple[str, ...] = ()


def run_study(
    path: str | Path,
    out: str | Path,
    *,
    jobs: int | None = None,
    executor: str = "local",
    scheduler: str | None = None,
    runs: int | None = None,
    force: bool = False,
    retry_failed: bool = False,
    accept_changed_plugins: bool = False,
    progress: bool = True,
) -> StudyResult:
    """Run (or resume) a study into ``out``.

    Args:
        retry_failed: also run again the runs whose last journal row failed (their new
            rows are appended; the old ones stay, superseded).
        accept_changed_plugins: resume even though a plugin the journal began with changed
            (version or source files); the change is recorded in the manifest.

    Returns:
        What was planned, run and skipped, and every failed run in the journal (from
        this session or an earlier one).

    Raises:
        UserError: a bad study file, scenario, name, option or unreachable scheduler; in
            every such case nothing has been written to ``out``.
    """
    study = load_study(path, runs=runs)
    regs = default_registries()
    out_dir = Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError("expected a folder for --out, found a file", file=out_dir)
    ex = regs.executors.get(executor, field="--executor")
    n_jobs = jobs if jobs is not None else _cpu_count()
    if n_jobs < 1:
        raise UserError(f"expected an integer ≥ 1, found {n_jobs}", field="--jobs")
    names = _check_and_warm(study, regs)
    manifest = _manifest(study, regs, runs)
    mode, plugin_changes = _check_resume(out_dir, manifest, force, accept_changed_plugins)
    session = ex.open(jobs=n_jobs, scheduler=scheduler)
    # from here on out_dir is ours: --force only clears it once the executor is up
    started = _now()
    try:
        if mode == "restart":
            _clear(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "traces").mkdir(exist_ok=True)
        if mode != "resume":
            write_json_atomic(out_dir / MANIFEST, manifest)
        journal = Journal(out_dir)
        try:
            retry = journal.failed_ids() if retry_failed else set()
            done = journal.done_ids() - retry
            todo = [t for t in study.tasks if t.run_id not in done]
            bar = (
                Progress(len(study.tasks), done=len(study.tasks) - len(todo)) if progress else None
            )
            for result in session.run(execute, todo):
                row = _row_of(result, todo, names)
                if result.get("trace") is not None:
                    # the trace goes first: a kill between the two leaves a trace without
                    # its row, and the run is redone (and its trace rewritten) on resume
                    write_lines_atomic(
                        out_dir / "traces" / f"{row['run_id']}.jsonl",
                        (json.dumps(e) + "\n" for e in result["trace"]),
                    )
                journal.append(row)
                if bar:
                    bar.update(ok=row["status"] == "ok")
            if bar:
                bar.finish()
        finally:
            journal.close()
    finally:
        session.close()
    final = dict(read_manifest(out_dir) or manifest)
    final["ended"] = _now()
    this: dict[str, Any] = {
        "started": started,
        "ended": final["ended"],
        "executor": executor,
        "jobs": n_jobs,
        "ran": len(todo),
    }
    if retry:
        this["retried"] = len(retry)
    if plugin_changes:
        # the journal now mixes rows of two plugin states: say so, and compare later
        # sessions with the state this one ran
        this["plugins_changed"] = list(plugin_changes)
        final["plugins"] = manifest["plugins"]
    final["sessions"] = [*final.get("sessions", []), this]
    write_json_atomic(out_dir / MANIFEST, final)
    rows = latest_rows(journal.rows)
    _write_parquet(out_dir, rows)
    failed = [r for r in rows if r.get("status") != "ok"]
    return StudyResult(
        len(study.tasks),
        len(todo),
        len(study.tasks) - len(todo),
        failed,
        out_dir,
        retried=len(retry),
        plugin_changes=plugin_changes,
    )


def _row_of(
    result: dict[str, Any], todo: Sequence[RunTask], names: Mapping[str, str]
) -> dict[str, Any]:
    """The journal row of an executor's result; failed rows get the scenario's name."""
    if result.get("worker_died"):
        t = todo[result["task_index"]]
        return {
            "run_id": t.run_id,
            "index": t.index,
            "cell": t.cell,
            "run": t.run,
            "params": dict(t.params),
            "scenario_file": t.scenario,
            "desmrta_version": __version__,
            "scenario": names.get(t.scenario),
            "strategy": t.strategy,
            "perception": t.perception,
            "seed": t.seed,
            "status": "error",
            "error": str(result["worker_died"]),
            "wall_s": None,
        }
    row: dict[str, Any] = result["row"]
    if row.get("scenario") is None:
        row["scenario"] = names.get(row["scenario_file"])
    return row


def _check_and_warm(study: Study, regs: Any) -> dict[str, str]:
    """Load every distinct (scenario, strategy, perception, overrides) once: bad input fails
    here, and the distance fields it computes are cached for the workers.

    Returns:
        The name of each scenario file (for the rows of runs that fail).
    """
    # names first, blamed on the study file's own fields (not on a --strategy nobody gave)
    for attr, registry in (("strategies", regs.strategies), ("perceptions", regs.perception)):
        for i, name in enumerate(getattr(study.spec, attr)):
            registry.get(name, file=str(study.file), field=f"{attr}[{i}]")
    _check_grid_scopes(study, regs)
    seen: set[tuple[Any, ...]] = set()
    names: dict[str, str] = {}
    session = session_for(regs)
    for t in study.tasks:
        key = (t.scenario, t.strategy, t.perception, t.overrides)
        if key in seen:
            continue
        seen.add(key)
        try:
            scenario = session.load(
                t.scenario, strategy=t.strategy, perception=t.perception, overrides=t.overrides
            )
            session.context(scenario)
        except UserError as exc:
            exc.annotate(f"in study {study.file}")
            raise
        names.setdefault(t.scenario, scenario.spec.name)
    return names


def _check_grid_scopes(study: Study, regs: Any) -> None:
    """Refuse a grid key ``params.NAME…`` for a strategy or perception model NAME the study
    does not run: it would multiply every cell by values nothing reads."""
    spec = study.spec
    for key in sorted(spec.grid):
        parts = key.split(".")
        if len(parts) < 2 or parts[0] != "params" or grid_scope(spec, key) is not None:
            continue
        for kind, registry, axis in (
            ("strategy", regs.strategies, spec.strategies),
            ("perception model", regs.perception, spec.perceptions),
        ):
            if parts[1] in registry:
                raise SpecError(
                    file=study.file,
                    field=f"grid.{key}",
                    expected="a parameter of a plugin the study's runs use",
                    found=key,
                    hint=f"{parts[1]!r} is a {kind} this study does not run (it runs "
                    + ", ".join(repr(n) for n in axis)
                    + "): every cell would repeat each value with no effect",
                )


def _manifest(study: Study, regs: Any, runs: int | None) -> dict[str, Any]:
    return {
        "study_file": str(study.file),
        "study_hash": study.content_hash,
        "study": read_toml(study.file),
        "study_name": study.spec.name or study.file.stem,
        "root_seed": study.spec.seed,
        "runs_per_cell": study.spec.runs,
        "runs_override": runs,
        "planned_runs": len(study.tasks),
        "desmrta_version": __version__,
        "plugins": {
            p.plugin: {
                "distribution": p.distribution,
                "version": p.version,
                "source_sha256": source_hash(regs.objects.get(p.plugin)),
            }
            for p in regs.plugins
        },
        "python": platform.python_version(),
        "numpy": np.__version__,
        "started": _now(),
        "ended": None,
        "sessions": [],
    }


def read_manifest(out_dir: Path) -> dict[str, Any] | None:
    path = out_dir / MANIFEST
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"unreadable manifest: {exc}", file=path) from None
    return data if isinstance(data, dict) else None


def _check_resume(
    out_dir: Path, manifest: dict[str, Any], force: bool, accept_changed_plugins: bool
) -> tuple[str, tuple[str, ...]]:
    """What to do with ``out_dir``: ``"new"``, ``"resume"`` its journal, or ``"restart"``
    (``--force``: clear the old study's files, once the executor is up), and the plugin
    changes a resume accepts. Refuses a folder that holds a different study, or other
    files, without ``--force``, and a changed plugin without ``--accept-changed-plugins``;
    writes nothing."""
    old = read_manifest(out_dir) if out_dir.exists() else None
    if old is None:
        if out_dir.exists() and any(out_dir.iterdir()):
            if force:
                return "restart", ()
            raise UserError(
                "the folder is not empty and holds no study manifest; choose an empty or new "
                "folder (or --force to start over in it)",
                file=out_dir,
            )
        return "new", ()
    changes = _differences(old, manifest)
    plugins = _plugin_changes(old, manifest)
    if force and (changes or plugins):
        return "restart", ()
    if changes:
        raise UserError(
            "the study changed since its journal began ("
            + "; ".join(changes + plugins)
            + "); use a new --out folder, or --force to start over in this one",
            file=out_dir,
        )
    if plugins and not accept_changed_plugins:
        raise UserError(
            "plugins changed since the journal began ("
            + "; ".join(plugins)
            + "): its finished runs ran the old code. Use a new --out folder, --force to "
            "start over, or --accept-changed-plugins to keep them and go on (the change is "
            "recorded in the manifest)",
            file=out_dir,
        )
    return "resume", tuple(plugins)


def _clear(out_dir: Path) -> None:
    """Remove a study's own files from ``out_dir`` (other files stay)."""
    for name in (JOURNAL, "runs.parquet", MANIFEST):
        (out_dir / name).unlink(missing_ok=True)
    shutil.rmtree(out_dir / "traces", ignore_errors=True)


def _differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What makes ``old``'s journal not this study's: each a short phrase."""
    out = []
    if old.get("study_hash") != new.get("study_hash"):
        a, b = old.get("study") or {}, new.get("study") or {}
        keys = sorted(set(a) | set(b))
        changed = [k for k in keys if a.get(k) != b.get(k)]
        out.append("study file fields changed: " + (", ".join(changed) or "formatting only"))
    if old.get("runs_per_cell") != new.get("runs_per_cell"):
        out.append(f"runs per cell {old.get('runs_per_cell')} → {new.get('runs_per_cell')}")
    # a journal mixing results of two versions would not be one study's results
    if old.get("desmrta_version") != new.get("desmrta_version"):
        out.append(f"desmrta version {old.get('desmrta_version')} → {new.get('desmrta_version')}")
    return out


def _plugin_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """A phrase per plugin the journal began with that is now another version, has other
    source files, or is gone. A plugin installed since cannot have changed a run."""
    a, b = old.get("plugins") or {}, new.get("plugins") or {}
    out = []
    for name in sorted(a):
        before, now = a[name], b.get(name)
        if now is None:
            out.append(f"plugin {name}: {plugin_text(before)} → not installed")
        elif _plugin_changed(before, now):
            out.append(f"plugin {name}: {plugin_text(before)} → {plugin_text(now)}")
    return out


def _plugin_changed(before: Any, now: Any) -> bool:
    """Whether a plugin's code differs: its ``dist version``, and its source hash when both
    manifests have one (one from before source hashes compares by version alone)."""
    (a, ha), (b, hb) = _plugin_state(before), _plugin_state(now)
    return a != b or (ha is not None and hb is not None and ha != hb)


def _plugin_state(value: Any) -> tuple[str, str | None]:
    if isinstance(value, dict):
        label = f"{value.get('distribution', '')} {value.get('version', '')}".strip()
        return label, value.get("source_sha256")
    return str(value), None


def _write_parquet(out_dir: Path, rows: list[dict[str, Any]]) -> None:
    """``runs.parquet`` for pandas/polars users (skipped without pyarrow)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return
    flat = []
    for r in rows:
        f: dict[str, Any] = {}
        for k, v in r.items():
            if k == "metrics" and isinstance(v, dict):
                f.update({f"metrics.{m}": x for m, x in v.items()})
            elif k == "counters" and isinstance(v, dict):
                f.update({f"counters.{m}": x for m, x in v.items()})
            elif isinstance(v, dict | list):
                f[k] = json.dumps(v, sort_keys=True)
            else:
                f[k] = v
        flat.append(f)
    keys = sorted({k for f in flat for k in f})
    # column by column, so a column's type comes from all its values (None in error rows)
    table = pa.Table.from_pydict({k: [f.get(k) for f in flat] for k in keys})
    with atomic_path(out_dir / "runs.parquet") as tmp:
        pq.write_table(table, tmp)


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def _cpu_count() -> int:
    import os

    return (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    )
