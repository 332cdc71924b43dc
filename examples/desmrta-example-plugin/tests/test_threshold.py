# file: tests/test_threshold.py
"""``threshold`` passes desmrta's checks, rebids only above its threshold, and runs in a study."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from desmrta.testing import check_strategy, run_scenario, tiny_scenario

from desmrta_example.threshold import Threshold


def test_threshold_conforms() -> None:
    check_strategy(Threshold(), "threshold")
    check_strategy(Threshold(), "threshold", params={"gamma_max": 0.5})


def test_threshold_rebids_when_the_active_tasks_risk_passes_it(tmp_path: Path) -> None:
    def rebids(gamma_max: float) -> list[dict[str, Any]]:
        params = {"threshold": {"gamma_max": gamma_max}}
        scenario = tiny_scenario(tmp_path / str(gamma_max), strategy="threshold", params=params)
        outcome = run_scenario(scenario)
        assert outcome.record["finished"]
        return [e for e in outcome.trace if e["kind"] in ("risk", "rebid")]

    assert not [e for e in rebids(1000.0) if e["kind"] == "rebid"]
    events = rebids(0.5)
    fired = [e for e in events if e["kind"] == "rebid"]
    assert fired
    for e in fired:  # the risk trace of that robot, task and instant is above the threshold
        (gamma,) = [
            r["gamma"]
            for r in events
            if r["kind"] == "risk"
            and (r["t"], r["robot"], r["task"]) == (e["t"], e["robot"], e["task"])
        ]
        assert gamma > 0.5


def test_threshold_runs_in_a_study_and_its_report(tmp_path: Path) -> None:
    scenario = tiny_scenario(tmp_path / "tiny")
    study = tmp_path / "study.toml"
    study.write_text(
        f'scenarios = ["{scenario.as_posix()}"]\n'
        'strategies = ["threshold", "non-adaptive"]\nperceptions = ["global"]\nruns = 2\n'
        '[grid]\n"params.threshold.gamma_max" = [0.5, 5.0]\n',
        encoding="utf-8",
    )
    desmrta, out = [sys.executable, "-m", "desmrta"], tmp_path / "out"
    subprocess.run(
        [*desmrta, "study", "run", str(study), "--out", str(out), "--jobs", "1"], check=True
    )
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    # the grid key is scoped to threshold: 2 values × 2 runs, and non-adaptive's 2 runs
    assert sorted(r["strategy"] for r in rows) == ["non-adaptive"] * 2 + ["threshold"] * 4
    assert all(r["status"] == "ok" and r["finished"] for r in rows)
    subprocess.run([*desmrta, "report", str(out)], check=True, capture_output=True)
    assert "threshold" in (out / "report" / "index.html").read_text(encoding="utf-8")
