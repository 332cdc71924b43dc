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
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from desmrta.coordination.plans import CostTable, best_plan
from desmrta.coordination.risk import PathRisk, path_risks
from desmrta.interfaces import Agent, BoolArray, FloatArray, Message


@dataclass(frozen=True)
class PlanInfo:
    """A teammate's plan as last heard."""

    robot: str
    tasks: tuple[str, ...]
    costs: Mapping[str, float]
    stamp: float
    active: str | None
    contracted: frozenset[str]
    #: locked task → (when it became locked, its cost then): see :meth:`Market._they_win`
    claims: Mapping[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class Evaluation:
    """Costs and risks of every open task for this robot at one planning step."""

    t: float
    tasks: list[str]
    dist: dict[str, float]
    gamma: dict[str, float]
    sigma: dict[str, float]
    direct_cost: dict[str, float]
    table: CostTable
    human_ids: list[str]
    per_human: FloatArray
    speeds: FloatArray
    #: (tasks, people): whether each person impacts each task's path (reaches the costmap's
    #: cutoff at one waypoint in expectation)
    impacts: BoolArray


@dataclass
class _Buying:
    nid: str
    task: str
    seller: str
    lift: bool
    stage: str  # "requested" | "accepted"


@dataclass
class _Selling:
    nid: str
    task: str
    buyer: str
    price: float


@dataclass
class Market:
    """One robot's market state.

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
    _between: dict[tuple[str, str], float] = field(default_factory=dict)
    _unprofitable: list[str] = field(default_factory=list)

    # -- evaluation ---------------------------------------------------------------------

    def evaluate(self, agent: Agent) -> Evaluation:
        """Distance, risk γ, uncertainty σ and cost of every open task, from here and now."""
        if self.last_eval is not None and self.last_eval.t == agent.now:
            tasks_now = agent.open_tasks()
            if tasks_now == self.last_eval.tasks:
                return self.last_eval
        tasks = agent.open_tasks()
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
        shape = agent.social_cost
        # one speed estimate per step: σ reads it, and the evaluation keeps it
        all_speeds = tracker.speeds()
        if len(tracker) and reachable:
            paths = [agent.path(t) for t in reachable]
            times = [agent.waypoint_times(p) for p in paths]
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
        between = {a: {b: self._dist_between(agent, a, b) for b in tasks if b != a} for a in tasks}
        table = CostTable(dist, between, risk_cost, agent.market.revenue)
        direct = {t: dist[t] + risk_cost[t] for t in tasks}
        ev = Evaluation(
            agent.now,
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

    def _dist_between(self, agent: Agent, a: str, b: str) -> float:
        key = (a, b)
        d = self._between.get(key)
        if d is None:
            d = agent.distance_between(a, b)
            self._between[key] = d
        return d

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
        locked = set(self.contracted)
        if self.plan:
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
        handler = getattr(self, f"_on_{msg.kind}", None)
        if handler is None:
            return False
        handler(agent, msg)
        return True

    def _on_plan(self, agent: Agent, msg: Message) -> None:
        p = msg.payload
        prev = self.others.get(msg.src)
        if prev is not None and prev.stamp > p["stamp"]:
            return  # reordered: an older plan arrived after a newer one
        for t in p.get("done", ()):
            if t not in agent.known_done:
                self.learn_done(agent, t)  # its "done" was lost, or came while cut off
        info = PlanInfo(
            msg.src,
            tuple(t for t in p["tasks"] if t not in agent.known_done),
            dict(p["costs"]),
            float(p["stamp"]),
            p["active"],
            frozenset(p["contracted"]),
            {t: (float(c[0]), float(c[1])) for t, c in p.get("claims", {}).items()},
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

    # -- active coordination: buyer ---------------------------------------------------------

    def consider_buying(self, agent: Agent, *, lift_for: str | None = None) -> bool:
        """Ask the holder of the task this robot could do most cheaply, if any beats its cost.

        Args:
            lift_for: a task for which the contract rule is lifted (ARBR's trigger).

        Returns:
            whether a request was sent.
        """
        if self.buying is not None or self.selling:
            return False
        ev = self.evaluate(agent)
        keep_first = self.active is not None
        best: tuple[float, str, str] | None = None
        for t in ev.tasks:
            if t in self.plan:
                continue
            holder = self.holder(t)
            if holder is None or holder == self.robot_id:
                continue
            lift = t == lift_for
            if self._has_contract(t, holder) and not lift:
                continue
            theirs = self.others[holder].costs.get(t, math.inf)
            mine = ev.table.insertion(self.plan, t, agent.market.max_plan_length, keep_first)
            gain = theirs - mine
            if gain > self.trade_margin_m and (best is None or (-gain, t) < (-best[0], best[1])):
                best = (gain, t, holder)
        if best is None:
            return False
        _, task, holder = best
        self.request(agent, task, holder, lift=task == lift_for)
        return True

    def request(self, agent: Agent, task: str, holder: str, *, lift: bool, rid: str = "") -> None:
        """Start active coordination for ``task`` with its holder."""
        nid = f"{self.robot_id}#{next(self._nid)}"
        self.bid_log[task] = agent.now
        self.buying = _Buying(nid, task, holder, lift, "requested")
        agent.trace("request", task=task, to=holder, nid=nid, lift=lift)
        agent.send(holder, "request", task=task, nid=nid, lift=lift, rid=rid)
        agent.after(
            agent.market.message_timeout_s, lambda: self._buyer_timeout(agent, nid, "requested")
        )

    def _buyer_timeout(self, agent: Agent, nid: str, stage: str) -> None:
        b = self.buying
        if b is not None and b.nid == nid and b.stage == stage:
            agent.trace("coordination_timeout", task=b.task, nid=nid, stage=stage)
            self.buying = None

    def _on_quote(self, agent: Agent, msg: Message) -> None:
        b = self.buying
        p = msg.payload
        if b is None or b.nid != p["nid"]:
            return
        price = p.get("price")
        if price is None:
            agent.trace("refused", task=b.task, by=msg.src, reason=p.get("reason", ""))
            self.buying = None
            return
        ev = self.evaluate(agent)
        if b.task not in ev.tasks or b.task in self.plan:
            # done meanwhile, or back in the plan by passive coordination while the quote was
            # on its way (a late message): there is nothing left to buy
            agent.send(msg.src, "decline", nid=b.nid)
            self.buying = None
            return
        mine = ev.table.insertion(
            self.plan, b.task, agent.market.max_plan_length, self.active is not None
        )
        gain = agent.market.revenue - mine
        if gain > price:
            b.stage = "accepted"
            agent.trace("accept", task=b.task, to=msg.src, price=round(price, 4), nid=b.nid)
            agent.send(msg.src, "accept", nid=b.nid)
            agent.after(
                agent.market.message_timeout_s,
                lambda: self._buyer_timeout(agent, b.nid, "accepted"),
            )
        else:
            agent.send(msg.src, "decline", nid=b.nid)
            self.buying = None

    def _on_confirm(self, agent: Agent, msg: Message) -> None:
        b = self.buying
        p = msg.payload
        if b is None or b.nid != p["nid"]:
            return
        self.buying = None
        task = b.task
        if task in agent.known_done:
            return
        self.contracts.add((task, frozenset((self.robot_id, msg.src))))
        self.compensation -= float(p["price"])
        agent.trace(
            "contract",
            task=task,
            seller=msg.src,
            buyer=self.robot_id,
            price=round(float(p["price"]), 4),
            nid=b.nid,
        )
        ev = self.evaluate(agent)
        if task in self.plan or task not in ev.tasks:
            # it re-entered the plan by passive coordination while the exchange ran
            if task in self.plan:
                self.contracted.add(task)
            self.broadcast_plan(agent)
            return
        # the bought task goes where it costs least; the robot's own active task stays first
        plan = list(self.plan)
        keep_first = self.active is not None
        best_i, best_c = len(plan), math.inf
        for i in range(1 if keep_first else 0, len(plan) + 1):
            c = ev.table.cost([*plan[:i], task, *plan[i:]])
            if c < best_c:
                best_i, best_c = i, c
        plan.insert(best_i, task)
        while len(plan) > agent.market.max_plan_length:
            # the plan's last other task goes back to the team, not the one just bought
            # (the seller has dropped it: cut here, nobody would hold it)
            plan.pop(max(i for i, t in enumerate(plan) if t != task))
        self.contracted.add(task)
        self._adopt(agent, plan, ev, f"bought from {msg.src}")

    # -- active coordination: seller --------------------------------------------------------

    def _on_request(self, agent: Agent, msg: Message) -> None:
        p = msg.payload
        task, nid, buyer = p["task"], p["nid"], msg.src
        reason = ""
        if task not in self.plan or task in agent.known_done:
            reason = "not held"
        elif self.selling or (self.buying is not None and not self._yield_to(buyer)):
            # one exchange at a time: two simultaneous trades priced on each other's old
            # plans can swap tasks into a worse allocation than either alone
            reason = "busy"
        elif self._has_contract(task, buyer):
            lifted = (p.get("rid") and self.rebid_open.get(task) == p["rid"]) or (
                p.get("lift") and self.allow_lift
            )
            if not lifted:
                reason = "contract"
        if reason:
            agent.trace("refuse", task=task, to=buyer, reason=reason, nid=nid)
            agent.send(buyer, "quote", nid=nid, price=None, reason=reason)
            return
        ev = self.evaluate(agent)
        marginal = ev.table.marginal(self.plan, task)
        price = max(0.0, agent.market.revenue - marginal)
        self.selling[nid] = _Selling(nid, task, buyer, price)
        agent.trace("quote", task=task, to=buyer, price=round(price, 4), nid=nid)
        agent.send(buyer, "quote", nid=nid, price=price)
        agent.after(agent.market.message_timeout_s, lambda: self._seller_timeout(agent, nid))

    def _yield_to(self, requester: str) -> bool:
        """Two robots that asked each other in the same instant would refuse each other
        ("busy") at every planning step in lockstep; the lower id goes first, so the
        higher one abandons its own request (still unanswered) and serves the other."""
        b = self.buying
        if b is None or b.stage != "requested" or requester >= self.robot_id:
            return False
        self.buying = None  # its quote, if it comes, no longer matches and is ignored
        return True

    def _seller_timeout(self, agent: Agent, nid: str) -> None:
        if self.selling.pop(nid, None) is not None:
            agent.trace("coordination_timeout", nid=nid, stage="quoted")

    def _on_decline(self, agent: Agent, msg: Message) -> None:
        s = self.selling.pop(msg.payload["nid"], None)
        if s is not None:
            agent.trace("declined", task=s.task, by=msg.src, nid=s.nid)

    def _on_accept(self, agent: Agent, msg: Message) -> None:
        s = self.selling.pop(msg.payload["nid"], None)
        if s is None or s.task not in self.plan:
            return  # too late: the quote timed out; the buyer's confirm time-out frees it
        self.contracts.add((s.task, frozenset((self.robot_id, s.buyer))))
        self.compensation += s.price
        self.rebid_open.pop(s.task, None)
        agent.count("active_coordinations")
        agent.trace("sold", task=s.task, buyer=s.buyer, price=round(s.price, 4), nid=s.nid)
        agent.send(s.buyer, "confirm", nid=s.nid, task=s.task, price=s.price)
        sold_cost = self.advertised.get(s.task, 0.0)
        self._drop(agent, s.task, f"sold to {s.buyer}")
        # until the buyer's own plan arrives, remember that it holds the task under contract,
        # so this robot's next replan does not take it straight back
        prev = self.others.get(s.buyer)
        self.others[s.buyer] = PlanInfo(
            s.buyer,
            (*(prev.tasks if prev else ()), s.task),
            {**(prev.costs if prev else {}), s.task: sold_cost},
            prev.stamp if prev else agent.now,
            prev.active if prev and prev.active else s.task,
            (prev.contracted if prev else frozenset()) | {s.task},
        )
        if self.plan:
            self.refresh_costs(agent)
            self.broadcast_plan(agent)
        else:
            self.replan(agent, "sold active task")

    def _has_contract(self, task: str, other: str) -> bool:
        return (task, frozenset((self.robot_id, other))) in self.contracts

    # -- rebidding (ARBR) ---------------------------------------------------------------------

    def rebid(self, agent: Agent, task: str) -> None:
        """Re-open a held task to the team with the contract rule lifted for this round."""
        rid = f"{self.robot_id}@{next(self._nid)}"
        self.bid_log[task] = agent.now
        self.rebid_open[task] = rid
        self.refresh_costs(agent)
        cost = self.advertised.get(task, math.inf)
        agent.trace("rebid", task=task, cost=round(cost, 4), rid=rid)
        agent.broadcast("rebid", task=task, cost=cost, rid=rid)
        agent.after(agent.market.message_timeout_s * 2, lambda: self._close_rebid(agent, task, rid))

    def _close_rebid(self, agent: Agent, task: str, rid: str) -> None:
        if self.rebid_open.get(task) == rid:
            del self.rebid_open[task]
            if task in self.plan:
                agent.trace("rebid_kept", task=task, rid=rid)

    def _on_rebid(self, agent: Agent, msg: Message) -> None:
        p = msg.payload
        task = p["task"]
        if self.buying is not None or task in self.plan or task in agent.known_done:
            return
        ev = self.evaluate(agent)
        if task not in ev.tasks:
            return
        mine = ev.table.insertion(
            self.plan, task, agent.market.max_plan_length, self.active is not None
        )
        # a rebid re-opens the task to the team: whoever is the best candidate takes it
        # (eq. 8's "r_j = argmin_r(c_tₐ,r)"), without the margin that keeps unsolicited
        # trades from thrashing; the holder is stopped and asked for it
        if mine < float(p["cost"]) - 1e-9:
            self.request(agent, task, msg.src, lift=True, rid=p["rid"])

    # -- introspection ----------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        return {
            "plan": list(self.plan),
            "contracts": sorted((t, sorted(p)) for t, p in self.contracts),
        }
