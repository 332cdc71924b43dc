"""The public entry points: load a scenario, run it, write its outputs."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from desmrta.errors import UserError
from desmrta.outputs import write_atomic
from desmrta.plugins import Registries, default_registries
from desmrta.scenario.load import Scenario, load_scenario, read_toml
from desmrta.sim.context import build_context
from desmrta.sim.kernel import simulate
from desmrta.sim.results import RunOutcome
from desmrta.spec.overrides import apply_overrides


def prepare(
    path: str | Path,
    *,
    strategy: str | None = None,
    perception: str | None = None,
    seed: int | None = None,
    overrides: Iterable[str] = (),
    registries: Registries | None = None,
) -> tuple[Scenario, Registries]:
    """Load and check a scenario (everything that can be wrong with the user's files)."""
    regs = registries or default_registries()
    scenario = load_scenario(
        path, regs, overrides, strategy=strategy, perception=perception, seed=seed
    )
    return scenario, regs


def run_scenario(
    path: str | Path,
    *,
    strategy: str | None = None,
    perception: str | None = None,
    seed: int | None = None,
    overrides: Iterable[str] = (),
    registries: Registries | None = None,
    tracks: bool = False,
) -> RunOutcome:
    """Run one scenario file and return its record and trace.

    Args:
        path: the scenario TOML file.
        strategy, perception, seed: replace the file's choices.
        overrides: ``dotted.key=VALUE`` strings (``--set``).
        registries: plugins to use (default: every installed plugin).
        tracks: sample headings and each robot's tracked people into the trace's
            ``poses`` (for a trace that will be written: ``docs/run-record.md``).

    Raises:
        UserError: the scenario, its world or the overrides are wrong.
    """
    scenario, regs = prepare(
        path,
        strategy=strategy,
        perception=perception,
        seed=seed,
        overrides=overrides,
        registries=registries,
    )
    return simulate(build_context(scenario, regs), tracks=tracks)


def record_sources(path: str | Path, overrides: Iterable[str] = ()) -> dict[str, str]:
    """Where a run's files are, as ``desmrta run`` adds them to its record (absolute paths).

    ``scenario_file`` is the scenario TOML, ``world_path`` the world it names (after the
    ``--set`` overrides); ``desmrta replay`` reads them to draw the run. Call it once the
    scenario has loaded: it re-reads only the TOML, not the world.
    """
    file = Path(path)
    raw = apply_overrides(read_toml(file), list(overrides), file=file)
    world = Path(str(raw["world"]))
    if not world.is_absolute():
        world = file.parent / world  # as the scenario loader resolves it
    return {"scenario_file": str(file.resolve()), "world_path": str(world.resolve())}


def write_outputs(
    outcome: RunOutcome, out_dir: str | Path, *, extra: Mapping[str, Any] | None = None
) -> None:
    """Write ``run.json`` and ``trace.jsonl`` into ``out_dir``, each atomically.

    Args:
        outcome: the run.
        out_dir: the folder (made if missing).
        extra: keys to add to the record in ``run.json`` (:func:`record_sources`).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UserError("expected a folder for --out, found a file", file=out)
    out.mkdir(parents=True, exist_ok=True)
    record = {**outcome.record, **(extra or {})}
    write_atomic(out / "run.json", json.dumps(record, indent=2) + "\n")
    write_atomic(out / "trace.jsonl", "".join(json.dumps(e) + "\n" for e in outcome.trace))


def dumps_record(record: Any) -> str:
    """The record as ``--json`` prints it: one line, keys in schema order."""
    return json.dumps(record, separators=(", ", ": "))
