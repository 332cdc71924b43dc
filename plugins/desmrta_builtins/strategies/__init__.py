"""Built-in strategies: ``greedy`` (baseline), ``non-adaptive`` and ``arbr`` (the paper's),
``periodic`` and ``event-only`` (the classic replanning schedules)."""

from __future__ import annotations

from desmrta import Registry, StrategyFactory, hookimpl
from desmrta_builtins.strategies.arbr import ARBR
from desmrta_builtins.strategies.greedy import Greedy
from desmrta_builtins.strategies.nonadaptive import NonAdaptive
from desmrta_builtins.strategies.reauction import EventOnly, Periodic


@hookimpl
def desmrta_register_strategies(registry: Registry[StrategyFactory]) -> None:
    registry.register(
        "greedy",
        Greedy(),
        description="a free robot claims the nearest unclaimed task; lower cost wins conflicts",
    )
    registry.register(
        "non-adaptive",
        NonAdaptive(),
        description="Hoplites market, replan on task done, verify each step, contract rule",
    )
    registry.register(
        "arbr",
        ARBR(),
        description="adaptive risk-based replanning (Algorithms 1–2); its trigger lifts the rule",
    )
    registry.register(
        "periodic", Periodic(), description="full re-auction every period, no trigger"
    )
    registry.register(
        "event-only", EventOnly(), description="re-auction on task done/added, person seen/lost"
    )
