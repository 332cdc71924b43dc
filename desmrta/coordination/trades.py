"""Active coordination of the market: request → quote → accept/decline → confirm, and rebids.

A buyer asks the holder of a task it could do more cheaply; the holder quotes, the buyer
accepts or declines, the holder confirms; every step has a time-out, so a lost message never
blocks a robot. Hoplites' contract rule allows one exchange per task and pair of robots; a
rebid (ARBR) re-opens a held task with the rule lifted for that round.
:class:`ActiveCoordination` is mixed into :class:`~desmrta.coordination.market.Market`, which
holds the state and the passive side it calls.
"""

from __future__ import annotations

import itertools
import math

from desmrta.coordination.records import Begun, Evaluation, PlanInfo, _Buying, _Selling
from desmrta.interfaces import Agent, Message


class ActiveCoordination:
    """The buyer's, the seller's and the rebid's side of one robot's market."""

    # the market's state (the dataclass fields of Market)
    robot_id: str
    allow_lift: bool
    trade_margin_m: float
    plan: list[str]
    advertised: dict[str, float]
    others: dict[str, PlanInfo]
    contracts: set[tuple[str, frozenset[str]]]
    contracted: set[str]
    rebid_open: dict[str, str]
    buying: _Buying | None
    selling: dict[str, _Selling]
    compensation: float
    bid_log: dict[str, float]
    _nid: itertools.count[int]

    # -- the passive side this one calls (Market's) ----------------------------------------

    @property
    def active(self) -> str | None:
        raise NotImplementedError

    def evaluate(self, agent: Agent) -> Evaluation:
        raise NotImplementedError

    def begin_evaluation(self, agent: Agent) -> Evaluation | Begun:
        raise NotImplementedError

    def cannot_win(self, agent: Agent, begun: Begun, task: str, cost: float) -> bool:
        raise NotImplementedError

    def defer(self, begun: Begun) -> None:
        raise NotImplementedError

    def finish_evaluation(self, agent: Agent, begun: Begun) -> Evaluation:
        raise NotImplementedError

    def holder(self, task: str) -> str | None:
        raise NotImplementedError

    def replan(self, agent: Agent, reason: str, *, keep_active: bool = False) -> None:
        raise NotImplementedError

    def broadcast_plan(self, agent: Agent) -> None:
        raise NotImplementedError

    def refresh_costs(self, agent: Agent) -> None:
        raise NotImplementedError

    def _adopt(self, agent: Agent, plan: list[str], ev: Evaluation, reason: str) -> None:
        raise NotImplementedError

    def _drop(self, agent: Agent, task: str, reason: str) -> None:
        raise NotImplementedError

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
        ev = self.begin_evaluation(agent)
        if isinstance(ev, Begun):
            # most of a fleet's robots are far from a rebid task: by distance alone they
            # would not ask for it, so its risk evaluation waits (deferred, not dropped:
            # one asked for later in this instant reads the tracks as they are now)
            if task not in ev.tasks or self.cannot_win(agent, ev, task, float(p["cost"]) - 1e-9):
                self.defer(ev)
                return
            ev = self.finish_evaluation(agent, ev)
        elif task not in ev.tasks:
            return
        mine = ev.table.insertion(
            self.plan, task, agent.market.max_plan_length, self.active is not None
        )
        # a rebid re-opens the task to the team: whoever is the best candidate takes it
        # (eq. 8's "r_j = argmin_r(c_tₐ,r)"), without the margin that keeps unsolicited
        # trades from thrashing; the holder is stopped and asked for it
        if mine < float(p["cost"]) - 1e-9:
            self.request(agent, task, msg.src, lift=True, rid=p["rid"])
