"""desmrta.study.spec: a study file expanded into run tasks (seeds, grid, scoped keys, ids)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from desmrta.errors import SpecError
from desmrta.spec.overrides import apply_overrides
from desmrta.study.runner import run_study
from desmrta.study.spec import load_study

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "tests" / "data" / "studies" / "arena-small.toml"
R1 = ROOT / "worlds" / "arena-r1" / "r-i.toml"


# --- seeds and the grid -------------------------------------------------------------------


def test_run_seeds_are_spawned_from_the_study_seed_by_run_index() -> None:
    study = load_study(SMALL)
    children = np.random.SeedSequence(2019).spawn(2)
    expected = [int(c.generate_state(1, dtype=np.uint32)[0]) for c in children]
    assert [t.seed for t in study.tasks] == expected * 2  # run r of every cell: one seed
    assert [t.index for t in study.tasks] == [0, 1, 2, 3]
    assert [t.strategy for t in study.tasks] == ["non-adaptive"] * 2 + ["arbr"] * 2
    assert len({t.run_id for t in study.tasks}) == 4
    assert all(Path(t.scenario) == R1 for t in study.tasks)  # absolute: any worker finds it


def test_grid_values_may_be_tables(tmp_path: Path) -> None:
    # a grid of latency distributions: each value becomes one --set of an inline table
    study = tmp_path / "latency.toml"
    study.write_text(
        f'scenarios = ["{R1}"]\nstrategies = ["greedy"]\nperceptions = ["global"]\nruns = 1\n'
        '[grid]\n"faults.latency" = [{kind = "fixed", value = 0.1}, '
        '{kind = "uniform", low = 0.0, high = 0.5, reorder = false}]\n',
        encoding="utf-8",
    )
    tasks = load_study(study).tasks
    assert [t.overrides for t in tasks] == [
        ('faults.latency={kind = "fixed", value = 0.1}',),
        ('faults.latency={kind = "uniform", low = 0.0, high = 0.5, reorder = false}',),
    ]
    for t in tasks:
        (text,) = t.overrides
        assert apply_overrides({}, [text]) == {"faults": {"latency": t.params["faults.latency"]}}


def test_runs_override_keeps_ids_and_seeds_of_the_first_runs() -> None:
    two, five = load_study(SMALL), load_study(SMALL, runs=5)
    assert len(five.tasks) == 10 and five.spec.runs == 5
    first = {(t.run_id, t.seed) for t in five.tasks if t.run < 2}
    assert first == {(t.run_id, t.seed) for t in two.tasks}
    assert two.content_hash == five.content_hash == hashlib.sha256(SMALL.read_bytes()).hexdigest()


def scoped_study(tmp_path: Path, grid: str, strategies: str = '"non-adaptive", "arbr"') -> Path:
    study = tmp_path / "scoped.toml"
    study.write_text(
        f'scenarios = ["{R1}"]\nstrategies = [{strategies}]\n'
        'perceptions = ["global", "conic"]\nruns = 2\nseed = 2019\n[grid]\n' + grid,
        encoding="utf-8",
    )
    return study


def test_a_grid_key_of_a_strategys_params_multiplies_only_that_strategys_cells(
    tmp_path: Path,
) -> None:
    study = scoped_study(
        tmp_path,
        '"params.arbr.gamma_min" = [1.0, 2.0, 3.0]\n"comms.loss_probability" = [0.0, 0.1]\n',
    )
    tasks = load_study(study).tasks
    cells: dict[tuple[str, str], set[str]] = {}
    for t in tasks:
        cells.setdefault((t.strategy, t.perception), set()).add(
            json.dumps(dict(t.params), sort_keys=True)
        )
    # the unscoped key multiplies every cell; the scoped one only arbr's
    assert {k: len(v) for k, v in cells.items()} == {
        ("non-adaptive", "global"): 2,
        ("non-adaptive", "conic"): 2,
        ("arbr", "global"): 6,
        ("arbr", "conic"): 6,
    }
    na = [t for t in tasks if t.strategy == "non-adaptive"]
    assert all("params.arbr.gamma_min" not in t.params for t in na)
    assert not any("params.arbr" in o for t in na for o in t.overrides)
    arbr = [t for t in tasks if t.strategy == "arbr"]
    assert all("params.arbr.gamma_min=" in " ".join(t.overrides) for t in arbr)
    assert [t.index for t in tasks] == list(range(len(tasks))) and len(tasks) == 2 * 16
    # an arbr cell has the id it has in a study of arbr alone (the scoping changes no id)
    alone = load_study(
        scoped_study(
            tmp_path,
            '"params.arbr.gamma_min" = [1.0, 2.0, 3.0]\n"comms.loss_probability" = [0.0, 0.1]\n',
            '"arbr"',
        )
    )
    assert {t.run_id for t in alone.tasks} == {t.run_id for t in arbr}


def test_a_grid_key_of_a_perception_models_params_multiplies_only_its_cells(
    tmp_path: Path,
) -> None:
    tasks = load_study(scoped_study(tmp_path, '"params.conic.range_m" = [2.0, 4.0]\n')).tasks
    per = {p: len({t.cell for t in tasks if t.perception == p}) for p in ("global", "conic")}
    assert per == {"global": 2, "conic": 4}  # 2 strategies × (1 or 2 values)


def test_shipped_studies_keep_their_run_ids() -> None:
    # the ids (hashes of each cell's configuration) the journals of these studies were
    # written with before grid keys could be scoped (the Γ_min studies that were pinned here
    # too, arbr alone with a scoped key, are replaced by studies/sensitivity/)
    expected = {
        "paper.toml": "a4df846bc2ddd09c",
        "reliability-loss.toml": "e5803aee24b153a6",
    }
    for name, digest in expected.items():
        ids = sorted(t.run_id for t in load_study(ROOT / "studies" / name).tasks)
        assert hashlib.sha256(" ".join(ids).encode()).hexdigest()[:16] == digest, name


@pytest.mark.parametrize(
    ("grid", "strategies", "message"),
    [
        (
            '"params.greedy.rebroadcast" = [true, false]\n',
            '"non-adaptive", "arbr"',
            "grid.params.greedy.rebroadcast: expected a parameter of a plugin the study's runs "
            "use, found 'params.greedy.rebroadcast'; 'greedy' is a strategy this study does not "
            "run (it runs 'non-adaptive', 'arbr')",
        ),
        (
            '"params.global.x" = [1, 2]\n',
            '"global"',
            "grid.params.global.x: expected a parameter of one strategy or one perception model",
        ),
    ],
    ids=["unrun-strategy", "strategy-and-perception"],
)
def test_a_grid_key_for_a_plugin_the_study_does_not_run_is_refused(
    tmp_path: Path, grid: str, strategies: str, message: str
) -> None:
    out = tmp_path / "out"
    with pytest.raises(SpecError) as info:
        run_study(scoped_study(tmp_path, grid, strategies), out, jobs=1, progress=False)
    assert message in str(info.value)
    assert info.value.exit_code == 2
    assert not out.exists()
