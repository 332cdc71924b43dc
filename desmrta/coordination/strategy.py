"""The market strategy base: Hoplites coordination, per-task risk and its trace, for subclasses.

A :class:`MarketStrategy` is one robot's side of the market
(:class:`~desmrta.coordination.market.Market`, its state in :attr:`MarketStrategy.market`). It
answers the kernel's calls the way every market strategy does — plan at the start, replan when
a task is done or added, take part in passive and active coordination on every message — and on
every planning step evaluates every open task (distance, risk γ, social uncertainty σ and cost:
an :class:`~desmrta.coordination.market.Evaluation`), records them as ``risk`` trace events
(what the report draws) and hands them to :meth:`MarketStrategy.step`, the one method a
subclass writes: it says *when* to verify, replan, rebid or wait; the market decides *what*.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from desmrta.coordination.market import Evaluation, Market
from desmrta.interfaces import Agent, Message


class MarketStrategy:
    """A robot whose decisions go through the Hoplites market; subclasses say *when*.

    Args:
        robot_id: this robot.
        allow_lift: honour requests that lift the contract rule (a rebidding team).
        full_reauction: every replan contests every task, active ones included.
        trade_margin_m: a buyer must beat the holder's cost by this much to ask.
    """

    def __init__(
        self,
        robot_id: str,
        *,
        allow_lift: bool = False,
        full_reauction: bool = False,
        trade_margin_m: float = 0.1,
    ):
        self.robot_id = robot_id
        self.market = Market(
            robot_id,
            allow_lift=allow_lift,
            full_reauction=full_reauction,
            trade_margin_m=trade_margin_m,
        )
        #: the task this robot stopped for and waits on (see :meth:`stop_and_rebid`)
        self.waiting_for: str | None = None

    # -- what a subclass writes ----------------------------------------------------------

    def step(self, agent: Agent, k: int, ev: Evaluation) -> None:
        """Decide at planning step ``k`` given this step's evaluation ``ev``.

        The usual body ends with :meth:`verify` (check the plan, re-advertise it, ask for a
        cheaper task) or :meth:`readvertise` (passive coordination only).
        """
        raise NotImplementedError

    def extra_risk_fields(self, task: str) -> dict[str, float]:
        """Fields added to each ``risk`` trace event of ``task`` (e.g. a filtered γ)."""
        return {}

    # -- views -----------------------------------------------------------------------------

    @property
    def active(self) -> str | None:
        """The task this robot executes (its plan's first), if any."""
        return self.market.active

    @property
    def plan(self) -> tuple[str, ...]:
        """This robot's plan, the active task first."""
        return tuple(self.market.plan)

    # -- the kernel's calls ----------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """What this robot's market is doing, as plain data (the invariants' report)."""
        return {"plan": list(self.market.plan)}

    def start(self, agent: Agent) -> None:
        self.market.replan(agent, "start")

    def on_planning_step(self, agent: Agent, k: int) -> None:
        self.forget_dead(agent)
        ev = self.market.evaluate(agent)
        self.record_risk(agent, ev, k)
        self.step(agent, k, ev)

    def on_message(self, agent: Agent, message: Message) -> None:
        self.market.on_message(agent, message)
        if message.kind == "done" and not self.market.plan:
            self.market.replan(agent, "task done elsewhere")

    def on_arrival(self, agent: Agent, task_id: str) -> None:
        self.market.on_arrival(agent, task_id)
        # the paper's first replanning moment: a task is done and the robot is ready
        self.market.replan(agent, "task done", keep_active=bool(self.market.plan))

    def on_task_added(self, agent: Agent, task_id: str) -> None:
        self.market.replan(agent, "task added", keep_active=bool(self.market.plan))

    # -- building blocks -------------------------------------------------------------------

    def forget_dead(self, agent: Agent) -> None:
        """Drop the plans of teammates presumed dead (their tasks are claimed again)."""
        dead = agent.presumed_dead() & set(self.market.others)
        if dead:
            self.market.forget(agent, dead)

    def record_risk(self, agent: Agent, ev: Evaluation, k: int) -> None:
        """One ``risk`` trace event per evaluated task: γ, σ, cost (and extra fields)."""
        for t in ev.tasks:
            agent.trace(
                "risk",
                k=k,
                task=t,
                gamma=round(ev.gamma[t], 5),
                sigma=round(ev.sigma[t], 4),
                cost=round(ev.direct_cost[t], 4),
                **self.extra_risk_fields(t),
            )

    def readvertise(self, agent: Agent) -> None:
        """Passive coordination between replans: the plan, its costs brought up to date, goes
        out every planning step, so a lost plan message (or a conflict the sender lost
        without hearing so) is corrected one step later rather than at the next replan."""
        self.market.refresh_costs(agent)
        self.market.broadcast_plan(agent)

    def verify(self, agent: Agent, ev: Evaluation) -> None:
        """Check the stored plan with current information (the paper's second moment):
        replan when idle or when a task nobody holds would fit, else re-advertise; then ask
        for a task a teammate holds at a higher cost (active coordination)."""
        m = self.market
        if not m.plan:
            m.replan(agent, "idle")
        else:
            unheld = [t for t in ev.tasks if m.holder(t) is None]
            if unheld and len(m.plan) < agent.market.max_plan_length:
                m.replan(agent, "unheld task", keep_active=True)
            else:
                self.readvertise(agent)
        m.consider_buying(agent)

    def stop_and_rebid(self, agent: Agent, task: str, reason: str) -> None:
        """Stop, and re-open ``task`` (one of this robot's plan) to the team with the contract
        rule lifted; the robot then waits on its active task (:meth:`wait_or_resume`).
        Counts a rebid (the run's ``rebids``)."""
        agent.count("rebids")
        agent.stop(reason)
        self.waiting_for = self.market.active
        self.market.rebid(agent, task)

    def wait_or_resume(self, agent: Agent, keep_waiting: Callable[[str], bool]) -> None:
        """While stopped for :attr:`waiting_for`: do nothing while an exchange is under way;
        go on (to the plan's new first task) once the task was sold; otherwise resume as soon
        as ``keep_waiting(task)`` is false (a ``wait_end`` trace event)."""
        m = self.market
        t = self.waiting_for
        if t is None or m.buying is not None:
            return  # an exchange is under way; its outcome decides
        if m.active != t:
            self.waiting_for = None
            agent.resume()
            m.execute(agent)
            return
        if not keep_waiting(t):
            self.waiting_for = None
            agent.trace("wait_end", task=t)
            agent.resume()
