"""Conformance checks for plugins: what a plugin's own tests run, and desmrta's suite too.

One check per kind of plugin, each taking the registered object and its name, plus
:func:`check_plugin` (one registry entry) and :func:`check_all` (every entry of a set of
registries). A check returns ``None`` when the plugin keeps its contract and raises
:class:`ConformanceError` — naming the plugin, its kind and what failed — when it does not.
Modelled on Gymnasium's ``check_env`` and PettingZoo's ``api_test``::

    from desmrta.testing import check_perception, check_strategy
    from acme_mrta import Lazy, Sonar

    def test_lazy_conforms() -> None:
        check_strategy(Lazy(), "lazy")

    def test_sonar_conforms() -> None:
        check_perception(Sonar(), "sonar")

Checks that run a simulation use :func:`tiny_scenario`: two robots and four tasks in an
8 m × 5 m room with a wall, a late task and a walking person, written to a temporary
folder; each check takes well under a second (``scenario=PATH`` runs another scenario).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from desmrta.api import run_scenario
from desmrta.plugins import HOOKS, Registries, default_registries
from desmrta.registry import Entry
from desmrta.testing.base import ConformanceError, ConformanceWarning
from desmrta.testing.executors import check_executor
from desmrta.testing.humans import check_human_motion
from desmrta.testing.metrics import check_metric
from desmrta.testing.navigation import check_navigation
from desmrta.testing.perception import check_perception
from desmrta.testing.social_cost import check_social_cost
from desmrta.testing.strategies import check_strategy
from desmrta.testing.tiny import tiny_scenario, tiny_world
from desmrta.testing.worlds import check_world_loader

__all__ = [
    "CHECKS",
    "ConformanceError",
    "ConformanceWarning",
    "check_all",
    "check_executor",
    "check_human_motion",
    "check_metric",
    "check_navigation",
    "check_perception",
    "check_plugin",
    "check_social_cost",
    "check_strategy",
    "check_world_loader",
    "run_scenario",
    "tiny_scenario",
    "tiny_world",
]

#: registry kind → (registries attribute, its check)
CHECKS: dict[str, tuple[str, Callable[..., None]]] = {
    "strategy": ("strategies", check_strategy),
    "perception model": ("perception", check_perception),
    "human motion model": ("human_motion", check_human_motion),
    "navigation model": ("navigation", check_navigation),
    "world loader": ("world_loaders", check_world_loader),
    "social cost model": ("social_cost", check_social_cost),
    "metric": ("metrics", check_metric),
    "executor": ("executors", check_executor),
}


def _provider(entry: Entry[Any]) -> str:
    p = entry.provider
    return f"{p.distribution} {p.version}".strip() + f", plugin {p.plugin}"


def check_plugin(
    entry: Entry[Any], *, registries: Registries | None = None, **options: Any
) -> None:
    """Run the check of ``entry``'s kind on it.

    Args:
        entry: a registry entry (``default_registries().strategies.entry("greedy")``).
        registries: the other plugins the check's runs use (default: the installed ones).
        options: passed on to the check (``params=``, ``scenario=``, ``humans=``,
            ``example=``, ``run=``; see each check).

    Raises:
        ConformanceError: the plugin failed its check (or its kind has none).
    """
    if entry.kind not in CHECKS:
        raise ConformanceError(
            f"{entry.kind} {entry.name!r}: no conformance check for this kind",
            kind=entry.kind,
            name=entry.name,
        )
    _, check = CHECKS[entry.kind]
    if "registries" in inspect.signature(check).parameters:
        options["registries"] = registries
    check(entry.obj, entry.name, provider=_provider(entry), **options)


def check_all(
    registries: Registries | None = None,
    *,
    distribution: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    skip: Sequence[str] = (),
) -> list[str]:
    """Check every plugin of ``registries`` (default: the installed ones).

    Args:
        registries: the plugins to check.
        distribution: check only the entries this distribution provides.
        options: options of :func:`check_plugin` per plugin, keyed ``"KIND:NAME"`` with KIND
            a registries attribute (``{"human_motion:csv": {"humans": [...]}}``).
        skip: ``"KIND:NAME"`` keys not to check.

    Returns:
        The ``KIND:NAME`` keys checked.

    Raises:
        ConformanceError: one or more plugins failed (``errors`` holds each failure),
            including a checked metric reporting a value name another metric reports.
    """
    regs = registries if registries is not None else default_registries()
    options = options or {}
    checked: list[str] = []
    errors: list[ConformanceError] = []
    for attr in HOOKS:
        for entry in getattr(regs, attr).entries():
            key = f"{attr}:{entry.name}"
            if key in skip or (distribution and entry.provider.distribution != distribution):
                continue
            checked.append(key)
            try:
                check_plugin(entry, registries=regs, **dict(options.get(key, {})))
            except ConformanceError as exc:
                errors.append(exc)
    owners: dict[str, list[str]] = {}
    for entry in regs.metrics.entries():
        for value in getattr(entry.obj, "names", ()) or ():
            owners.setdefault(str(value), []).append(entry.name)
    for value, names in owners.items():
        blamed = [n for n in names if f"metrics:{n}" in checked]
        if len(names) > 1 and blamed:
            others = " and ".join(repr(n) for n in names if n != blamed[0])
            errors.append(
                ConformanceError(
                    f"metric {blamed[0]!r}: reports {value!r}, which metric {others} reports "
                    "too (value names must be unique across metrics)",
                    kind="metric",
                    name=blamed[0],
                    problem=f"reports {value!r} as another metric does",
                )
            )
    if errors:
        lines = "\n".join(f"  - {e}" for e in errors)
        raise ConformanceError(
            f"{len(errors)} conformance failure(s) among {len(checked)} plugins:\n{lines}",
            errors=errors,
        )
    return checked
