"""The Hoplites-style market of one robot: plans, passive and active coordination.

Passive coordination: every robot broadcasts its plan with the marginal cost of each task
(and the tasks it knows done, so a lost "done" is made good by the next plan); a task in two
plans goes to the lower cost (ties: lower robot id), except that a task a
robot is executing (its *active* task) or holds under contract moves only by active
coordination. Active coordination is request → quote → accept/decline → confirm between a
buyer and the holder, each step with a time-out, so a lost message never blocks a robot.
Hoplites' contract rule allows it once per task and pair of robots; a strategy may lift the
rule for one exchange (ARBR does when its risk trigger fires).

Strategies (through :class:`desmrta.MarketStrategy`, whose ``verify`` checks the stored plan)
decide *when* to call :meth:`Market.replan`, :meth:`Market.consider_buying` and
:meth:`Market.rebid`; the market decides *what*. It is plain Python over an
:class:`~desmrta.interfaces.Agent`, testable without a SimPy environment.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from desmrta.coordination.plans import CostTable, best_plan
from desmrta.coordination.records import Begun, Evaluation, PlanInfo, _Buying, _Selling
from desmrta.coordination.risk import PathRisk, path_risks
from desmrta.coordination.trades import ActiveCoordination
from desmrta.interfaces import Agent, Message


@dataclass
class Market(ActiveCoordination):
    """One robot's market state, its plans and passive coordination.

    Active coordination (buying, selling, rebids) is :class:`ActiveCoordination`'s, in
    :mod:`desmrta.coordination.trades`.

    Args:
        robot_id: this robot.
        allow_lift: honour requests that lift the contract rule (ARBR teams).
        full_reauction: every replan contests every task, active ones included (periodic,
            event-only); otherwise active and contracted tasks move only by active
            coordination.
        trade_margin_m: a buyer must beat the holder's cost by this much to ask.
    """

    robot_id: str
    allow_lift: bool = False
    full_reauction: bool = False
    trade_margin_m: float = 0.1
    plan: list[str] = field(default_factory=list)
    advertised: dict[str, float] = field(default_factory=dict)
    others: dict[str, PlanInfo] = field(default_factory=dict)
    contracts: set[tuple[str, frozenset[str]]] = field(default_factory=set)
    contracted: set[str] = field(default_factory=set)
    #: locked task (active, or under contract) → (when it became locked, its cost then)
    claims: dict[str, tuple[float, float]] = field(default_factory=dict)
    rebid_open: dict[str, str] = field(default_factory=dict)
    buying: _Buying | None = None
    selling: dict[str, _Selling] = field(default_factory=dict)
    compensation: float = 0.0
    last_eval: Evaluation | None = None
    bid_log: dict[str, float] = field(default_factory=dict)
    _nid: itertools.count = field(default_factory=itertools.count)
    _deferred: Begun | None = None
    _unprofitable: list[str] = field(default_factory=list)
    #: message kind → bound handler (or None), looked up once
    _handlers: dict[str, Callable[[Agent, Message], None] | None] = field(
        default_factory=dict, compare=False, repr=False
    )

    # -- evaluation ---------------------------------------------------------------------

    def evaluate(self, agent: Agent) -> Evaluation:
        """Distance, risk γ, uncertainty σ and cost of every open task, from here and now."""
        begun = self.begin_evaluation(agent)
        return begun if isinstance(begun, Evaluation) else self.finish_evaluation(agent, begun)

    def begin_evaluation(self, agent: Agent) -> Evaluation | Begun:
        """This instant's evaluation if it was made already; else its first half, the
        distances and paths (what :meth:`cannot_win` needs), to be finished or deferred."""
        now, tasks = agent.now, agent.open_tasks()
        # an instant's evaluation, finished or deferred, holds for the instant unless tasks
        # were done or added meanwhile
        for made in (self.last_eval, self._deferred):
            if made is not None and made.t == now and made.tasks == tasks:
                return made
        here = agent.position()
        dist = {t: agent.distance(t, here) for t in tasks}
        tracker = agent.tracker
        reachable = [t for t in tasks if math.isfinite(dist[t])]
        limit = agent.market.max_risk_tasks
        if limit and len(reachable) > limit:
            # the risk of far tasks waits until they come near (or into the plan): a path
            # and its risk per task per planning step is the cost that grows with the map
            near = sorted((t for t in reachable if t not in self.plan), key=lambda t: dist[t])
            keep = set(self.plan) | set(near[: max(0, limit - len(self.plan))])
            reachable = [t for t in reachable if t in keep]
        paths = [agent.path(t) for t in reachable] if len(tracker) and reachable else []
        times = [agent.waypoint_times(p) for p in paths]
        return Begun(agent.now, tasks, dist, reachable, paths, times, tracker)

    def cannot_win(self, agent: Agent, begun: Begun, task: str, cost: float) -> bool:
        """Whether inserting ``task`` into this robot's plan costs more than ``cost`` (by a
        margin far above rounding) by distance alone: risk only adds to a cost, so the
        evaluation's risk cannot change the answer and need not be computed."""
        table = CostTable(
            begun.dist,
            _Between(agent, begun.tasks),
            dict.fromkeys(begun.tasks, 0.0),
            agent.market.revenue,
        )
        plan_len, has_active = agent.market.max_plan_length, self.active is not None
        return table.insertion(self.plan, task, plan_len, has_active) >= cost + 1e-6

    def defer(self, begun: Begun) -> None:
        """Keep ``begun`` unfinished: an evaluation asked for later in the same instant
        finishes it, from the tracks as they were when it began (what this instant's
        evaluation read before deferring existed)."""
        begun.tracker = begun.tracker.snapshot()
        self._deferred = begun

    def finish_evaluation(self, agent: Agent, begun: Begun) -> Evaluation:
        """The risk, σ and costs of an evaluation begun by :meth:`begin_evaluation`."""
        self._deferred = None
        tasks, dist, reachable = begun.tasks, begun.dist, begun.reachable
        paths, times, tracker = begun.paths, begun.times, begun.tracker
        shape = agent.social_cost
        # one speed estimate per step: σ reads it, and the evaluation keeps it
        all_speeds = tracker.speeds()
        if paths:
            social = shape.covariances(tracker.velocities())
            # σ reads the speed of the people whose motion is significant: a standing
            # person's estimated speed is filter noise, not motion (docs/model.md)
            speeds = np.where(tracker.moving(), all_speeds, 0.0)
            risk = path_risks(
                paths,
                times,
                tracker.predict_blocks,
                social,
                speeds,
                impact_level=shape.cutoff / shape.amplitude,
                compiled_state=(
                    tracker.cv_state() if agent.market.risk_backend == "numba" else None
                ),
            )
        else:
            n = len(reachable)
            risk = PathRisk(
                np.zeros(n), np.zeros((n, 0)), np.zeros(n), np.zeros((n, 0), dtype=bool)
            )
        gamma = dict.fromkeys(tasks, 0.0)
        sigma = dict.fromkeys(tasks, 0.0)
        per_human = np.zeros((len(tasks), len(tracker)))
        impacts = np.zeros((len(tasks), len(tracker)), dtype=bool)
        index = {t: i for i, t in enumerate(tasks)}
        for j, t in enumerate(reachable):
            gamma[t] = float(risk.gamma[j])
            sigma[t] = float(risk.sigma[j])
            per_human[index[t]] = risk.per_human[j]
            impacts[index[t]] = risk.impacts[j]
        # f(γ) = λ·Δs·γ: γ·Δs is the path's length through personal space (a pass through a
        # known person is σ_s·√(2π) = 1.25 m), so bids do not change with the spacing
        w = agent.market.risk_weight * agent.waypoint_spacing_m
        risk_cost = {t: w * gamma[t] for t in tasks}
        # task-to-task distances on demand: a plan reads a few, and building all T² of them
        # every planning step was a fleet's cost that grew with the square of its tasks
        table = CostTable(dist, _Between(agent, tasks), risk_cost, agent.market.revenue)
        direct = {t: dist[t] + risk_cost[t] for t in tasks}
        ev = Evaluation(
            begun.t,
            tasks,
            dist,
            gamma,
            sigma,
            direct,
            table,
            list(tracker.ids),
            per_human,
            all_speeds,
            impacts,
        )
        self.last_eval = ev
        return ev

    def forget(self, agent: Agent, robots: set[str]) -> None:
        """Teammates presumed dead: their plans no longer hold tasks (passive coordination
        re-claims them); an exchange with one of them is abandoned."""
        for rid in robots:
            info = self.others.pop(rid, None)
            if info is not None:
                agent.trace("presumed_dead", teammate=rid, orphaned=list(info.tasks))
        if self.buying is not None and self.buying.seller in robots:
            self.buying = None
        for nid in [n for n, s in self.selling.items() if s.buyer in robots]:
            del self.selling[nid]

    # -- views ----------------------------------------------------------------------------

    @property
    def active(self) -> str | None:
        return self.plan[0] if self.plan else None

    def holder(self, task: str) -> str | None:
        """Who holds ``task`` as far as this robot knows (itself included)."""
        if task in self.plan:
            return self.robot_id
        best: tuple[float, str] | None = None
        for info in self.others.values():
            if task in info.tasks:
                cand = (info.costs.get(task, math.inf), info.robot)
                if task == info.active or task in info.contracted:
                    return info.robot
                if best is None or cand < best:
                    best = cand
        return best[1] if best else None

    def _locked_by_others(self) -> set[str]:
        locked: set[str] = set()
        for info in self.others.values():
            if info.active:
                locked.add(info.active)
            locked |= info.contracted
        return locked

    # -- passive coordination ---------------------------------------------------------------

    def replan(self, agent: Agent, reason: str, *, keep_active: bool = False) -> None:
        """Choose the most profitable plan given teammates' plans, adopt and broadcast it."""
        ev = self.evaluate(agent)
        excluded = set(agent.known_done) | {s.task for s in self.selling.values()}
        if not self.full_reauction:
            excluded |= self._locked_by_others()
        prefix: list[str] = []
        if keep_active and self.active and self.active in ev.tasks:
            prefix = [self.active]
        candidates = [t for t in ev.tasks if t not in excluded]
        for t in candidates:
            self.bid_log[t] = agent.now
        max_len = agent.market.max_plan_length
        plan: tuple[str, ...] = ()
        for _ in range(len(candidates) + 1):
            plan, _b = best_plan(ev.table, candidates, max_len, prefix=prefix)
            lost = [t for t in plan if t not in prefix and self._outbid(t, ev.table, plan)]
            if not lost:
                break
            candidates = [t for t in candidates if t not in lost]
        self._note_unprofitable(agent, plan, candidates, ev)
        self._adopt(agent, list(plan), ev, reason)

    def _note_unprofitable(
        self, agent: Agent, plan: tuple[str, ...], candidates: list[str], ev: Evaluation
    ) -> None:
        """Trace the tasks this robot leaves although nobody holds them, because no plan
        with them has a positive balance (eq. 1: risk can outweigh the revenue); once per
        change of that set, so a crowd that keeps a task unprofitable is one event."""
        left = sorted(
            t
            for t in candidates
            if t not in plan
            and math.isfinite(ev.dist[t])
            and self.holder(t) is None
            and ev.table.balance([t]) <= 0
        )
        if left != self._unprofitable:
            self._unprofitable = left
            if left:
                agent.trace(
                    "unprofitable",
                    tasks=left,
                    balances={t: round(ev.table.balance([t]), 3) for t in left},
                )

    def _outbid(self, task: str, table: CostTable, plan: tuple[str, ...]) -> bool:
        mine = (table.marginal(plan, task), self.robot_id)
        for info in self.others.values():
            if task in info.tasks:
                if not self.full_reauction and (task == info.active or task in info.contracted):
                    return True
                if (info.costs.get(task, math.inf), info.robot) < mine:
                    return True
        return False

    def _adopt(self, agent: Agent, plan: list[str], ev: Evaluation, reason: str) -> None:
        old = list(self.plan)
        self.plan = plan
        self.contracted &= set(plan)
        self.advertised = {t: ev.table.marginal(plan, t) for t in plan}
        if plan != old:
            agent.trace(
                "plan",
                tasks=plan,
                reason=reason,
                costs={t: round(c, 4) for t, c in self.advertised.items()},
            )
        self.broadcast_plan(agent)
        self.execute(agent)

    def _lock_claims(self, now: float) -> None:
        """Stamp each task as it becomes locked (the plan's first, or under contract) and
        forget the stamp when it stops being locked: a claim says since when a robot has
        been driving to a task, or held it under contract."""
        if not self.plan:
            # nothing to lock: the common case of a fleet's idle robots, for every plan heard
            self.claims = {}
            return
        locked = set(self.contracted)
        locked.add(self.plan[0])
        self.claims = {
            t: self.claims.get(t) or (now, self.advertised.get(t, math.inf))
            for t in self.plan
            if t in locked
        }

    def broadcast_plan(self, agent: Agent) -> None:
        self._lock_claims(agent.now)
        agent.broadcast(
            "plan",
            tasks=list(self.plan),
            costs=dict(self.advertised),
            stamp=agent.now,
            active=self.active,
            contracted=sorted(self.contracted),
            claims={t: list(c) for t, c in self.claims.items()},
            # every plan repeats the tasks known done: a lost "done" is made good by the next
            # plan, even when the robot that did the task dies or is cut off meanwhile
            done=sorted(agent.known_done),
        )

    def execute(self, agent: Agent) -> None:
        """Drive to the plan's first task (or stand still without one)."""
        self._lock_claims(agent.now)
        if self.active is None:
            if agent.goal is not None:
                agent.drop_goal("no plan")
            return
        if agent.goal != self.active:
            agent.go_to(self.active)

    def refresh_costs(self, agent: Agent) -> None:
        """Recompute the advertised cost of each task of the plan with current information."""
        ev = self.evaluate(agent)
        self.plan = [t for t in self.plan if t in ev.tasks]
        self.advertised = {t: ev.table.marginal(self.plan, t) for t in self.plan}

    def _drop(self, agent: Agent, task: str, reason: str) -> None:
        was_active = task == self.active
        self.plan = [t for t in self.plan if t != task]
        self.advertised.pop(task, None)
        self.contracted.discard(task)
        agent.trace("yield", task=task, reason=reason)
        if was_active:
            if self.plan:
                self.execute(agent)
            else:
                agent.drop_goal(reason)

    # -- messages -------------------------------------------------------------------------

    def on_message(self, agent: Agent, msg: Message) -> bool:
        """Handle a market message; returns False for kinds the market does not know."""
        kind = msg.kind
        handler = self._handlers.get(kind)
        if handler is None:
            handler = self._handlers[kind] = getattr(self, f"_on_{kind}", None)
        if handler is None:
            return False
        handler(agent, msg)
        return True

    def _on_plan(self, agent: Agent, msg: Message) -> None:
        # a fleet's R − 1 copies of every robot's plan at every planning step: the common
        # case (nothing new done, no task of ours in it) takes set operations, not loops
        p = msg.payload
        prev = self.others.get(msg.src)
        if prev is not None and prev.stamp > p["stamp"]:
            return  # reordered: an older plan arrived after a newer one
        known = agent.known_done
        done = p.get("done", ())
        if not known.issuperset(done):
            for t in done:
                if t not in known:
                    self.learn_done(agent, t)  # its "done" was lost, or came while cut off
        tasks = p["tasks"]
        claims = p.get("claims")
        info = PlanInfo(
            msg.src,
            tuple(tasks) if known.isdisjoint(tasks) else tuple(t for t in tasks if t not in known),
            dict(p["costs"]),
            float(p["stamp"]),
            p["active"],
            frozenset(p["contracted"]),
            {t: (float(c[0]), float(c[1])) for t, c in claims.items()} if claims else {},
        )
        self.others[msg.src] = info
        self._lock_claims(agent.now)  # the plan may have moved on since it was last sent
        for t in list(self.plan):
            if t in info.tasks and self._they_win(t, info):
                self._drop(agent, t, f"conflict with {msg.src}")
                if not self.plan:
                    self.replan(agent, "lost conflict")
                else:
                    self.broadcast_plan(agent)

    def _they_win(self, task: str, info: PlanInfo) -> bool:
        mine_locked = task in self.contracted or task == self.active
        theirs_locked = task in info.contracted or task == info.active
        if not self.full_reauction:
            if task in self.contracted and task not in info.contracted:
                return False
            if task in info.contracted and task not in self.contracted:
                return True
            if mine_locked and not theirs_locked:
                return False
            if theirs_locked and not mine_locked:
                return True
            if mine_locked and theirs_locked:
                return self._their_claim_first(task, info)
        mine = (self.advertised.get(task, math.inf), self.robot_id)
        theirs = (info.costs.get(task, math.inf), info.robot)
        return theirs < mine

    def _their_claim_first(self, task: str, info: PlanInfo) -> bool:
        """Two robots driving to one task claimed it without knowing of each other (in the
        same instant, or while their plans were on the way): the earlier claim (the time
        the task became locked) stands, and claims of the same instant go to the lower
        cost then (ties: lower id).

        Costs change as robots drive and people move, so comparing today's cost with a plan
        a latency old lets both robots keep the task (each reads the other's stale cost),
        and comparing at the plans' stamps lets both yield (the order flips between the
        stamps each side sees). A claim is fixed while it is held, so both sides compare
        the same numbers and agree once one plan each way has arrived. A cheaper newcomer
        can still buy the task by active coordination, as Hoplites moves active tasks."""
        t_mine, c_mine = self.claims.get(task, (math.inf, math.inf))
        t_theirs, c_theirs = info.claims.get(task, (info.stamp, info.costs.get(task, math.inf)))
        return (t_theirs, c_theirs, info.robot) < (t_mine, c_mine, self.robot_id)

    def _on_done(self, agent: Agent, msg: Message) -> None:
        self.learn_done(agent, msg.payload["task"])

    def learn_done(self, agent: Agent, task: str) -> None:
        """A task is done (here or elsewhere): forget it everywhere."""
        agent.known_done.add(task)
        for info in list(self.others.values()):
            if task in info.tasks:
                self.others[info.robot] = PlanInfo(
                    info.robot,
                    tuple(t for t in info.tasks if t != task),
                    info.costs,
                    info.stamp,
                    None if info.active == task else info.active,
                    info.contracted - {task},
                    info.claims,
                )
        if task in self.plan:
            was_active = task == self.active
            self.plan = [t for t in self.plan if t != task]
            self.advertised.pop(task, None)
            self.contracted.discard(task)
            if was_active and agent.goal == task:
                agent.drop_goal("done elsewhere")
                # on to the plan's next task: nothing else would set the robot going again
                # while it holds a plan (verify only re-advertises it)
                self.execute(agent)

    def on_arrival(self, agent: Agent, task: str) -> None:
        agent.broadcast("done", task=task)
        self.learn_done(agent, task)

    # -- introspection ----------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        return {
            "plan": list(self.plan),
            "contracts": sorted((t, sorted(p)) for t, p in self.contracts),
        }


class _Between(Mapping[str, Mapping[str, float]]):
    """``between[a][b]`` over an evaluation's tasks: the FMM distance from task a's
    location to task b's, as the agent gives it (the run keeps it: tasks do not move)."""

    def __init__(self, agent: Agent, tasks: Sequence[str]):
        self._agent, self._tasks = agent, tuple(tasks)

    def __getitem__(self, a: str) -> Mapping[str, float]:
        return _BetweenRow(self, a)

    def __iter__(self) -> Iterator[str]:
        return iter(self._tasks)

    def __len__(self) -> int:
        return len(self._tasks)


class _BetweenRow(Mapping[str, float]):
    def __init__(self, table: _Between, a: str):
        self._table, self._a = table, a

    def __getitem__(self, b: str) -> float:
        return self._table._agent.distance_between(self._a, b)

    def __iter__(self) -> Iterator[str]:
        return (b for b in self._table._tasks if b != self._a)

    def __len__(self) -> int:
        return len(self._table._tasks) - (self._a in self._table._tasks)
