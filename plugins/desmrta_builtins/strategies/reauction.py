"""Strategies ``periodic`` and ``event-only`` (SPEC §8): full re-auctions, no risk trigger.

- ``periodic`` re-auctions every ``period_s``: every task is contested again by cost,
  active ones included, with no contract rule.
- ``event-only`` re-auctions only on events: a task done or added, a person first seen
  or lost (dropped by the tracker after its time-out).
"""

from __future__ import annotations

from dataclasses import dataclass

from desmrta import Agent, Evaluation, MarketStrategy, spec_field


@dataclass(frozen=True)
class PeriodicParams:
    period_s: float = spec_field(2.0, gt=0.0, doc="time between full re-auctions")


class PeriodicRobot(MarketStrategy):
    def __init__(self, robot_id: str, params: PeriodicParams):
        super().__init__(robot_id, allow_lift=True, full_reauction=True, trade_margin_m=0.0)
        self.params = params
        self._next = params.period_s

    def step(self, agent: Agent, k: int, ev: Evaluation) -> None:
        if agent.now + 1e-9 >= self._next:
            self._next += self.params.period_s
            self.market.replan(agent, "periodic")
        elif not self.market.plan and ev.tasks:
            self.market.replan(agent, "idle")
        else:
            self.readvertise(agent)


class Periodic:
    Params = PeriodicParams

    def create(self, params: PeriodicParams | None, robot_id: str) -> PeriodicRobot:
        return PeriodicRobot(robot_id, params or PeriodicParams())


class EventOnlyRobot(MarketStrategy):
    def __init__(self, robot_id: str):
        super().__init__(robot_id, allow_lift=True, full_reauction=True, trade_margin_m=0.0)

    def step(self, agent: Agent, k: int, ev: Evaluation) -> None:
        events = agent.tracker.pop_events()
        if events:
            kinds = sorted({f"{kind} {pid}" for _, kind, pid in events})
            self.market.replan(agent, "event: " + ", ".join(kinds))
        elif not self.market.plan and ev.tasks:
            self.market.replan(agent, "idle")
        else:
            self.readvertise(agent)


class EventOnly:
    Params = None

    def create(self, params: None, robot_id: str) -> EventOnlyRobot:
        return EventOnlyRobot(robot_id)
