"""The public entry points: load a scenario, run it, write its outputs."""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from desmrta.errors import UserError
from desmrta.maps.fields import FieldCache
from desmrta.outputs import write_atomic
from desmrta.plugins import Registries, default_registries
from desmrta.scenario.caches import CACHE_SIZE, Caches, cache_dir_from_env
from desmrta.scenario.load import (
    Scenario,
    load_scenario,
    read_toml,
    resolve_world_path,
    world_key,
)
from desmrta.sim.context import RunContext, build_context
from desmrta.sim.kernel import simulate
from desmrta.sim.results import RunOutcome
from desmrta.spec.overrides import apply_overrides, override_key


class Session:
    """The plugins and caches that the runs of one process share: worlds, route graphs,
    distance fields, and parsed scenarios, so a scenario is parsed once and run for many
    seeds.

    Args:
        registries: the plugins (default: every installed plugin, loaded when first needed).
        cache_dir: the on-disk cache folder (``None``: memory only). The command line
            passes ``$DESMRTA_CACHE_DIR`` (:func:`default_session`); nothing below reads it.
        caches: caches to share with another session (then ``cache_dir`` is ignored).
    """

    def __init__(
        self,
        registries: Registries | None = None,
        *,
        cache_dir: Path | str | None = None,
        caches: Caches | None = None,
    ):
        self._registries = registries
        self.caches = caches if caches is not None else Caches(cache_dir)
        self._scenarios: dict[tuple[Any, ...], tuple[Scenario, Any]] = {}
        self.parsed = 0  # scenario files parsed (not served from the cache)

    @property
    def registries(self) -> Registries:
        if self._registries is None:
            self._registries = default_registries()
        return self._registries

    @property
    def fields(self) -> FieldCache:
        """The distance fields navigation models share across runs."""
        return self.caches.fields

    def load(
        self,
        path: str | Path,
        *,
        strategy: str | None = None,
        perception: str | None = None,
        seed: int | None = None,
        overrides: Iterable[str] = (),
    ) -> Scenario:
        """Read and check a scenario file (every time: see :meth:`scenario` to parse once).

        Raises:
            UserError: anything wrong with the file, its world or the overrides.
        """
        self.parsed += 1
        return load_scenario(
            path,
            self.registries,
            overrides,
            strategy=strategy,
            perception=perception,
            seed=seed,
            caches=self.caches,
        )

    def scenario(
        self,
        path: str | Path,
        *,
        strategy: str | None = None,
        perception: str | None = None,
        seed: int | None = None,
        overrides: Iterable[str] = (),
    ) -> Scenario:
        """The scenario as :meth:`load` reads it, parsed once per file content, choices and
        overrides, whatever the seed: a run's seed is applied to the parsed scenario.

        A file whose bytes changed, or whose world file changed, is read again. With
        ``seed``, a ``seed=…`` override is dropped (the seed replaces it anyway).

        Raises:
            UserError: as :meth:`load`.
        """
        file = Path(path)
        rest = [o for o in overrides if seed is None or not _sets_seed(o)]
        try:
            digest = hashlib.sha256(file.read_bytes()).hexdigest()
        except OSError:
            # unreadable: the loader says so
            return self.load(
                file, strategy=strategy, perception=perception, seed=seed, overrides=rest
            )
        key = (str(file.resolve()), digest, strategy, perception, tuple(rest), seed is None)
        hit = self._scenarios.get(key)
        if hit is not None:
            scenario, stamp = hit
            if _world_stamp(scenario, self.registries) == stamp:
                return scenario.with_seed(seed)
        # with a seed, the file's own seed is never used (and may be anything)
        scenario = self.load(
            file,
            strategy=strategy,
            perception=perception,
            seed=None if seed is None else 0,
            overrides=rest,
        )
        if len(self._scenarios) >= CACHE_SIZE:
            self._scenarios.pop(next(iter(self._scenarios)))
        self._scenarios[key] = (scenario, _world_stamp(scenario, self.registries))
        return scenario.with_seed(seed)

    def context(self, scenario: Scenario, *, seed: int | None = None) -> RunContext:
        """The run context of ``scenario`` with ``seed`` (default: the scenario's)."""
        return build_context(scenario, self.registries, seed=seed, fields=self.fields)

    def run(
        self, scenario: Scenario, *, seed: int | None = None, tracks: bool = False
    ) -> RunOutcome:
        """Run ``scenario`` once with ``seed`` (default: the scenario's); see
        :func:`run_scenario` for ``tracks``."""
        return simulate(self.context(scenario, seed=seed), tracks=tracks)


def _sets_seed(text: str) -> bool:
    try:
        return override_key(text) == "seed"
    except UserError:
        return False  # a malformed override: the loader reports it


def _world_stamp(scenario: Scenario, registries: Registries) -> Any:
    return world_key(resolve_world_path(scenario.spec.world, scenario.file), registries)


@functools.cache
def default_session() -> Session:
    """This process's session: the installed plugins, and the cache folder
    ``$DESMRTA_CACHE_DIR`` names (read here, once)."""
    return Session(cache_dir=cache_dir_from_env())


def session_for(registries: Registries | None) -> Session:
    """The default session, or one with other plugins sharing its caches."""
    default = default_session()
    if registries is None or registries is default.registries:
        return default
    return Session(registries, caches=default.caches)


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
    session = session_for(registries)
    scenario = session.load(
        path, strategy=strategy, perception=perception, seed=seed, overrides=overrides
    )
    return scenario, session.registries


def run_scenario(
    path: str | Path,
    *,
    strategy: str | None = None,
    perception: str | None = None,
    seed: int | None = None,
    overrides: Iterable[str] = (),
    registries: Registries | None = None,
    tracks: bool = False,
    session: Session | None = None,
) -> RunOutcome:
    """Run one scenario file and return its record and trace.

    Args:
        path: the scenario TOML file.
        strategy, perception, seed: replace the file's choices.
        overrides: ``dotted.key=VALUE`` strings (``--set``).
        registries: plugins to use (default: every installed plugin).
        tracks: sample headings and each robot's tracked people into the trace's
            ``poses`` (for a trace that will be written: ``docs/run-record.md``).
        session: the caches and plugins to use (default: this process's session, or one
            sharing its caches with ``registries``).

    Raises:
        UserError: the scenario, its world or the overrides are wrong.
    """
    s = session if session is not None else session_for(registries)
    scenario = s.load(
        path, strategy=strategy, perception=perception, seed=seed, overrides=overrides
    )
    return s.run(scenario, tracks=tracks)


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
