# file: desmrta_example/threshold.py
"""Strategy ``threshold``: stop and rebid when the active task's risk γ exceeds a threshold.

:class:`desmrta.MarketStrategy` runs the market and the risk; this says when to rebid.
"""

from __future__ import annotations

from dataclasses import dataclass

from desmrta import (
    Agent,
    Evaluation,
    MarketStrategy,
    Registry,
    StrategyFactory,
    hookimpl,
    spec_field,
)


@dataclass(frozen=True)
class ThresholdParams:
    gamma_max: float = spec_field(5.0, gt=0.0, doc="rebid when the active task's γ exceeds this")
    cooldown_s: float = spec_field(5.0, ge=0.0, doc="least time between rebids of one task")
    max_wait_s: float = spec_field(3.0, ge=0.0, doc="longest wait after a rebid")


class ThresholdRobot(MarketStrategy):
    def __init__(self, params: ThresholdParams, robot_id: str):
        super().__init__(robot_id, allow_lift=True)  # a rebid lifts the contract rule
        self.params = params
        self.rebid_at: dict[str, float] = {}

    def step(self, agent: Agent, k: int, ev: Evaluation) -> None:
        p, held, task = self.params, self.waiting_for, self.active
        if held is not None:  # stopped by a rebid: go on when γ is down, or after max_wait_s
            waited = agent.now - self.rebid_at[held] >= p.max_wait_s
            self.wait_or_resume(agent, lambda t: ev.gamma.get(t, 0.0) > p.gamma_max and not waited)
        fresh = agent.now - self.rebid_at.get(task or "", -p.cooldown_s) >= p.cooldown_s
        if self.waiting_for is None and task and fresh and ev.gamma.get(task, 0.0) > p.gamma_max:
            self.rebid_at[task] = agent.now
            self.stop_and_rebid(agent, task, f"risk {ev.gamma[task]:.2f} > {p.gamma_max}")
        elif self.waiting_for is None:
            self.verify(agent, ev)  # check the plan, re-advertise it, ask for cheaper tasks
        else:
            self.readvertise(agent)  # teammates see its cost while it waits


class Threshold:
    Params = ThresholdParams

    def create(self, params: ThresholdParams | None, robot_id: str) -> ThresholdRobot:
        return ThresholdRobot(params or ThresholdParams(), robot_id)


@hookimpl
def desmrta_register_strategies(registry: Registry[StrategyFactory]) -> None:
    registry.register("threshold", Threshold(), description="stop and rebid when γ > gamma_max")
