"""What the analysis tools share: a study's journal read once, and a run of it run again
with a pose trace (the journal keeps records, not traces)."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from desmrta.api import run_scenario
from desmrta.sim.results import RunOutcome


def ok_rows(study: Path) -> list[dict[str, Any]]:
    """The ok rows of ``study``'s journal; exit 2 naming the file when there is none."""
    journal = study / "runs.jsonl"
    if not journal.is_file():
        print(f"error: {journal}: no such journal", file=sys.stderr)
        raise SystemExit(2)
    rows = [json.loads(line) for line in journal.read_text().splitlines() if line.strip()]
    return [r for r in rows if r.get("status") == "ok"]


def rerun(row: dict[str, Any], sets: Iterable[str], pose_step_s: float = 0.05) -> RunOutcome:
    """The journal row's run again (its scenario file, strategy, perception and seed, with
    the study's overrides ``sets``), its poses sampled every ``pose_step_s``."""
    return run_scenario(
        row["scenario_file"],
        strategy=row["strategy"],
        perception=row["perception"],
        seed=row["seed"],
        overrides=[*sets, f"trace.pose_step_s={pose_step_s}"],
    )


def code(row: dict[str, Any]) -> str:
    """The paper's code of a row's strategy and perception (NG, NL, AG, AL)."""
    return row["strategy"][0].upper() + ("G" if row["perception"] == "global" else "L")
