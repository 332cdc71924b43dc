"""The study journal: ``runs.jsonl`` (append-only, one row per finished run) and its manifest.

Rows are written and flushed as runs end. A torn last line (the process died mid-write)
is discarded on resume and its run redone, so no run is lost or counted twice.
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
