"""The Hoplites market without SimPy: passive and active coordination, by hand-carried messages.

Each robot is a :class:`FakeAgent` (the slice of :class:`~desmrta.sim.agent.RobotAgent` the market
uses) on a straight-line plane; a :class:`Team` records what they send and when they ask to be
called back, and the tests deliver, drop or delay those messages and advance time by hand.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import pytest
from desmrta_builtins.social_cost import IsotropicShape

from desmrta.coordination.market import Market
from desmrta.interfaces import Message
from desmrta.people.tracking import Tracker
from desmrta.sim.agent import RobotAgent
from desmrta.spec.model import MarketSpec, TrackingSpec

XY = tuple[float, float]


class FakeAgent:
    """A robot on an empty plane: distances are straight lines, paths straight segments."""

    def __init__(self, team: Team, robot_id: str, xy: XY):
        self.team = team
        self.id = robot_id
        self.xy = xy
        self.known_done: set[str] = set()
        self.tracker = Tracker(TrackingSpec())
        self.social_cost = IsotropicShape(77.0, 0.5, 10.0, 5.0)
        self.waypoint_spacing_m = 0.05
        self.market = team.spec
        self.goal: str | None = None
        self.speed_mps = 0.5

    @property
    def now(self) -> float:
        return self.team.now

    def open_tasks(self) -> list[str]:
        return [t for t in self.team.tasks if t not in self.known_done]

    def position(self) -> XY:
        return self.xy

    def distance(self, task: str, xy: XY | None = None) -> float:
        a = self.xy if xy is None else xy
        b = self.team.tasks[task]
        return math.hypot(b[0] - a[0], b[1] - a[1])

    def distance_between(self, a: str, b: str) -> float:
        return self.distance(b, self.team.tasks[a])

    def path(self, task: str, xy: XY | None = None) -> np.ndarray:
        a = np.array(self.xy if xy is None else xy)
        b = np.array(self.team.tasks[task])
        n = max(2, math.ceil(float(np.hypot(*(b - a))) / self.waypoint_spacing_m) + 1)
        return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)

    def waypoint_times(self, path: np.ndarray) -> np.ndarray:
        seg = np.hypot(*np.diff(path, axis=0).T)
        return self.now + np.concatenate(([0.0], np.cumsum(seg))) / self.speed_mps

    def go_to(self, task: str) -> None:
        self.goal = task
        self.trace("go", task=task)

    def drop_goal(self, reason: str = "") -> None:
        if self.goal is not None:
            self.trace("drop", task=self.goal, reason=reason)
        self.goal = None

    def send(self, dst: str, kind: str, **payload: Any) -> None:
        self.team.outbox.append(Message(kind, self.id, dst, self.now, dict(payload)))

    def broadcast(self, kind: str, **payload: Any) -> None:
        for dst in self.team.agents:
            if dst != self.id:
                self.send(dst, kind, **payload)

    def after(self, delay_s: float, callback: Callable[[], None]) -> None:
        self.team.timers.append((self.now + delay_s, next(self.team.seq), callback))

    def trace(self, kind: str, **fields: Any) -> None:
        self.team.events.append({"t": self.now, "kind": kind, "robot": self.id, **fields})

    def count(self, counter: str, n: int = 1) -> None:
        self.team.counters[counter] = self.team.counters.get(counter, 0) + n


@dataclass
class Team:
    """The robots, their markets, and the messages and time-outs between them."""

    tasks: dict[str, XY]
    spec: MarketSpec = field(default_factory=MarketSpec)
    now: float = 0.0
    agents: dict[str, FakeAgent] = field(default_factory=dict)
    markets: dict[str, Market] = field(default_factory=dict)
    outbox: list[Message] = field(default_factory=list)
    timers: list[tuple[float, int, Callable[[], None]]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    seq: Any = field(default_factory=lambda: iter(range(10**9)))

    def add(self, robot_id: str, xy: XY, **market: Any) -> None:
        self.agents[robot_id] = FakeAgent(self, robot_id, xy)
        self.markets[robot_id] = Market(robot_id, **market)

    def __getitem__(self, robot_id: str) -> tuple[Market, RobotAgent]:
        """The market and, typed as the real thing, the agent it is called with."""
        return self.markets[robot_id], cast(RobotAgent, self.agents[robot_id])

    def move(self, robot_id: str, xy: XY) -> None:
        self.agents[robot_id].xy = xy

    def take(self, kind: str | None = None, dst: str | None = None) -> list[Message]:
        """Remove and return the queued messages of ``kind`` to ``dst`` (all by default)."""
        hit = [
            m
            for m in self.outbox
            if (kind is None or m.kind == kind) and (dst is None or m.dst == dst)
        ]
        self.outbox = [m for m in self.outbox if m not in hit]
        return hit

    def drop(self, kind: str, dst: str | None = None) -> int:
        """Lose the queued messages of ``kind``."""
        return len(self.take(kind, dst))

    def deliver(self, messages: Iterable[Message]) -> None:
        for m in messages:
            handled = self.markets[m.dst].on_message(cast(RobotAgent, self.agents[m.dst]), m)
            assert handled, m.kind

    def pump(self, kind: str | None = None, limit: int = 100) -> None:
        """Deliver queued messages (of ``kind``) in order, with whatever they cause, until none."""
        for _ in range(limit):
            batch = self.take(kind)
            if not batch:
                return
            self.deliver(batch)
        raise AssertionError("messages keep coming")

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass, firing the call-backs that fall due."""
        end = self.now + dt
        while True:
            due = sorted(t for t in self.timers if t[0] <= end + 1e-12)
            if not due:
                break
            first = due[0]
            self.timers.remove(first)
            self.now = max(self.now, first[0])
            first[2]()
        self.now = end

    def kinds(self, kind: str, robot: str | None = None) -> list[dict[str, Any]]:
        return [e for e in self.events if e["kind"] == kind and robot in (None, e["robot"])]


CONTRACT = ("t1", frozenset({"r1", "r2"}))


def _team(lift1: bool = False, lift2: bool = False, third: bool = False) -> Team:
    """r1 at the origin, r2 10 m east, task t1 between them at x = 4 (nearer r1)."""
    team = Team({"t1": (4.0, 0.0)})
    team.add("r1", (0.0, 0.0), allow_lift=lift1)
    team.add("r2", (10.0, 0.0), allow_lift=lift2)
    if third:
        team.add("r3", (4.0, 10.0))
    return team


def _r1_holds_t1(team: Team) -> None:
    """r1 plans t1, everyone hears it and plans around it."""
    m1, a1 = team["r1"]
    m1.replan(a1, "start")
    team.pump()
    for rid in team.markets:
        if rid != "r1":
            m, a = team[rid]
            m.replan(a, "start")
    team.pump()


def _r1_falls_behind(team: Team, at: float = 1.0) -> None:
    """r1 is sent back 5 m west: t1 now costs it 9 m against r2's 6 m."""
    m1, a1 = team["r1"]
    team.now = at
    team.move("r1", (-5.0, 0.0))
    m1.refresh_costs(a1)
    m1.broadcast_plan(a1)
    team.pump("plan")


def _sell_t1_to_r2(team: Team) -> None:
    _r1_holds_t1(team)
    _r1_falls_behind(team)
    m2, a2 = team["r2"]
    assert m2.consider_buying(a2)
    team.pump()


# -- request → quote → accept → confirm ------------------------------------------------------


def test_a_sale_moves_the_task_and_records_the_contract_on_both_sides() -> None:
    team = _team()
    _r1_holds_t1(team)
    m1, _ = team["r1"]
    m2, a2 = team["r2"]
    assert m1.plan == ["t1"]
    assert m2.plan == []
    assert team.agents["r1"].goal == "t1"
    _r1_falls_behind(team)

    assert m2.consider_buying(a2)
    (request,) = team.take()
    assert (request.kind, request.dst) == ("request", "r1")
    assert request.payload["task"] == "t1"
    assert request.payload["lift"] is False
    team.deliver([request])
    (quote,) = team.take()
    assert quote.kind == "quote"
    # what r1 loses by giving t1 up: its revenue less the 9 m it would drive
    assert quote.payload["price"] == pytest.approx(100.0 - 9.0)
    team.deliver([quote])
    (accept,) = team.take()
    assert accept.kind == "accept"  # r2 gains 100 − 6 > 91
    team.deliver([accept])
    confirm = team.take("confirm")
    assert len(confirm) == 1
    assert team.counters == {"active_coordinations": 1}
    assert m1.plan == []
    assert team.agents["r1"].goal is None
    team.deliver(confirm)
    team.pump()

    assert m2.plan == ["t1"]
    assert m2.contracted == {"t1"}
    assert team.agents["r2"].goal == "t1"
    assert CONTRACT in m1.contracts
    assert CONTRACT in m2.contracts
    assert m1.compensation == pytest.approx(91.0)
    assert m2.compensation == pytest.approx(-91.0)
    assert m1.buying is None and m2.buying is None
    assert m1.selling == {} and m2.selling == {}
    # counted once, by the seller, however many messages the exchange took
    assert team.counters == {"active_coordinations": 1}
    assert [e["robot"] for e in team.kinds("sold")] == ["r1"]
    assert [e["robot"] for e in team.kinds("contract")] == ["r2"]
    # r1 now knows t1 is r2's, under contract, and does not take it back by passive replanning
    assert m1.holder("t1") == "r2"
    assert m1.others["r2"].contracted == frozenset({"t1"})
    m1, a1 = team["r1"]
    m1.replan(a1, "idle")
    assert m1.plan == []


def test_a_quote_for_a_task_already_back_in_the_plan_is_declined() -> None:
    # Before: with the quote late (latency), passive coordination had meanwhile put the task
    # into the buyer's plan, and pricing its insertion a second time raised KeyError.
    team = _team()
    _r1_holds_t1(team)
    _r1_falls_behind(team)
    m2, a2 = team["r2"]
    assert m2.consider_buying(a2)
    team.pump("request")
    (quote,) = team.take("quote")
    m2.plan = ["t1"]  # r1 yielded it, and r2's replan took it while the quote travelled
    m2.advertised = {"t1": 6.0}
    team.deliver([quote])
    (decline,) = team.take()
    assert decline.kind == "decline"
    assert m2.buying is None and m2.plan == ["t1"]


def test_no_request_unless_the_buyer_beats_the_holder_by_the_margin() -> None:
    team = _team()
    _r1_holds_t1(team)
    m2, a2 = team["r2"]
    m1, a1 = team["r1"]
    assert not m2.consider_buying(a2)  # 6 m against r1's 4 m
    for t, x, asks in [(1.0, -2.05, False), (2.0, -2.2, True)]:
        # r1 at 6.05 m, then 6.2 m, from t1, against r2's 6 m and a 0.1 m margin
        team.now = t
        team.move("r1", (x, 0.0))
        m1.refresh_costs(a1)
        m1.broadcast_plan(a1)
        team.pump()
        assert m2.consider_buying(a2) is asks
    (request,) = team.take()
    assert request.payload["task"] == "t1"


def test_the_buyer_declines_a_price_above_its_gain() -> None:
    team = _team()
    _r1_holds_t1(team)
    _r1_falls_behind(team)
    m2, a2 = team["r2"]
    assert m2.consider_buying(a2)
    team.pump("request")
    (quote,) = team.take("quote")
    dear = Message("quote", "r1", "r2", team.now, {**quote.payload, "price": 95.0})
    team.deliver([dear])  # r2 gains only 100 − 6 = 94
    (decline,) = team.take()
    assert decline.kind == "decline"
    assert m2.buying is None
    team.deliver([decline])
    m1, _ = team["r1"]
    assert m1.selling == {}
    assert m1.plan == ["t1"]
    assert "active_coordinations" not in team.counters


# -- the contract rule -----------------------------------------------------------------------


def _r2_falls_behind(team: Team) -> None:
    """After the sale, r2 is sent 20 m further east: r1 (at 9 m) would now do t1 cheaper."""
    m2, a2 = team["r2"]
    team.now = 2.0
    team.move("r2", (30.0, 0.0))
    m2.refresh_costs(a2)
    m2.broadcast_plan(a2)
    team.pump("plan")


def test_a_buyer_does_not_ask_again_for_a_task_under_contract_with_the_holder() -> None:
    team = _team()
    _sell_t1_to_r2(team)
    _r2_falls_behind(team)
    m1, a1 = team["r1"]
    assert not m1.consider_buying(a1)
    assert team.take("request") == []
    # unless the rule is lifted for that task (ARBR's trigger)
    assert m1.consider_buying(a1, lift_for="t1")
    (request,) = team.take("request")
    assert request.payload["lift"] is True


@pytest.mark.parametrize(
    ("holder_lifts", "requester_lifts", "outcome"),
    [
        pytest.param(False, False, "contract", id="non-adaptive-holder/plain-request"),
        pytest.param(False, True, "contract", id="non-adaptive-holder/lifting-request"),
        pytest.param(True, False, "contract", id="arbr-holder/plain-request"),
        pytest.param(True, True, "sold", id="arbr-holder/lifting-request"),
    ],
)
def test_second_coordination_for_the_same_task_and_pair(
    holder_lifts: bool, requester_lifts: bool, outcome: str
) -> None:
    team = _team(lift2=holder_lifts)
    _sell_t1_to_r2(team)
    _r2_falls_behind(team)
    m1, a1 = team["r1"]
    m2, _ = team["r2"]
    m1.request(a1, "t1", "r2", lift=requester_lifts)
    team.pump()
    if outcome == "contract":
        (refusal,) = team.kinds("refuse", "r2")
        assert refusal["reason"] == "contract"
        assert team.kinds("refused", "r1")[0]["reason"] == "contract"
        assert m2.plan == ["t1"]
        assert m1.buying is None
        assert team.counters == {"active_coordinations": 1}
    else:
        assert team.counters == {"active_coordinations": 2}
        assert m1.plan == ["t1"]
        assert m2.plan == []
        assert [e["robot"] for e in team.kinds("sold")] == ["r1", "r2"]


@pytest.mark.parametrize("holder_lifts", [False, True], ids=["non-adaptive", "arbr"])
def test_an_open_rebid_allows_a_second_coordination(holder_lifts: bool) -> None:
    team = _team(lift2=holder_lifts)
    _sell_t1_to_r2(team)
    _r2_falls_behind(team)
    m1, _ = team["r1"]
    m2, a2 = team["r2"]
    m2.rebid(a2, "t1")
    (rebid,) = team.take("rebid")
    assert rebid.payload["cost"] == pytest.approx(26.0)
    rid = rebid.payload["rid"]
    assert m2.rebid_open == {"t1": rid}
    team.deliver([rebid])
    (request,) = team.take("request")
    assert request.payload["rid"] == rid
    team.deliver([request])
    team.pump()
    assert team.kinds("refuse") == []
    assert team.counters == {"active_coordinations": 2}
    assert m1.plan == ["t1"]
    assert m2.plan == []
    assert m2.rebid_open == {}  # the sale closes the rebid


def test_a_closed_rebid_no_longer_lifts_the_rule() -> None:
    team = _team()
    _sell_t1_to_r2(team)
    _r2_falls_behind(team)
    m2, a2 = team["r2"]
    m2.rebid(a2, "t1")
    rebid = team.take("rebid")
    team.advance(2.0 * team.spec.message_timeout_s + 0.01)
    assert m2.rebid_open == {}
    assert team.kinds("rebid_kept", "r2")
    team.deliver(rebid)  # heard too late: r1 asks with the old round's id
    team.pump()
    assert team.kinds("refuse", "r2")[0]["reason"] == "contract"
    assert m2.plan == ["t1"]
    assert team.counters == {"active_coordinations": 1}


def test_a_rebid_draws_no_request_from_a_robot_that_cannot_do_better() -> None:
    team = _team()
    _sell_t1_to_r2(team)  # r2 is at 6 m, r1 at 9 m
    m2, a2 = team["r2"]
    team.now = 2.0
    m2.rebid(a2, "t1")
    team.pump("rebid")
    assert team.take("request") == []


def test_a_rebid_a_robot_cannot_win_by_distance_is_not_risk_evaluated_until_asked(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """r1 (9 m from t1) hears r2's rebid (6 m): distance alone rules out a request, so the
    risk waits; asked for later in the same instant, the evaluation reads the tracks as
    they were when the rebid came, as one made then would have."""
    from desmrta.coordination import market as market_module

    team = _team()
    _sell_t1_to_r2(team)
    m1, a1 = team["r1"]
    m2, a2 = team["r2"]
    team.now = 2.0
    a1.tracker.update(1.9, ["h1"], np.array([[-2.0, 0.3]]))
    then = Market("r1", plan=list(m1.plan)).evaluate(a1)  # no memo: the tracks of now
    calls = []
    real = market_module.path_risks
    monkeypatch.setattr(
        market_module, "path_risks", lambda *a, **k: calls.append(1) or real(*a, **k)
    )
    m2.rebid(a2, "t1")
    team.pump("rebid")
    assert team.take("request") == [] and calls == []
    # the person is seen again in the same instant, elsewhere
    a1.tracker.update(2.0, ["h1"], np.array([[-1.0, 0.0]]))
    later = m1.evaluate(a1)
    assert calls == [1]
    assert later.gamma == then.gamma and later.gamma["t1"] > 0.0
    assert Market("r1", plan=list(m1.plan)).evaluate(a1).gamma != then.gamma
    assert m1.evaluate(a1) is later  # and it is this instant's evaluation from now on


# -- time-outs -----------------------------------------------------------------------------


def _exchange_started(team: Team) -> None:
    _r1_holds_t1(team)
    _r1_falls_behind(team)
    m2, a2 = team["r2"]
    assert m2.consider_buying(a2)


def test_a_lost_request_times_out() -> None:
    team = _team()
    _exchange_started(team)
    m2, a2 = team["r2"]
    assert team.drop("request") == 1
    assert m2.buying is not None
    assert not m2.consider_buying(a2)  # one exchange at a time
    team.advance(team.spec.message_timeout_s)
    assert m2.buying is None
    assert team.kinds("coordination_timeout", "r2")[0]["stage"] == "requested"
    assert m2.consider_buying(a2)  # free to ask again


def test_a_lost_quote_times_out_on_both_sides() -> None:
    team = _team()
    _exchange_started(team)
    m1, _ = team["r1"]
    m2, _ = team["r2"]
    team.pump("request")
    assert team.drop("quote") == 1
    assert m1.selling and m2.buying is not None
    team.advance(team.spec.message_timeout_s)
    assert m1.selling == {}
    assert m2.buying is None
    assert m1.plan == ["t1"]
    # and the seller is not left "busy"
    again = Message("request", "r2", "r1", team.now, {"task": "t1", "nid": "x", "lift": False})
    team.deliver([again])
    assert team.kinds("quote", "r1")[-1]["nid"] == "x"


def test_a_lost_accept_times_out_and_nothing_moves() -> None:
    team = _team()
    _exchange_started(team)
    m1, _ = team["r1"]
    m2, _ = team["r2"]
    team.pump("request")
    team.pump("quote")
    assert team.drop("accept") == 1
    assert m2.buying is not None and m2.buying.stage == "accepted"
    team.advance(team.spec.message_timeout_s)
    assert m1.selling == {}
    assert m2.buying is None
    assert {e["stage"] for e in team.kinds("coordination_timeout")} == {"quoted", "accepted"}
    assert m1.plan == ["t1"]
    assert m2.plan == []
    assert "active_coordinations" not in team.counters


def test_an_accept_after_the_quote_timed_out_is_ignored() -> None:
    team = _team()
    _exchange_started(team)
    m1, _ = team["r1"]
    team.pump("request")
    team.pump("quote")
    late = team.take("accept")
    team.advance(team.spec.message_timeout_s)
    team.deliver(late)
    assert team.take("confirm") == []
    assert m1.plan == ["t1"]
    assert "active_coordinations" not in team.counters
