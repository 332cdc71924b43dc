"""What the analysis tools share: a study's journal read once, with the overrides its
study file applied to every run (the manifest's ``set``: a row does not record them), and
a run of it run again with a pose trace (the journal keeps records, not traces)."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from reproduction import CODES, RADII_M

from desmrta.api import run_scenario
from desmrta.sim.results import RunOutcome

__all__ = ["RADII_M", "code", "ok_rows", "rerun"]


def ok_rows(study: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """The ok rows of ``study``'s journal and the study's own overrides; exit 2 naming the
    file when there is no journal."""
    journal = study / "runs.jsonl"
    if not journal.is_file():
        print(f"error: {journal}: no such journal", file=sys.stderr)
        raise SystemExit(2)
    rows = [json.loads(line) for line in journal.read_text().splitlines() if line.strip()]
    manifest = study / "manifest.json"
    sets: list[str] = []
    if manifest.is_file():
        sets = list(json.loads(manifest.read_text()).get("study", {}).get("set", []))
    return [r for r in rows if r.get("status") == "ok"], sets


def rerun(row: dict[str, Any], sets: Iterable[str], pose_step_s: float = 0.05) -> RunOutcome:
    """The journal row's run again (its scenario file, strategy, perception and seed, with
    the overrides ``sets``), its poses sampled every ``pose_step_s``; exit 2 when the
    re-run's record M5 is not the journal's (the overrides are not the study's)."""
    out = run_scenario(
        row["scenario_file"],
        strategy=row["strategy"],
        perception=row["perception"],
        seed=row["seed"],
        overrides=[*sets, f"trace.pose_step_s={pose_step_s}"],
    )
    if out.record["metrics"].get("M5") != row["metrics"].get("M5"):
        print(
            f"error: run {row['run_id']}: the re-run's M5 {out.record['metrics'].get('M5')} "
            f"is not the journal's {row['metrics'].get('M5')}: different overrides or code",
            file=sys.stderr,
        )
        raise SystemExit(2)
    return out


def code(row: dict[str, Any]) -> str:
    """The paper's code of a row's strategy and perception (NG, NL, AG, AL), as the
    reproduction tables name it."""
    return CODES.get((row["strategy"], row["perception"]), f"{row['strategy']}/{row['perception']}")
