"""How a report names, orders and pairs the cells of a study: codes and metrics.

Nothing here knows a plugin by name. A cell's code joins the short codes its strategy and
perception model declare (``code = "A"``; the built-ins give the paper's N/A and G/L, so the
paper's cells are NG, NL, AG, AL); a plugin without one is named in full
(``risk-horizon/global``). Cells are ordered as the study lists its strategies and
perception models (the first of each is the baseline of a comparison), metrics as the
metric plugins list their values (:class:`desmrta.interfaces.MetricInfo` labels them).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Codes:
    """The codes of a study's strategy × perception cells, in the study's order.

    Attributes:
        strategies: the study's strategies, baseline first.
        perceptions: its perception models, baseline first.
        strategy_codes: each strategy's declared short code.
        perception_codes: each perception model's declared short code.
    """

    strategies: tuple[str, ...] = ()
    perceptions: tuple[str, ...] = ()
    strategy_codes: Mapping[str, str] = field(default_factory=dict)
    perception_codes: Mapping[str, str] = field(default_factory=dict)

    def code(self, strategy: str, perception: str) -> str:
        """``AG`` when both declare a code, ``strategy/perception`` otherwise."""
        s = self.strategy_codes.get(strategy)
        p = self.perception_codes.get(perception)
        return f"{s}{p}" if s and p else f"{strategy}/{perception}"

    def cell_order(self, strategy: str, perception: str) -> tuple[int, str, int, str]:
        """Sort key of a cell: the study's strategy order, then its perception order
        (the study's first of each is the baseline); unlisted names after, by name."""
        return (
            _rank(self.strategies, strategy),
            strategy,
            _rank(self.perceptions, perception),
            perception,
        )

    def code_order(self, code: str) -> tuple[Any, ...]:
        """Sort key of a code, as :meth:`cell_order` sorts its cell."""
        for s in self.strategies:
            for p in self.perceptions:
                if self.code(s, p) == code:
                    return (0, *self.cell_order(s, p))
        return (1, len(self.strategies), code, 0, "")


def _rank(names: Sequence[str], name: str) -> int:
    return names.index(name) if name in names else len(names)


def study_codes(
    rows: Iterable[Mapping[str, Any]],
    study: Mapping[str, Any] | None = None,
    registries: Any = None,
) -> Codes:
    """The codes of a journal's cells: the order of the study file's ``strategies`` and
    ``perceptions`` (without one, the order cells first appear in the journal), the short
    codes the installed plugins declare.

    Args:
        rows: journal rows (``strategy``, ``perception``).
        study: the study file's parsed content (the manifest's ``study``), if known.
        registries: the plugins to ask (default: the installed ones).
    """
    strategies: list[str] = []
    perceptions: list[str] = []
    study = study or {}
    for names, key in ((strategies, "strategies"), (perceptions, "perceptions")):
        listed = study.get(key)
        if isinstance(listed, list):
            names.extend(str(n) for n in listed)
    for r in sorted(rows, key=lambda r: int(r.get("index", 0) or 0)):
        for names, key in ((strategies, "strategy"), (perceptions, "perception")):
            name = str(r.get(key))
            if name not in names:
                names.append(name)
    if registries is None:
        from desmrta.plugins import default_registries

        registries = default_registries()
    return Codes(
        tuple(strategies),
        tuple(perceptions),
        _declared(registries.strategies, strategies),
        _declared(registries.perception, perceptions),
    )


def _declared(registry: Any, names: Iterable[str]) -> dict[str, str]:
    """The short code each of ``names`` declares (``code``), if its plugin is installed and
    the code is unique among them (two plugins claiming ``A`` would make ``AG`` ambiguous)."""
    found: dict[str, str] = {}
    for name in names:
        if name in registry:
            code = getattr(registry.entry(name).obj, "code", None)
            if isinstance(code, str) and code:
                found[name] = code
    taken = list(found.values())
    return {n: c for n, c in found.items() if taken.count(c) == 1}


#: the distribution of the kernel and its built-in plugins
KERNEL_DISTRIBUTION = "desmrta"


def metric_order(registries: Any = None) -> tuple[str, ...]:
    """Every value name of the installed metric plugins: the built-in plugins' first (the
    paper's M1–M5 lead, so Table II keeps its layout), then the others', plugins by name,
    each plugin's values in the order it lists them."""
    if registries is None:
        from desmrta.plugins import default_registries

        registries = default_registries()
    entries = sorted(
        registries.metrics.entries(),
        key=lambda e: (e.provider.distribution != KERNEL_DISTRIBUTION, e.name),
    )
    out: list[str] = []
    for entry in entries:
        out += [str(n) for n in getattr(entry.obj, "names", ()) if str(n) not in out]
    return tuple(out)


def metric_names(
    rows: Iterable[Mapping[str, Any]], order: Sequence[str] | None = None
) -> tuple[str, ...]:
    """Every metric the ok runs report, in the metric plugins' order (:func:`metric_order`);
    a metric no installed plugin names follows, by name."""
    order = metric_order() if order is None else order
    seen: set[str] = set()
    for r in rows:
        if r.get("status") == "ok":
            seen.update((r.get("metrics") or {}).keys())
    return tuple(m for m in order if m in seen) + tuple(sorted(seen - set(order)))
