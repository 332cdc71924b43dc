"""Reports and ``desmrta run`` know no plugin by name: cells are coded from the plugins'
declared codes in the study's order, metrics come from the metric plugins."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from desmrta.plugins import default_registries
from desmrta.report.codes import metric_names, metric_order, study_codes
from desmrta.report.stats import paired, table

ROOT = Path(__file__).resolve().parents[1]
R1 = ROOT / "worlds" / "arena-r1" / "r-i.toml"

#: a third-party metric plugin, loaded through DESMRTA_PLUGINS in a real process
TALLY = """
from types import MappingProxyType

import desmrta


class Tally:
    Params = None
    names = ("K1", "K2")
    info = MappingProxyType({"K1": desmrta.MetricInfo("robots in the team", "robots")})

    def compute(self, inputs):
        return {"K1": len(inputs.robot_ids), "K2": float(inputs.mission_time_s) / 2}


@desmrta.hookimpl
def desmrta_register_metrics(registry):
    registry.register("tally", Tally(), description="robots in the team (a test plugin)")
"""


def row(strategy: str, perception: str, run: int, m1: float, index: int = 0) -> dict[str, Any]:
    return {
        "run_id": f"{strategy}-{perception}-{run}",
        "index": index,
        "scenario": "S",
        "strategy": strategy,
        "perception": perception,
        "run": run,
        "status": "ok",
        "finished": True,
        "params": {},
        "metrics": {"M1": m1, "Z9": 1.0},
    }


def test_cells_are_coded_by_the_plugins_and_ordered_by_the_study() -> None:
    rows = [row(s, "global", r, float(r)) for s in ("arbr", "non-adaptive") for r in range(3)]
    # the journal lists arbr first; the study lists non-adaptive first: the study decides
    codes = study_codes(rows, {"strategies": ["non-adaptive", "arbr"], "perceptions": ["global"]})
    assert codes.code("arbr", "global") == "AG" and codes.code("non-adaptive", "global") == "NG"
    assert [r.code for r in table(rows, ["M1"], codes)] == ["NG", "AG"]
    assert {(c.a, c.b) for c in paired(rows, metrics=["M1"], codes=codes)} == {("NG", "AG")}
    # without the study, the journal's order: arbr is the baseline
    codes = study_codes(rows)
    assert {(c.a, c.b) for c in paired(rows, metrics=["M1"], codes=codes)} == {("AG", "NG")}


def test_a_strategy_without_a_code_is_named_in_full() -> None:
    rows = [row(s, p, 0, 1.0) for s in ("greedy", "arbr") for p in ("global", "conic")]
    codes = study_codes(rows, {"strategies": ["greedy", "arbr"], "perceptions": ["conic"]})
    assert codes.code("greedy", "conic") == "greedy/conic"
    assert codes.code("arbr", "conic") == "AL"
    assert sorted(["AG", "AL", "greedy/global", "greedy/conic"], key=codes.code_order) == [
        "greedy/conic",
        "greedy/global",
        "AL",
        "AG",
    ]


def test_two_plugins_claiming_one_code_are_named_in_full() -> None:
    class Claims:
        code = "A"

    class Strategies:
        """Every strategy declares the code ``A``."""

        def __contains__(self, name: object) -> bool:
            return True

        def entry(self, name: str) -> Any:
            return SimpleNamespace(obj=Claims())

    regs = SimpleNamespace(strategies=Strategies(), perception=default_registries().perception)
    rows = [row(s, "global", 0, 1.0) for s in ("arbr", "non-adaptive")]
    codes = study_codes(rows, registries=regs)
    assert codes.code("arbr", "global") == "arbr/global"
    assert codes.code("non-adaptive", "global") == "non-adaptive/global"
    # the real plugins' codes are unique
    assert study_codes(rows).code("arbr", "global") == "AG"


def test_metrics_follow_the_metric_plugins_paper_first() -> None:
    order = metric_order()
    assert order[:5] == ("M1", "M2", "M3", "M4", "M5")
    rows = [{"status": "ok", "metrics": {"Z9": 1, "M2": 1, "M1": 2, "A0": 0}}]
    assert metric_names(rows) == ("M1", "M2", "A0", "Z9")  # unknown ones after, by name


@pytest.fixture(scope="module")
def tally_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("tally")
    (folder / "tally_metric.py").write_text(TALLY, encoding="utf-8")
    path = os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")])
    return dict(os.environ, DESMRTA_PLUGINS="tally_metric", PYTHONPATH=path)


def desmrta(env: dict[str, str], *args: str | Path) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        [sys.executable, "-m", "desmrta", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return proc


def test_run_shows_a_third_party_metric_and_a_non_paper_strategy(
    tally_env: dict[str, str],
) -> None:
    out = desmrta(tally_env, "run", R1, "--strategy", "greedy", "--seed", "1").stdout
    assert "strategy=greedy" in out
    lines = out.splitlines()
    assert lines[1].startswith("  M1 ") and " M5 " in lines[1]  # the paper's first
    assert any("K1 2 robots" in line and "K2 " in line for line in lines), out


def test_the_report_shows_a_third_party_metric_and_a_non_paper_strategy(
    tally_env: dict[str, str], tmp_path: Path
) -> None:
    study = tmp_path / "mixed.toml"
    study.write_text(
        f"name = 'mixed'\nscenarios = [{json.dumps(str(R1))}]\n"
        'strategies = ["greedy", "non-adaptive"]\nperceptions = ["global"]\nruns = 2\nseed = 5\n',
        encoding="utf-8",
    )
    out = tmp_path / "study"
    desmrta(tally_env, "study", "run", study, "--out", out, "--jobs", "1")
    desmrta(tally_env, "report", out)
    md = (out / "report" / "table.md").read_text(encoding="utf-8")
    head = next(line for line in md.splitlines() if line.startswith("| scenario"))
    assert head.index("M1 total distance travelled [m]") < head.index("K1 robots in the team")
    assert "K1 robots in the team [robots] median / mean" in head and "| K2 median" in head
    assert "| R-I | – | greedy/global | 2 | " in md and "| R-I | – | NG | 2 | " in md
    assert md.index("greedy/global") < md.index("| NG |")  # the study lists greedy first
    comps = (out / "report" / "comparisons.md").read_text(encoding="utf-8")
    assert "### NG − greedy/global" in comps
    html = (out / "report" / "index.html").read_text(encoding="utf-8")
    assert "greedy/global" in html and "K1 robots in the team [robots]" in html
