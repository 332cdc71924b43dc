"""Read one run of a study for a replay: its journal row and its kept trace.

A study keeps ``traces/RUN_ID.jsonl`` for the first ``keep_traces`` runs of each cell; the
journal row (``runs.jsonl``) is the run's record, and the study's ``set`` plus the cell's
grid values are the overrides its scenario was loaded with.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from desmrta.errors import UserError
from desmrta.replay.record import RunFiles, check_record, read_trace_of
from desmrta.study.journal import JOURNAL, MANIFEST, latest_rows, read_rows
from desmrta.study.spec import _toml_value  # the grid's own spelling of a value

#: at most this many run numbers are listed in a message
LISTED = 30


def is_study(folder: Path) -> bool:
    return (folder / JOURNAL).is_file()


def read_study_run(folder: str | Path, n: int) -> RunFiles:
    """Run ``n`` (the journal's ``index``) of the study in ``folder``.

    Raises:
        UserError: not a study folder, no run ``n``, a failed run, or no kept trace (the
            message lists the runs that have one).
    """
    folder = Path(folder)
    if not folder.exists():
        raise UserError("study folder not found", file=folder)
    journal = folder / JOURNAL
    if not journal.is_file():
        raise UserError(
            f"expected a study folder (holding {JOURNAL}) for --run, found none", file=journal
        )
    by_index = _rows(folder)
    kept = kept_runs(folder)
    row = by_index.get(n)
    if row is None:
        known = sorted(by_index)
        span = f"runs {known[0]}–{known[-1]}" if known else "no runs"
        raise UserError(
            f"expected a run of the journal ({span}), found {n}", file=journal, field="--run"
        )
    run_id = str(row.get("run_id"))
    if row.get("status") != "ok":
        raise UserError(
            f"run {n} ({run_id}) failed: there is nothing to replay; {with_trace(kept)}",
            file=journal,
            field="--run",
        )
    trace = _trace(folder, row)
    if not trace.is_file():
        raise UserError(
            f"run {n} ({run_id}) kept no trace (a study keeps the first keep_traces runs "
            f"of each cell); {with_trace(kept)}",
            file=trace,
            field="--run",
        )
    check_record(row, journal)
    return read_trace_of(folder, row, trace, journal, _overrides(folder, row))


def with_trace(kept: list[int]) -> str:
    """``runs with a trace: 0, 3, 6`` (the first :data:`LISTED`)."""
    if not kept:
        return "no run of this study has a kept trace"
    shown = ", ".join(str(i) for i in kept[:LISTED])
    more = f", … ({len(kept)} in all)" if len(kept) > LISTED else ""
    return f"runs with a trace: {shown}{more}"


def kept_runs(folder: Path) -> list[int]:
    """The journal indices of the runs of the study ``folder`` that kept their trace."""
    return sorted(i for i, r in _rows(folder).items() if _trace(folder, r).is_file())


def _rows(folder: Path) -> dict[int, dict[str, Any]]:
    rows = latest_rows(read_rows(folder / JOURNAL)[0])
    return {r["index"]: r for r in rows if isinstance(r.get("index"), int)}


def _trace(folder: Path, row: dict[str, Any]) -> Path:
    return folder / "traces" / f"{row.get('run_id')}.jsonl"


def _overrides(folder: Path, row: dict[str, Any]) -> tuple[str, ...]:
    study_set: list[str] = []
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        value = manifest.get("study", {}).get("set", [])
        study_set = [str(v) for v in value] if isinstance(value, list) else []
    except (OSError, ValueError, AttributeError):
        pass  # without a manifest the grid values alone are applied
    params = row.get("params")
    if not isinstance(params, dict):
        params = {}
    return (*study_set, *(f"{k}={_toml_value(v)}" for k, v in params.items()))
