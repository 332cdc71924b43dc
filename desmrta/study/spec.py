"""The study file: a grid of scenarios × strategies × perception models × parameters × runs."""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from desmrta.errors import SpecError, UserError
from desmrta.scenario.load import read_toml
from desmrta.spec.schema import parse, spec_field


@dataclass(frozen=True)
class StudySpec:
    """A study file (``studies/*.toml``)."""

    scenarios: tuple[str, ...] = spec_field(
        min_len=1, doc="scenario files, relative to the study file"
    )
    strategies: tuple[str, ...] = spec_field(min_len=1, doc="strategy names")
    perceptions: tuple[str, ...] = spec_field(min_len=1, doc="perception model names")
    runs: int = spec_field(10, ge=1, doc="runs per cell (each cell shares its seeds)")
    seed: int = spec_field(0, ge=0, doc="root seed of the study's SeedSequence")
    name: str = spec_field("", doc="display name (the file's stem by default)")
    set: tuple[str, ...] = spec_field((), doc="overrides applied to every run (KEY=VALUE)")
    grid: Mapping[str, tuple[Any, ...]] = spec_field(
        default_factory=dict,
        doc="parameter grid: dotted key → array of values; the cartesian product is run",
    )
    keep_traces: int = spec_field(1, ge=0, doc="keep the traces of the first N runs of each cell")


@dataclass(frozen=True)
class RunTask:
    """One run of a study, as sent to a worker (plain data, picklable)."""

    run_id: str
    index: int
    cell: str
    scenario: str
    strategy: str
    perception: str
    params: Mapping[str, Any]
    overrides: tuple[str, ...]
    run: int
    seed: int
    keep_trace: bool


@dataclass(frozen=True)
class Study:
    spec: StudySpec
    file: Path
    content_hash: str
    tasks: tuple[RunTask, ...]


def load_study(path: str | Path, *, runs: int | None = None) -> Study:
    """Read a study file and expand its grid into run tasks (stable order and ids).

    Args:
        path: the study TOML file.
        runs: replaces the number of runs per cell (``--runs``).

    Raises:
        UserError: the file is missing, malformed, or its grid is empty.
    """
    file = Path(path)
    raw = read_toml(file)
    spec = parse(StudySpec, raw, file=file)
    if runs is not None:
        if runs < 1:
            raise SpecError(file=None, field="--runs", expected="an integer ≥ 1", found=runs)
        spec = StudySpec(**{**spec.__dict__, "runs": runs})
    for key, values in spec.grid.items():
        if not isinstance(values, tuple) or not values:
            raise SpecError(
                file=file, field=f"grid.{key}", expected="a non-empty array of values", found=values
            )
    digest = hashlib.sha256(file.read_bytes()).hexdigest()
    return Study(spec, file, digest, tuple(_expand(spec, file)))


def grid_scope(spec: StudySpec, key: str, file: Path | None = None) -> tuple[str, str] | None:
    """The plugin a grid key is scoped to: ``("strategy", NAME)`` or ``("perception", NAME)``
    for a key ``params.NAME…`` whose NAME is one of the study's strategies (perception
    models), else ``None`` (the key multiplies every cell).

    The rule reads only the study file, so a cell's id never depends on what is installed.

    Raises:
        SpecError: NAME is both one of the study's strategies and one of its perceptions.
    """
    parts = key.split(".")
    if len(parts) < 2 or parts[0] != "params":
        return None
    name = parts[1]
    axes = (("strategy", spec.strategies), ("perception", spec.perceptions))
    hits = [axis for axis, names in axes if name in names]
    if len(hits) > 1:
        raise SpecError(
            file=file,
            field=f"grid.{key}",
            expected="a parameter of one strategy or one perception model",
            found=key,
            hint=f"{name!r} is both a strategy and a perception model of this study",
        )
    return (hits[0], name) if hits else None


def _expand(spec: StudySpec, file: Path) -> list[RunTask]:
    keys = sorted(spec.grid)
    scopes = {k: grid_scope(spec, k, file) for k in keys}
    root = np.random.SeedSequence(spec.seed)
    # run r of every cell shares its seed: common random numbers make codes paired
    seeds = [int(s.generate_state(1, dtype=np.uint32)[0]) for s in root.spawn(spec.runs)]
    tasks: list[RunTask] = []
    index = 0
    for scenario in spec.scenarios:
        scen_path = _resolve(scenario, file)
        for strategy in spec.strategies:
            for perception in spec.perceptions:
                # a key scoped to another strategy (perception) would run identical cells
                mine = [
                    k
                    for k in keys
                    if scopes[k] in (None, ("strategy", strategy), ("perception", perception))
                ]
                combos = list(itertools.product(*(spec.grid[k] for k in mine)))
                for combo in combos:
                    params = dict(zip(mine, combo, strict=True))
                    overrides = tuple(spec.set) + tuple(
                        f"{k}={_toml_value(v)}" for k, v in params.items()
                    )
                    cell = _cell_id(scenario, strategy, perception, params)
                    for r in range(spec.runs):
                        run_id = _run_id(cell, r)
                        tasks.append(
                            RunTask(
                                run_id=run_id,
                                index=index,
                                cell=cell,
                                scenario=str(scen_path),
                                strategy=strategy,
                                perception=perception,
                                params=params,
                                overrides=overrides,
                                run=r,
                                seed=seeds[r],
                                keep_trace=r < spec.keep_traces,
                            )
                        )
                        index += 1
    if not tasks:
        raise UserError("the study's grid is empty", file=file)
    return tasks


def _resolve(scenario: str, file: Path) -> Path:
    # absolute: a Dask worker started in another folder must find the same file
    p = Path(scenario)
    return (p if p.is_absolute() else (file.parent / p)).resolve()


def _cell_id(scenario: str, strategy: str, perception: str, params: Mapping[str, Any]) -> str:
    blob = json.dumps([scenario, strategy, perception, params], sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def _run_id(cell: str, run: int) -> str:
    return f"{cell}-{run:04d}"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):  # an inline table: a grid of latency distributions, failures…
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return repr(v)
