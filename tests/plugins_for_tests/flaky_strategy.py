"""A test-only plugin: strategy ``flaky`` fails its runs while ``FLAKY_BROKEN=1`` is set in
the environment (a plugin with a bug), and runs as ``non-adaptive`` once it is not (the bug
fixed, without touching the plugin's files)."""

from __future__ import annotations

import os
from typing import Any

from desmrta_builtins.strategies.nonadaptive import NonAdaptive

import desmrta
from desmrta.interfaces import StrategyFactory
from desmrta.registry import Registry


class Flaky:
    Params = None

    def create(self, params: Any, robot_id: str) -> Any:
        robot = NonAdaptive().create(None, robot_id)
        if os.environ.get("FLAKY_BROKEN") == "1":
            inner = robot.on_planning_step

            def on_planning_step(agent: Any, k: int) -> None:
                if k >= 3:
                    raise RuntimeError("flaky_strategy: the bug")
                inner(agent, k)

            robot.on_planning_step = on_planning_step
        return robot


@desmrta.hookimpl
def desmrta_register_strategies(registry: Registry[StrategyFactory]) -> None:
    registry.register("flaky", Flaky(), description="test only: fails while FLAKY_BROKEN=1")
