"""The study journal: ``runs.jsonl`` (append-only, one row per finished run) and its manifest.

Rows are written and flushed as runs end. A torn last line (the process died mid-write)
is discarded on resume and its run redone, so no run is lost or counted twice. A failed
run that ``--retry-failed`` runs again gets a second row, appended: the last row of a run
id is its result (:func:`latest_rows`), the earlier ones its history.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TextIO

from desmrta.outputs import atomic_path, write_atomic

JOURNAL = "runs.jsonl"
MANIFEST = "manifest.json"


def read_rows(path: Path) -> tuple[list[dict[str, Any]], int]:
    """Complete rows of a journal, and the byte length they occupy (the rest is torn)."""
    if not path.exists():
        return [], 0
    data = path.read_bytes()
    rows: list[dict[str, Any]] = []
    good = 0
    pos = 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:
            break  # a last line without its newline was cut short
        line = data[pos:nl]
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            break
        if isinstance(row, dict) and "run_id" in row:
            rows.append(row)
        pos = nl + 1
        good = pos
    return rows, good


def latest_rows(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per run id, its last (a retried run's earlier failures dropped), in the
    order those last rows were written."""
    last: dict[str, int] = {}
    listed = list(rows)
    for i, r in enumerate(listed):
        last[r["run_id"]] = i
    return [listed[i] for i in sorted(last.values())]


def plugin_text(value: Any) -> str:
    """A manifest's ``plugins`` value as text: ``desmrta 0.1.0, source 1a2b3c4d5e6f``
    (manifests from before source hashes hold the ``"desmrta 0.1.0"`` string itself)."""
    if not isinstance(value, dict):
        return str(value)
    text = f"{value.get('distribution', '?')} {value.get('version', '')}".strip()
    digest = value.get("source_sha256")
    return f"{text}, source {digest[:12]}" if digest else text


class Journal:
    """Appends rows to ``runs.jsonl``, truncating a torn tail first."""

    def __init__(self, directory: Path):
        self.path = directory / JOURNAL
        rows, good = read_rows(self.path)
        self.rows = rows
        if self.path.exists() and self.path.stat().st_size != good:
            with self.path.open("r+b") as fh:
                fh.truncate(good)
        self._fh: TextIO = self.path.open("a", encoding="utf-8")

    def done_ids(self) -> set[str]:
        return {r["run_id"] for r in self.rows}

    def failed_ids(self) -> set[str]:
        """Run ids whose last row failed (what ``--retry-failed`` runs again)."""
        return {r["run_id"] for r in latest_rows(self.rows) if r.get("status") != "ok"}

    def append(self, row: dict[str, Any]) -> None:
        self._fh.write(json.dumps(row, separators=(",", ":")) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.rows.append(row)

    def close(self) -> None:
        self._fh.close()


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path``, which never holds a half-written file."""
    # default=str: a TOML date in the study file is not JSON
    write_atomic(path, json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def write_lines_atomic(path: Path, lines: Iterable[str]) -> None:
    """Write ``lines`` to ``path``, which never holds a half-written file."""
    with atomic_path(path) as tmp, tmp.open("w", encoding="utf-8") as fh:
        for line in lines:
            fh.write(line)
