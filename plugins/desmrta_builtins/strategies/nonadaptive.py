"""Strategy ``non-adaptive``: the Hoplites-based replanning of the paper's §III-C.

Replan when a task is done and the robot is ready for the next; on every planning step
verify the stored plan with current information (re-advertise its costs, ask for any task
another robot holds at a higher cost). Active coordination happens at most once per task
and pair of robots (Hoplites' contract rule), which is what leaves R-I's Robot2 passing
the person after the person turns.
"""

from __future__ import annotations

from dataclasses import dataclass

from desmrta import Agent, Evaluation, MarketStrategy, spec_field


@dataclass(frozen=True)
class NonAdaptiveParams:
    trade_margin_m: float = spec_field(
        0.1, ge=0.0, doc="a buyer must beat the holder's cost by this much to ask"
    )


class NonAdaptiveRobot(MarketStrategy):
    def step(self, agent: Agent, k: int, ev: Evaluation) -> None:
        self.verify(agent, ev)


class NonAdaptive:
    Params = NonAdaptiveParams
    code = "N"  # the paper's: reports name its cells NG and NL

    def create(self, params: NonAdaptiveParams | None, robot_id: str) -> NonAdaptiveRobot:
        p = params or NonAdaptiveParams()
        return NonAdaptiveRobot(
            robot_id, allow_lift=False, full_reauction=False, trade_margin_m=p.trade_margin_m
        )
